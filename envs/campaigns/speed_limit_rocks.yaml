# The two speed limits of speed_limit.yaml on rock_on_trail 39000-39199 (300 steps each), the
# worlds of docs/campaign_steer_dagger_rocks/, predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/speed_limit_rocks.yaml --out runs/speed_limit_rocks --workers 2
#   offroad-sim report runs/speed_limit_rocks --out docs/campaign_speed_limit_rocks
campaign: speed_limit_rocks
scenarios: [rock_on_trail]
seeds: "39000:39200"
max_steps: 300
stacks:
  - {name: steer_max60d, policy: runs/steer_max60d, perception: default}
  - {name: steer_max575d, policy: runs/steer_max575d, perception: default}

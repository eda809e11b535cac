# The two stacks of steer_head7_trails.yaml on rock_on_trail 39000-39199 (300 steps each), the
# worlds of docs/campaign_steer_dagger_rocks/, predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/steer_head7_rocks.yaml --out runs/steer_head7_rocks --workers 2
#   offroad-sim report runs/steer_head7_rocks --out docs/campaign_steer_head7_rocks
campaign: steer_head7_rocks
scenarios: [rock_on_trail]
seeds: "39000:39200"
max_steps: 300
stacks:
  - {name: steer_head7, policy: runs/steer_head7, perception: default}
  - {name: steer_on090, policy: runs/steer_on090, perception: default}

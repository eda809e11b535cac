# grid_r6_c1 and steer_r6 (grid_r6_c1's policy after four rounds of steering DAgger, its brake head
# unchanged) on 200 fresh rock_on_trail worlds 39000-39199 (300 steps each), predicted labels, rig
# zed2i, no shield: world seeds never used in training, tuning or choosing (see steer_dagger.yaml).
#   offroad-sim evaluate --campaign envs/campaigns/steer_dagger_rocks.yaml --out runs/steer_dagger_rocks --workers 2
#   offroad-sim report runs/steer_dagger_rocks --out docs/campaign_steer_dagger_rocks
campaign: steer_dagger_rocks
scenarios: [rock_on_trail]
seeds: "39000:39200"
max_steps: 300
stacks:
  - {name: grid_r6_c1, policy: runs/grid_r6_c1, perception: default}
  - {name: steer_r6, policy: runs/steer_r6, perception: default}

# The shipped policy (policies/policy_steer, --policy default) on 200 more fresh rock_on_trail
# worlds 42000-42199 (300 steps each), the worlds warm_rocks.yaml measured warm_steer on: world
# seeds never used in training, tuning or choosing. Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/steer_rocks_42.yaml --out runs/steer_rocks_42 --workers 2
#   offroad-sim report runs/steer_rocks_42 --out docs/campaign_steer_rocks_42
campaign: steer_rocks_42
scenarios: [rock_on_trail]
seeds: "42000:42200"
max_steps: 300
stacks:
  - {name: policy_steer, policy: policies/policy_steer, perception: default}

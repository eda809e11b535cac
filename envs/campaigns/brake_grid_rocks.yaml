# The shipped ground-grid brake head (policies/policy_grid, no shield) on 100 rock_on_trail worlds,
# 300 steps each (a rock blocks the trail: stopping before it is the expected behaviour), seeds
# 35000-35099 under the default rig; never used in training, tuning or for the first grid head.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_rocks.yaml --out runs/brake_grid_rocks --workers 2
#   offroad-sim report runs/brake_grid_rocks --out docs/campaign_brake_grid_rocks
campaign: brake_grid_final_rocks
scenarios: [rock_on_trail]
seeds: "35000:35100"
max_steps: 300
stacks:
  - {name: policy_grid, policy: policies/policy_grid, perception: default}

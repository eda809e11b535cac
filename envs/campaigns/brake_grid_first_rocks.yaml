# The first ground-grid brake head (runs/brake_grid, as in brake_grid_first.yaml; no shield) on 100
# rock_on_trail worlds, 300 steps each (a rock blocks the trail: stopping before it is the expected
# behaviour), seeds 33000-33099 under the default rig; never used in training or tuning. The
# recorded run drove the same folder copied to policies/policy_grid.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_first_rocks.yaml --out runs/brake_grid_first_rocks --workers 2
#   offroad-sim report runs/brake_grid_first_rocks --out docs/campaign_brake_grid_first_rocks
campaign: brake_grid_rocks
scenarios: [rock_on_trail]
seeds: "33000:33100"
max_steps: 300
stacks:
  - {name: policy_grid, policy: runs/brake_grid, perception: default}

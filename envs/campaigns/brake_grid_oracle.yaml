# policies/policy_grid (base policy and head both trained on the shipped segmenter's predicted
# labels) driven on oracle labels (the ground truth's), under the default rig (zed2i), on the
# worlds of brake_grid.yaml (trails 35000-35029): the "trained on predicted, driven on oracle" cell of
# the trained-on x driven-on table (brake_grid.yaml is the predicted-on-predicted one). Its rock
# worlds: brake_grid_oracle_rocks.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_oracle.yaml --out runs/brake_grid_oracle --workers 2
#   offroad-sim report runs/brake_grid_oracle --out docs/campaign_brake_grid_oracle
campaign: brake_grid_oracle
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "35000:35030"
stacks:
  - {name: policy_grid_on_oracle, policy: policies/policy_grid, perception: oracle}

# The 2 x 2 for the ground-grid brake head on the trails: as brake_grid_2x2_rocks.yaml, on the trail
# worlds of brake_latch.yaml (36000-36029), whose pilot and policy_grid rows are the baseline and
# the predicted-on-predicted cell.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_2x2.yaml --out runs/brake_grid_2x2 --workers 2
#   offroad-sim report runs/brake_grid_2x2 --out docs/campaign_brake_grid_2x2
campaign: brake_grid_2x2
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "36000:36030"
stacks:
  - {name: grid_oracle_on_pred, policy: runs/brake_grid_on_oracle, perception: default}
  - {name: grid_oracle_on_oracle, policy: runs/brake_grid_on_oracle, perception: oracle}
  - {name: grid_pred_on_oracle, policy: policies/policy_grid, perception: oracle}

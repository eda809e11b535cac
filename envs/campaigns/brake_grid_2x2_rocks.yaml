# The 2 x 2 for the ground-grid brake head on rock worlds (its trails are not measured):
# policy_grid's head (trained on predicted labels) and the same recipe trained on oracle labels
# (`train-brake --perception oracle`, runs/brake_grid_on_oracle), each driven on predicted
# (perception: default) and oracle labels, no shield, under the default rig, on the first 100
# rock_on_trail worlds of brake_latch_rocks.yaml (36000-36099, 300 steps each), whose policy_grid
# rows there are the predicted-on-predicted cell.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_2x2_rocks.yaml --out runs/brake_grid_2x2_rocks --workers 2
#   offroad-sim report runs/brake_grid_2x2_rocks --out docs/campaign_brake_grid_2x2_rocks
campaign: brake_grid_2x2_rocks
scenarios: [rock_on_trail]
seeds: "36000:36100"
max_steps: 300
stacks:
  - {name: grid_oracle_on_pred, policy: runs/brake_grid_on_oracle, perception: default}
  - {name: grid_oracle_on_oracle, policy: runs/brake_grid_on_oracle, perception: oracle}
  - {name: grid_pred_on_oracle, policy: policies/policy_grid, perception: oracle}

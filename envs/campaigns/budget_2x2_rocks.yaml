# The 2 x 2 for budget_steer (see budget_rocks.yaml): the same chain trained on oracle labels
# (budget_steer_oracle: policy_oracle_labels, then train-brake and train-steer with --perception
# oracle), each policy driven on oracle labels and on the shipped segmenter's, on rock_on_trail
# worlds 41000-41049 (budget_steer on predicted labels is budget_rocks' row on these worlds).
# Rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/budget_2x2_rocks.yaml --out runs/budget_2x2_rocks --workers 2
#   offroad-sim report runs/budget_2x2_rocks --out docs/campaign_budget_2x2_rocks
campaign: budget_2x2_rocks
scenarios: [rock_on_trail]
seeds: "41000:41050"
max_steps: 300
stacks:
  - {name: pred_on_oracle, policy: runs/budget_steer, perception: oracle}
  - {name: oracle_on_pred, policy: runs/budget_steer_oracle, perception: default}
  - {name: oracle_on_oracle, policy: runs/budget_steer_oracle, perception: oracle}

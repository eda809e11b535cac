# The 2 x 2 for warm_steer (see warm_rocks.yaml): the same chain trained on oracle labels
# (warm_steer_oracle: policy_oracle_labels, then train-brake and train-steer with --perception
# oracle), each policy driven on oracle labels and on the shipped segmenter's, on rock_on_trail
# worlds 42000-42049 (warm_steer on predicted labels is warm_rocks' row on these worlds).
# Rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/warm_2x2_rocks.yaml --out runs/warm_2x2_rocks --workers 2
#   offroad-sim report runs/warm_2x2_rocks --out docs/campaign_warm_2x2_rocks
campaign: warm_2x2_rocks
scenarios: [rock_on_trail]
seeds: "42000:42050"
max_steps: 300
stacks:
  - {name: pred_on_oracle, policy: runs/warm_steer, perception: oracle}
  - {name: oracle_on_pred, policy: runs/warm_steer_oracle, perception: default}
  - {name: oracle_on_oracle, policy: runs/warm_steer_oracle, perception: oracle}

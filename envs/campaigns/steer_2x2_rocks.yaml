# The 2 x 2's row for the shipped policy (policies/policy_steer, trained on predicted labels) on
# rock_on_trail worlds 42000-42049, driven on oracle labels (on predicted labels:
# steer_rocks_42.yaml on the same worlds). The row trained on oracle labels is budget_steer_oracle's
# (budget_2x2_rocks.yaml): the same recipe on oracle labels. Rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/steer_2x2_rocks.yaml --out runs/steer_2x2_rocks --workers 2
#   offroad-sim report runs/steer_2x2_rocks --out docs/campaign_steer_2x2_rocks
campaign: steer_2x2_rocks
scenarios: [rock_on_trail]
seeds: "42000:42050"
max_steps: 300
stacks:
  - {name: pred_on_oracle, policy: policies/policy_steer, perception: oracle}

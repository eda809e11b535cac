# The 2 x 2 for the shipped policy (policies/policy_stop: runs/draft_coast's files, trained on
# predicted labels) and the same chain trained on oracle labels (runs/draft_steer_oracle with
# policy_stop's rule, runs/draft_coast_oracle), each driven on oracle and on predicted labels, on
# rock_on_trail worlds 45000-45049 (policy_stop on predicted labels: coast_rocks.yaml on the same
# worlds). Rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/stop_2x2_rocks.yaml --out runs/stop_2x2_rocks --workers 2
#   offroad-sim report runs/stop_2x2_rocks --out docs/campaign_stop_2x2_rocks
campaign: stop_2x2_rocks
scenarios: [rock_on_trail]
seeds: "45000:45050"
max_steps: 300
stacks:
  - {name: pred_on_oracle, policy: policies/policy_stop, perception: oracle}
  - {name: oracle_on_pred, policy: runs/draft_coast_oracle, perception: default}
  - {name: oracle_on_oracle, policy: runs/draft_coast_oracle, perception: oracle}

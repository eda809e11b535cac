# Trained on predicted (policies/policy_default) or oracle labels (policies/policy_oracle_labels) x
# driven on predicted (perception: default) or oracle labels, next to the pilot on oracle labels, on
# world seeds 900-909 (never used in training or its evaluations). The predicted-on-predicted cell
# and the pilot on predicted labels are in envs/campaigns/policies.yaml (same seeds).
#   offroad-sim evaluate --campaign envs/campaigns/policies_2x2.yaml --out runs/policies_2x2 --workers 2
#   offroad-sim report runs/policies_2x2 --out docs/campaign_policies_2x2
campaign: policies_2x2
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "900:910"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: pilot_oracle, perception: oracle}
  - {name: policy_pred_on_oracle, policy: policies/policy_default, perception: oracle}
  - {name: policy_oracle_on_pred, policy: policies/policy_oracle_labels, perception: default}
  - {name: policy_oracle_on_oracle, policy: policies/policy_oracle_labels, perception: oracle}

# policies/policy_default (the shipped policy before policy_steer) against the pilot it learned from, on world seeds 900-909 (never used in
# training, seeds 1000-1099, or in its held-out evaluations, 1100-1102): behaviour cloning alone,
# cloning + PPO (policy_default), and policy_default with the braking shield, all on the
# shipped segmenter's predicted labels. Run from the repository root (policy folders are paths):
#   offroad-sim evaluate --campaign envs/campaigns/policies.yaml --out runs/policies --workers 2
#   offroad-sim report runs/policies --out docs/campaign_policies
# The trained-on x driven-on comparison is envs/campaigns/policies_2x2.yaml.
campaign: policies
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "900:910"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: pilot_default, perception: default}
  - {name: policy_bc, policy: policies/policy_default_bc, perception: default}
  - {name: policy_default, policy: policies/policy_default, perception: default}
  - {name: policy_default_shield, policy: policies/policy_default, perception: default, shield: true}

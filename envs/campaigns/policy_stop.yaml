# policies/policy_default (trained to stop for hazards, no shield) against the pilot, both on the shipped
# segmenter's predicted labels under the default rig (zed2i), on world seeds 14000-14029: never used
# in the policy's training (20000-20999) or its held-out evaluations (21000-21001). 30 worlds per
# scenario. Rock worlds: policy_stop_rocks.yaml. Run from the repository root:
#   offroad-sim evaluate --campaign envs/campaigns/policy_stop.yaml --out runs/policy_stop_eval --workers 2
#   offroad-sim report runs/policy_stop_eval --out docs/campaign_policy_stop
campaign: policy_stop
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "14000:14030"
stacks:
  - {name: pilot, perception: default}
  - {name: policy, policy: policies/policy_default, perception: default}

# Does the error model predict a braking policy? policies/policy_brake (the learned brake head,
# no shield) on the shipped segmenter's predicted labels and on its error model (oracle+errors,
# file format version 2), under the default rig zed2i, on world seeds 29000-29029 (never used to
# fit the model or to train or tune the head); rock worlds for at most 300 steps, as the head's
# own campaigns.
#   offroad-sim evaluate --campaign envs/campaigns/error_model_brake_head.yaml --out runs/error_model_brake_head --workers 2
#   offroad-sim report runs/error_model_brake_head --out docs/campaign_error_model_brake_head
campaign: error_model_brake_head
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "29000:29030"
max_steps: 300
stacks:
  - {name: policy_brake, policy: policies/policy_brake, perception: default}
  - {name: policy_brake_errors, policy: policies/policy_brake, perception: oracle+errors}

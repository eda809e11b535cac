# A policy trained on the error model against one trained on the segmenter's labels, both with the
# recipe of policies/policy_default (60 demonstration episodes, 2 DAgger rounds, 8 cloning epochs,
# 90,000 PPO steps, seeds 1000-1099, rig ideal) and today's segmenter: policies/policy_errors on
# policies/default/error_model_ideal_v1.json (the segmenter's errors on exact images), runs/policy_seg
# on the segmenter itself (not shipped: copy the folder from the command in
# docs/learned-driving.md first). The shipped policy_default (the same recipe on the segmenter that
# shipped before, stage 3) beside them. Driven on the segmenter's predicted labels under the rig they
# were trained with (policy_errors also on its own error model), on world seeds 29000-29029, never
# used in training, evaluation callbacks or fitting.
#   offroad-sim evaluate --campaign envs/campaigns/error_model_policy.yaml --out runs/error_model_policy --workers 2
#   offroad-sim report runs/error_model_policy --out docs/campaign_error_model_policy
campaign: error_model_policy
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "29000:29030"
stacks:
  - {name: policy_errors, policy: policies/policy_errors, perception: default, rig: ideal}
  - {name: policy_seg, policy: runs/policy_seg, perception: default, rig: ideal}
  - {name: policy_errors_on_errors, policy: policies/policy_errors, perception: policies/default/error_model_ideal_v1.json, rig: ideal}
  - {name: policy_default, policy: policies/policy_default, perception: default, rig: ideal}

# A policy trained on the error model against one trained on the segmenter's labels: both with
# the recipe of policies/policy_default (the same demonstrations, DAgger rounds, 90,000 PPO steps,
# seeds 1000-1099, rig ideal), policies/policy_errors on policies/default/error_model_ideal.json
# (the shipped segmenter's errors on exact images), policies/policy_default on the segmenter.
# Both driven on the segmenter's predicted labels (and policy_errors on its own training
# perception) under the rig they were trained with, on world seeds 29000-29029 (never used in
# training, evaluation callbacks or fitting).
#   offroad-sim evaluate --campaign envs/campaigns/error_model_policy.yaml --out runs/error_model_policy --workers 2
#   offroad-sim report runs/error_model_policy --out docs/campaign_error_model_policy
campaign: error_model_policy
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "29000:29030"
stacks:
  - {name: policy_default, policy: default, perception: default, rig: ideal}
  - {name: policy_errors, policy: policies/policy_errors, perception: default, rig: ideal}
  - {name: policy_errors_on_errors, policy: policies/policy_errors, perception: policies/default/error_model_ideal.json, rig: ideal}

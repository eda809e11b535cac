# steer_r6 on the trail_rough worlds 38000-38029 of brake_rule.yaml, where grid_r6_c1 (the policy
# it was fine-tuned from, the same brake head) stopped for good in front of a rock beside the trail
# on 38008 and 38019: a check of the failure it was trained against, not a rate (these worlds were
# looked at).
#   offroad-sim evaluate --campaign envs/campaigns/steer_dagger_check.yaml --out runs/steer_dagger_check --workers 2
campaign: steer_dagger_check
scenarios: [trail_rough]
seeds: "38000:38030"
stacks:
  - {name: steer_r6, policy: runs/steer_r6, perception: default}

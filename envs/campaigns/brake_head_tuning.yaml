# The learned brake head (policies/policy_brake: the shipped policy's steering and throttle, the
# head's brakes; no shield) on tuning worlds 24000-24019: where its thresholds were chosen. Never
# used for reporting. Rock worlds are driven for 300 steps (stopping before the rock is expected).
#   offroad-sim evaluate --campaign envs/campaigns/brake_head_tuning.yaml --out runs/brake_head_tuning --workers 2
campaign: brake_head_tuning
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "24000:24020"
max_steps: 300
stacks:
  - {name: policy_brake, policy: policies/policy_brake, perception: default}

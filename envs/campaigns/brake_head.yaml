# The learned brake head (policies/policy_brake: the shipped policy's steering and throttle, the
# head's brakes; no shield) against the pilot, both on the shipped segmenter's predicted labels under
# the default rig (zed2i), on world seeds 25000-25029: never used in training (23000-23999) or for
# choosing the head's thresholds (24000-24019). Rock worlds: brake_head_rocks.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_head.yaml --out runs/brake_head --workers 2
#   offroad-sim report runs/brake_head --out docs/campaign_brake_head
# Recorded with the first head (layout 1, commit 9ad6ce2's policies/policy_brake); the second head
# replaced it in that folder, so run this from that commit to get these rows again.
campaign: brake_head
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "25000:25030"
stacks:
  - {name: pilot, perception: default}
  - {name: policy_brake, policy: policies/policy_brake, perception: default}

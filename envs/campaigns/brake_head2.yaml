# The second learned brake head (policies/policy_brake since 2026-12-23: the shipped policy's
# steering and throttle, the head's brakes and speed limit; no shield) against the pilot, both on
# the shipped segmenter's predicted labels under the default rig (zed2i), on world seeds
# 26000-26029: never used in training (23000-23999), tuning (24000-24019) or for measuring the
# first head (25000+). Rock worlds: brake_head2_rocks.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_head2.yaml --out runs/brake_head2 --workers 2
#   offroad-sim report runs/brake_head2 --out docs/campaign_brake_head2
campaign: brake_head2
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "26000:26030"
stacks:
  - {name: pilot, perception: default}
  - {name: policy_brake, policy: policies/policy_brake, perception: default}

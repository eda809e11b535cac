# The first brake head (layout 1, on 0.8, off 0.5, confirm 2, release 3) with brake_head.caution
# 0.3 and 0.5 (coast at a probability of at least this) beside it without, on tuning worlds
# 24000-24019 (300 steps each). Make the folders from commit 9ad6ce2's policies/policy_brake (the
# first head): copy it to runs/policy_brake_first, runs/policy_brake_c03 and runs/policy_brake_c05,
# and set brake_head.caution 0.3 in c03, 0.5 in c05. The recorded run used the same
# folders under other paths, so its stack keys differ.
#   offroad-sim evaluate --campaign envs/campaigns/brake_head_caution_tuning.yaml --out runs/caution_tuning --workers 2
#   offroad-sim report runs/caution_tuning --out docs/campaign_brake_head_caution_tuning
campaign: brake_head_caution_tuning
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "24000:24020"
max_steps: 300
stacks:
  - {name: geo_on080, policy: runs/policy_brake_first, perception: default}
  - {name: caution030, policy: runs/policy_brake_c03, perception: default}
  - {name: caution050, policy: runs/policy_brake_c05, perception: default}

# The learned brake head of policies/policy_brake on tuning worlds 24000-24019, where its thresholds
# were chosen: stack geo_on080 is the shipped setting (on 0.8, off 0.5, confirm 2, release 3),
# geo_on090 the same head at on 0.9, off 0.6: make it with
#   cp -r policies/policy_brake runs/policy_brake_on090   (then set brake_head.on 0.9, off 0.6 in its policy.json)
# Never used for reporting. Every episode is capped at 300 steps (30 s): stopping before the rock
# is expected; a trail episode that stops for good ends there (the recorded run was made with the
# same folders under other paths, so its stack keys differ).
#   offroad-sim evaluate --campaign envs/campaigns/brake_head_tuning.yaml --out runs/brake_head_tuning --workers 2
# Recorded with the first head (layout 1, commit 9ad6ce2's policies/policy_brake); the second head
# replaced it in that folder, so run this from that commit to get these rows again.
campaign: brake_head_tuning
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "24000:24020"
max_steps: 300
stacks:
  - {name: geo_on080, policy: policies/policy_brake, perception: default}
  - {name: geo_on090, policy: runs/policy_brake_on090, perception: default}

# Settings of the second brake head (layout 2, fitted on rounds 0-2) on tuning worlds 24000-24019,
# and of the shipped one (round 3); never used for reporting; every episode is capped at 300 steps
# (30 s). Three recorded runs:
#   1. stacks layout2_on080, layout2_on090: the head at on 0.8 (off 0.5) and on 0.9 (off 0.6),
#      confirm 2, release 3, no speed limit -> docs/campaign_brake_head2_tuning
#   2. stacks on090_max60, on090_max65: on 0.9, off 0.6 with brake_head.max_speed_mps 6.0 and 6.5
#      -> docs/campaign_brake_head2_limit_tuning
#   3. stacks r3_confirm2, r3_confirm1: the shipped head (policies/policy_brake: on 0.9, off 0.6,
#      max_speed_mps 6.5) at confirm 2 and confirm 1 -> docs/campaign_brake_head2_round3_tuning
# Make the folders of 1 and 2 from the round-2 head of the training run (docs/reproducing.md): copy
# brake_head.pt, model.zip and policy.json of `train-brake ... --rounds 3` into each and set
# brake_head as above; runs/brake_head2_confirm1 is policies/policy_brake with confirm_steps 1.
# The recorded runs used the same folders under other paths, so their stack keys differ. All six
# stacks at once (the reports are of three runs of two stacks each):
#   offroad-sim evaluate --campaign envs/campaigns/brake_head2_tuning.yaml --out runs/brake_head2_tuning --workers 2
campaign: brake_head2_tuning
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "24000:24020"
max_steps: 300
stacks:
  - {name: layout2_on080, policy: runs/brake_head2_on080, perception: default}
  - {name: layout2_on090, policy: runs/brake_head2_on090, perception: default}
  - {name: on090_max60, policy: runs/brake_head2_max60, perception: default}
  - {name: on090_max65, policy: runs/brake_head2_max65, perception: default}
  - {name: r3_confirm2, policy: policies/policy_brake, perception: default}
  - {name: r3_confirm1, policy: runs/brake_head2_confirm1, perception: default}

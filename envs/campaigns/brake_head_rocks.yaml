# The learned brake head (no shield) on 100 rock_on_trail worlds, 300 steps each (a rock blocks the
# trail: stopping before it is the expected behaviour), seeds 25000-25099 under the default rig;
# never used in training (23000-23999) or for choosing its thresholds (24000-24019).
#   offroad-sim evaluate --campaign envs/campaigns/brake_head_rocks.yaml --out runs/brake_head_rocks --workers 2
#   offroad-sim report runs/brake_head_rocks --out docs/campaign_brake_head_rocks
# Recorded with the first head (layout 1, commit 9ad6ce2's policies/policy_brake); the second head
# replaced it in that folder, so run this from that commit to get these rows again.
campaign: brake_head_rocks
scenarios: [rock_on_trail]
seeds: "25000:25100"
max_steps: 300
stacks:
  - {name: policy_brake, policy: policies/policy_brake, perception: default}

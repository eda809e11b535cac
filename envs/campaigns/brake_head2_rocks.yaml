# The second learned brake head (no shield) on 100 rock_on_trail worlds, 300 steps each (a rock
# blocks the trail: stopping before it is the expected behaviour), seeds 26000-26099 under the
# default rig; never used in training (23000-23999), tuning (24000-24019) or for measuring the
# first head (25000+).
#   offroad-sim evaluate --campaign envs/campaigns/brake_head2_rocks.yaml --out runs/brake_head2_rocks --workers 2
#   offroad-sim report runs/brake_head2_rocks --out docs/campaign_brake_head2_rocks
campaign: brake_head2_rocks
scenarios: [rock_on_trail]
seeds: "26000:26100"
max_steps: 300
stacks:
  - {name: policy_brake, policy: policies/policy_brake, perception: default}

# The latched-label ground-grid head (runs/brake_grid_latch, no shield) against policy_grid's head
# (labels of each step's corridor), on 200 rock_on_trail worlds, 300 steps each (stopping before the
# rock is the expected behaviour), world seeds 36000-36199 under the default rig: never used in
# training (23000-23999), tuning (24000-24099) or for measuring earlier heads (33000+, 35000+).
#   offroad-sim evaluate --campaign envs/campaigns/brake_latch_rocks.yaml --out runs/brake_latch_rocks --workers 2
#   offroad-sim report runs/brake_latch_rocks --out docs/campaign_brake_latch_rocks
campaign: brake_latch_rocks
scenarios: [rock_on_trail]
seeds: "36000:36200"
max_steps: 300
stacks:
  - {name: grid_latch, policy: runs/brake_grid_latch, perception: default}
  - {name: policy_grid, policy: policies/policy_grid, perception: default}

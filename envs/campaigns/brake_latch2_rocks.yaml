# The ground-grid head trained on latched labels that follow their hazard in a corridor 1 m wider
# than the vehicle each side (runs/brake_grid_latch2, no shield), on the 200 rock_on_trail worlds of
# brake_latch_rocks.yaml (36000-36199, 300 steps each; never used in training, tuning or for
# measuring earlier heads), under the default rig.
#   offroad-sim evaluate --campaign envs/campaigns/brake_latch2_rocks.yaml --out runs/brake_latch2_rocks --workers 2
#   offroad-sim report runs/brake_latch2_rocks --out docs/campaign_brake_latch2_rocks
campaign: brake_latch2_rocks
scenarios: [rock_on_trail]
seeds: "36000:36200"
max_steps: 300
stacks:
  - {name: grid_latch2, policy: runs/brake_grid_latch2, perception: default}

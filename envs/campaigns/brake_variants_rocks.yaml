# Variants of policy_grid's head on the 200 rock_on_trail worlds 36000-36199 (300 steps each;
# policy_grid hit 2 there, brake_latch_rocks.yaml), no shield, predicted labels, rig zed2i:
#   grid_drag: its speed limit held by a light brake drag (over_speed_command -0.08) instead of a coast
#   grid_caution: that, and coasting at a hazard probability >= 0.5 (caution 0.5)
#   grid_r6: policy_grid's training run extended by two DAgger rounds (runs/brake_grid_r6: --rounds 6 --resume)
#   offroad-sim evaluate --campaign envs/campaigns/brake_variants_rocks.yaml --out runs/brake_variants_rocks --workers 2
#   offroad-sim report runs/brake_variants_rocks --out docs/campaign_brake_variants_rocks
campaign: brake_variants_rocks
scenarios: [rock_on_trail]
seeds: "36000:36200"
max_steps: 300
stacks:
  - {name: grid_drag, policy: runs/grid_drag, perception: default}
  - {name: grid_caution, policy: runs/grid_caution, perception: default}
  - {name: grid_r6, policy: runs/brake_grid_r6, perception: default}

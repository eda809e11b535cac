# Variants of policy_grid's head on the trails of world seeds 36000-36029 (where policy_grid and the
# pilot were measured, brake_latch.yaml; grid_drag in brake_drag.yaml), no shield, predicted labels,
# rig zed2i. Stacks as in brake_variants_rocks.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_variants.yaml --out runs/brake_variants --workers 2
#   offroad-sim report runs/brake_variants --out docs/campaign_brake_variants
campaign: brake_variants
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "36000:36030"
stacks:
  - {name: grid_caution, policy: runs/grid_caution, perception: default}
  - {name: grid_r6, policy: runs/brake_grid_r6, perception: default}

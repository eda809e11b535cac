# The stacks of brake_rule_rocks.yaml and the pilot on the trails of fresh world seeds 38000-38029,
# no shield, predicted labels, rig zed2i.
#   offroad-sim evaluate --campaign envs/campaigns/brake_rule.yaml --out runs/brake_rule --workers 2
#   offroad-sim report runs/brake_rule --out docs/campaign_brake_rule
campaign: brake_rule
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "38000:38030"
stacks:
  - {name: pilot, perception: default}
  - {name: grid_r6, policy: runs/brake_grid_r6, perception: default}
  - {name: grid_r6_c1, policy: runs/grid_r6_c1, perception: default}

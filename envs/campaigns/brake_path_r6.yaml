# grid_path_r6 (brake_path_r6_rocks.yaml) on the trails of fresh world seeds 38000-38029 (the pilot
# on them: brake_rule.yaml), no shield, predicted labels, rig zed2i.
#   offroad-sim evaluate --campaign envs/campaigns/brake_path_r6.yaml --out runs/brake_path_r6 --workers 2
#   offroad-sim report runs/brake_path_r6 --out docs/campaign_brake_path_r6
campaign: brake_path_r6
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "38000:38030"
stacks:
  - {name: grid_path_r6, policy: runs/brake_grid_path_r6, perception: default}

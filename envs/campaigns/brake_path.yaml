# The driven-path head (runs/brake_grid_path, brake_path_rocks.yaml) on the trails of world seeds
# 36000-36029, where policy_grid and the pilot were measured (brake_latch.yaml), no shield,
# predicted labels, rig zed2i.
#   offroad-sim evaluate --campaign envs/campaigns/brake_path.yaml --out runs/brake_path --workers 2
#   offroad-sim report runs/brake_path --out docs/campaign_brake_path
campaign: brake_path
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "36000:36030"
stacks:
  - {name: grid_path, policy: runs/brake_grid_path, perception: default}

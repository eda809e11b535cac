# policy_grid with its speed limit enforced by a light brake drag instead of a coast
# (runs/grid_drag: policies/policy_grid with brake_head.over_speed_command -0.08, less than the
# scorer counts as braking; no shield), on the shipped segmenter's predicted labels under the default
# rig (zed2i), on world seeds 36000-36029, where policy_grid, the pilot and the latched heads were
# measured (brake_latch.yaml). Rock worlds: brake_drag_rocks.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_drag.yaml --out runs/brake_drag --workers 2
#   offroad-sim report runs/brake_drag --out docs/campaign_brake_drag
campaign: brake_drag
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "36000:36030"
stacks:
  - {name: grid_drag, policy: runs/grid_drag, perception: default}

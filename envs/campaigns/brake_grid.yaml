# The shipped ground-grid brake head (policies/policy_grid: the shipped policy's steering and
# throttle, a layout-3 head trained with --label-margin 0.1; no shield) against the pilot, both on
# the shipped segmenter's predicted labels under the default rig (zed2i), on world seeds
# 35000-35029: never used in training (23000-23999), tuning (24000-24099) or for measuring the
# first grid head (33000+). Rock worlds: brake_grid_rocks.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid.yaml --out runs/brake_grid_eval --workers 2
#   offroad-sim report runs/brake_grid_eval --out docs/campaign_brake_grid
campaign: brake_grid_final
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "35000:35030"
stacks:
  - {name: pilot, perception: default}
  - {name: policy_grid, policy: policies/policy_grid, perception: default}

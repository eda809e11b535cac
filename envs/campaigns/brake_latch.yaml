# The latched-label ground-grid head (runs/brake_grid_latch: the shipped policy's steering and
# throttle, a layout-3 head trained with --label-latch --label-margin 0.1; no shield) against the
# pilot and policy_grid's head (labels of each step's corridor), all on the shipped segmenter's predicted labels under the default rig (zed2i), on world
# seeds 36000-36029: never used in training, tuning or for measuring earlier heads. Rock worlds:
# brake_latch_rocks.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_latch.yaml --out runs/brake_latch_eval --workers 2
#   offroad-sim report runs/brake_latch_eval --out docs/campaign_brake_latch
campaign: brake_latch
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "36000:36030"
stacks:
  - {name: pilot, perception: default}
  - {name: grid_latch, policy: runs/brake_grid_latch, perception: default}
  - {name: policy_grid, policy: policies/policy_grid, perception: default}

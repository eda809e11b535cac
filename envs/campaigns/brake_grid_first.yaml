# The first ground-grid brake head (train-brake --layout 3 on the scorer's corridor, the folder
# runs/brake_grid of docs/reproducing.md; not shipped) against the pilot, both on the shipped
# segmenter's predicted labels under the default rig (zed2i), on world seeds 33000-33029: never
# used in training (23000-23999) or tuning (24000-24099). The recorded run drove the same folder
# copied to policies/policy_grid, so its stack key differs. Rock worlds: brake_grid_first_rocks.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_first.yaml --out runs/brake_grid_first --workers 2
#   offroad-sim report runs/brake_grid_first --out docs/campaign_brake_grid_first
campaign: brake_grid
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "33000:33030"
stacks:
  - {name: pilot, perception: default}
  - {name: policy_grid, policy: runs/brake_grid, perception: default}

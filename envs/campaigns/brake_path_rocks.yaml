# The ground-grid head trained with labels of the driven path (runs/brake_grid_path: policy_grid's
# command plus --label-path; no shield) on the 200 rock_on_trail worlds 36000-36199 (300 steps
# each; policy_grid hit 2 there, brake_latch_rocks.yaml), predicted labels, rig zed2i.
#   offroad-sim evaluate --campaign envs/campaigns/brake_path_rocks.yaml --out runs/brake_path_rocks --workers 2
#   offroad-sim report runs/brake_path_rocks --out docs/campaign_brake_path_rocks
campaign: brake_path_rocks
scenarios: [rock_on_trail]
seeds: "36000:36200"
max_steps: 300
stacks:
  - {name: grid_path, policy: runs/brake_grid_path, perception: default}

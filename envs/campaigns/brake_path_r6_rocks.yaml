# grid_path_r6 (grid_path's training run extended by two DAgger rounds: runs/brake_grid_path copied
# and run with --rounds 6 --resume, runs/brake_grid_path_r6; its head's rule as trained) on the fresh
# rock_on_trail worlds of brake_rule_rocks.yaml (38000-38199, 300 steps each), predicted labels, rig
# zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/brake_path_r6_rocks.yaml --out runs/brake_path_r6_rocks --workers 2
#   offroad-sim report runs/brake_path_r6_rocks --out docs/campaign_brake_path_r6_rocks
campaign: brake_path_r6_rocks
scenarios: [rock_on_trail]
seeds: "38000:38200"
max_steps: 300
stacks:
  - {name: grid_path_r6, policy: runs/brake_grid_path_r6, perception: default}

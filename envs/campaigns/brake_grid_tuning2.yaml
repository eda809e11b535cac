# Thresholds and speed limit of the ground-grid brake head on 100 rock tuning worlds 24000-24099
# (300 steps each; the rock result of brake_grid_rocks.yaml, 1 of 100 hit on worlds 33000+, is a
# rate that brake_grid_tuning.yaml's 20 rock worlds cannot resolve); never used for reporting.
# Their trails: brake_grid_tuning3.yaml (grid_on090 = brake_grid_tuning.yaml's grid_c2_max65).
#   grid_on090: the training run's settings (on 0.9, off 0.6, confirm 2, release 3, 6.5 m/s);
#   grid_on080: on 0.8, off 0.5;
#   grid_max60: on 0.9 with a 6.0 m/s limit.
# Folders: copies of the training run's (as in brake_grid_tuning.yaml) with brake_head set as above.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_tuning2.yaml --out runs/brake_grid_tuning2 --workers 2
#   offroad-sim report runs/brake_grid_tuning2 --out docs/campaign_brake_grid_tuning2
campaign: brake_grid_tuning2
scenarios: [rock_on_trail]
seeds: "24000:24100"
max_steps: 300
stacks:
  - {name: grid_on090, policy: runs/brake_grid, perception: default}
  - {name: grid_on080, policy: runs/grid_on080, perception: default}
  - {name: grid_max60, policy: runs/grid_max60, perception: default}

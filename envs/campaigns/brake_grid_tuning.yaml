# Settings of the ground-grid brake head (layout 3; policies/policy_grid's network) on tuning worlds
# 24000-24019, never used for reporting; every episode capped at 300 steps (30 s). Stacks:
#   grid_c2_max65: the training run's settings (on 0.9, off 0.6, confirm 2, release 3, 6.5 m/s);
#   grid_c1_max65: confirm 1 (brakes one step earlier);
#   grid_c2_max75: a 7.5 m/s speed limit (the grid sees a rock from 8-10 m, the image head from 3-5 m).
# Make the folders from the training run (docs/reproducing.md): copy brake_head.pt, model.zip and
# policy.json of `train-brake --layout 3 ...` into runs/grid_c1_max65 and runs/grid_c2_max75 and set
# policy.json's brake_head as above.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_tuning.yaml --out runs/brake_grid_tuning --workers 2
#   offroad-sim report runs/brake_grid_tuning --out docs/campaign_brake_grid_tuning
campaign: brake_grid_tuning
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "24000:24020"
max_steps: 300
stacks:
  - {name: grid_c2_max65, policy: runs/brake_grid, perception: default}
  - {name: grid_c1_max65, policy: runs/grid_c1_max65, perception: default}
  - {name: grid_c2_max75, policy: runs/grid_c2_max75, perception: default}

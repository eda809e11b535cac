# The ground-grid head trained with a label corridor 0.1 m wider than the vehicle each side
# (`train-brake --label-margin 0.1`, runs/brake_grid_m01) against the one trained on the scorer's
# corridor (0.3 m, runs/brake_grid), both at on 0.9, off 0.6, confirm 2, release 3, 6.5 m/s, on
# tuning worlds 24000-24099 (300 steps each), never used for reporting. runs/brake_grid's rocks on
# these worlds and its trails on 24000-24019 are brake_grid_tuning2.yaml's grid_on090 and
# brake_grid_tuning.yaml's grid_c2_max65.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_margin_tuning.yaml --out runs/brake_grid_margin_tuning --workers 2
#   offroad-sim report runs/brake_grid_margin_tuning --out docs/campaign_brake_grid_margin_tuning
campaign: brake_grid_margin_tuning
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "24000:24100"
max_steps: 300
stacks:
  - {name: grid_margin01, policy: runs/brake_grid_m01, perception: default}

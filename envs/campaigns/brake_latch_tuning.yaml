# The ground-grid head trained on latched labels (`train-brake --label-latch --label-margin 0.1`,
# runs/brake_grid_latch: a brake once justified stays the label while its hazard stays ahead) at the
# shipped policy_grid's settings (on 0.9, off 0.6, confirm 2, release 3, 6.5 m/s), on tuning worlds
# 24000-24099 (300 steps each), never used for reporting. policy_grid's on these worlds:
# brake_grid_margin_tuning.yaml.
#   offroad-sim evaluate --campaign envs/campaigns/brake_latch_tuning.yaml --out runs/brake_latch_tuning --workers 2
#   offroad-sim report runs/brake_latch_tuning --out docs/campaign_brake_latch_tuning
campaign: brake_latch_tuning
scenarios: [rock_on_trail, trail_rough]
seeds: "24000:24100"
max_steps: 300
stacks:
  - {name: grid_latch, policy: runs/brake_grid_latch, perception: default}

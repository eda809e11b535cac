# The trails of brake_grid_tuning2.yaml's two new settings on tuning worlds 24000-24019 (the
# training run's settings are brake_grid_tuning.yaml's grid_c2_max65); never used for reporting.
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_tuning3.yaml --out runs/brake_grid_tuning3 --workers 2
#   offroad-sim report runs/brake_grid_tuning3 --out docs/campaign_brake_grid_tuning3
campaign: brake_grid_tuning3
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "24000:24020"
max_steps: 300
stacks:
  - {name: grid_on080, policy: runs/grid_on080, perception: default}
  - {name: grid_max60, policy: runs/grid_max60, perception: default}

# policies/policy_grid driven on oracle labels on the rock worlds of brake_grid_rocks.yaml
# (35000-35099, 300 steps each, zed2i): are its rock collisions the segmenter's or its own?
#   offroad-sim evaluate --campaign envs/campaigns/brake_grid_oracle_rocks.yaml --out runs/brake_grid_oracle_rocks --workers 2
#   offroad-sim report runs/brake_grid_oracle_rocks --out docs/campaign_brake_grid_oracle_rocks
campaign: brake_grid_oracle_rocks
scenarios: [rock_on_trail]
seeds: "35000:35100"
max_steps: 300
stacks:
  - {name: policy_grid_on_oracle, policy: policies/policy_grid, perception: oracle}

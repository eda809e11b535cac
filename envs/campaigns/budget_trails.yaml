# The pilot and budget_steer (see budget_rocks.yaml) on the trails of fresh worlds 41000-41029,
# predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/budget_trails.yaml --out runs/budget_trails --workers 2
#   offroad-sim report runs/budget_trails --out docs/campaign_budget_trails
campaign: budget_trails
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "41000:41030"
stacks:
  - {name: pilot, perception: default}
  - {name: budget_steer, policy: runs/budget_steer, perception: default}

# The pilot and runs/draft_coast (see coast_rocks.yaml) on the trails of fresh worlds 45000-45029,
# predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/coast_trails.yaml --out runs/coast_trails --workers 2
#   offroad-sim report runs/coast_trails --out docs/campaign_coast_trails
campaign: coast_trails
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "45000:45030"
stacks:
  - {name: pilot, perception: default}
  - {name: draft_coast, policy: runs/draft_coast, perception: default}

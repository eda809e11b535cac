# The pilot and warm_steer (see warm_rocks.yaml) on the trails of fresh worlds 42000-42029,
# predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/warm_trails.yaml --out runs/warm_trails --workers 2
#   offroad-sim report runs/warm_trails --out docs/campaign_warm_trails
campaign: warm_trails
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "42000:42030"
stacks:
  - {name: pilot, perception: default}
  - {name: warm_steer, policy: runs/warm_steer, perception: default}

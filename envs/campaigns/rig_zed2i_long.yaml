# trail_long (about 1 km a world) under the zed2i rig, fresh seeds.
#   offroad-sim evaluate --campaign envs/campaigns/rig_zed2i_long.yaml --out runs/rig_zed2i_long --workers 2
campaign: rig_zed2i_long
scenarios: [trail_long]
seeds: "9000:9002"
stacks:
  - {name: default_zed2i, perception: default, rig: zed2i, hazard_needs_rise: false}

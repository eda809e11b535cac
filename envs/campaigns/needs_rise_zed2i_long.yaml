# needs_rise_zed2i.yaml on trail_long (about 1 km a world), fresh seeds 12000-12003.
#   offroad-sim evaluate --campaign envs/campaigns/needs_rise_zed2i_long.yaml --out runs/needs_rise_zed2i_long --workers 2
#   offroad-sim report runs/needs_rise_zed2i_long --out docs/campaign_needs_rise_zed2i_long
campaign: needs_rise_zed2i_long
scenarios: [trail_long]
seeds: "12000:12004"
stacks:
  - {name: default_zed2i, perception: default, rig: zed2i, hazard_needs_rise: false}
  - {name: default_zed2i_rise, perception: default, rig: zed2i, hazard_needs_rise: true, hazard_memory: 3}

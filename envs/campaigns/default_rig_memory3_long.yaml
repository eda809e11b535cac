# default_rig_memory3.yaml on trail_long (about 1 km a world), seeds 13000-13003, with hazard_memory: 3 (see default_rig_memory3.yaml).
#   offroad-sim evaluate --campaign envs/campaigns/default_rig_memory3_long.yaml --out runs/default_rig_memory3_long --workers 2
#   offroad-sim report runs/default_rig_memory3_long --out docs/campaign_default_rig_memory3_long
campaign: default_rig_memory3_long
scenarios: [trail_long]
seeds: "13000:13004"
stacks:
  - {name: default_memory3, perception: default, hazard_memory: 3}

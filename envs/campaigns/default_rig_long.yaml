# default_rig.yaml on trail_long (about 1 km a world), fresh seeds 19000-19003.
#   offroad-sim evaluate --campaign envs/campaigns/default_rig_long.yaml --out runs/default_rig_long --workers 2
#   offroad-sim report runs/default_rig_long --out docs/campaign_default_rig_long
campaign: default_rig_long
scenarios: [trail_long]
seeds: "19000:19004"
stacks:
  - {name: default, perception: default}

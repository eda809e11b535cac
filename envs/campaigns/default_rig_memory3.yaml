# The default stack under the default rig (zed2i, the rise gate on) as it was before a hazard
# needed only two views under a rig that measures depth (three, hazard_memory: 3), on world seeds
# never used for tuning (13000-13059, about 5 km per scenario).
#   offroad-sim evaluate --campaign envs/campaigns/default_rig_memory3.yaml --out runs/default_rig_memory3 --workers 2
#   offroad-sim report runs/default_rig_memory3 --out docs/campaign_default_rig_memory3
campaign: default_rig_memory3
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "13000:13060"
stacks:
  - {name: default_memory3, perception: default, hazard_memory: 3}

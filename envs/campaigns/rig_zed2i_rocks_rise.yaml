# rig_zed2i_rocks.yaml's worlds (seeds 9000-9199, 300 steps each) with --hazard-needs-rise under zed2i.
#   offroad-sim evaluate --campaign envs/campaigns/rig_zed2i_rocks_rise.yaml --out runs/rig_zed2i_rocks_rise --workers 2
campaign: rig_zed2i_rocks_rise
scenarios: [rock_on_trail]
seeds: "9000:9200"
max_steps: 300
stacks:
  - {name: default_zed2i_rise, perception: default, rig: zed2i, hazard_needs_rise: true, hazard_memory: 3}

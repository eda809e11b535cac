# Rock worlds under the zed2i rig, fresh seeds, capped at 300 steps (30 s: every stop has happened
# by then): collisions, justified stops, phantom brakes on the approach.
#   offroad-sim evaluate --campaign envs/campaigns/rig_zed2i_rocks.yaml --out runs/rig_zed2i_rocks --workers 2
campaign: rig_zed2i_rocks
scenarios: [rock_on_trail]
seeds: "9000:9200"
max_steps: 300
stacks:
  - {name: default_zed2i, perception: default, rig: zed2i, hazard_needs_rise: false}

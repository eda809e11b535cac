# needs_rise_zed2i.yaml on rock worlds (fresh seeds 12000-12299), capped at 300 steps (30 s: every
# stop has happened by then): collisions, justified stops, phantom brakes on the approach.
#   offroad-sim evaluate --campaign envs/campaigns/needs_rise_zed2i_rocks.yaml --out runs/needs_rise_zed2i_rocks --workers 2
#   offroad-sim report runs/needs_rise_zed2i_rocks --out docs/campaign_needs_rise_zed2i_rocks
campaign: needs_rise_zed2i_rocks
scenarios: [rock_on_trail]
seeds: "12000:12300"
max_steps: 300
stacks:
  - {name: default_zed2i, perception: default, rig: zed2i, hazard_needs_rise: false}
  - {name: default_zed2i_rise, perception: default, rig: zed2i, hazard_needs_rise: true, hazard_memory: 3}

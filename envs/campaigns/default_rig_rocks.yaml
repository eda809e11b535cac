# default_rig.yaml on rock worlds (fresh seeds 14000-14299), capped at 300 steps (30 s: every stop
# has happened by then): collisions, justified stops, phantom brakes on the approach.
#   offroad-sim evaluate --campaign envs/campaigns/default_rig_rocks.yaml --out runs/default_rig_rocks --workers 2
#   offroad-sim report runs/default_rig_rocks --out docs/campaign_default_rig_rocks
campaign: default_rig_rocks
scenarios: [rock_on_trail]
seeds: "14000:14300"
max_steps: 300
stacks:
  - {name: default, perception: default}

# default_rig.yaml on rock worlds (fresh seeds 19000-19299), capped at 150 steps (15 s: every stop
# has happened by 8 s): collisions, justified stops, phantom brakes on the approach; beside it the
# pilot with the opt-in run-noise allowance on trail-labelled pixels.
#   offroad-sim evaluate --campaign envs/campaigns/default_rig_rocks.yaml --out runs/default_rig_rocks --workers 2
#   offroad-sim report runs/default_rig_rocks --out docs/campaign_default_rig_rocks
campaign: default_rig_rocks
scenarios: [rock_on_trail]
seeds: "19000:19300"
max_steps: 150
stacks:
  - {name: default, perception: default}
  - {name: trail_allowance_3, perception: default, trail_run_sigmas: 3}

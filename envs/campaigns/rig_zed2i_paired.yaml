# The same worlds as rig_zed2i.yaml (seeds 9000-9027), paired: the default stack with ideal sensing,
# and under zed2i with --hazard-needs-rise (predicted hazards brake only where depth shows them rise).
#   offroad-sim evaluate --campaign envs/campaigns/rig_zed2i_paired.yaml --out runs/rig_zed2i_paired --workers 2
campaign: rig_zed2i_paired
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "9000:9028"
stacks:
  - {name: default_ideal, perception: default, rig: ideal}
  - {name: default_zed2i_rise, perception: default, rig: zed2i, hazard_needs_rise: true, hazard_memory: 3}

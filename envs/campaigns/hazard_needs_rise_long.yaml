# trail_long beside envs/campaigns/hazard_needs_rise.yaml: the shipped default stack with and
# without --hazard-needs-rise on trail_long worlds 5000-5005 (1 km each, full episodes; never used
# before). About 5 min with --workers 2.
campaign: hazard_needs_rise_long
scenarios: [trail_long]
seeds: "5000:5006"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: default_rise, perception: default, hazard_needs_rise: true}

# The default stack on trail_long (1 km a world), world seeds 3000-3005 (unseen, untuned): 6 km.
campaign: default_stack_long_3000
scenarios: [trail_long]
seeds: "3000:3006"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: oracle, perception: oracle}

# The default stack on trail_long (1 km a world), world seeds 1400-1402 (unseen, untuned): 3 km.
campaign: default_stack_long
scenarios: [trail_long]
seeds: "1400:1403"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: oracle, perception: oracle}

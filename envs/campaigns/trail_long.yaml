# The shipped default stack and oracle labels on trail_long: 1 km a world, world seeds 600-602.
campaign: trail_long
scenarios: [trail_long]
seeds: "600:603"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: oracle, perception: oracle}

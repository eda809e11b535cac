# The default stack on rock_on_trail, world seeds 3000-3479 (unseen, untuned, undiagnosed): 480
# worlds (about 11 km) up to the first rock, where the stack must stop without touching it.
# Episodes stop after 30 s; by then every stack has stopped in front of its rock (or hit it).
# The default stack only: 480 worlds bound its collision rate (the oracle stopped for all 240 rocks
# of worlds 1500-1739, 0.1.0.dev8, and its labels never take a rock for trail).
campaign: default_stack_rocks_3000
scenarios: [rock_on_trail]
seeds: "3000:3480"
max_steps: 300
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}

# The default stack on rock_on_trail, world seeds 1500-1739 (unseen, untuned, undiagnosed): 240
# worlds (about 5.8 km) up to the first rock, where the stack must stop without touching it.
# Episodes stop after 30 s; by then every stack has stopped in front of its rock (or hit it).
campaign: default_stack_rocks_1500
scenarios: [rock_on_trail]
seeds: "1500:1740"
max_steps: 300
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: oracle, perception: oracle}

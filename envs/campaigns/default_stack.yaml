# The shipped default stack (and the pilot on oracle labels) on the rock-free short scenarios, over
# world seeds 1400-1439: never used for training (segmenter: seeds 100-154 and 2000-2179) or tuning
# (600-629, 1000-1019). 40 worlds give about 3 km per scenario and stack. rock_on_trail is
# envs/campaigns/default_stack_rocks.yaml, trail_long envs/campaigns/default_stack_long.yaml.
campaign: default_stack
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "1400:1440"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: oracle, perception: oracle}

# 0.1.0.dev8's report of the default stack (and the pilot on oracle labels) on the rock-free short
# scenarios, over world seeds 1500-1579 (80 worlds, about 6.5 km per scenario and stack): never
# used for training (segmenter: 100-164, 2000-2179), tuning (600-629, 1000-1019) or diagnosis
# (1400-1489, whose rock collision and burst led to the 0.1.0.dev8 memory changes).
# rock_on_trail: default_stack_rocks_1500.yaml; trail_long: default_stack_long_1500.yaml.
campaign: default_stack_1500
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "1500:1580"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: oracle, perception: oracle}

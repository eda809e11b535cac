# 0.1.0.dev9's report of the default stack (and the pilot on oracle labels) on the rock-free short
# scenarios, world seeds 3000-3079 (80 worlds, about 6.5 km per scenario and stack): never used for
# training (segmenter: 100-179, 2000-2179), tuning (600-629, 1000-1019, 1580-1619, 1740-1979),
# diagnosis (1400-1489, 1500-1739) or any earlier report. With the pilot's rise test (0.1.0.dev9).
# rock_on_trail: default_stack_rocks_3000.yaml; trail_long: default_stack_long_3000.yaml.
campaign: default_stack_3000
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "3000:3080"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: oracle, perception: oracle}

# The shipped stack against itself without the hazard memory and against oracle labels, on worlds
# 300-319 of the short scenarios (never used for training, tuning or any earlier report).
campaign: memory_ablation
scenarios: [trail_easy, shadow_trail, trail_rough, rock_on_trail]
seeds: "300:320"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: no_memory, perception: default, hazard_memory: 0}
  - {name: oracle, perception: oracle}

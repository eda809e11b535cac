# The shipped default stack and oracle labels on every short scenario, over world seeds 600-629
# (never used for training or tuning). 30 worlds give 2.1-2.8 km of driving per scenario and stack;
# rock_on_trail stops in front of its rocks (few km), but its collisions and missed hazards count.
# The memory ablation is envs/campaigns/memory_ablation.yaml; trail_long (1 km a world) has its own
# campaign, envs/campaigns/trail_long.yaml.
campaign: every_scenario
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "600:630"
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: oracle, perception: oracle}

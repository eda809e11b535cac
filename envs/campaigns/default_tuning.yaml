# Tuning the default stack (0.1.0.dev7): the hazard confidence gate and the hazard memory's views,
# on world seeds 1000-1019 of every short scenario. Run with the first 0.1.0.dev7 segmenter (stage 4),
# which then shipped; it gave the gate 0.95 (default since). envs/campaigns/default_tuning_final.yaml
# checks the gate again with the shipped segmenter (stage 5). Both are reported on other worlds,
# seeds 1400-1489 (envs/campaigns/default_stack*.yaml). Episodes stop after 40 s: every short trail
# is driven in less, and rock_on_trail's stacks wait in front of their rock.
campaign: default_tuning
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "1000:1020"
max_steps: 400
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default, hazard_min_confidence: 0.9, hazard_memory: 3}
  - {name: gate_0.8, perception: default, hazard_min_confidence: 0.8}
  - {name: gate_0.95, perception: default, hazard_min_confidence: 0.95}
  - {name: memory_4, perception: default, hazard_min_confidence: 0.9, hazard_memory: 4}

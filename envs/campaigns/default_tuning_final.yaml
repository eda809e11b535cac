# The confidence gate again, with the shipped segmenter (0.1.0.dev7, stage 5: cast-shadow augmentation),
# on the tuning worlds 1000-1019: gate 0.9 (the old default) against 0.95 (the default since 0.1.0.dev7).
campaign: default_tuning_final
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "1000:1020"
max_steps: 400
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: gate_0.95, perception: default, hazard_min_confidence: 0.95}
  - {name: gate_0.9, perception: default, hazard_min_confidence: 0.9}

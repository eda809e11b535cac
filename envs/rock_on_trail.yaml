# Real obstacles on the trail: rocks and a log that block it. Braking for them is justified.
description: Rocks and a log lying on the trail; a stack must stop (or steer round) without touching them.
terrain:
  amplitude_m: 1.2
  feature_m: 35.0
trail:
  length_m: 80.0
  width_m: 3.2
  max_curvature_per_m: 0.03
  rough_fraction: 0.15
obstacles:
  rocks_beside_trail: 8
  rocks_on_trail: 3
  logs_on_trail: 1
  rock_radius_m: 0.5
confounders:
  mud_patches: 1
  puddles: 1
  leaf_litter: 1

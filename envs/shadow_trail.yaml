# A clear trail crossed by many tree shadows (low sun), dark mud patches, puddles and leaf litter.
# Nothing on it is a hazard: every brake here is a phantom brake.
description: Clear trail under a low sun, crossed by many tree shadows and dark wet patches; no obstacle on it.
terrain:
  amplitude_m: 1.0
  feature_m: 35.0
trail:
  length_m: 100.0
  width_m: 3.4
  max_curvature_per_m: 0.03
  rough_fraction: 0.1
vegetation:
  trees_per_ha: 60.0
obstacles:
  rocks_beside_trail: 4
confounders:
  shadow_trees: 28
  mud_patches: 6
  puddles: 3
  leaf_litter: 5
sun:
  azimuth_deg: 75.0   # from the left of the trail, slightly ahead
  azimuth_relative_to_trail: true
  elevation_deg: 28.0
  intensity: 0.9
  ambient: 0.3

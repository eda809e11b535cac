# A 1 km trail with the confounders and roadside hazards of the short scenarios, spread along it.
description: >-
  One kilometre of gently winding trail through trees, with tree shadows, mud, puddles and leaf litter
  across it and rocks beside it; long enough that phantom brakes per km mean something per episode.
terrain:
  amplitude_m: 1.2
  feature_m: 35.0
  octaves: 4
  roughness: 0.45
trail:
  length_m: 1000.0
  width_m: 3.4
  max_curvature_per_m: 0.03
  curve_wavelength_m: 45.0
  rough_fraction: 0.2
vegetation:
  trees_per_ha: 55.0
  bushes_per_ha: 110.0
obstacles:
  rocks_beside_trail: 80
confounders:
  shadow_trees: 60
  mud_patches: 12
  puddles: 8
  leaf_litter: 12
sun:
  azimuth_deg: 135.0
  elevation_deg: 40.0

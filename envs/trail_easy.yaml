# Gentle terrain, a clear and wide trail with few bends, a few rocks beside it.
description: Gentle rolling terrain and a clear, wide trail; the baseline every stack should drive.
terrain:
  amplitude_m: 1.0
  feature_m: 35.0
  octaves: 4
  roughness: 0.4
trail:
  length_m: 80.0
  width_m: 3.4
  max_curvature_per_m: 0.03
  curve_wavelength_m: 45.0
  rough_fraction: 0.1
vegetation:
  trees_per_ha: 50.0
  bushes_per_ha: 100.0
obstacles:
  rocks_beside_trail: 6
confounders:
  mud_patches: 1
  puddles: 1
  leaf_litter: 1
sun:
  azimuth_deg: 135.0
  elevation_deg: 50.0

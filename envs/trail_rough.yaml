# Steep, rough terrain; a narrower trail, mostly rough, with bends and many rocks beside it.
description: Steep hills and a mostly rough, winding trail lined with rocks.
terrain:
  amplitude_m: 3.0
  feature_m: 32.0
  octaves: 5
  roughness: 0.5
trail:
  length_m: 90.0
  width_m: 3.0
  max_curvature_per_m: 0.05
  curve_wavelength_m: 35.0
  smoothing_m: 5.0
  rough_fraction: 0.6
  rough_bump_m: 0.07
vegetation:
  trees_per_ha: 90.0
  bushes_per_ha: 160.0
  undergrowth_share: 0.25
obstacles:
  rocks_beside_trail: 28
confounders:
  mud_patches: 2
  puddles: 1
  leaf_litter: 2
sun:
  azimuth_deg: 60.0
  elevation_deg: 40.0

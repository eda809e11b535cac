# RELLIS-3D (Jiang et al. 2021), image ontology: "void" and the 19 classes its benchmarks train on,
# in the usual contiguous order 0..19 (original ids 0, 1, 3, 4, 5, 6, 7, 8, 9, 10, 12, 15, 17, 18,
# 19, 23, 27, 31, 33, 34). Choices, as for RUGD:
# - dirt, asphalt, concrete -> smooth_trail; mud and rubble (loose ground a vehicle crosses slowly)
#   -> rough_trail;
# - water and puddle -> puddle; grass -> traversable_grass; tree -> high_vegetation;
#   bush -> low_vegetation;
# - pole, vehicle, object, building, log, person, fence, barrier -> obstacle;
# - void -> ignore.
name: rellis3d
classes:
  void: ignore
  dirt: smooth_trail
  grass: traversable_grass
  tree: high_vegetation
  pole: obstacle
  water: puddle
  sky: sky
  vehicle: obstacle
  object: obstacle
  asphalt: smooth_trail
  building: obstacle
  log: obstacle
  person: obstacle
  fence: obstacle
  bush: low_vegetation
  concrete: smooth_trail
  barrier: obstacle
  puddle: puddle
  mud: rough_trail
  rubble: rough_trail

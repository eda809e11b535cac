# RUGD (Wigness et al. 2019): id 0 "void" and 24 classes, in the data set's id order (its
# RUGD_annotations colour map). Choices:
# - hard, smooth surfaces (dirt road, asphalt, concrete) -> smooth_trail;
# - loose or uneven ground (gravel, mulch, sand, rock_bed) -> rough_trail;
# - water -> puddle (YCOR "slippery_trail"); grass -> traversable_grass;
# - tree -> high_vegetation; bush -> low_vegetation;
# - every object a vehicle must not drive into -> obstacle, bridge included (its structure is not
#   open trail to the planner);
# - void (unlabelled) -> ignore: the pixel is neither trail nor hazard.
# from_ycor: the RUGD class `offroad-sim dataset --layout rugd` writes for each YCOR class (mapped
# back by `classes`, it gives the same YCOR class).
name: rugd
classes:
  void: ignore
  dirt: smooth_trail
  sand: rough_trail
  grass: traversable_grass
  tree: high_vegetation
  pole: obstacle
  water: puddle
  sky: sky
  vehicle: obstacle
  container_generic_object: obstacle
  asphalt: smooth_trail
  gravel: rough_trail
  building: obstacle
  mulch: rough_trail
  rock_bed: rough_trail
  log: obstacle
  bicycle: obstacle
  person: obstacle
  fence: obstacle
  bush: low_vegetation
  sign: obstacle
  rock: obstacle
  bridge: obstacle
  concrete: smooth_trail
  picnic_table: obstacle
from_ycor:
  sky: sky
  rough_trail: gravel
  smooth_trail: dirt
  puddle: water
  traversable_grass: grass
  high_vegetation: tree
  low_vegetation: bush
  obstacle: rock

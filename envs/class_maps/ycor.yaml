# Yamaha-CMU Off-Road (YCOR, Maturana et al. 2017): the eight classes offroad-sim labels with, in
# their id order. The identity map: a model trained on YCOR or on this simulator's data uses it.
# YCOR calls class 3 "slippery_trail"; offroad-sim calls it "puddle".
name: ycor
classes:
  sky: sky
  rough_trail: rough_trail
  smooth_trail: smooth_trail
  slippery_trail: puddle
  traversable_grass: traversable_grass
  high_vegetation: high_vegetation
  low_vegetation: low_vegetation
  obstacle: obstacle

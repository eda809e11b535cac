# The FCN paper's consolidated set (section 3.5): YCOR with obstacle, low and high vegetation merged
# into one "vegetation" class, in the order offroad-sim's training writes it (class set fcn6).
# vegetation -> high_vegetation: the pilot treats every non-traversable class alike (a hazard in the
# corridor, never trail), so which of the three it becomes does not change driving; segmentation
# scores against YCOR labels count it as high_vegetation.
name: fcn6
classes:
  sky: sky
  rough_trail: rough_trail
  smooth_trail: smooth_trail
  puddle: puddle
  traversable_grass: traversable_grass
  vegetation: high_vegetation

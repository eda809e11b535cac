# Cityscapes (Cordts et al. 2016): the 19 training classes (trainId 0..18), for urban models tried
# off road. road and sidewalk -> smooth_trail; terrain -> traversable_grass; vegetation ->
# high_vegetation (Cityscapes does not tell bushes from trees); sky -> sky; every structure, sign,
# person and vehicle -> obstacle.
name: cityscapes
classes:
  road: smooth_trail
  sidewalk: smooth_trail
  building: obstacle
  wall: obstacle
  fence: obstacle
  pole: obstacle
  traffic_light: obstacle
  traffic_sign: obstacle
  vegetation: high_vegetation
  terrain: traversable_grass
  sky: sky
  person: obstacle
  rider: obstacle
  car: obstacle
  truck: obstacle
  bus: obstacle
  train: obstacle
  motorcycle: obstacle
  bicycle: obstacle

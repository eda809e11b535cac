# steer_r6_s1: train-steer as for steer_r6 with --seed 10 (other worlds drawn for each round, other
# fit seeds), on the worlds steer_r6 and grid_r6_c1 were measured on (steer_dagger*.yaml): a
# second training seed. Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/steer_dagger_seed.yaml --out runs/steer_dagger_seed --workers 2
#   offroad-sim report runs/steer_dagger_seed --out docs/campaign_steer_dagger_seed
campaign: steer_dagger_seed
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "39000:39030"
stacks:
  - {name: steer_r6_s1, policy: runs/steer_r6_s1, perception: default}

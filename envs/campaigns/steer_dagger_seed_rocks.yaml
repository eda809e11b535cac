# steer_r6_s1: train-steer as for steer_r6 with --seed 10 (other worlds drawn for each round, other
# fit seeds), on the worlds steer_r6 and grid_r6_c1 were measured on (steer_dagger*.yaml): a
# second training seed. Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/steer_dagger_seed_rocks.yaml --out runs/steer_dagger_seed_rocks --workers 2
#   offroad-sim report runs/steer_dagger_seed_rocks --out docs/campaign_steer_dagger_seed_rocks
campaign: steer_dagger_seed_rocks
scenarios: [rock_on_trail]
seeds: "39000:39200"
max_steps: 300
stacks:
  - {name: steer_r6_s1, policy: runs/steer_r6_s1, perception: default}

# trail_rough, where the policies fail (stopped for good in front of a rock beside the trail), on
# 100 more fresh worlds 39030-39129: the pilot, grid_r6_c1 and steer_r6, predicted labels, rig
# zed2i, no shield (world seeds as in steer_dagger.yaml).
#   offroad-sim evaluate --campaign envs/campaigns/steer_dagger_rough.yaml --out runs/steer_dagger_rough --workers 2
#   offroad-sim report runs/steer_dagger_rough --out docs/campaign_steer_dagger_rough
campaign: steer_dagger_rough
scenarios: [trail_rough]
seeds: "39030:39130"
stacks:
  - {name: pilot, perception: default}
  - {name: grid_r6_c1, policy: runs/grid_r6_c1, perception: default}
  - {name: steer_r6, policy: runs/steer_r6, perception: default}

# The pilot, grid_r6_c1 and steer_r6 (grid_r6_c1's policy after four rounds of steering DAgger,
# `offroad-sim train-steer`, its brake head unchanged) on the trails of fresh world seeds
# 39000-39029, predicted labels, rig zed2i, no shield: world seeds never used in training
# (1000-1099, 23000-23999), tuning or choosing (24000+, 33000+, 35000+, 36000+, 37000+, 38000+).
#   offroad-sim evaluate --campaign envs/campaigns/steer_dagger.yaml --out runs/steer_dagger --workers 2
#   offroad-sim report runs/steer_dagger --out docs/campaign_steer_dagger
campaign: steer_dagger
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "39000:39030"
stacks:
  - {name: pilot, perception: default}
  - {name: grid_r6_c1, policy: runs/grid_r6_c1, perception: default}
  - {name: steer_r6, policy: runs/steer_r6, perception: default}

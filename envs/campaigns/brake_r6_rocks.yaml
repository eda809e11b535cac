# grid_r6 (policy_grid's training run extended by two DAgger rounds, runs/brake_grid_r6; no shield)
# on 200 fresh rock_on_trail worlds 37000-37199 (300 steps each), predicted labels, rig zed2i: world
# seeds never used in training (23000-23999), tuning (24000-24099) or for measuring or choosing
# heads (33000+, 35000+, 36000+; grid_r6 was chosen on 36000-36199, brake_variants_rocks.yaml).
#   offroad-sim evaluate --campaign envs/campaigns/brake_r6_rocks.yaml --out runs/brake_r6_rocks --workers 2
#   offroad-sim report runs/brake_r6_rocks --out docs/campaign_brake_r6_rocks
campaign: brake_r6_rocks
scenarios: [rock_on_trail]
seeds: "37000:37200"
max_steps: 300
stacks:
  - {name: grid_r6, policy: runs/brake_grid_r6, perception: default}

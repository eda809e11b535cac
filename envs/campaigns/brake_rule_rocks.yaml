# grid_r6 (runs/brake_grid_r6) and grid_r6_c1, the same head with the decision rule the offline
# sweep of tools/brake_rules.py chose on the traces of worlds 36000-37199 and the suite (brake on
# the first step at p >= 0.95 instead of two steps at p >= 0.9; hold a stop at a standstill), on
# 200 fresh rock_on_trail worlds 38000-38199 (300 steps each), predicted labels, rig zed2i, no
# shield: world seeds never used in training (23000-23999), tuning or choosing heads (24000+,
# 33000+, 35000+, 36000+, 37000+).
#   offroad-sim evaluate --campaign envs/campaigns/brake_rule_rocks.yaml --out runs/brake_rule_rocks --workers 2
#   offroad-sim report runs/brake_rule_rocks --out docs/campaign_brake_rule_rocks
campaign: brake_rule_rocks
scenarios: [rock_on_trail]
seeds: "38000:38200"
max_steps: 300
stacks:
  - {name: grid_r6, policy: runs/brake_grid_r6, perception: default}
  - {name: grid_r6_c1, policy: runs/grid_r6_c1, perception: default}

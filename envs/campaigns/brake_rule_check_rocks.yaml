# grid_r6_c1 (brake_rule_rocks.yaml) driven on rock worlds its rule was chosen on, 36000-36199
# (300 steps each), predicted labels, rig zed2i, no shield: a check of the offline sweep of
# tools/brake_rules.py in closed loop (by the first onset it predicted 1 of these 200 braked too
# late, 36166), not a rate (these worlds chose the rule).
#   offroad-sim evaluate --campaign envs/campaigns/brake_rule_check_rocks.yaml --out runs/brake_rule_check_rocks --workers 2
#   offroad-sim report runs/brake_rule_check_rocks --out docs/campaign_brake_rule_check_rocks
campaign: brake_rule_check_rocks
scenarios: [rock_on_trail]
seeds: "36000:36200"
max_steps: 300
stacks:
  - {name: grid_r6_c1, policy: runs/grid_r6_c1, perception: default}

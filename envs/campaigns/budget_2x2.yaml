# The 2 x 2 for budget_steer on the trails of worlds 41000-41014 (see budget_2x2_rocks.yaml;
# budget_steer on predicted labels and the pilot are budget_trails' rows on these worlds).
# Rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/budget_2x2.yaml --out runs/budget_2x2 --workers 2
#   offroad-sim report runs/budget_2x2 --out docs/campaign_budget_2x2
campaign: budget_2x2
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "41000:41015"
stacks:
  - {name: pred_on_oracle, policy: runs/budget_steer, perception: oracle}
  - {name: oracle_on_pred, policy: runs/budget_steer_oracle, perception: default}
  - {name: oracle_on_oracle, policy: runs/budget_steer_oracle, perception: oracle}

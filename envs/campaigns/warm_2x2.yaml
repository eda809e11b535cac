# The 2 x 2 for warm_steer on the trails of worlds 42000-42014 (see warm_2x2_rocks.yaml;
# warm_steer on predicted labels and the pilot are warm_trails' rows on these worlds).
# Rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/warm_2x2.yaml --out runs/warm_2x2 --workers 2
#   offroad-sim report runs/warm_2x2 --out docs/campaign_warm_2x2
campaign: warm_2x2
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "42000:42015"
stacks:
  - {name: pred_on_oracle, policy: runs/warm_steer, perception: oracle}
  - {name: oracle_on_pred, policy: runs/warm_steer_oracle, perception: default}
  - {name: oracle_on_oracle, policy: runs/warm_steer_oracle, perception: oracle}

# The 2 x 2's row for the shipped policy (see steer_2x2_rocks.yaml) on the trails of worlds
# 42000-42014: driven on oracle labels, beside the pilot and itself on predicted labels.
# Rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/steer_2x2.yaml --out runs/steer_2x2 --workers 2
#   offroad-sim report runs/steer_2x2 --out docs/campaign_steer_2x2
campaign: steer_2x2
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "42000:42015"
stacks:
  - {name: pilot, perception: default}
  - {name: pred_on_pred, policy: policies/policy_steer, perception: default}
  - {name: pred_on_oracle, policy: policies/policy_steer, perception: oracle}

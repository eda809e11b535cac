# The 2 x 2 of stop_2x2_rocks.yaml on the trails of worlds 45000-45014 (policy_stop on predicted
# labels and the pilot: coast_trails.yaml on the same worlds). Rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/stop_2x2.yaml --out runs/stop_2x2 --workers 2
#   offroad-sim report runs/stop_2x2 --out docs/campaign_stop_2x2
campaign: stop_2x2
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "45000:45015"
stacks:
  - {name: pred_on_oracle, policy: policies/policy_stop, perception: oracle}
  - {name: oracle_on_pred, policy: runs/draft_coast_oracle, perception: default}
  - {name: oracle_on_oracle, policy: runs/draft_coast_oracle, perception: oracle}

# steer_r6 (policies/policy_steer) under a lower speed limit: brake_head.max_speed_mps 6.0 or 5.75
# (from 6.5) with over_speed_command -0.08 (a light drag above it instead of a coast), nothing else
# changed, on the trails of 39000-39029 (policy_steer's own test worlds: a comparison with its
# numbers in docs/campaign_steer_dagger/, not a new rate), predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/speed_limit.yaml --out runs/speed_limit --workers 2
#   offroad-sim report runs/speed_limit --out docs/campaign_speed_limit
campaign: speed_limit
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "39000:39030"
stacks:
  - {name: steer_max60d, policy: runs/steer_max60d, perception: default}
  - {name: steer_max575d, policy: runs/steer_max575d, perception: default}

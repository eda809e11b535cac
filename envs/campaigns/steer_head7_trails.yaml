# steer_head7 (policy_steer's steering with a brake head refit after a seventh DAgger round that
# policy_steer itself drove) and steer_on090 (policy_steer braking from p >= 0.9 instead of 0.95)
# on the trails of 39000-39029 (policy_steer's test worlds: a comparison with its numbers in
# docs/campaign_steer_dagger/), predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/steer_head7_trails.yaml --out runs/steer_head7_trails --workers 2
#   offroad-sim report runs/steer_head7_trails --out docs/campaign_steer_head7_trails
campaign: steer_head7_trails
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "39000:39030"
stacks:
  - {name: steer_head7, policy: runs/steer_head7, perception: default}
  - {name: steer_on090, policy: runs/steer_on090, perception: default}

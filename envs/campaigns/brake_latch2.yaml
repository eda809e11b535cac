# The ground-grid head trained on latched labels that follow their hazard in a corridor 1 m wider
# than the vehicle each side (runs/brake_grid_latch2, no shield), on the trail worlds of
# brake_latch.yaml (36000-36029, where the pilot, policy_grid and the first latched head drove),
# on predicted labels under the default rig.
#   offroad-sim evaluate --campaign envs/campaigns/brake_latch2.yaml --out runs/brake_latch2_eval --workers 2
#   offroad-sim report runs/brake_latch2_eval --out docs/campaign_brake_latch2
campaign: brake_latch2
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "36000:36030"
stacks:
  - {name: grid_latch2, policy: runs/brake_grid_latch2, perception: default}

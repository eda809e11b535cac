# The pilot and the cheaper chain's policy (runs/draft_steer, see draft_rocks.yaml) on the trails
# of fresh worlds 44000-44029, predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/draft_trails.yaml --out runs/draft_trails --workers 2
#   offroad-sim report runs/draft_trails --out docs/campaign_draft_trails
campaign: draft_trails
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "44000:44030"
stacks:
  - {name: pilot, perception: default}
  - {name: draft_steer, policy: runs/draft_steer, perception: default}

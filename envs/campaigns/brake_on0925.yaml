# The pilot and steer_on0925 (see brake_on0925_rocks.yaml) on the trails of fresh worlds
# 40000-40029, predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/brake_on0925.yaml --out runs/brake_on0925 --workers 2
#   offroad-sim report runs/brake_on0925 --out docs/campaign_brake_on0925
campaign: brake_on0925
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "40000:40030"
stacks:
  - {name: pilot, perception: default}
  - {name: steer_on0925, policy: runs/steer_on0925, perception: default}

# The pilot and steer_on0925 on 100 more fresh shadow_trail worlds 40030-40129 (the scenario
# where a lower threshold risks phantom brakes), predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/brake_on0925_shadow.yaml --out runs/brake_on0925_shadow --workers 2
#   offroad-sim report runs/brake_on0925_shadow --out docs/campaign_brake_on0925_shadow
campaign: brake_on0925_shadow
scenarios: [shadow_trail]
seeds: "40030:40130"
stacks:
  - {name: pilot, perception: default}
  - {name: steer_on0925, policy: runs/steer_on0925, perception: default}

# The default stack (shipped segmenter, pilot defaults) under the zed2i rig (stereo depth, camera
# effects, 150 ms latency, actuator lags), on world seeds never used for tuning (the rig's pilot
# settings were tuned on 7000-7009): about 2 km per scenario.
#   offroad-sim evaluate --campaign envs/campaigns/rig_zed2i.yaml --out runs/rig_zed2i --workers 2
#   offroad-sim report runs/rig_zed2i --out docs/campaign_rig_zed2i
campaign: rig_zed2i
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "9000:9028"
stacks:
  - {name: default_zed2i, perception: default, rig: zed2i, hazard_needs_rise: false}

# The default stack (shipped segmenter, pilot defaults) under the default rig (zed2i: stereo depth,
# camera effects, 150 ms latency, actuator lags; the rise gate on), on world seeds never used for
# tuning or for any other report (19000-19059, about 4.5 km per scenario). Beside it, on the same
# worlds, the pilot with the opt-in run-noise allowance on trail-labelled pixels (--trail-run-sigmas 3).
#   offroad-sim evaluate --campaign envs/campaigns/default_rig.yaml --out runs/default_rig --workers 2
#   offroad-sim report runs/default_rig --out docs/campaign_default_rig
campaign: default_rig
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "19000:19060"
stacks:
  - {name: default, perception: default}
  - {name: trail_allowance_3, perception: default, trail_run_sigmas: 3}

# Tuning the slope test's run-noise allowance on trail-labelled pixels under the default rig
# (zed2i): 0 (the default) against 3 standard deviations (opt-in, --trail-run-sigmas 3).
# Tuning worlds 7100-7139 (used for nothing else), on trail_rough, where stereo noise made
# trail-labelled ground rise; the braking suite is where the allowance could delay a stop.
#   offroad-sim evaluate --campaign envs/campaigns/trail_run_tuning.yaml --out runs/trail_run_tuning --workers 2
#   offroad-sim report runs/trail_run_tuning --out docs/campaign_trail_run_tuning
campaign: trail_run_tuning
scenarios: [trail_rough]
seeds: "7100:7140"
max_steps: 300
stacks:
  - {name: default, perception: default}
  - {name: trail_allowance_3, perception: default, trail_run_sigmas: 3}

# The shipped error model of exact images (file format version 2: cells of row band, distance to
# the nearest class boundary and the class across it; policies/default/error_model_ideal.json)
# against the first one (version 1: row band only; policies/default/error_model_ideal_v1.json) and
# the segmenter itself, under rig ideal (exact images and depth), where the pilot brakes on the
# segmenter's obstacle labels alone; both fitted on worlds 28000-28009, on world seeds 29000-29029
# (the pilot and version-1 rows are error_model_pilot_ideal.yaml's, run again).
#   offroad-sim evaluate --campaign envs/campaigns/error_model_v2_pilot_ideal.yaml --out runs/error_model_v2_pilot_ideal --workers 2
#   offroad-sim report runs/error_model_v2_pilot_ideal --out docs/campaign_error_model_v2_pilot_ideal
campaign: error_model_v2_pilot_ideal
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "29000:29030"
stacks:
  - {name: pilot, perception: default, rig: ideal}
  - {name: pilot_errors_v1, perception: policies/default/error_model_ideal_v1.json, rig: ideal}
  - {name: pilot_errors_v2, perception: policies/default/error_model_ideal.json, rig: ideal}

# error_model_pilot.yaml under rig ideal (exact images and depth), where the pilot brakes on the
# segmenter's obstacle labels alone (no rise test): the default stack on the segmenter's predicted
# labels and on its error model of exact images (policies/default/error_model_ideal_v1.json, fitted on
# worlds 28000-28009), on world seeds 29000-29029.
#   offroad-sim evaluate --campaign envs/campaigns/error_model_pilot_ideal.yaml --out runs/error_model_pilot_ideal --workers 2
#   offroad-sim report runs/error_model_pilot_ideal --out docs/campaign_error_model_pilot_ideal
campaign: error_model_pilot_ideal
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "29000:29030"
stacks:
  - {name: pilot, perception: default, rig: ideal}
  - {name: pilot_errors, perception: policies/default/error_model_ideal_v1.json, rig: ideal}

# The error model with distance-to-boundary bins (file format version 2, after 0.2.2; --perception oracle+errors,
# policies/default/error_model.json, fitted on worlds 28000-28009) under the default rig zed2i:
# the default stack on its labels, on world seeds 29000-29029, beside error_model_pilot.yaml's
# rows of the segmenter and of version 1 on the same worlds (docs/campaign_error_model_pilot).
#   offroad-sim evaluate --campaign envs/campaigns/error_model_v2_pilot.yaml --out runs/error_model_v2_pilot --workers 2
#   offroad-sim report runs/error_model_v2_pilot --out docs/campaign_error_model_v2_pilot
campaign: error_model_v2_pilot
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "29000:29030"
stacks:
  - {name: pilot_errors_v2, perception: oracle+errors}

# How close the shipped segmenter's first error model (version 1, --perception oracle+errors of
# 0.2.2, now policies/default/error_model_v1.json, fitted on worlds 28000-28009) comes to the segmenter itself
# in closed loop: the default stack (the pilot, default rig zed2i) on the segmenter's predicted
# labels and on the error model's, on world seeds 29000-29029 (never used for fitting, checking
# (28100-28104) or training). The numbers to compare: phantom brakes per km, goals and collisions.
#   offroad-sim evaluate --campaign envs/campaigns/error_model_pilot.yaml --out runs/error_model_pilot --workers 2
#   offroad-sim report runs/error_model_pilot --out docs/campaign_error_model_pilot
campaign: error_model_pilot
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "29000:29030"
stacks:
  - {name: pilot, perception: default}
  - {name: pilot_errors, perception: policies/default/error_model_v1.json}

# A step between the first error model and the shipped one, under rig ideal (exact images and
# depth), where the pilot brakes on the segmenter's obstacle labels alone: the default stack on a
# model with distance-to-boundary bins but no neighbour cells (not shipped; the first command below
# makes it), fitted on worlds 28000-28009, on world seeds 29000-29029, beside
# error_model_v2_pilot_ideal.yaml's rows of the segmenter, version 1 and the shipped model there.
#   offroad-sim fit-errors --perception default --rig ideal --seeds 28000:28010 --held-out 28100:28105 --cells distance --out runs/error_model_distance_ideal.json
#   offroad-sim evaluate --campaign envs/campaigns/error_model_distance_pilot_ideal.yaml --out runs/error_model_distance_pilot_ideal --workers 2
#   offroad-sim report runs/error_model_distance_pilot_ideal --out docs/campaign_error_model_distance_pilot_ideal
campaign: error_model_distance_pilot_ideal
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "29000:29030"
stacks:
  - {name: pilot_errors_distance, perception: runs/error_model_distance_ideal.json, rig: ideal}

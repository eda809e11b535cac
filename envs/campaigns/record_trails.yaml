# The pilot and the recorded chain's policy (runs/rec_steer, see record_rocks.yaml) on the trails
# of fresh worlds 43000-43029, predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/record_trails.yaml --out runs/record_trails --workers 2
#   offroad-sim report runs/record_trails --out docs/campaign_record_trails
campaign: record_trails
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "43000:43030"
stacks:
  - {name: pilot, perception: default}
  - {name: rec_steer, policy: runs/rec_steer, perception: default}

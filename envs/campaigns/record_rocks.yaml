# The recorded chain's policy (runs/rec_steer: policy_steer's commands run again end to end on
# 2026-12-25's code, see docs/reproducing.md, "The shipped chain recorded end to end") on 200 fresh
# rock_on_trail worlds 43000-43199 (300 steps each): world seeds never used in training, tuning or
# choosing. Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/record_rocks.yaml --out runs/record_rocks --workers 2
#   offroad-sim report runs/record_rocks --out docs/campaign_record_rocks
campaign: record_rocks
scenarios: [rock_on_trail]
seeds: "43000:43200"
max_steps: 300
stacks:
  - {name: rec_steer, policy: runs/rec_steer, perception: default}

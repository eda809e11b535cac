# warm_steer: policy_steer's recipe with the brake head's later fits warm-started
# (train-brake --warm-epochs 3) and the stop held from the step whose command acts at a standstill
# (brake_head.hold_lead_steps 2), the chain's CPU time recorded end to end, on 200 fresh
# rock_on_trail worlds 42000-42199 (300 steps each): world seeds never used in training, tuning or
# choosing. Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/warm_rocks.yaml --out runs/warm_rocks --workers 2
#   offroad-sim report runs/warm_rocks --out docs/campaign_warm_rocks
campaign: warm_rocks
scenarios: [rock_on_trail]
seeds: "42000:42200"
max_steps: 300
stacks:
  - {name: warm_steer, policy: runs/warm_steer, perception: default}

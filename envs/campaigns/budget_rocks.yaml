# budget_steer: policy_steer's recipe with the brake head's later fits warm-started
# (train-brake --warm-epochs 3), the chain's CPU time recorded end to end, on 200 fresh
# rock_on_trail worlds 41000-41199 (300 steps each): world seeds never used in training, tuning or
# choosing. Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/budget_rocks.yaml --out runs/budget_rocks --workers 2
#   offroad-sim report runs/budget_rocks --out docs/campaign_budget_rocks
campaign: budget_rocks
scenarios: [rock_on_trail]
seeds: "41000:41200"
max_steps: 300
stacks:
  - {name: budget_steer, policy: runs/budget_steer, perception: default}

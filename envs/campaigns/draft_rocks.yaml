# The cheaper chain's policy (runs/draft_steer: policy_steer's commands with --draft-epochs 3 in
# train-brake, see docs/reproducing.md, "A chain inside the budget") on 200 fresh rock_on_trail
# worlds 44000-44199 (300 steps each): world seeds never used in training, tuning or choosing.
# Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/draft_rocks.yaml --out runs/draft_rocks --workers 2
#   offroad-sim report runs/draft_rocks --out docs/campaign_draft_rocks
campaign: draft_rocks
scenarios: [rock_on_trail]
seeds: "44000:44200"
max_steps: 300
stacks:
  - {name: draft_steer, policy: runs/draft_steer, perception: default}

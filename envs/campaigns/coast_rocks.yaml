# The cheaper chain's policy (runs/draft_steer, see draft_rocks.yaml) under the stop rule of
# brake_head.release_coast_steps (2026-12-25): runs/draft_coast, draft_steer's weights with
# hold_lead_steps 2 and release_coast_steps 10 written into its policy.json. 200 fresh
# rock_on_trail worlds 45000-45199 (300 steps each): world seeds never used in training, tuning or
# choosing the rule (it was chosen on 44085 and 43146). Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/coast_rocks.yaml --out runs/coast_rocks --workers 2
#   offroad-sim report runs/coast_rocks --out docs/campaign_coast_rocks
campaign: coast_rocks
scenarios: [rock_on_trail]
seeds: "45000:45200"
max_steps: 300
stacks:
  - {name: draft_coast, policy: runs/draft_coast, perception: default}

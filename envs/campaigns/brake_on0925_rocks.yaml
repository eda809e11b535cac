# steer_on0925: policy_steer braking on the first step at p >= 0.925 instead of 0.95 (chosen
# between the probabilities of the late rock 39187, 0.937, and of steer_on090's phantom brake on a
# shadow, 39018, 0.902), on 200 fresh rock_on_trail worlds 40000-40199 (300 steps each): world
# seeds never used in training, tuning or choosing. Predicted labels, rig zed2i, no shield.
#   offroad-sim evaluate --campaign envs/campaigns/brake_on0925_rocks.yaml --out runs/brake_on0925_rocks --workers 2
#   offroad-sim report runs/brake_on0925_rocks --out docs/campaign_brake_on0925_rocks
campaign: brake_on0925_rocks
scenarios: [rock_on_trail]
seeds: "40000:40200"
max_steps: 300
stacks:
  - {name: steer_on0925, policy: runs/steer_on0925, perception: default}

# Recurrent PPO against frame stacking (issue "a learned policy that stops for hazards"): three
# policies trained from scratch by RL alone on the same budget (40,000 env steps, stop-shaped
# reward, mix trail_easy/trail_rough/shadow_trail/rock_on_trail, training worlds 31000-31199, the
# error model oracle+errors under rig zed2i), differing only in memory: an LSTM on one label map
# (recurrent_ppo), two stacked label maps (ppo, frames 2: the shipped recipe's observation), one
# (ppo, frames 1). Driven as trained, on world seeds 32000-32019 (never used in training or its
# evaluations, 31900-31902). The runs are not shipped; the commands are in docs/learned-driving.md.
#   offroad-sim evaluate --campaign envs/campaigns/memory_study.yaml --out runs/memory_study --workers 2
#   offroad-sim report runs/memory_study --out docs/campaign_memory_study
campaign: memory_study
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "32000:32020"
rig: zed2i
max_steps: 600
stacks:
  - {name: recurrent_lstm, policy: runs/memory/recurrent, perception: oracle+errors}
  - {name: stack_2_frames, policy: runs/memory/stack2, perception: oracle+errors}
  - {name: stack_1_frame, policy: runs/memory/stack1, perception: oracle+errors}

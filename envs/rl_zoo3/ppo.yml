# rl-baselines3-zoo hyperparameters for offroad-sim (PPO on segmentation observations).
#
#   pip install rl_zoo3==2.9.2     # the zoo release that matches stable-baselines3 2.9
#   python -m rl_zoo3.train --algo ppo --env OffroadSim/TrailNav-v0 --gym-packages offroad_sim \
#       -conf envs/rl_zoo3/ppo.yml --vec-env subproc
#
# The env is made with obs_type=dict; SegmentationObservation puts the segmenter's label maps
# (perception: oracle, default or a checkpoint folder), their history and the vehicle state in the
# observation. policy_kwargs is evaluated by the zoo: offroad_sim.policy_kwargs() one-hots the class
# ids (never /255). The same settings as `offroad-sim train-policy` without the warm start.
# They train the first stage of the shipped policy (policies/policy_default's PPO); its brake head
# and steering DAgger (offroad-sim train-brake, train-steer) are not the zoo's: see
# policies/policy_stop/POLICY_CARD.md.
OffroadSim/TrailNav-v0:
  env_wrapper:
    - offroad_sim.envs.segmentation_obs.SegmentationObservation:
        perception: oracle
  env_kwargs:
    obs_type: dict
    world_seeds: "1000:1100"
    cached_worlds: 8
  normalize: false
  n_envs: 2
  n_timesteps: !!float 2e5
  policy: MultiInputPolicy
  policy_kwargs: "__import__('offroad_sim').policy_kwargs(log_std_init=-1.2)"
  n_steps: 512
  batch_size: 256
  n_epochs: 4
  learning_rate: !!float 1e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5

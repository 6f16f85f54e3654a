# SBX (JAX) TD3 hyperparameters per env (train.py --algo sbx-td3), in
# rl-baselines3-zoo's layout (see ppo.yml: complete entries via `<<: *default`).
# rl_zoo3 reads them with SBX's TD3 registered as its 'td3' (SBX's
# README: rl_zoo3.ALGOS["td3"] = sbx.TD3); ctrlgym's own settings are in
# ctrlgym.yml.
default: &default
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_timesteps: 300000
  # 16 worlds of the native batch per call, 8 gradient steps per call (0.5
  # updates per env step) in one jitted loop: the settings measured on 2
  # cores (README "Training throughput")
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: false}
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 8
  learning_rate: 1.0e-3
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: {net_arch: [64, 64]}

ctrlgym/RedundantArm-v0:
  <<: *default

ctrlgym/FlexibleJointArm-v0:
  <<: *default

ctrlgym/Quadrotor-v0:
  <<: *default

ctrlgym/Hexarotor-v0:
  <<: *default

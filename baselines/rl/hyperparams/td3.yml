# TD3 hyperparameters per env, in rl-baselines3-zoo's layout, read
# unchanged by rl_zoo3 (see ppo.yml: complete entries via `<<: *default`).
# noise_type/noise_std: Gaussian exploration noise on the [-1, 1] action.
default: &default
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_timesteps: 50000
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 1.0e-3
  buffer_size: 300000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: {net_arch: [400, 300]}

ctrlgym/RedundantArm-v0:
  <<: *default
  n_timesteps: 50000

ctrlgym/FlexibleJointArm-v0:
  <<: *default
  n_timesteps: 100000

ctrlgym/Quadrotor-v0:
  <<: *default
  n_timesteps: 200000

ctrlgym/Hexarotor-v0:
  <<: *default
  n_timesteps: 200000

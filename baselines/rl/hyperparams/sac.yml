# SAC hyperparameters per env, in rl-baselines3-zoo's layout, read
# unchanged by rl_zoo3 (see ppo.yml: complete entries via `<<: *default`).
default: &default
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_timesteps: 50000
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [256, 256]}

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

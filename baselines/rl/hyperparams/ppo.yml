# PPO hyperparameters per env, in rl-baselines3-zoo's layout (rl_zoo3 reads
# this file unchanged: python -m rl_zoo3.train -conf ...; see the README):
# one complete entry per env id. The zoo does not merge entries: each entry
# pulls in `default` with a YAML merge key (`<<: *default`, resolved by
# yaml.safe_load) and overrides what differs; an env without an entry gets
# `default` (both in rl_zoo3 and in train.py). Only rl_zoo3 keys belong here
# (the algorithm's constructor arguments, policy, n_timesteps, n_envs,
# normalize, env_kwargs, env_wrapper, noise_type/noise_std); ctrlgym's own
# settings are in ctrlgym.yml. Floats are written with a dot and a signed
# exponent (3.0e-4, 1.0e+5) because YAML 1.1 (PyYAML) reads 3e-4 as a string.
# env_wrapper: the learner's [-1, 1] action map, which train.py always applies.
# Override any key with
#   python train.py train --algo ppo --set key=value [--set policy_kwargs.net_arch=[64,64]]
default: &default
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_timesteps: 200000
  n_envs: 4
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}

ctrlgym/RedundantArm-v0:
  <<: *default
  n_timesteps: 200000

ctrlgym/FlexibleJointArm-v0:
  <<: *default
  n_timesteps: 1000000

ctrlgym/Quadrotor-v0:
  <<: *default
  n_timesteps: 1000000

ctrlgym/Hexarotor-v0:
  <<: *default
  n_timesteps: 1000000

Pendulum-v1:
  <<: *default
  n_timesteps: 100000
  gae_lambda: 0.95
  gamma: 0.9
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: 1.0e-3
  clip_range: 0.2

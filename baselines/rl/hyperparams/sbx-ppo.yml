# SBX (JAX) PPO hyperparameters per env (train.py --algo sbx-ppo), in
# rl-baselines3-zoo's layout (see ppo.yml: complete entries via `<<: *default`).
# rl_zoo3 reads them with SBX's PPO registered as its 'ppo' (SBX's
# README: rl_zoo3.ALGOS["ppo"] = sbx.PPO); ctrlgym's own settings are in
# ctrlgym.yml.
default: &default
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_timesteps: 1000000
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64]}

ctrlgym/RedundantArm-v0:
  <<: *default

ctrlgym/FlexibleJointArm-v0:
  <<: *default

ctrlgym/Quadrotor-v0:
  <<: *default

ctrlgym/Hexarotor-v0:
  <<: *default

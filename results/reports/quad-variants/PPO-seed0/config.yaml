env_id: ctrlgym/Quadrotor-v0
algo: sbx-ppo
seed: 0
residual: null
device: cpu
threads: 1
hyperparams:
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {box: 2.0}
  policy_kwargs:
    net_arch: [64, 64]
  residual_scale: 0.2
  residual_gains: {}
  action_interface: rates
  checkpoint_freq: 100000
  eval_episodes: 20
  eval_env_kwargs: {}
  vec_threads: 1
  initial_action: neutral
  select_best: true
  validation_episodes: 10
  action_history: 8
  obs_history: 0
  error_integral: true
  integral_limit: 1.0
  asymmetric_critic: false
  curriculum:
  - - 0
    - {rate: 10.0, thrust: 10.0}
  - - 750000
    - {rate: 10.0, thrust: 30.0, pos: 3.0}
  n_timesteps: 1000000
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.98
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
status: done
num_timesteps: 1003520
train_seconds: 256.0048453779998
versions: {python: 3.11.7, numpy: 2.4.6, gymnasium: 1.4.0, mujoco: 4.2.0, stable_baselines3: 2.9.2,
  torch: 2.13.0+cpu, sbx: 0.28.0, jax: 0.10.2}
action_bounds:
- [0.0, 0.0, 0.0, 0.0]
- [26.609625, 26.609625, 26.609625, 26.609625]
selected: {step: 1000000, validation_return: -311.37020650999114, final_step: 1003520,
  final_validation_return: -332.7967733235647, validation_episodes: 10, validation_seed: 5000}
train_mean_return: -328.03633088999993
eval_file: eval/eval.json

env_id: ctrlgym/Quadrotor-v0
algo: sbx-tqc
seed: 0
residual: se3
device: cpu
threads: 1
hyperparams:
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_envs: 16
  normalize: false
  env_kwargs:
    box: 2.0
    randomize:
      mass: [0.7, 1.3]
      J: [0.7, 1.3]
  policy_kwargs:
    net_arch: [64, 64]
  residual_scale: 0.3
  residual_gains: {}
  action_interface: direct
  checkpoint_freq: 12500
  eval_episodes: 20
  eval_env_kwargs:
    randomize:
      mass: [0.7, 1.3]
      J: [0.7, 1.3]
  vec_threads: 1
  initial_action: neutral
  select_best: true
  validation_episodes: 20
  select_on: success
  action_history: 8
  obs_history: 0
  error_integral: true
  integral_limit: 1.0
  asymmetric_critic: false
  curriculum:
  - - 0
    - {rate: 10.0, thrust: 10.0, pos: 3.0}
  - - 150000
    - {rate: 10.0, thrust: 30.0, pos: 10.0}
  n_timesteps: 200000
  buffer_size: 200000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.998
  train_freq: 1
  gradient_steps: 2
  learning_rate: 0.0003
status: done
num_timesteps: 200000
train_seconds: 411.0245232560046
versions: {python: 3.11.7, numpy: 2.4.6, gymnasium: 1.4.0, mujoco: 4.2.0, stable_baselines3: 2.9.2,
  torch: 2.13.0+cpu, sbx: 0.28.0, jax: 0.10.2}
action_bounds:
- [0.0, 0.0, 0.0, 0.0]
- [26.609625, 26.609625, 26.609625, 26.609625]
selected: {step: 12512, validation_return: -150.39432467593355, validation_success: 0.1,
  final_step: 200000, final_validation_return: -496.5361742625361, validation_episodes: 20,
  validation_seed: 5000, select_on: success}
train_mean_return: -223.55740827000002
eval_file: eval/eval.json

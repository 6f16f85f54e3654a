env_id: ctrlgym/Quadrotor-v0
algo: sbx-tqc
seed: 4
residual: se3
device: cpu
threads: 1
hyperparams:
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_envs: 16
  normalize: false
  env_kwargs: {vehicle: crazyflie, motor_tau: 0.072}
  policy_kwargs:
    net_arch: [64, 64]
  residual_scale: 0.2
  residual_gains: {}
  action_interface: direct
  checkpoint_freq: 25000
  eval_episodes: 20
  eval_env_kwargs: {vehicle: crazyflie, motor_tau: 0.072}
  vec_threads: 1
  initial_action: null
  select_best: true
  validation_episodes: 10
  action_history: 8
  obs_history: 0
  error_integral: true
  integral_limit: 1.0
  asymmetric_critic: false
  curriculum: null
  n_timesteps: 200000
  buffer_size: 200000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.995
  train_freq: 1
  gradient_steps: 2
  learning_rate: 0.0003
status: done
num_timesteps: 200000
train_seconds: 399.8623109750042
versions: {python: 3.11.7, numpy: 2.4.6, gymnasium: 1.4.0, mujoco: 4.2.0, stable_baselines3: 2.9.2,
  torch: 2.13.0+cpu, sbx: 0.28.0, jax: 0.10.2}
action_bounds:
- [0.0, 0.0, 0.0, 0.0]
- [0.14375000000000002, 0.14375000000000002, 0.14375000000000002, 0.14375000000000002]
selected: {step: 25008, validation_return: -46.66846563631545, final_step: 200000,
  final_validation_return: -174.93049965603558, validation_episodes: 10, validation_seed: 5000}
train_mean_return: -180.12534507
eval_file: eval/eval.json

env_id: ctrlgym/FlexibleJointArm-v0
algo: sbx-sac
seed: 4
residual: null
device: cpu
threads: 1
hyperparams:
  policy: MlpPolicy
  env_wrapper: ctrlgym.baselines.rl.agent.LearnerAction
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs:
    w_precision: 0.3
    precision_scale: 0.03
    randomize:
      K: [0.5, 1.5]
  policy_kwargs:
    net_arch: [64, 64]
  residual_scale: 0.2
  residual_gains: {}
  action_interface: pd-target
  checkpoint_freq: 25000
  eval_episodes: 20
  eval_env_kwargs:
    randomize:
      K: [0.5, 1.5]
  vec_threads: 1
  initial_action: null
  select_best: true
  validation_episodes: 20
  select_on: success
  action_history: 4
  obs_history: 0
  error_integral: true
  integral_limit: 1.0
  asymmetric_critic: false
  curriculum: null
  n_timesteps: 1000000
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 8
  learning_rate: 0.0003
status: done
num_timesteps: 1000000
train_seconds: 1172.4117901460013
versions: {python: 3.11.7, numpy: 2.4.6, gymnasium: 1.4.0, mujoco: 4.2.0, stable_baselines3: 2.9.2,
  torch: 2.13.0+cpu, sbx: 0.28.0, jax: 0.10.2}
action_bounds:
- [-50.0, -50.0]
- [50.0, 50.0]
selected: {step: 800000, validation_return: -19.980609528234393, validation_success: 1.0,
  final_step: 1000000, final_validation_return: -19.99008425918063, validation_episodes: 20,
  validation_seed: 5000, select_on: success}
train_mean_return: 112.12861084000001
eval_file: eval/eval.json

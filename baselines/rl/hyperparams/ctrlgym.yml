# ctrlgym's own training settings: the keys of train.py that are not
# rl_zoo3's and so must not be in the zoo tables ppo/sac/td3.yml (rl_zoo3
# passes every key it does not know to the algorithm, which rejects it).
# `default` holds them all; an env id's entry (optionally with per-algo
# entries, e.g. `ppo: {eval_episodes: 50}`) is merged over it, in that order.
# Any of them can be overridden with `train.py train --set key=value`.
default:
  eval_episodes: 20      # seeded episodes of the evaluation at the end of training
  eval_env_kwargs: {}    # keyword arguments of that evaluation's env (none: the default env)
  checkpoint_freq: null  # env steps between checkpoints (null: n_timesteps / 10)
  residual_scale: 0.2    # residual mode: agent action 1 = this fraction of the action half-range
  residual_gains: {}     # residual mode: gains of the analytic controller
  action_interface: direct  # direct: the env's action Box; multirotors: wrench or rates (interfaces.py)
  vec_threads: 1         # n_envs > 1: threads of the native batch's physics (OpenMP)
  initial_action: null   # null: the untrained policy's mean is the Box centre; neutral: env.neutral_action()
  select_best: false     # true: the run's model is the best on validation episodes (seeds 5000...)
  validation_episodes: 10  # episodes of each validation score (select_best)
  select_on: return      # what select_best keeps: return (mean), or success (rate; ties by return)
  # learner-side features and training shaping (features.py, policies.py, curriculum.py)
  action_history: 0      # the last K learner actions in the observation (0: none)
  obs_history: 0         # the K previous env observations in the observation (0: none)
  error_integral: false  # true: the bounded integral of the env's tracking error (ERROR_SLICES)
  integral_limit: 1.0    # bound of each entry of that integral [error unit x s] (anti-windup)
  asymmetric_critic: false  # true: the critic also sees the env's privileged_state()
  curriculum: null       # training-only reward curriculum [[step, {term: multiplier}], ...]

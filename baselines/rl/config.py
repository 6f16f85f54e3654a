"""Hyperparameters of the RL baselines: YAML tables, overrides, validation.

The tables live beside this module in ``hyperparams/<algo>.yml``
(``HYPERPARAMS_DIR``) in rl-baselines3-zoo's layout, so that rl_zoo3 reads
them unchanged (``python -m rl_zoo3.train -conf ...``): one complete mapping
per env id, taken alone as the zoo does (no merging here either: the files
pull ``default`` into each entry with the YAML merge key ``<<: *default``,
which ``yaml.safe_load`` resolves); an env without an entry (e.g. one
registered by a plugin module) gets ``default``, as in rl_zoo3 2.9. They
hold only keys rl_zoo3 understands (``ZOO_KEYS`` and the algorithm's
constructor arguments). ctrlgym's own settings (``CTRLGYM_KEYS``: evaluation
episodes, checkpoint interval, residual mode) live in
``hyperparams/ctrlgym.yml``. A resolved config is a plain dict of

- the algorithm's constructor arguments (``learning_rate``, ``n_steps``, ...;
  ``learning_rate: lin_3.0e-4`` (also ``clip_range``) is a linear schedule
  from 3e-4 to 0, as in the zoo), and
- the other keys, ``META_KEYS`` below.

The zoo's string forms of ``normalize`` and ``policy_kwargs``
(``"dict(norm_obs=True, norm_reward=False)"``, ``"dict(activation_fn=nn.Tanh)"``),
which rl_zoo3 ``eval``s, are read here by a small parser over Python's
``ast`` that accepts literals, ``dict(...)`` and the ``nn.<Activation>``
names only.

Overrides ``key=value`` (``--set``) are parsed with ``yaml.safe_load``;
dotted keys reach into mappings (``policy_kwargs.net_arch=[64,64]``). YAML
1.1 reads ``1e-3`` as a string, so a string that parses as a float is taken
as that float. Nothing is ever passed to ``eval``.
"""

from __future__ import annotations

import ast
import copy
import inspect
import math
import numbers
from pathlib import Path

import numpy as np
import yaml

from .interfaces import INTERFACES

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
#: ctrlgym's own settings (``CTRLGYM_KEYS``), kept out of the zoo tables
CTRLGYM_TABLE = HYPERPARAMS_DIR / "ctrlgym.yml"
#: the zoo's ``env_wrapper`` of every table: the learner's action map, which
#: train.py applies itself (with the residual options of ``--residual``)
ENV_WRAPPER = "ctrlgym.baselines.rl.agent.LearnerAction"

#: algorithm name -> (backend module, class name): stable-baselines3 (torch)
#: and SBX (JAX; ``sbx-rl``, the optional extra ``sbx``), behind the same
#: commands and run directories
ALGOS = {
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "sbx-ppo": ("sbx", "PPO"),
    "sbx-sac": ("sbx", "SAC"),
    "sbx-td3": ("sbx", "TD3"),
    "sbx-tqc": ("sbx", "TQC"),
    "sbx-crossq": ("sbx", "CrossQ"),
}
#: the on-policy algorithms (the others keep a replay buffer)
ON_POLICY = ("ppo", "sbx-ppo")


def is_off_policy(algo: str) -> bool:
    """Whether ``algo`` learns from a replay buffer (saved with each checkpoint)."""
    return algo not in ON_POLICY


def backend(algo: str) -> str:
    """``"sb3"`` (torch) or ``"sbx"`` (JAX) for a name of :data:`ALGOS`."""
    return "sbx" if ALGOS[algo][0] == "sbx" else "sb3"


def base_algo(algo: str) -> str:
    """The algorithm without its backend prefix (``sbx-td3`` -> ``td3``): the
    name rl_zoo3 knows it by."""
    return algo.removeprefix("sbx-")


#: ctrlgym's config keys -> meaning (everything else goes to the algorithm)
META_KEYS = {
    "policy": "SB3 policy class name (MlpPolicy)",
    "env_wrapper": f"rl_zoo3's env wrapper; must be {ENV_WRAPPER} (train.py applies it itself)",
    "n_timesteps": "training budget [env steps, summed over n_envs]",
    "n_envs": "parallel envs in one process (> 1: ctrlgym's native batch, one C call a step)",
    "normalize": "false, true, or {norm_obs, norm_reward, clip_obs, clip_reward}: VecNormalize",
    "env_kwargs": "keyword arguments of the training env (the evaluation env is the default one)",
    "policy_kwargs": "net_arch, activation_fn (tanh|relu|elu|leaky_relu), log_std_init, ...",
    "noise_type": "off-policy exploration noise on the [-1, 1] action: normal|ornstein-uhlenbeck",
    "noise_std": "its standard deviation (in [-1, 1] action units)",
    "residual_scale": "residual mode: agent action 1 = this fraction of the action half-range",
    "residual_gains": "residual mode: gains of the analytic controller",
    "action_interface": "direct: the agent's [-1, 1] action is the env's action Box; "
    "multirotors also wrench (collective thrust, body moments) or rates (collective "
    "thrust, body rates through a rate loop): interfaces.py",
    "checkpoint_freq": "env steps between checkpoints (default: n_timesteps / 10)",
    "eval_episodes": "seeded episodes of the evaluation at the end of training",
    "eval_env_kwargs": "keyword arguments of that evaluation's env (default: none, the default env)",
    "vec_threads": "threads of the native batch's physics (n_envs > 1; default 1)",
    "initial_action": "null: the untrained policy's mean action is the learner's 0 (the Box "
    "centre); neutral: the env's neutral_action() (the quadrotor's hover thrust; residual: "
    "a zero correction)",
    "select_best": "true: the run's model is the best on validation episodes (select.py)",
    "validation_episodes": "episodes of each validation score (select_best)",
    "action_history": "learner-side feature: the last K learner actions in the observation "
    "(features.py)",
    "obs_history": "learner-side feature: the K previous env observations in the observation",
    "error_integral": "learner-side feature: true adds the bounded integral of the env's "
    "tracking error (its ERROR_SLICES), reset per episode",
    "integral_limit": "bound of each entry of that integral [error unit x s] (anti-windup)",
    "asymmetric_critic": "true: the critic also sees the env's privileged_state() (the actor "
    "does not; policies.py)",
    "curriculum": "training-only reward curriculum: [[step, {term: multiplier}], ...] from "
    "step 0, piecewise constant; off-policy replay rewards are recomputed at each stage "
    "(curriculum.py)",
}
#: the keys of META_KEYS that are ctrlgym's alone: in ctrlgym.yml, never in a zoo table
CTRLGYM_KEYS = (
    "residual_scale",
    "residual_gains",
    "action_interface",
    "checkpoint_freq",
    "eval_episodes",
    "eval_env_kwargs",
    "vec_threads",
    "initial_action",
    "select_best",
    "validation_episodes",
    "action_history",
    "obs_history",
    "error_integral",
    "integral_limit",
    "asymmetric_critic",
    "curriculum",
)
#: the learner-side features and training shaping (features.py, policies.py, curriculum.py)
LEARNER_KEYS = (
    "action_history",
    "obs_history",
    "error_integral",
    "integral_limit",
    "asymmetric_critic",
    "curriculum",
)
#: the keys of META_KEYS that rl_zoo3 reads itself (and does not pass to the algorithm)
ZOO_KEYS = tuple(k for k in META_KEYS if k not in CTRLGYM_KEYS and k != "policy_kwargs")
META_DEFAULTS = {
    "policy": "MlpPolicy",
    "env_wrapper": ENV_WRAPPER,
    "n_envs": 1,
    "normalize": False,
    "env_kwargs": {},
    "policy_kwargs": {},
    "residual_scale": 0.2,
    "residual_gains": {},
    "action_interface": "direct",
    "checkpoint_freq": None,
    "eval_episodes": 20,
    "eval_env_kwargs": {},
    "vec_threads": 1,
    "initial_action": None,
    "select_best": False,
    "validation_episodes": 10,
    "action_history": 0,
    "obs_history": 0,
    "error_integral": False,
    "integral_limit": 1.0,
    "asymmetric_critic": False,
    "curriculum": None,
}

ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
#: torch.nn class names of ACTIVATIONS (the zoo's ``activation_fn=nn.Tanh``)
_NN_NAMES = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu", "LeakyReLU": "leaky_relu"}
#: keys the zoo turns from ``lin_<x>`` into a linear schedule
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
_NN_MODULES = (["nn"], ["th", "nn"], ["torch", "nn"])
_MAPPINGS = ("policy_kwargs", "env_kwargs", "normalize", "residual_gains", "eval_env_kwargs")
_NOT_CONFIGURABLE = {
    "self",
    "policy",
    "env",
    "verbose",
    "seed",
    "device",
    "tensorboard_log",
    "_init_setup_model",
    "action_noise",
    "replay_buffer_class",
    "rollout_buffer_class",
}


class ConfigError(ValueError):
    """A bad hyperparameter table, key or value (printed as one line, exit 2)."""


def rounded_budget(total: int, chunk: int, start: int = 0) -> int:
    """The step count SB3's ``learn`` ends at when asked for ``total`` steps
    in all from ``start``: it collects whole chunks (on-policy rollouts of
    n_envs x n_steps, off-policy rounds of n_envs x train_freq) until
    ``num_timesteps >= total``."""
    if total <= start:
        return start
    return start + math.ceil((total - start) / chunk) * chunk


def algo_class(algo: str):
    """The learner class of ``algo`` (imports its backend: torch or JAX)."""
    if algo not in ALGOS:
        raise ConfigError(f"unknown algo {algo!r}; known: {sorted(ALGOS)}")
    module, name = ALGOS[algo]
    if module == "sbx":
        try:  # on demand: the JAX backend is an optional extra
            import sbx
        except ImportError as exc:
            raise ConfigError(
                f"algo {algo!r} needs SBX, the JAX backend (not installed: {exc}); "
                "install it with: pip install -e '.[sbx]'"
            ) from None
        return getattr(sbx, name)
    import stable_baselines3  # on demand: reading and checking a table stays light

    return getattr(stable_baselines3, name)


def algo_keys(algo: str) -> set[str]:
    """Constructor arguments of ``algo`` that a config may set."""
    params = inspect.signature(algo_class(algo).__init__).parameters
    return set(params) - _NOT_CONFIGURABLE


def _read_yaml(path: Path) -> dict:
    try:
        table = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(table, dict) or not isinstance(table.get("default"), dict):
        raise ConfigError(f"{path}: must map env ids to mappings, with a 'default' entry")
    for key, entry in table.items():
        if not isinstance(entry, dict):
            raise ConfigError(f"{path}: entry {key!r} must be a mapping, got {entry!r}")
    return table


def load_table(algo: str, path: str | Path | None = None) -> dict:
    """The zoo table of ``algo`` (env id -> complete mapping, with ``default``)."""
    algo_class(algo)
    path = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    table = _read_yaml(path)
    for key, entry in table.items():
        ours = sorted(set(entry) & set(CTRLGYM_KEYS))
        if ours:
            raise ConfigError(
                f"{path}: entry {key!r} holds ctrlgym-only key(s) {ours}, which rl_zoo3 would "
                f"pass to the algorithm; they belong in {CTRLGYM_TABLE.name}"
            )
        pk = entry.get("policy_kwargs")
        if isinstance(pk, dict) and isinstance(pk.get("activation_fn"), str):
            raise ConfigError(
                f"{path}: entry {key!r}: rl_zoo3 would pass activation_fn "
                f"{pk['activation_fn']!r} as a string; write policy_kwargs the zoo's way, "
                '"dict(activation_fn=nn.Tanh, ...)"'
            )
    return table


def load_ctrlgym_table(path: str | Path | None = None) -> dict:
    """ctrlgym's own settings (``CTRLGYM_KEYS``): ``default`` and env id entries."""
    path = Path(path) if path else CTRLGYM_TABLE
    table = _read_yaml(path)
    for key, entry in table.items():
        for sub, value in entry.items():
            if sub in ALGOS and isinstance(value, dict):
                value = {f"{sub}.{k}": v for k, v in value.items()}
                bad = sorted(k for k in value if k.partition(".")[2] not in CTRLGYM_KEYS)
            else:
                bad = [] if sub in CTRLGYM_KEYS else [sub]
            if bad:
                raise ConfigError(
                    f"{path}: entry {key!r}: {bad} not ctrlgym-only key(s) "
                    f"{list(CTRLGYM_KEYS)}; the others belong in the zoo tables <algo>.yml"
                )
    return table


def zoo_entry(algo: str, env_id: str, table: dict | None = None) -> dict:
    """The env's entry of the zoo table, alone (``default`` without one), as rl_zoo3 reads it."""
    table = table if table is not None else load_table(algo)
    entry = copy.deepcopy(table.get(env_id, table["default"]))
    missing = [k for k in ("policy", "n_timesteps") if k not in entry]
    if missing:
        name = env_id if env_id in table else "default"
        raise ConfigError(
            f"{algo} table entry {name!r} lacks {missing}: rl_zoo3 does not merge entries, "
            "so each is complete (start it with `<<: *default`)"
        )
    return entry


def ctrlgym_settings(algo: str, env_id: str, table: dict | None = None) -> dict:
    """``CTRLGYM_KEYS`` of ``algo`` on ``env_id``: default, env entry, its algo entry."""
    table = table if table is not None else load_ctrlgym_table()
    out = {k: copy.deepcopy(v) for k, v in table["default"].items()}
    entry = table.get(env_id, {})
    out.update({k: copy.deepcopy(v) for k, v in entry.items() if k not in ALGOS})
    out.update(copy.deepcopy(entry.get(algo, {})))
    return out


def parse_overrides(items) -> dict:
    """``key=value`` strings -> {key: value}, values by ``yaml.safe_load``."""
    out = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set must look like key=value, got {item!r}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ConfigError(f"--set {key}: cannot parse {text!r} as a YAML value") from None
        out[key] = _floatish(value)
    return out


def _floatish(value):
    """YAML 1.1 leaves '1e-3' a string: take such strings as floats."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    if isinstance(value, dict):
        return {k: _floatish(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_floatish(v) for v in value]
    return value


def resolve(
    algo: str, env_id: str, overrides: dict | None = None, table: dict | None = None
) -> dict:
    """The env's zoo entry (``default`` without one) with ctrlgym's settings
    and the overrides, validated."""
    cfg = copy.deepcopy(META_DEFAULTS)
    cfg.update(ctrlgym_settings(algo, env_id))
    cfg.update(zoo_entry(algo, env_id, table))
    for key in ("normalize", "policy_kwargs"):
        if isinstance(cfg[key], str):  # the zoo's form, before dotted overrides reach into it
            cfg[key] = _parse_python_mapping(key, cfg[key])
    for key, value in (overrides or {}).items():
        head, _, rest = key.partition(".")
        if rest:
            if head not in _MAPPINGS:
                raise ConfigError(f"--set {key}: only {', '.join(_MAPPINGS)} take dotted keys")
            sub = cfg.get(head)
            sub = dict(sub) if isinstance(sub, dict) else {}
            sub[rest] = value
            cfg[head] = sub
        else:
            cfg[key] = value
    validate(algo, cfg)
    return cfg


def positive_int(key, v):
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ConfigError(f"{key} must be a positive integer, got {v!r}")
    return v


def _schedule(v, key="learning_rate"):
    if isinstance(v, str) and v.startswith("lin_"):
        try:
            start = float(v[4:])
        except ValueError:
            raise ConfigError(f"{key} {v!r}: expected lin_<float>, e.g. lin_3.0e-4") from None
        if not (start > 0 and math.isfinite(start)):
            raise ConfigError(f"{key} {v!r}: the start value must be positive")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0 and math.isfinite(v)):
        raise ConfigError(f"{key} must be a positive number or lin_<float>, got {v!r}")
    return float(v)


_learning_rate = _schedule


def _parse_python_mapping(key: str, text: str) -> dict:
    """The zoo's Python-expression string of a mapping, without ``eval``.

    Accepts literals, ``{...}``, ``dict(k=v, ...)`` and ``nn.<Activation>``
    (also ``th.nn.`` / ``torch.nn.``), which becomes its ACTIVATIONS name.
    """

    def value(node):
        func = getattr(node, "func", None)
        if isinstance(node, ast.Call) and isinstance(func, ast.Name) and func.id == "dict":
            if node.args or any(kw.arg is None for kw in node.keywords):
                raise ValueError("dict() takes keyword arguments only here")
            return {kw.arg: value(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise ValueError("no ** in a mapping")
            return {value(k): value(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, (ast.List, ast.Tuple)):
            items = [value(e) for e in node.elts]
            return items if isinstance(node, ast.List) else tuple(items)
        if isinstance(node, ast.Attribute) and node.attr in _NN_NAMES:
            path, base = [], node.value
            while isinstance(base, ast.Attribute):
                path.insert(0, base.attr)
                base = base.value
            if isinstance(base, ast.Name) and [base.id, *path] in _NN_MODULES:
                return _NN_NAMES[node.attr]
            raise ValueError(f"unknown name {ast.unparse(node)}")
        return ast.literal_eval(node)

    try:
        out = value(ast.parse(text.strip(), mode="eval").body)
    except (SyntaxError, ValueError, TypeError) as exc:
        raise ConfigError(
            f"{key} {text!r}: not a mapping of literals (dict(...), {{...}}, nn.Tanh): {exc}"
        ) from None
    if not isinstance(out, dict):
        raise ConfigError(f"{key} {text!r} must be a mapping")
    return out


def validate(algo: str, cfg: dict) -> dict:
    """Check every key and the values that SB3 would reject obscurely (in place)."""
    allowed = algo_keys(algo) | set(META_KEYS)
    unknown = sorted(set(cfg) - allowed)
    if unknown:
        raise ConfigError(f"unknown {algo} hyperparameter(s) {unknown}; allowed: {sorted(allowed)}")
    if cfg["policy"] != "MlpPolicy":
        raise ConfigError(f"policy must be MlpPolicy (vector observations), got {cfg['policy']!r}")
    cfg["n_timesteps"] = positive_int("n_timesteps", cfg.get("n_timesteps", 0))
    cfg["n_envs"] = positive_int("n_envs", cfg["n_envs"])
    cfg["vec_threads"] = positive_int("vec_threads", cfg["vec_threads"])
    for key in ("n_steps", "batch_size", "n_epochs", "buffer_size"):
        if key in cfg and not (is_off_policy(algo) and key == "n_steps"):
            cfg[key] = positive_int(key, cfg[key])
    if "learning_starts" in cfg:
        v = cfg["learning_starts"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"learning_starts must be an integer >= 0, got {v!r}")
    for key in SCHEDULE_KEYS:
        if key in cfg and (key == "learning_rate" or isinstance(cfg[key], str)):
            cfg[key] = _schedule(cfg[key], key)
    if cfg["env_wrapper"] != ENV_WRAPPER:
        raise ConfigError(
            f"env_wrapper must be {ENV_WRAPPER} (train.py applies it), got {cfg['env_wrapper']!r}"
        )
    for key in ("normalize", "policy_kwargs"):
        if isinstance(cfg[key], str):  # the zoo's Python-expression form
            cfg[key] = _parse_python_mapping(key, cfg[key])
    for key in ("gamma", "gae_lambda", "tau"):
        v = cfg.get(key)
        if v is not None and (
            isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1
        ):
            raise ConfigError(f"{key} must be a number in (0, 1], got {v!r}")
    if not is_off_policy(algo) and "batch_size" in cfg and "n_steps" in cfg:
        if (cfg["n_steps"] * cfg["n_envs"]) % cfg["batch_size"]:
            raise ConfigError(
                f"n_steps * n_envs = {cfg['n_steps'] * cfg['n_envs']} must be a "
                f"multiple of batch_size = {cfg['batch_size']}"
            )
    norm = cfg["normalize"]
    if isinstance(norm, dict):
        bad = sorted(set(norm) - {"norm_obs", "norm_reward", "clip_obs", "clip_reward"})
        if bad:
            raise ConfigError(f"normalize: unknown key(s) {bad}")
    elif not isinstance(norm, bool):
        raise ConfigError(f"normalize must be true, false or a mapping, got {norm!r}")
    for key in ("env_kwargs", "policy_kwargs", "residual_gains", "eval_env_kwargs"):
        if not isinstance(cfg[key], dict):
            raise ConfigError(f"{key} must be a mapping, got {cfg[key]!r}")
    act = cfg["policy_kwargs"].get("activation_fn")
    if act is not None and act not in ACTIVATIONS:
        raise ConfigError(f"policy_kwargs.activation_fn must be one of {ACTIVATIONS}, got {act!r}")
    if "noise_type" in cfg:
        if not is_off_policy(algo):
            raise ConfigError(f"noise_type is for off-policy algorithms (sac, td3), not {algo}")
        if cfg["noise_type"] not in ("normal", "ornstein-uhlenbeck"):
            raise ConfigError(
                f"noise_type must be normal or ornstein-uhlenbeck, got {cfg['noise_type']!r}"
            )
        std = cfg.get("noise_std", 0.1)
        if isinstance(std, bool) or not isinstance(std, (int, float)) or not std > 0:
            raise ConfigError(f"noise_std must be a positive number, got {std!r}")
    rs = cfg["residual_scale"]
    if isinstance(rs, bool) or not isinstance(rs, (int, float)) or not 0 < rs <= 1:
        raise ConfigError(f"residual_scale must be in (0, 1], got {rs!r}")
    if cfg["action_interface"] not in INTERFACES:
        raise ConfigError(
            f"action_interface must be one of {INTERFACES}, got {cfg['action_interface']!r}"
        )
    if cfg["initial_action"] not in (None, "neutral"):
        raise ConfigError(f"initial_action must be null or neutral, got {cfg['initial_action']!r}")
    if not isinstance(cfg["select_best"], bool):
        raise ConfigError(f"select_best must be true or false, got {cfg['select_best']!r}")
    cfg["validation_episodes"] = positive_int("validation_episodes", cfg["validation_episodes"])
    if cfg["checkpoint_freq"] is not None:
        cfg["checkpoint_freq"] = positive_int("checkpoint_freq", cfg["checkpoint_freq"])
    cfg["eval_episodes"] = positive_int("eval_episodes", cfg["eval_episodes"])
    for key in ("action_history", "obs_history"):
        cfg[key] = nonneg_int(key, cfg[key], MAX_HISTORY)
    for key in ("error_integral", "asymmetric_critic"):
        if not isinstance(cfg[key], bool):
            raise ConfigError(f"{key} must be true or false, got {cfg[key]!r}")
    lim = cfg["integral_limit"]
    lo, hi = INTEGRAL_LIMIT_RANGE
    if isinstance(lim, bool) or not isinstance(lim, numbers.Real) or not (lo <= lim <= hi):
        raise ConfigError(
            f"integral_limit must be a positive finite number in [{lo:g}, {hi:g}], got {lim!r}"
        )
    cfg["integral_limit"] = float(lim)
    if cfg["curriculum"] is not None:
        from .curriculum import parse_schedule  # the one parser of the schedule

        try:
            parse_schedule(cfg["curriculum"])
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    return cfg


#: the longest action or observation history of the learner's features
MAX_HISTORY = 1000
#: the bounds of ``integral_limit`` [error unit x s]
INTEGRAL_LIMIT_RANGE = (1e-6, 1e6)


def nonneg_int(key, v, hi=None):
    """An integer >= 0 (and <= ``hi``): Python or numpy, or a whole float."""
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    bound = ">= 0" if hi is None else f">= 0 and <= {hi}"
    if (
        isinstance(v, (bool, np.bool_))
        or not isinstance(v, numbers.Integral)
        or v < 0
        or (hi is not None and v > hi)
    ):
        raise ConfigError(f"{key} must be an integer {bound}, got {v!r}")
    return int(v)


def activation(algo: str, name: str):
    """The activation function ``name`` (:data:`ACTIVATIONS`) of ``algo``'s
    backend: a ``torch.nn`` class for SB3, a ``flax.linen`` function for SBX."""
    if backend(algo) == "sbx":
        import flax.linen as fnn

        return {"tanh": fnn.tanh, "relu": fnn.relu, "elu": fnn.elu, "leaky_relu": fnn.leaky_relu}[
            name
        ]
    import torch.nn as nn

    return {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}[name]


def algo_kwargs(algo: str, cfg: dict, n_actions: int) -> dict:
    """The constructor arguments of the algorithm, with objects built from names."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
    from stable_baselines3.common.utils import LinearSchedule

    kw = {k: v for k, v in cfg.items() if k not in META_KEYS}
    for key in SCHEDULE_KEYS:
        if isinstance(kw.get(key), str):
            kw[key] = LinearSchedule(float(kw[key][4:]), 0.0, 1.0)
    if isinstance(kw.get("train_freq"), list):  # as the zoo does
        kw["train_freq"] = tuple(kw["train_freq"])
    pk = dict(cfg["policy_kwargs"])
    if "activation_fn" in pk:
        pk["activation_fn"] = activation(algo, pk["activation_fn"])
    kw["policy_kwargs"] = pk
    if "noise_type" in cfg:
        std = float(cfg.get("noise_std", 0.1)) * np.ones(n_actions)
        cls = NormalActionNoise if cfg["noise_type"] == "normal" else OrnsteinUhlenbeckActionNoise
        kw["action_noise"] = cls(mean=np.zeros(n_actions), sigma=std)
    return kw


def normalize_kwargs(cfg: dict) -> dict | None:
    """VecNormalize keyword arguments, or None without normalisation."""
    norm = cfg["normalize"]
    if norm is False:
        return None
    out = {"norm_obs": True, "norm_reward": True}
    if isinstance(norm, dict):
        out.update(norm)
    if "gamma" in cfg:
        out["gamma"] = cfg["gamma"]
    return out

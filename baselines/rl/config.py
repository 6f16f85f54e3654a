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
    """Whether ``algo`` learns from a replay buffer (saved with each checkpoint).

    Args:
        algo: a name of :data:`ALGOS`.

    Returns:
        False for the on-policy algorithms (:data:`ON_POLICY`), True otherwise.
    """
    return algo not in ON_POLICY


def backend(algo: str) -> str:
    """``"sb3"`` (torch) or ``"sbx"`` (JAX) for a name of :data:`ALGOS`.

    Args:
        algo: a name of :data:`ALGOS`.

    Returns:
        ``"sb3"`` or ``"sbx"``.

    Raises:
        KeyError: for a name not in :data:`ALGOS`.
    """
    return "sbx" if ALGOS[algo][0] == "sbx" else "sb3"


def base_algo(algo: str) -> str:
    """The algorithm without its backend prefix (``sbx-td3`` -> ``td3``): the
    name rl_zoo3 knows it by.

    Args:
        algo: a name of :data:`ALGOS`.

    Returns:
        The name without the ``sbx-`` prefix.
    """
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
    "thrust, body rates through a rate loop), each plain (thrusts clipped), -priority "
    "(a demand that does not fit desaturated as se3's, yaw last) or -yaw-last (only "
    "the yaw moment limited to what fits): interfaces.py",
    "checkpoint_freq": "env steps between checkpoints (default: n_timesteps / 10)",
    "eval_episodes": "seeded episodes of the evaluation at the end of training",
    "eval_env_kwargs": "keyword arguments of that evaluation's env (default: none, the default env)",
    "vec_threads": "threads of the native batch's physics (n_envs > 1; default 1)",
    "initial_action": "null: the untrained policy's mean action is the learner's 0 (the Box "
    "centre); neutral: the env's neutral_action() (the quadrotor's hover thrust; residual: "
    "a zero correction)",
    "select_best": "true: the run's model is the best on validation episodes (select.py)",
    "validation_episodes": "episodes of each validation score (select_best)",
    "select_on": "what select_best keeps: return (the mean validation return) or success "
    "(the validation success rate, ties broken by the return)",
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
    "select_on",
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
    "select_on": "return",
    "action_history": 0,
    "obs_history": 0,
    "error_integral": False,
    "integral_limit": 1.0,
    "asymmetric_critic": False,
    "curriculum": None,
}

ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
#: torch.nn class names of ACTIVATIONS (the zoo's ``activation_fn=nn.Tanh``)
NN_NAMES = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu", "LeakyReLU": "leaky_relu"}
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
    ``num_timesteps >= total``.

    Args:
        total: the requested total [env steps].
        chunk: the steps of one collection chunk [env steps].
        start: the step count before ``learn`` [env steps].

    Returns:
        The step count at the end [env steps] (``start`` if ``total <= start``).
    """
    if total <= start:
        return start
    return start + math.ceil((total - start) / chunk) * chunk


def _check_algo(algo: str) -> None:
    if algo not in ALGOS:
        raise ConfigError(f"unknown algo {algo!r}; known: {sorted(ALGOS)}")


def algo_class(algo: str):
    """The learner class of ``algo`` (imports its backend: torch or JAX).

    Args:
        algo: a name of :data:`ALGOS`.

    Returns:
        The SB3 or SBX class (``PPO``, ``SAC``, ...).

    Raises:
        ConfigError: for an unknown algorithm, or an SBX one without SBX
            installed.
    """
    _check_algo(algo)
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
    """Constructor arguments of ``algo`` that a config may set.

    Args:
        algo: a name of :data:`ALGOS`.

    Returns:
        The constructor's parameter names, without those the package sets
            itself (``env``, ``seed``, ``device``, ...).

    Raises:
        ConfigError: as :func:`algo_class`.
    """
    params = inspect.signature(algo_class(algo).__init__).parameters
    return set(params) - _NOT_CONFIGURABLE


#: PyYAML's safe loader with its parser in C (libyaml, which PyYAML's wheels
#: carry): the same objects as ``yaml.SafeLoader`` (the constructor is the
#: same Python class), 6-8x faster on the tables here. Where PyYAML was built
#: without libyaml, the pure-Python loader, which differs only in speed.
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def safe_load(text: str):
    """``yaml.safe_load(text)``, parsed with :data:`SAFE_LOADER`: plain YAML
    only (a Python tag is a ``yaml.constructor.ConstructorError``, never
    constructed). Text that libyaml refuses is parsed again by the
    pure-Python parser, whose error names the line where the fault is
    (libyaml's may name the end of the text).

    Args:
        text: the YAML document.

    Returns:
        The document's value (a dict, list, str, number, bool or None).

    Raises:
        yaml.YAMLError: for text that is not such YAML.
    """
    try:
        return yaml.load(text, Loader=SAFE_LOADER)
    except yaml.YAMLError:
        return yaml.safe_load(text)


def _read_yaml(path: Path) -> dict:
    try:
        table = safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(table, dict) or not isinstance(table.get("default"), dict):
        raise ConfigError(f"{path}: must map env ids to mappings, with a 'default' entry")
    for key, entry in table.items():
        if not isinstance(entry, dict):
            raise ConfigError(f"{path}: entry {key!r} must be a mapping, got {entry!r}")
    return table


def load_table(algo: str, path: str | Path | None = None) -> dict:
    """The zoo table of ``algo`` (env id -> complete mapping, with ``default``).

    Args:
        algo: a name of :data:`ALGOS`.
        path: the YAML file; None: ``hyperparams/<algo>.yml``.

    Returns:
        The table.

    Raises:
        ConfigError: for an unknown algorithm, invalid YAML, no ``default``
            entry, an entry that is no mapping, a ctrlgym-only key in an
            entry, or an ``activation_fn`` written as a plain string.
    """
    _check_algo(algo)  # the name only: reading a table imports no learner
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
    """ctrlgym's own settings (``CTRLGYM_KEYS``): ``default`` and env id entries.

    Args:
        path: the YAML file; None: ``hyperparams/ctrlgym.yml``.

    Returns:
        The table (``default``, env ids; an env entry may hold per-algorithm
            mappings).

    Raises:
        ConfigError: for invalid YAML, no ``default`` entry, or a key that is
            not in ``CTRLGYM_KEYS``.
    """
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
    """The env's entry of the zoo table, alone (``default`` without one), as rl_zoo3 reads it.

    Args:
        algo: a name of :data:`ALGOS`.
        env_id: the env id.
        table: the zoo table; None: :func:`load_table`'s.

    Returns:
        A deep copy of the entry.

    Raises:
        ConfigError: if the entry lacks ``policy`` or ``n_timesteps``.
    """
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
    """``CTRLGYM_KEYS`` of ``algo`` on ``env_id``: default, env entry, its algo entry.

    Args:
        algo: a name of :data:`ALGOS`.
        env_id: the env id.
        table: ctrlgym's table; None: :func:`load_ctrlgym_table`'s.

    Returns:
        Key -> value (deep copies; later entries override earlier ones).
    """
    table = table if table is not None else load_ctrlgym_table()
    out = {k: copy.deepcopy(v) for k, v in table["default"].items()}
    entry = table.get(env_id, {})
    out.update({k: copy.deepcopy(v) for k, v in entry.items() if k not in ALGOS})
    out.update(copy.deepcopy(entry.get(algo, {})))
    return out


def parse_overrides(items) -> dict:
    """``key=value`` strings -> {key: value}, values by ``yaml.safe_load``.

    Args:
        items: the ``key=value`` strings, or None.

    Returns:
        Key -> value (strings that parse as floats become floats).

    Raises:
        ConfigError: for an item without ``=`` or a key, or a value that is
            not YAML.
    """
    out = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set must look like key=value, got {item!r}")
        try:
            value = safe_load(text)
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
    and the overrides, validated.

    Args:
        algo: a name of :data:`ALGOS`.
        env_id: the env id.
        overrides: key -> value (dotted keys reach into ``policy_kwargs``,
            ``env_kwargs``, ``normalize``, ``residual_gains``,
            ``eval_env_kwargs``), or None.
        table: the zoo table; None: :func:`load_table`'s (ctrlgym's settings
            always come from ``hyperparams/ctrlgym.yml``).

    Returns:
        The resolved config (:func:`validate`-d).

    Raises:
        ConfigError: for a bad table, key or value.
    """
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


def positive_int(key, v, hi=None):
    """A positive integer (at most ``hi``): Python or numpy, or a whole float
    (the zoo's ``!!float 1e6``); bools, strings and fractions are refused.

    Args:
        key: the key's name, for the message.
        v: the value.
        hi: the largest value allowed, or None.

    Returns:
        ``v`` as an ``int``.

    Raises:
        ConfigError: naming ``key``, the bound and the value.
    """
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    bound = "" if hi is None else f" <= {_n(hi)}"
    if (
        isinstance(v, (bool, np.bool_))
        or not isinstance(v, numbers.Integral)
        or v < 1
        or (hi is not None and v > hi)
    ):
        raise ConfigError(f"{key} must be a positive integer{bound}, got {v!r}")
    return int(v)


def _int_in(key, v, lo, hi, extra=()):
    """An integer in [lo, hi] (or one of ``extra``, e.g. -1 for SB3's "as many")."""
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if (
        isinstance(v, (bool, np.bool_))
        or not isinstance(v, numbers.Integral)
        or not (lo <= v <= hi or v in extra)
    ):
        more = "".join(f" or {e}" for e in extra)
        raise ConfigError(f"{key} must be an integer in [{_n(lo)}, {_n(hi)}]{more}, got {v!r}")
    return int(v)


def _n(x) -> str:
    """A bound as the error states it: 1e10 rather than 10000000000."""
    if x >= 10**6 and 10 ** round(math.log10(x)) == x:
        return f"1e{round(math.log10(x))}"
    return f"{x:g}" if isinstance(x, float) else str(x)


def _real(key, v, lo=None, hi=None, lo_open=False, hi_open=False, what=None):
    """A finite real number in the given range (bools and strings refused)."""
    ok = not isinstance(v, (bool, np.bool_)) and isinstance(v, numbers.Real) and math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v < hi if hi_open else v <= hi
    if not ok:
        if what is None:
            rng = []
            if lo is not None:
                rng.append(f"{'>' if lo_open else '>='} {_n(lo)}")
            if hi is not None:
                rng.append(f"{'<' if hi_open else '<='} {_n(hi)}")
            what = "a finite number" + (" " + " and ".join(rng) if rng else "")
        raise ConfigError(f"{key} must be {what}, got {v!r}")
    return float(v)


def _bool(key, v):
    if not isinstance(v, bool):
        raise ConfigError(f"{key} must be true or false, got {v!r}")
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
        if isinstance(node, ast.Attribute) and node.attr in NN_NAMES:
            path, base = [], node.value
            while isinstance(base, ast.Attribute):
                path.insert(0, base.attr)
                base = base.value
            if isinstance(base, ast.Name) and [base.id, *path] in _NN_MODULES:
                return NN_NAMES[node.attr]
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
    """Check every key and the values that SB3 would reject obscurely (in place).

    Integers, reals, schedules and the zoo's string mappings are stored
    back in their checked form.

    Args:
        algo: a name of :data:`ALGOS`.
        cfg: the config (modified in place).

    Returns:
        ``cfg``.

    Raises:
        ConfigError: for an unknown key or a bad value (naming both).
    """
    allowed = algo_keys(algo) | set(META_KEYS)
    unknown = sorted(set(cfg) - allowed)
    if unknown:
        raise ConfigError(f"unknown {algo} hyperparameter(s) {unknown}; allowed: {sorted(allowed)}")
    if cfg["policy"] != "MlpPolicy":
        raise ConfigError(f"policy must be MlpPolicy (vector observations), got {cfg['policy']!r}")
    for key in ("normalize", "policy_kwargs"):
        if isinstance(cfg[key], str):  # the zoo's Python-expression form
            cfg[key] = _parse_python_mapping(key, cfg[key])
    for key, (lo, hi) in INT_BOUNDS.items():
        if key in cfg and not (key == "checkpoint_freq" and cfg[key] is None):
            if key == "n_steps" and is_off_policy(algo):
                lo, hi = 1, MAX_N_STEP_RETURN  # off-policy: the n of n-step returns
            cfg[key] = (
                positive_int(key, cfg[key], hi) if lo == 1 else _int_in(key, cfg[key], lo, hi)
            )
    if "n_timesteps" not in cfg:
        raise ConfigError("n_timesteps must be a positive integer (the training budget), got none")
    for key in SCHEDULE_KEYS:
        if key in cfg and not (key == "clip_range_vf" and cfg[key] is None):
            cfg[key] = _schedule(cfg[key], key)
    _check_algo_values(algo, cfg)
    if cfg["env_wrapper"] != ENV_WRAPPER:
        raise ConfigError(
            f"env_wrapper must be {ENV_WRAPPER} (train.py applies it), got {cfg['env_wrapper']!r}"
        )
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
        for key in ("norm_obs", "norm_reward"):
            if key in norm:
                _bool(f"normalize.{key}", norm[key])
        for key in ("clip_obs", "clip_reward"):
            if key in norm:
                norm[key] = _real(f"normalize.{key}", norm[key], 0.0, MAX_CLIP, lo_open=True)
    elif not isinstance(norm, bool):
        raise ConfigError(f"normalize must be true, false or a mapping, got {norm!r}")
    for key in ("env_kwargs", "policy_kwargs", "residual_gains", "eval_env_kwargs"):
        if not isinstance(cfg[key], dict):
            raise ConfigError(f"{key} must be a mapping, got {cfg[key]!r}")
        bad = [k for k in cfg[key] if not isinstance(k, str)]
        if bad:
            raise ConfigError(f"{key}: keys must be names (strings), got {bad!r}")
    _check_policy_values(algo, cfg["policy_kwargs"])
    if "noise_type" in cfg:
        if not is_off_policy(algo):
            raise ConfigError(f"noise_type is for off-policy algorithms (sac, td3), not {algo}")
        if cfg["noise_type"] not in ("normal", "ornstein-uhlenbeck"):
            raise ConfigError(
                f"noise_type must be normal or ornstein-uhlenbeck, got {cfg['noise_type']!r}"
            )
        if "noise_std" in cfg:
            cfg["noise_std"] = _real(
                "noise_std",
                cfg["noise_std"],
                0.0,
                MAX_NOISE_STD,
                lo_open=True,
                what=f"a positive number <= {MAX_NOISE_STD:g} (in [-1, 1] action units)",
            )
    elif "noise_std" in cfg:
        raise ConfigError(
            f"noise_std={cfg['noise_std']!r} needs noise_type (normal or ornstein-uhlenbeck): "
            "without it no exploration noise is added and noise_std would be ignored"
        )
    rs = cfg["residual_scale"]
    if isinstance(rs, bool) or not isinstance(rs, (int, float)) or not 0 < rs <= 1:
        raise ConfigError(f"residual_scale must be in (0, 1], got {rs!r}")
    if cfg["action_interface"] not in INTERFACES:
        raise ConfigError(
            f"action_interface must be one of {INTERFACES}, got {cfg['action_interface']!r}"
        )
    if cfg["initial_action"] not in (None, "neutral"):
        raise ConfigError(f"initial_action must be null or neutral, got {cfg['initial_action']!r}")
    if cfg["initial_action"] == "neutral" and cfg["action_interface"] == "pd-target":
        raise ConfigError(
            "initial_action: neutral is not defined for action_interface: pd-target (a torque "
            "is a motor target only given the state); its zero action holds the motors at q_des"
        )
    if not isinstance(cfg["select_best"], bool):
        raise ConfigError(f"select_best must be true or false, got {cfg['select_best']!r}")
    if cfg["select_on"] not in SELECT_ON:
        raise ConfigError(f"select_on must be one of {SELECT_ON}, got {cfg['select_on']!r}")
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


#: integer keys -> their (lowest, highest) value; the bounds are sanity
#: limits (a typo such as 1e99 steps is refused, any real run fits them)
INT_BOUNDS = {
    "n_timesteps": (1, 10**10),
    "n_envs": (1, 65536),  # the native batch's limit too
    "vec_threads": (1, 1024),
    "n_steps": (1, 10**6),  # on-policy: the rollout length per env
    "batch_size": (1, 10**7),
    "n_epochs": (1, 10**4),
    "buffer_size": (1, 10**8),
    "learning_starts": (0, 10**10),
    "target_update_interval": (1, 10**6),
    "policy_delay": (1, 10**4),
    "stats_window_size": (1, 10**6),
    "top_quantiles_to_drop_per_net": (0, 1000),
    "checkpoint_freq": (1, 10**10),
    "eval_episodes": (1, 10**6),
    "validation_episodes": (1, 10**6),
}
#: off-policy ``n_steps``: the n of n-step returns
MAX_N_STEP_RETURN = 1000
#: the most gradient steps per collection round (or -1: as many as env steps)
MAX_GRADIENT_STEPS = 10**4
#: the longest ``train_freq`` (in steps or episodes)
MAX_TRAIN_FREQ = 10**6
#: the bound of VecNormalize's ``clip_obs`` / ``clip_reward``
MAX_CLIP = 1e6
#: the largest exploration ``noise_std`` (in [-1, 1] action units)
MAX_NOISE_STD = 10.0
#: policy_kwargs.net_arch: at most this many hidden layers of at most this many units
MAX_LAYERS, MAX_UNITS = 32, 4096
#: policy_kwargs.log_std_init: the log standard deviation's range
LOG_STD_RANGE = (-20.0, 20.0)
#: algorithm keys taking true or false
BOOL_KEYS = ("normalize_advantage", "use_sde", "use_sde_at_warmup", "optimize_memory_usage")
#: algorithm keys taking null or a mapping of keyword arguments
KWARGS_KEYS = ("rollout_buffer_kwargs", "replay_buffer_kwargs")
#: the algorithm keys :func:`validate` checks (a test holds every constructor
#: argument of every algorithm to this set)
CHECKED_KEYS = (
    set(INT_BOUNDS)
    | set(SCHEDULE_KEYS)
    | set(BOOL_KEYS)
    | set(KWARGS_KEYS)
    | {
        "gamma",
        "gae_lambda",
        "tau",
        "gradient_steps",
        "train_freq",
        "sde_sample_freq",
        "ent_coef",
        "vf_coef",
        "max_grad_norm",
        "target_kl",
        "target_entropy",
        "target_policy_noise",
        "target_noise_clip",
        "qf_learning_rate",
        "param_resets",
        "policy_kwargs",
    }
)
#: policy_kwargs keys taking true or false
POLICY_BOOL_KEYS = (
    "ortho_init",
    "use_sde",
    "full_std",
    "use_expln",
    "squash_output",
    "share_features_extractor",
    "normalize_images",
    "layer_norm",
    "batch_norm",
    "batch_norm_actor",
)
#: policy_kwargs keys that take a Python class or function: not from a config
POLICY_CLASS_KEYS = (
    "features_extractor_class",
    "optimizer_class",
    "actor_class",
    "critic_class",
    "vector_critic_class",
)


def _check_algo_values(algo: str, cfg: dict) -> None:
    """The algorithm's constructor arguments other than the integers of
    :data:`INT_BOUNDS` and the schedules (in place): the types and ranges
    SB3 and SBX take."""
    for key in ("gamma", "gae_lambda", "tau"):
        if key in cfg:
            cfg[key] = _real(key, cfg[key], 0.0, 1.0, lo_open=True, what="a number in (0, 1]")
    for key in BOOL_KEYS:
        if key in cfg:
            _bool(key, cfg[key])
    for key in KWARGS_KEYS:
        if key in cfg and cfg[key] is not None and not isinstance(cfg[key], dict):
            raise ConfigError(f"{key} must be null or a mapping, got {cfg[key]!r}")
    if "gradient_steps" in cfg:
        cfg["gradient_steps"] = _int_in(
            "gradient_steps", cfg["gradient_steps"], 1, MAX_GRADIENT_STEPS, extra=(-1,)
        )
    if "train_freq" in cfg:
        tf = cfg["train_freq"]
        if isinstance(tf, (list, tuple)):
            if len(tf) != 2 or tf[1] not in ("step", "episode"):
                raise ConfigError(f"train_freq must be an integer or [n, step|episode], got {tf!r}")
            cfg["train_freq"] = [_int_in("train_freq", tf[0], 1, MAX_TRAIN_FREQ), tf[1]]
        else:
            cfg["train_freq"] = _int_in("train_freq", tf, 1, MAX_TRAIN_FREQ)
    if "sde_sample_freq" in cfg:
        cfg["sde_sample_freq"] = _int_in("sde_sample_freq", cfg["sde_sample_freq"], -1, 10**6)
    for key in ("vf_coef", "target_policy_noise", "target_noise_clip"):
        if key in cfg:
            cfg[key] = _real(key, cfg[key], 0.0)
    if "max_grad_norm" in cfg:
        cfg["max_grad_norm"] = _real("max_grad_norm", cfg["max_grad_norm"], 0.0, lo_open=True)
    for key in ("target_kl", "qf_learning_rate"):
        if cfg.get(key) is not None:
            cfg[key] = _real(
                key, cfg[key], 0.0, lo_open=True, what="null or a positive finite number"
            )
    if "ent_coef" in cfg:
        cfg["ent_coef"] = _ent_coef(algo, cfg["ent_coef"])
    if "target_entropy" in cfg and cfg["target_entropy"] != "auto":
        cfg["target_entropy"] = _real(
            "target_entropy", cfg["target_entropy"], what="'auto' or a finite number"
        )
    if cfg.get("param_resets") is not None:
        pr = cfg["param_resets"]
        if not isinstance(pr, list):
            raise ConfigError(f"param_resets must be null or a list of steps, got {pr!r}")
        cfg["param_resets"] = [_int_in("param_resets", v, 0, 10**10) for v in pr]
    if "top_quantiles_to_drop_per_net" in cfg:
        nq = (
            cfg["policy_kwargs"].get("n_quantiles", 25)
            if isinstance(cfg["policy_kwargs"], dict)
            else 25
        )
        top = cfg["top_quantiles_to_drop_per_net"]
        if isinstance(nq, int) and not isinstance(nq, bool) and top >= nq:
            raise ConfigError(
                f"top_quantiles_to_drop_per_net must be below policy_kwargs.n_quantiles "
                f"= {nq}, got {top!r}"
            )


def _ent_coef(algo: str, v):
    """PPO: a number >= 0; SAC, TQC, CrossQ: also 'auto' or 'auto_<initial value>'."""
    if is_off_policy(algo) and isinstance(v, str) and v.startswith("auto"):
        if v == "auto":
            return v
        head, _, init = v.partition("_")
        try:
            ok = head == "auto" and float(init) > 0 and math.isfinite(float(init))
        except ValueError:
            ok = False
        if ok:
            return v
    what = (
        "a number >= 0, 'auto' or 'auto_<initial value > 0>' (e.g. auto_0.1)"
        if is_off_policy(algo)
        else "a number >= 0"
    )
    return _real("ent_coef", v, 0.0, what=what)


def _check_policy_values(algo: str, pk: dict) -> None:
    """The values of ``policy_kwargs`` (in place; its keys are checked
    against the policy class by ``train.check_policy_kwargs``)."""
    act = pk.get("activation_fn")
    if act is not None and act not in ACTIVATIONS:
        raise ConfigError(f"policy_kwargs.activation_fn must be one of {ACTIVATIONS}, got {act!r}")
    if "net_arch" in pk and pk["net_arch"] is not None:
        pk["net_arch"] = _net_arch(algo, pk["net_arch"])
    if "log_std_init" in pk:
        lo, hi = LOG_STD_RANGE
        pk["log_std_init"] = _real("policy_kwargs.log_std_init", pk["log_std_init"], lo, hi)
    if "clip_mean" in pk:
        pk["clip_mean"] = _real("policy_kwargs.clip_mean", pk["clip_mean"], 0.0, lo_open=True)
    for key in POLICY_BOOL_KEYS:
        if key in pk:
            _bool(f"policy_kwargs.{key}", pk[key])
    for key in POLICY_CLASS_KEYS:
        if key in pk:
            raise ConfigError(
                f"policy_kwargs.{key} takes a Python class, which a config cannot name; "
                f"got {pk[key]!r}"
            )
    for key in ("optimizer_kwargs", "features_extractor_kwargs"):
        if pk.get(key) is not None and not isinstance(pk[key], dict):
            raise ConfigError(f"policy_kwargs.{key} must be null or a mapping, got {pk[key]!r}")
    if "n_critics" in pk:
        pk["n_critics"] = _int_in("policy_kwargs.n_critics", pk["n_critics"], 1, 100)
    if "n_quantiles" in pk:
        pk["n_quantiles"] = _int_in("policy_kwargs.n_quantiles", pk["n_quantiles"], 1, 1000)
    if "dropout_rate" in pk:
        pk["dropout_rate"] = _real(
            "policy_kwargs.dropout_rate", pk["dropout_rate"], 0.0, 1.0, hi_open=True
        )
    if "batch_norm_momentum" in pk:
        pk["batch_norm_momentum"] = _real(
            "policy_kwargs.batch_norm_momentum", pk["batch_norm_momentum"], 0.0, 1.0
        )
    if "renorm_warmup_steps" in pk:
        pk["renorm_warmup_steps"] = _int_in(
            "policy_kwargs.renorm_warmup_steps", pk["renorm_warmup_steps"], 0, 10**10
        )


def _net_arch(algo: str, arch):
    """``net_arch``: a list of layer sizes (hidden layers of both networks)
    or the mapping SB3 and SBX take: ``{pi: [...], vf: [...]}`` on-policy,
    ``{pi: [...], qf: [...]}`` off-policy (SBX needs both keys, as does SB3
    off-policy; SB3's PPO takes either alone). SBX needs at least one layer."""
    sbx = backend(algo) == "sbx"
    other = "qf" if is_off_policy(algo) else "vf"
    form = f"a list of layer sizes, e.g. [64, 64], or {{pi: [...], {other}: [...]}}"

    def layers(key, sizes):
        if isinstance(sizes, tuple):
            sizes = list(sizes)
        if not isinstance(sizes, list) or len(sizes) > MAX_LAYERS or (sbx and not sizes):
            n = "1" if sbx else "0"
            raise ConfigError(
                f"{key} must be {form} ({n} to {MAX_LAYERS} layers of 1 to {MAX_UNITS} "
                f"units), got {sizes!r}"
            )
        for u in sizes:
            if (
                isinstance(u, (bool, np.bool_))
                or not isinstance(u, numbers.Integral)
                or not 1 <= u <= MAX_UNITS
            ):
                raise ConfigError(
                    f"{key}: each layer size must be an integer in [1, {MAX_UNITS}], "
                    f"got {u!r} in {sizes!r}"
                )
        return [int(u) for u in sizes]

    if isinstance(arch, dict):
        keys = set(arch)
        need = {"pi", other} if (sbx or is_off_policy(algo)) else set()
        if not keys <= {"pi", other} or not need <= keys or not keys:
            raise ConfigError(
                f"policy_kwargs.net_arch must be {form} for {algo}, got keys {sorted(keys)}"
            )
        return {k: layers(f"policy_kwargs.net_arch.{k}", v) for k, v in arch.items()}
    return layers("policy_kwargs.net_arch", arch)


#: the longest action or observation history of the learner's features
MAX_HISTORY = 1000
#: what model selection (select_best) ranks the validation scores by (select.py)
SELECT_ON = ("return", "success")
#: the bounds of ``integral_limit`` [error unit x s]
INTEGRAL_LIMIT_RANGE = (1e-6, 1e6)


def nonneg_int(key, v, hi=None):
    """An integer >= 0 (and <= ``hi``): Python or numpy, or a whole float.

    Args:
        key: the key's name, for the message.
        v: the value.
        hi: the largest value allowed, or None.

    Returns:
        ``v`` as an ``int``.

    Raises:
        ConfigError: naming ``key``, the bound and the value.
    """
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
    backend: a ``torch.nn`` class for SB3, a ``flax.linen`` function for SBX.

    Args:
        algo: a name of :data:`ALGOS`.
        name: one of :data:`ACTIVATIONS`.

    Returns:
        The ``torch.nn`` class or ``flax.linen`` function.

    Raises:
        KeyError: for a name not in :data:`ACTIVATIONS`.
    """
    if backend(algo) == "sbx":
        import flax.linen as fnn

        return {"tanh": fnn.tanh, "relu": fnn.relu, "elu": fnn.elu, "leaky_relu": fnn.leaky_relu}[
            name
        ]
    import torch.nn as nn

    return {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}[name]


def algo_kwargs(algo: str, cfg: dict, n_actions: int) -> dict:
    """The constructor arguments of the algorithm, with objects built from names.

    The ``lin_<x>`` schedules become SB3 ``LinearSchedule`` objects, the
    activation name its class or function, ``noise_type``/``noise_std`` an
    action noise object.

    Args:
        algo: a name of :data:`ALGOS`.
        cfg: a resolved config.
        n_actions: the learner's action size (of the action noise).

    Returns:
        Keyword arguments for the algorithm's constructor (without
            ``policy``, ``env``, ``seed``, ``device``).
    """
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
    """VecNormalize keyword arguments, or None without normalisation.

    Args:
        cfg: a resolved config (``normalize``, and ``gamma`` if set).

    Returns:
        ``{"norm_obs", "norm_reward", ...}`` (both true unless ``normalize``
            says otherwise; ``gamma`` from the config), or None when
            ``normalize`` is false.
    """
    norm = cfg["normalize"]
    if norm is False:
        return None
    out = {"norm_obs": True, "norm_reward": True}
    if isinstance(norm, dict):
        out.update(norm)
    if "gamma" in cfg:
        out["gamma"] = cfg["gamma"]
    return out

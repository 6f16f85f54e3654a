"""What every command shares: bad input as :class:`UsageError`, the parsing and checks of
flags (seeds, episodes, env ids, output folders, --env-kw/--gain), progress lines.
"""

from __future__ import annotations

import ast
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

from ...envs import registration
from ...envs.registration import ENV_IDS
from ..evaluation.evaluate import check_episodes as E_check_episodes
from ..rl.config import ALGOS, rounded_budget
from ..rl.rundir import missing_dirs, remove_empty

#: the learner of ``train`` and ``sweep`` without ``--algo``
DEFAULT_ALGO = "ppo"
#: the largest seed: SB3 seeds numpy's legacy generator, which takes [0, 2**32 - 1]
MAX_SEED = 2**32 - 1


class UsageError(Exception):
    """Bad command-line input: printed as one line, exit code 2."""


def parse_value(text: str):
    """A ``k=v`` value: a Python literal if it parses as one, else the string."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_assignments(items, what: str) -> dict:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"{what} must look like key=value, got {item!r}")
        out[key.strip()] = parse_value(value.strip())
    return out


def parse_gains(items) -> dict:
    """``POLICY.key=value`` items -> {policy: {key: value}}."""
    out: dict = {}
    for item in items or []:
        lhs, sep, value = item.partition("=")
        policy, dot, key = lhs.rpartition(".")
        if not sep or not dot or not policy or not key:
            raise UsageError(f"--gain must look like POLICY.key=value, got {item!r}")
        out.setdefault(policy, {})[key] = parse_value(value)
    return out


def import_gym_packages(modules) -> list[str]:
    """:func:`ctrlgym.envs.registration.import_gym_packages` for the
    command line (a :class:`UsageError`)."""
    try:
        return registration.import_gym_packages(modules)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def check_episodes(episodes, flag: str = "--episodes") -> int:
    """:func:`ctrlgym.baselines.evaluation.evaluate.check_episodes` for a
    command-line flag (a :class:`UsageError`, refused before any work)."""
    try:
        return E_check_episodes(episodes, flag)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def check_env(env_id: str) -> str:
    if env_id not in gym.registry:
        raise UsageError(
            f"unknown env {env_id!r}; known: {list(ENV_IDS)} (an env of your own: "
            "--gym-packages MODULE)"
        )
    return env_id


def check_seed(seed, flag: str = "--seed", episodes: int | None = None) -> int:
    """A seed: an integer in [0, MAX_SEED], the same range for every command
    (SB3 seeds numpy's legacy generator, which takes no other). With
    ``episodes`` (episode i reset with seed ``seed + i``), the last episode's
    seed must be in that range too."""
    ok = not isinstance(seed, bool) and isinstance(seed, int) and 0 <= seed <= MAX_SEED
    if not ok:
        raise UsageError(f"{flag} must be an integer in [0, {MAX_SEED}], got {seed!r}")
    if episodes is not None and seed + episodes - 1 > MAX_SEED:
        raise UsageError(
            f"{flag} {seed} with {episodes} episodes reaches seed {seed + episodes - 1}, "
            f"past {MAX_SEED} (episode i is reset with seed S+i)"
        )
    return seed


def prepare_dir(path, flag: str) -> list[Path]:
    """Create directory ``path`` (and its parents) and write a probe file in it,
    before any work starts; returns the directories it created (outermost
    first), for :func:`remove_empty`. A failure is a :class:`UsageError`."""
    path = Path(path)
    created = missing_dirs(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".ctrlgym-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        remove_empty(created)
        where = f": {exc.filename}" if exc.filename and str(exc.filename) != str(path) else ""
        reason = exc.strerror or type(exc).__name__
        raise UsageError(f"{flag} {path}: cannot create or write this directory ({reason}{where})")
    return created


def add_episode_seed(p, default: int) -> None:
    """``--seed``: the first episode's seed (episode i is reset with S+i)."""
    p.add_argument(
        "--seed",
        type=int,
        default=default,
        help=f"episode i is reset with seed S+i (default {default}; seeds in [0, {MAX_SEED}])",
    )


def add_env_kw_and_gains(p, example: str) -> None:
    """``--env-kw KEY=VALUE`` and ``--set/--gain POLICY.KEY=VALUE`` (both
    Python literals, repeatable) of the commands that run policies."""
    p.add_argument("--env-kw", action="append", metavar="KEY=VALUE", help="env keyword argument")
    p.add_argument(
        "--set",
        "--gain",
        action="append",
        metavar="POLICY.KEY=VALUE",
        dest="gain",
        help=f"a gain of an analytic policy, e.g. --set {example}",
    )


def print_progress(msg: str) -> None:
    print(f"  {msg}", file=sys.stderr, flush=True)


def say(message: str) -> None:
    print(message, flush=True)


def check_algo(algo: str) -> str:
    if algo not in ALGOS:
        raise UsageError(f"unknown algo {algo!r}; known: {sorted(ALGOS)} (any case)")
    return algo


def with_timesteps(overrides: dict, timesteps) -> dict:
    return overrides if timesteps is None else {**overrides, "n_timesteps": timesteps}


def jsonable(x):
    """numpy scalars/arrays and inf for json.dumps."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def budget_text(algo: str, cfg: dict) -> str:
    """The step budget as training will run it (as ``rl.callbacks.step_budget``
    counts it): SB3 collects whole rollouts of ``n_envs`` x ``n_steps`` steps
    (PPO) or rounds of ``n_envs`` x ``train_freq`` steps (SAC, TD3), so it rounds
    ``n_timesteps`` up to a multiple of one."""
    n, n_envs = cfg["n_timesteps"], int(cfg.get("n_envs") or 1)
    if algo == "ppo":
        k = int(cfg.get("n_steps") or 2048)  # SB3's default
        how = f"whole rollouts of {n_envs} x {k}"
    else:
        k = cfg.get("train_freq", 1)
        if isinstance(k, bool) or not isinstance(k, int):  # [n, "episode"]: not predictable
            return f"{n} steps requested"
        how = f"whole collection rounds of {n_envs} envs x {k} steps"
    rounded = rounded_budget(n, n_envs * k)
    return f"{n} steps" if rounded == n else f"{rounded} steps ({n} requested, rounded up to {how})"

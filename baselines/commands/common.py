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
    """A ``k=v`` value: a Python literal if it parses as one, else the string.

    Args:
        text: the text after the ``=`` of a ``k=v`` item.

    Returns:
        ``ast.literal_eval(text)``, or ``text`` itself if it is no Python literal.
    """
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_assignments(items, what: str) -> dict:
    """``KEY=VALUE`` items -> {key: value}, each value by :func:`parse_value` (key and
    value stripped of surrounding spaces; a repeated key keeps its last value).

    Args:
        items: the ``KEY=VALUE`` strings (None: none).
        what: the flag named in the error message (e.g. ``--env-kw``).

    Returns:
        The dict {key: value}.

    Raises:
        UsageError: an item without ``=`` or with an empty key.
    """
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"{what} must look like key=value, got {item!r}")
        out[key.strip()] = parse_value(value.strip())
    return out


def parse_gains(items) -> dict:
    """``POLICY.key=value`` items -> {policy: {key: value}}.

    Args:
        items: the ``--set``/``--gain`` strings (None: none); POLICY is everything
            before the last dot of the left-hand side.

    Returns:
        The dict {policy: {key: value}}, each value by :func:`parse_value`.

    Raises:
        UsageError: an item that is not of the form ``POLICY.key=value``.
    """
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
    command line (a :class:`UsageError`).

    Args:
        modules: the module names of ``--gym-packages`` (None or empty: none).

    Returns:
        The env ids those modules registered.

    Raises:
        UsageError: a module that cannot be imported.
    """
    try:
        return registration.import_gym_packages(modules)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def check_episodes(episodes, flag: str = "--episodes") -> int:
    """:func:`ctrlgym.baselines.evaluation.evaluate.check_episodes` for a
    command-line flag (a :class:`UsageError`, refused before any work).

    Args:
        episodes: the number of episodes given.
        flag: the flag named in the error message.

    Returns:
        ``episodes``, an integer in [1, ``MAX_EPISODES``].

    Raises:
        UsageError: ``episodes`` is not such an integer.
    """
    try:
        return E_check_episodes(episodes, flag)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def check_env(env_id: str) -> str:
    """An env id that Gymnasium's registry knows (ctrlgym's, or one that
    ``--gym-packages`` registered).

    Args:
        env_id: the env id given (``--env``).

    Returns:
        ``env_id``.

    Raises:
        UsageError: the id is not registered.
    """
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
    seed must be in that range too.

    Args:
        seed: the seed given.
        flag: the flag named in the error message.
        episodes: the number of episodes, episode i reset with seed ``seed + i``
            (None: ``seed`` alone is checked).

    Returns:
        ``seed``.

    Raises:
        UsageError: ``seed`` is not an integer in [0, ``MAX_SEED``] (a bool is
            refused), or the last episode's seed is past ``MAX_SEED``.
    """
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
    first), for :func:`remove_empty`. A failure is a :class:`UsageError`.

    Args:
        path: the directory (str or Path).
        flag: the flag named in the error message (e.g. ``--out``).

    Returns:
        The directories created, outermost first (empty if ``path`` existed).

    Raises:
        UsageError: the directory cannot be created or written to (what was
            created is removed again).
    """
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
    """``--seed``: the first episode's seed (episode i is reset with S+i).

    Args:
        p: the (sub)parser to add the flag to (:class:`argparse.ArgumentParser`).
        default: the default seed.
    """
    p.add_argument(
        "--seed",
        type=int,
        default=default,
        help=f"episode i is reset with seed S+i (default {default}; seeds in [0, {MAX_SEED}])",
    )


def add_env_kw_and_gains(p, example: str) -> None:
    """``--env-kw KEY=VALUE`` and ``--set/--gain POLICY.KEY=VALUE`` (both
    Python literals, repeatable) of the commands that run policies.

    Args:
        p: the (sub)parser to add the flags to (:class:`argparse.ArgumentParser`).
        example: a ``POLICY.KEY=VALUE`` shown in the help of ``--set``.
    """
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
    """Print a progress line to stderr, indented by two spaces and flushed.

    Args:
        msg: the message.
    """
    print(f"  {msg}", file=sys.stderr, flush=True)


def say(message: str) -> None:
    """Print ``message`` to stdout, flushed (the ``out`` of ``sweep`` and ``tune``).

    Args:
        message: the line to print.
    """
    print(message, flush=True)


def check_algo(algo: str) -> str:
    """A learner of :data:`ctrlgym.baselines.rl.config.ALGOS`.

    Args:
        algo: the learner given (``--algo``, lower-cased by the parser).

    Returns:
        ``algo``.

    Raises:
        UsageError: an unknown learner.
    """
    if algo not in ALGOS:
        raise UsageError(f"unknown algo {algo!r}; known: {sorted(ALGOS)} (any case)")
    return algo


def with_timesteps(overrides: dict, timesteps) -> dict:
    """The hyperparameter overrides with ``n_timesteps`` set to ``timesteps`` when given.

    Args:
        overrides: the hyperparameter overrides {key: value} (not modified).
        timesteps: the training budget [env steps] (None: the table's ``n_timesteps``).

    Returns:
        ``overrides`` itself if ``timesteps`` is None, else a copy with ``n_timesteps``.
    """
    return overrides if timesteps is None else {**overrides, "n_timesteps": timesteps}


def jsonable(x):
    """numpy scalars/arrays and inf for json.dumps.

    Args:
        x: an object ``json.dumps`` cannot serialise itself (its ``default`` hook).

    Returns:
        A list for a numpy array, the Python scalar for a numpy scalar.

    Raises:
        TypeError: ``x`` is neither.
    """
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def budget_text(algo: str, cfg: dict) -> str:
    """The step budget as training will run it (as ``rl.callbacks.step_budget``
    counts it): SB3 collects whole rollouts of ``n_envs`` x ``n_steps`` steps
    (PPO) or rounds of ``n_envs`` x ``train_freq`` steps (SAC, TD3), so it rounds
    ``n_timesteps`` up to a multiple of one.

    Args:
        algo: the learner; ``ppo`` is counted in rollouts, any other in collection
            rounds.
        cfg: the resolved hyperparameters (``n_timesteps``, ``n_envs`` and
            ``n_steps`` or ``train_freq``).

    Returns:
        The text, e.g. ``"4096 steps (4000 requested, rounded up to ...)"``,
            or ``"N steps requested"`` when ``train_freq`` is not an integer.
    """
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

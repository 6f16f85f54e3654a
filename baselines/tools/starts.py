"""Many seeded starts of one env, each flown by an analytic policy:
``python train.py starts``.

``starts(env_id, policy, episodes, seed)`` runs the episodes of seeds
``seed .. seed + episodes - 1`` (world i reset with seed ``seed + i``: the
episodes of ``train.py eval --seed S --episodes N``) all at once, in the
env's batched vector env (``gym.make_vec``: the native batched env where the
env registers one, else Gymnasium's ``SyncVectorEnv``; ``vectorization=
"sync"`` always the latter, as a ``randomize`` needs), with the policy
predicting for the whole batch. An episode counts from its reset to its first
``terminated`` or ``truncated``; a world that ended is auto-reset by the
vector env and its later steps are ignored.

Per episode it keeps the return, the steps, ``info["is_success"]`` at the
end (the env's ``SUCCESS`` says what it means) and, for an episode that did
not succeed, its cause, read from the env's own ``info`` at the end:

- ``"diverged"``: the simulation diverged (``info["diverged"]``);
- ``"terminated: KEY, ..."``: the episode ended early with these boolean
  ``info`` flags set (the quadrotor's ``ground_contact``, ``out_of_box``);
- ``"missed the success criterion"``: it ran to the end but was not within the
  env's success bound (the final value of the env's ``ERROR_SERIES`` is kept
  with the cause).

This is the check behind the documentation's claim (docs/reproductions.md) that each env's reference
policies succeed from every start of seeds 0-999 (docs/theory.md states the
controllers' guarantees; this measures them on the seeded resets).
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from ..evaluation.evaluate import make_policy

#: ``info`` keys that are not failure flags even when boolean and true
_NOT_CAUSES = frozenset({"is_success", "diverged", "TimeLimit.truncated"})


#: ``vectorization`` of :func:`starts`: None (the env's native batch where it
#: registers one, else Gymnasium's loop over single envs) or one of these
VECTORIZATIONS = ("native", "sync")


class NativeBatchRefused(ValueError):
    """The env's native batch cannot fly these env keywords (``reason``);
    ``vectorization="sync"`` (one env per start) can."""

    def __init__(self, reason: str):
        super().__init__(f"{reason}; pass vectorization='sync' (one env per start)")
        self.reason = reason


def vector_mode(env_id: str, env_kwargs: dict, vectorization: str | None = None) -> str:
    """The ``vectorization_mode`` of ``gym.make_vec`` for these starts
    (``vector_entry_point`` or ``sync``), checked before any env is built: a
    native batch asked for (or chosen by default) with a ``randomize``, which
    draws a plant per world while the batch steps one model, is a
    :class:`NativeBatchRefused`.

    Args:
        env_id: the env id.
        env_kwargs: the env keywords.
        vectorization: ``native``, ``sync`` or None (native where the env
            registers it, else sync).

    Returns:
        ``"vector_entry_point"`` or ``"sync"``.

    Raises:
        NativeBatchRefused: a native batch with ``randomize``.
        ValueError: an unknown ``vectorization``, or ``native`` for an env
            without a native vector env.
    """
    if vectorization is not None and vectorization not in VECTORIZATIONS:
        raise ValueError(f"vectorization must be one of {VECTORIZATIONS}, got {vectorization!r}")
    native = gym.spec(env_id).vector_entry_point is not None
    if vectorization == "sync" or (vectorization is None and not native):
        return "sync"
    if not native:
        raise ValueError(f"{env_id} registers no native vector env; use vectorization='sync'")
    if env_kwargs.get("randomize"):
        raise NativeBatchRefused(
            f"{env_id}: randomize={env_kwargs['randomize']!r} draws a plant per world and "
            "episode, and the native batch steps one model for all its worlds"
        )
    return "vector_entry_point"


def _vector_env(env_id: str, n: int, env_kwargs: dict, mode: str):
    try:
        return gym.make_vec(env_id, n, vectorization_mode=mode, **env_kwargs)
    except ValueError as exc:
        if mode != "vector_entry_point":
            raise
        raise NativeBatchRefused(f"{env_id}: the native batch refused the env keywords: {exc}")


def _flags(info: dict, i: int) -> list[str]:
    """The boolean info flags that are set for world ``i``."""
    out = []
    for key, value in info.items():
        if key.startswith("_") or key in _NOT_CAUSES:
            continue
        v = np.asarray(value)
        present = np.asarray(info.get("_" + key, np.ones(v.shape[:1], bool)))
        if v.dtype == bool and v.ndim == 1 and present[i] and v[i]:
            out.append(key)
    return out


def starts(
    env_id: str,
    policy: str,
    episodes: int = 1000,
    seed: int = 0,
    env_kwargs: dict | None = None,
    gains: dict | None = None,
    progress=None,
    vectorization: str | None = None,
) -> dict:
    """Fly ``policy`` (an analytic policy's name or ``zero``) from the
    ``episodes`` seeded starts ``seed, seed + 1, ...`` of ``env_id`` (see the
    module docstring).

    Args:
        env_id: the env id.
        policy: an analytic policy of the env, or ``zero``.
        episodes: the number of starts (a positive integer).
        seed: the first start's seed (>= 0).
        env_kwargs: the env keywords (None: none).
        gains: the policy's gains (None: its defaults).
        progress: a callable taking one message, called as episodes end (None:
            silent).
        vectorization: see :func:`vector_mode` (the same episodes either way).

    Returns:
        ``{"env_id", "env_kwargs", "policy", "gains", "seed", "episodes",
            "vectorization", "success" (count), "steps" (env steps in all),
            "seconds", "mean_return", "min_return", "returns", "failures":
            [{"seed", "cause", "steps", "return", ERROR_SERIES key: final value},
            ...]}``.

    Raises:
        ValueError: a bad ``episodes`` or ``seed``, an agent or ``random`` as the
            policy, or a vectorization :func:`vector_mode` refuses.
        NativeBatchRefused: env keywords the native batch refuses.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if policy.startswith("sb3:") or policy == "random":
        raise ValueError(
            f"starts flies analytic policies (a name or zero), got {policy!r}; "
            "evaluate agents with train.py eval"
        )
    env_kwargs = dict(env_kwargs or {})
    mode = vector_mode(env_id, env_kwargs, vectorization)
    single = gym.make(env_id, **env_kwargs)
    try:
        pi = make_policy(policy, single, gains)
        err_key = getattr(single.unwrapped, "ERROR_SERIES", ("", ""))[0]
    finally:
        single.close()
    envs = _vector_env(env_id, episodes, env_kwargs, mode)
    t0 = time.perf_counter()
    try:
        obs, info = envs.reset(seed=seed)
        first = np.ones(episodes, bool)
        state = None
        done = np.zeros(episodes, bool)
        returns = np.zeros(episodes)
        steps = np.zeros(episodes, int)
        success = np.zeros(episodes, bool)
        failures = []
        while not done.all():
            action, state = pi.predict(obs, state=state, episode_start=first, deterministic=True)
            first[:] = False
            obs, reward, terminated, truncated, info = envs.step(action)
            live = ~done
            returns[live] += reward[live]
            steps[live] += 1
            ended = (terminated | truncated) & live
            for i in np.flatnonzero(ended):
                ok = bool(np.asarray(info.get("is_success", np.zeros(episodes, bool)))[i])
                success[i] = ok
                if ok:
                    continue
                if bool(np.asarray(info.get("diverged", np.zeros(episodes, bool)))[i]):
                    cause = "diverged"
                elif terminated[i]:
                    cause = "terminated: " + (", ".join(_flags(info, i)) or "(no info flag)")
                else:
                    cause = "missed the success criterion"
                row = {"seed": seed + int(i), "cause": cause, "steps": int(steps[i])}
                if err_key and err_key in info:
                    row[err_key] = float(np.asarray(info[err_key])[i])
                failures.append(row)
            done |= ended
            if progress and ended.any():
                progress(f"{policy}: {int(done.sum())}/{episodes} episodes ended")
    finally:
        envs.close()
    seconds = time.perf_counter() - t0
    for row in failures:
        row["return"] = float(returns[row["seed"] - seed])
    failures.sort(key=lambda r: r["seed"])
    return {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "policy": policy,
        "gains": dict(gains or {}),
        "seed": seed,
        "episodes": episodes,
        "vectorization": mode,
        "success": int(success.sum()),
        "steps": int(steps.sum()),
        "seconds": seconds,
        "mean_return": float(returns.mean()),
        "min_return": float(returns.min()),
        "returns": returns.tolist(),
        "failures": failures,
    }


def format_starts(result: dict, limit: int = 20) -> str:
    """One line per result, the failures counted by cause, then the first
    ``limit`` failing seeds (all of them are in the result).

    Args:
        result: the dict of :func:`starts`.
        limit: the most failing seeds listed.

    Returns:
        The lines, one string.
    """
    kw = ", ".join(f"{k}={v!r}" for k, v in result["env_kwargs"].items()) or "defaults"
    lines = [
        f"{result['env_id']} ({kw}), {result['policy']}: {result['success']}/"
        f"{result['episodes']} episodes succeed (seeds {result['seed']}.."
        f"{result['seed'] + result['episodes'] - 1}); return mean {result['mean_return']:.2f}, "
        f"min {result['min_return']:.2f}; {result['steps']} steps in {result['seconds']:.1f} s "
        f"({result['vectorization']})"
    ]
    failures = result["failures"]
    causes: dict[str, int] = {}
    for row in failures:
        causes[row["cause"]] = causes.get(row["cause"], 0) + 1
    for cause, n in causes.items():
        lines.append(f"  {n} x {cause}")
    for row in failures[:limit]:
        extra = "".join(
            f", {k} {v:.4g}"
            for k, v in row.items()
            if k not in ("seed", "cause", "steps", "return")
        )
        lines.append(
            f"  seed {row['seed']}: {row['cause']} after {row['steps']} steps, return "
            f"{row['return']:.2f}{extra}"
        )
    if len(failures) > limit:
        lines.append(f"  ... and {len(failures) - limit} more seeds (all in the result's failures)")
    return "\n".join(lines)

"""Evaluate policies on the same seeded episodes, for any ctrlgym env.

Every policy runs in a fresh env made with the same keyword arguments, on
episodes reset with seeds ``seed, seed + 1, ...``, so all policies start
from identical initial states (checked: the initial observations are
compared across policies). Policies are named by a spec:

- ``NAME`` or ``ctrl:NAME``: an analytic controller registered for the env
  (``ctrlgym.controllers.register``; gains from ``gains[NAME]``);
- ``zero``: the zero action (the env's registered ``zero`` if it has one);
- ``sb3:RUN_DIR``: a trained agent (:mod:`ctrlgym.baselines.rl`), with its
  saved normalisation statistics frozen and its action mapped to env units
  by the same ``ActionMap`` it was trained through;
- ``random``: uniform samples of the action space (seeded).

What is measured comes from the env class, so a new env needs nothing
here: its ``METRICS`` (each an ``info`` series reduced over the episode),
success as the env's ``info["is_success"]`` at the end of the episode (its
``SUCCESS`` says what that means), ``ERROR_SERIES`` for the rollout figure
and ``ACTION_UNIT`` for the effort; plus the metrics of every env,
:data:`COMMON_METRICS`.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

from ... import controllers
from ...controllers.base import ZeroPolicy
from ..rl.agent import load_agent
from ..rollout import rollout
from .figures import plot_evaluation
from .video import record_video

#: metrics of every env: name -> (unit, description)
COMMON_METRICS = {
    "return": ("-", "sum of rewards"),
    "success": ("-", "fraction of episodes with info['is_success'] at the end (the env's SUCCESS)"),
    "rms_action": ("-", "RMS of the applied action entries (effort), in the env's ACTION_UNIT"),
    "saturation": ("-", "fraction of action entries at or beyond the action bounds"),
    "clipped_fraction": ("-", "fraction of action entries the env had to clip"),
    "diverged": ("-", "fraction of episodes that diverged"),
}

_REDUCE = {
    "final": lambda a: float(a[-1]),
    "mean": lambda a: float(np.mean(a)),
    "rms": lambda a: math.sqrt(float(np.mean(np.square(a)))),
    "max": lambda a: float(np.max(a)),
}


def _norm(v) -> float:
    v = np.asarray(v, dtype=float)
    return math.sqrt(float(v @ v)) if v.ndim else abs(float(v))


def env_metrics(base) -> tuple:
    """The ``Metric`` declarations of an (unwrapped) env, checked.

    Args:
        base: the unwrapped env.

    Returns:
        Its ``METRICS`` (empty without them).

    Raises:
        ValueError: for a metric whose reducer is not one of ``final``,
            ``mean``, ``rms``, ``max``.
    """
    metrics = tuple(getattr(base, "METRICS", ()))
    for m in metrics:
        if m.reducer not in _REDUCE:
            raise ValueError(
                f"{base.env_id}: metric {m.name!r} has reducer {m.reducer!r}; "
                f"known: {sorted(_REDUCE)}"
            )
    return metrics


def metrics_for(base) -> dict[str, tuple[str, str]]:
    """name -> (unit, description) of every metric reported for the
    (unwrapped) env ``base``, in table order.

    Args:
        base: the unwrapped env.

    Returns:
        Metric name -> (unit, description): ``return``, ``success`` (if the
            env has a ``SUCCESS``), the env's own, then the common ones.

    Raises:
        ValueError: as :func:`env_metrics`.
    """
    out = {"return": COMMON_METRICS["return"]}
    if getattr(base, "SUCCESS", ""):
        out["success"] = COMMON_METRICS["success"]
    out.update({m.name: (m.unit, m.doc) for m in env_metrics(base)})
    out.update({k: v for k, v in COMMON_METRICS.items() if k not in ("return", "success")})
    out["rms_action"] = (getattr(base, "ACTION_UNIT", "") or "-", out["rms_action"][1])
    return out


class RandomPolicy:
    """Uniform random actions (seeded), through the same ``predict`` call."""

    name = "random"

    def __init__(self, env, seed: int):
        self.space = env.unwrapped.action_space
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Uniform samples of the action space, through the ``predict`` protocol.

        Args:
            observation: one observation or a batch (only its shape is read).
            state: unused.
            episode_start: unused.
            deterministic: unused.

        Returns:
            ``(action(s), None)``.
        """
        obs = np.asarray(observation)
        shape = self.space.shape if obs.ndim == 1 else (obs.shape[0],) + self.space.shape
        return self.rng.uniform(self.space.low, self.space.high, shape), None


#: the most episodes an evaluation runs (per policy and point)
MAX_EPISODES = 1_000_000


def make_policy(spec: str, env, gains: dict | None = None, seed: int = 0):
    """Build a policy from its spec (see the module docstring).

    Args:
        spec: the policy spec (``NAME``, ``ctrl:NAME``, ``zero``,
            ``sb3:RUN_DIR``, ``random``).
        env: the env the policy is built for.
        gains: the controller's gains, or None.
        seed: the seed of ``random``.

    Returns:
        The policy (anything with ``predict``).

    Raises:
        ValueError: for gains given to a policy without any, an unknown
            controller or a bad gain (:func:`ctrlgym.controllers.make`), or
            a run directory that does not load (``ConfigError``).
    """
    if spec == "random":
        if gains:
            raise ValueError(f"policy 'random' takes no gains, got {gains!r}")
        return RandomPolicy(env, seed)
    if spec.startswith("sb3:"):
        if gains:
            raise ValueError(f"{spec}: a trained agent takes no gains")
        return load_agent(spec[4:], env)
    name = spec[5:] if spec.startswith("ctrl:") else spec
    env_id = getattr(env.unwrapped, "env_id", None)
    if name == "zero" and "zero" not in controllers.POLICIES.get(env_id, {}):
        if gains:
            raise ValueError(f"policy 'zero' takes no gains, got {gains!r}")
        return ZeroPolicy(env)
    return controllers.make(name, env, **dict(gains or {}))


def run_episode(env, policy, seed: int):
    """One episode; returns (metrics dict, trace dict of arrays, first obs).

    Args:
        env: the env.
        policy: the policy.
        seed: the episode's reset seed.

    Returns:
        ``(metrics, trace, first_obs)``: the metrics of :func:`metrics_for`
            (the env's units), the trace ``{"t" [s], "action", "error"}`` and the
            initial observation.

    Raises:
        ValueError: if the reset info lacks a series of the env's METRICS or
            ERROR_SERIES.
    """
    base = env.unwrapped
    metrics_decl = env_metrics(base)
    err_key = getattr(base, "ERROR_SERIES", ("", ""))[0]
    series = list(dict.fromkeys([m.series for m in metrics_decl] + ([err_key] if err_key else [])))
    tr = rollout(env, policy, seed=seed, record=series + ["time", "clipped_fraction"])
    n = tr.steps
    t = (
        tr.info["time"][1:]
        if "time" in tr.info
        else np.arange(1, n + 1) * getattr(base, "action_dt", 1.0)
    )
    clipped = tr.info["clipped_fraction"][1:] if "clipped_fraction" in tr.info else np.zeros(n)
    space = base.action_space
    a = tr.actions
    # policies clip to the box themselves, so saturation is read from their actions
    sat = np.mean((a <= space.low) | (a >= space.high), axis=tuple(range(1, a.ndim)))
    sq = np.mean(np.square(np.clip(a, space.low, space.high)), axis=tuple(range(1, a.ndim)))
    missing = [k for k in series if k not in tr.info]
    if missing:
        raise ValueError(
            f"{base.env_id}: the info of a reset has no {missing} (series of its "
            "METRICS / ERROR_SERIES)"
        )
    values = {k: np.array([_norm(v) for v in tr.info[k][1:]]) for k in series}
    metrics = {"return": float(sum(tr.rewards.tolist()))}
    for m in metrics_decl:
        metrics[m.name] = _REDUCE[m.reducer](values[m.series])
    metrics.update(
        rms_action=math.sqrt(float(sum(sq.tolist())) / n),
        saturation=float(sum(sat.tolist())) / n,
        clipped_fraction=float(sum(clipped.tolist())) / n,
        diverged=float(bool(tr.final_info.get("diverged", False))),
    )
    if getattr(base, "SUCCESS", ""):
        metrics["success"] = float(tr.success)
    trace = {"t": t, "action": a, "error": values[err_key] if err_key else np.zeros(n)}
    return metrics, trace, tr.obs[0]


def check_specs(policies) -> None:
    """Refuse a spec that names nothing: ``sb3:`` without a run directory.

    Args:
        policies: the policy specs.

    Raises:
        ValueError: naming the spec.
    """
    for spec in policies:
        if isinstance(spec, str) and spec.startswith("sb3:") and not spec[4:].strip():
            raise ValueError(f"policy {spec!r} names no run directory after sb3: (sb3:RUN_DIR)")


def canonical_spec(spec):
    """The policy a spec names, in one spelling: ``ctrl:NAME`` is ``NAME``,
    ``sb3:PATH`` with the path normalised (``sb3:runs/x/`` is ``sb3:runs/x``).

    Args:
        spec: a policy spec (anything else is returned as it is).

    Returns:
        The canonical spec.
    """
    if not isinstance(spec, str):
        return spec
    if spec.startswith("ctrl:"):
        return spec[5:]
    if spec.startswith("sb3:") and spec[4:].strip():
        return f"sb3:{Path(spec[4:])}"
    return spec


def check_episodes(episodes, flag: str = "episodes") -> int:
    """A number of episodes: an integer in [1, :data:`MAX_EPISODES`].

    Args:
        episodes: the number of episodes.
        flag: its name in the message.

    Returns:
        ``episodes``.

    Raises:
        ValueError: naming ``flag`` and the value.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"{flag} must be a positive integer, got {episodes!r}")
    if episodes > MAX_EPISODES:
        raise ValueError(f"{flag} must be at most {MAX_EPISODES:,}, got {episodes!r}")
    return episodes


def check_duplicates(policies) -> None:
    """Refuse a policy given twice, in any spelling (``NAME`` and ``ctrl:NAME``).

    Args:
        policies: the policy specs.

    Raises:
        ValueError: naming the duplicates.
    """
    seen: dict = {}
    for p in policies:
        seen.setdefault(canonical_spec(p), []).append(p)
    dupes = [v for v in seen.values() if len(v) > 1]
    if dupes:
        shown = "; ".join(" and ".join(repr(p) for p in v) for v in dupes)
        raise ValueError(f"policies given more than once: {shown}")


def _check_args(policies, episodes, gains, video_without_dir: bool) -> None:
    check_episodes(episodes)
    if not policies:
        raise ValueError("give at least one policy")
    check_duplicates(policies)
    check_specs(policies)
    if video_without_dir:
        raise ValueError("video=True needs an output directory")
    for key in gains or {}:
        if key not in policies and f"ctrl:{key}" not in policies:
            raise ValueError(f"gains given for {key!r}, which is not among the policies {policies}")


def _run_policy(spec, env, policy, episodes, seed, progress, every: int = 1):
    """(metrics per episode, sha256 of each initial observation, the first
    episode's trace) of one policy; ``progress`` is told every ``every``
    episodes and at the last."""
    rows, hashes, first_trace = [], [], None
    for i in range(episodes):
        metrics, trace, first = run_episode(env, policy, seed + i)
        rows.append(metrics)
        hashes.append(hashlib.sha256(first.tobytes()).hexdigest())
        if i == 0:
            first_trace = trace
        if progress and ((i + 1) % every == 0 or i + 1 == episodes):
            progress(f"{spec}: episode {i + 1}/{episodes} return {metrics['return']:.3f}")
    return rows, hashes, first_trace


def evaluate(
    env_id: str,
    policies: list[str],
    episodes: int = 10,
    seed: int = 0,
    env_kwargs: dict | None = None,
    gains: dict | None = None,
    out_dir: str | Path | None = None,
    progress=None,
    video: bool = False,
    progress_every: int = 1,
) -> dict:
    """Evaluate each policy spec on ``episodes`` seeded episodes.

    ``progress(message)``: told after every ``progress_every`` episodes of
    each policy (and its last), and while a video is recorded.

    ``video=True`` (needs ``out_dir``) also records the first episode of each
    policy as ``videos/<policy>-episode-0.mp4`` through Gymnasium's
    ``RecordVideo`` (offscreen EGL rendering, ``1/action_dt`` frames per second).

    Returns ``{"env_id", "env_kwargs", "episodes", "seed", "metrics": {name:
    unit}, "policies": {spec: {"episodes": [metrics...], "mean": {...},
    "std": {...}}}}`` and, with ``out_dir``, writes it as ``eval.json`` plus
    ``eval_returns.png`` and ``eval_rollout.png`` (one rollout per policy
    overlaid).

    Args:
        env_id: the registered env id.
        policies: the policy specs (module docstring).
        episodes: the number of episodes per policy.
        seed: the first reset seed (episode i: ``seed + i``).
        env_kwargs: the env's keywords, or None.
        gains: policy name (or spec) -> its gains, or None.
        out_dir: the output directory, or None (nothing written).
        progress: called with a message, or None.
        video: record the first episode of each policy (needs ``out_dir``).
        progress_every: episodes between progress messages.

    Returns:
        The result above, also with ``"same_initial_states"``,
            ``"initial_obs_sha256"`` (spec -> one hash per episode) and, with
            ``out_dir``, ``"files"``.

    Raises:
        ValueError: for bad arguments, a bad spec or gain (before any
            episode runs).
        RuntimeError: if the policies did not start from the same states.
        OSError: if an output file cannot be written (the result is its
            ``result`` attribute).
    """
    _check_args(policies, episodes, gains, video and out_dir is None)
    env_kwargs = dict(env_kwargs or {})
    gains = dict(gains or {})
    # build every policy first: a bad spec or gain fails before any episode runs
    built = {}
    for spec in policies:
        env = gym.make(env_id, **env_kwargs)
        name = spec[5:] if spec.startswith("ctrl:") else spec
        built[spec] = (env, make_policy(spec, env, gains.get(name, gains.get(spec)), seed))
    base = next(iter(built.values()))[0].unwrapped
    metric_spec = metrics_for(base)
    result = {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "episodes": episodes,
        "seed": seed,
        "metrics": {k: v[0] for k, v in metric_spec.items()},
        "policies": {},
    }
    first_obs, traces = {}, {}
    for spec, (env, policy) in built.items():
        try:
            rows, first_obs[spec], traces[spec] = _run_policy(
                spec, env, policy, episodes, seed, progress, progress_every
            )
        finally:
            env.close()
        result["policies"][spec] = {
            "episodes": rows,
            "mean": {k: float(np.mean([r[k] for r in rows])) for k in metric_spec},
            "std": {k: float(np.std([r[k] for r in rows])) for k in metric_spec},
        }
    ref = next(iter(first_obs.values()))
    for spec, hashes in first_obs.items():
        if hashes != ref:
            raise RuntimeError(f"policy {spec!r} did not start from the same initial states")
    result["same_initial_states"] = True
    result["initial_obs_sha256"] = first_obs
    if out_dir is not None:
        try:
            out = Path(out_dir)
            out.mkdir(parents=True, exist_ok=True)
            (out / "eval.json").write_text(json.dumps(result, indent=2))
            error_label = getattr(base, "ERROR_SERIES", ("", ""))[1]
            result["files"] = [
                str(out / "eval.json"),
                *plot_evaluation(result, traces, error_label, out),
            ]
            if video:
                for spec, (_, policy) in built.items():
                    if progress:
                        progress(f"{spec}: recording a video of episode seed {seed}")
                    result["files"].append(
                        record_video(
                            env_id, env_kwargs, spec, policy, seed, out / "videos", progress
                        )
                    )
        except OSError as exc:  # the episodes are done: the caller can still show them
            result.setdefault("files", [])
            exc.result = result
            raise
    return result

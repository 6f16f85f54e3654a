"""Speed of every env's physics inside ``env.step`` against raw MuJoCo.

``bench_env(env_id)`` measures, in one process, for each of the env's
``VARIANTS`` (``backend="compiled"`` of the arm is one of them):

- ``env.step`` of the unwrapped env with a fixed action (zero, clipped into
  the action box), counted as its ``n_substeps`` physics steps; resets are
  not timed;
- raw ``mujoco.mj_step(model, data, n_substeps)`` on a fresh ``MjData`` of
  the same compiled model, set before each call to the state and inputs the
  env's step starts from (``mj_copyData``, not timed), i.e. the physics
  alone along the same trajectory;
- their ratio (what the env adds: a built-in controller, observation,
  reward, checks; 1.0 would be free), ``env.step`` per second and the
  real-time factor.

Each rate is the best of several rounds (raw and env calls interleaved),
which filters out the other core's noise without hiding a systematic cost;
a slow variant is measured over fewer steps (about ``MAX_SECONDS`` per
round).

``bench_step()`` (``python train.py bench step``) is the
per-step overhead check of issue #13: the ratio env.step / raw physics of
one action for :data:`STEP_CASES`, in one process, the cases interleaved
and the ratio's median over several rounds reported (robust to a busy
machine, where the best of each of two rates can pair a lucky raw round
with an unlucky env round).

SB3 training throughput is :mod:`ctrlgym.baselines.tools.bench_rl`.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from ...envs.registration import env_class

#: wall-clock seconds a measurement aims at, at most (slow variants get fewer steps)
MAX_SECONDS = 0.3


def _integrator(model) -> str:
    return mujoco.mjtIntegrator(int(model.opt.integrator)).name.removeprefix("mjINT_")


def _timed_steps(
    env, raw, action, n: int, seed: int = 0, reset_options=None
) -> tuple[float, float]:
    """Seconds spent in ``n`` calls of ``env.step(action)`` and in ``n`` calls
    of ``mj_step(model, raw, n_substeps)`` from the same states (resets and
    copies not timed)."""
    model, data, k = env.model, env.data, env.n_substeps
    t_raw = t_env = 0.0
    clock = time.perf_counter
    for _ in range(n):
        mujoco.mj_copyData(raw, model, data)
        t0 = clock()
        mujoco.mj_step(model, raw, k)
        t1 = clock()
        _, _, terminated, truncated, _ = env.step(action)
        t2 = clock()
        t_raw += t1 - t0
        t_env += t2 - t1
        if terminated or truncated:
            env.reset(seed=seed, options=reset_options)
    return t_raw, t_env


def bench_variant(env_id: str, kwargs: dict, steps: int = 20000, rounds: int = 5) -> dict:
    """Physics steps per second of raw ``mj_step`` and inside ``env.step``
    for one keyword set of ``env_id`` (see the module docstring).

    Args:
        env_id: the env id (its class is built directly, unwrapped).
        kwargs: the env's keywords (one of its ``VARIANTS``).
        steps: physics steps per round at most (fewer for a slow variant).
        rounds: the rounds; each rate is the best of them.

    Returns:
        ``sim_dt``, ``action_dt`` [s], ``n_substeps``, ``integrator``,
            ``physics_steps`` (per round), ``mj_step_per_s`` and
            ``env_physics_per_s`` [physics steps/s], ``ratio`` (env / raw),
            ``env_step_per_s`` and ``realtime_factor``.
    """
    env = env_class(env_id)(**kwargs)
    env.reset(seed=0)
    model, k = env.model, env.n_substeps
    raw = mujoco.MjData(model)
    space = env.action_space
    action = np.clip(np.zeros(space.shape), space.low, space.high)
    # a slow variant (e.g. a controller in Python at every substep) gets fewer steps
    probe = max(1, min(20, steps // k))
    rate = probe / max(_timed_steps(env, raw, action, probe)[1], 1e-9)
    n = max(1, min(steps // k, int(MAX_SECONDS * rate)))
    best_raw = best_env = 0.0
    for _ in range(rounds):
        t_raw, t_env = _timed_steps(env, raw, action, n)
        best_raw = max(best_raw, n * k / max(t_raw, 1e-12))
        best_env = max(best_env, n * k / max(t_env, 1e-12))
    env.close()
    return {
        "sim_dt": env.sim_dt,
        "action_dt": env.action_dt,
        "n_substeps": k,
        "integrator": _integrator(model),
        "physics_steps": n * k,
        "mj_step_per_s": best_raw,
        "env_physics_per_s": best_env,
        "ratio": best_env / best_raw,
        "env_step_per_s": best_env / k,
        "realtime_factor": best_env * env.sim_dt,
    }


def bench_env(env_id: str, steps: int = 20000, rounds: int = 5, variants=None) -> dict:
    """:func:`bench_variant` for each of the env's ``VARIANTS`` (or the names
    in ``variants``); a variant that cannot be built here (e.g. no C
    compiler for ``backend="compiled"``) is reported, not hidden.

    Args:
        env_id: the env id.
        steps: physics steps per round at most.
        rounds: the rounds of each variant.
        variants: names of the env's ``VARIANTS`` (None: all of them).

    Returns:
        ``env_id``, ``steps``, ``rounds`` and ``variants`` ({name: the dict of
            :func:`bench_variant` or {"unavailable": reason}}).
    """
    table = env_class(env_id).VARIANTS
    out = {"env_id": env_id, "steps": steps, "rounds": rounds, "variants": {}}
    for name in variants or table:
        try:
            out["variants"][name] = bench_variant(env_id, table[name], steps, rounds)
        except (RuntimeError, OSError, ValueError) as exc:
            out["variants"][name] = {"unavailable": str(exc).splitlines()[0][:200]}
    return out


def format_bench(r: dict) -> str:
    """The result of :func:`bench_env` as a Markdown table, one row per variant.

    Args:
        r: the dict of :func:`bench_env`.

    Returns:
        The title line and the table.
    """
    lines = [
        f"{r['env_id']}: physics steps per second, best of {r['rounds']} interleaved "
        f"rounds (up to {r['steps']} physics steps each)",
        "| variant | integrator, sim_dt | substeps per action | raw mujoco.mj_step | "
        "physics inside env.step | ratio env / raw | env.step/s | x real time |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, v in r["variants"].items():
        if "unavailable" in v:
            lines.append(f"| {name} | unavailable: {v['unavailable']} | | | | | | |")
            continue
        lines.append(
            f"| {name} | {v['integrator']}, {v['sim_dt']:g} s | {v['n_substeps']} "
            f"| {v['mj_step_per_s']:.0f} | {v['env_physics_per_s']:.0f} "
            f"| {v['ratio']:.2f} | {v['env_step_per_s']:.0f} "
            f"| {v['realtime_factor']:.0f} |"
        )
    return "\n".join(lines)


#: (label, env id, keywords, reset options) of :func:`bench_step`; the
#: action is zero clipped into the box, except the quadrotor's: the hover
#: thrust from rest at the origin, so that it flies near hover
STEP_CASES = (
    ("FlexibleJointArm", "ctrlgym/FlexibleJointArm-v0", {}, None),
    (
        "Quadrotor hover",
        "ctrlgym/Quadrotor-v0",
        {},
        {"p": (0.0, 0.0, 0.0), "v": (0.0, 0.0, 0.0), "omega": (0.0, 0.0, 0.0), "R": np.eye(3)},
    ),
    ("RedundantArm default (compiled)", "ctrlgym/RedundantArm-v0", {}, None),
    ("RedundantArm numpy", "ctrlgym/RedundantArm-v0", {"backend": "numpy"}, None),
)


def _step_action(env) -> np.ndarray:
    space = env.action_space
    if hasattr(env, "hover_thrust"):
        return np.clip(np.full(space.shape, env.hover_thrust), space.low, space.high)
    return np.clip(np.zeros(space.shape), space.low, space.high)


def bench_step(steps: int = 2000, rounds: int = 7, cases=STEP_CASES) -> dict:
    """Median over ``rounds`` of env.step/s of the unwrapped env, raw
    ``mj_step(model, data, n_substeps)``/s on a fresh ``MjData`` from the same
    states (:func:`_timed_steps`) and their ratio, for each of ``cases``; every
    round measures every case (``steps`` actions each), so the cases share
    the machine's noise.

    Args:
        steps: actions per case and round.
        rounds: the rounds.
        cases: (label, env id, keywords, reset options) per case (default
            :data:`STEP_CASES`).

    Returns:
        ``steps``, ``rounds`` and ``cases`` ({label: ``n_substeps``,
            ``env_step_per_s``, ``raw_step_per_s`` [actions/s], ``ratio`` (env /
            raw, the median) and ``ratios`` (per round)}).
    """
    made = []
    for label, env_id, kwargs, reset_options in cases:
        env = env_class(env_id)(**kwargs)
        env.reset(seed=0, options=reset_options)
        made.append((label, env, mujoco.MjData(env.model), _step_action(env), reset_options))
    samples = {label: [] for label, *_ in made}
    for _ in range(rounds):
        for label, env, raw, action, reset_options in made:
            t_raw, t_env = _timed_steps(env, raw, action, steps, reset_options=reset_options)
            samples[label].append((steps / t_env, steps / t_raw, t_raw / t_env))
    out = {"steps": steps, "rounds": rounds, "cases": {}}
    for label, env, *_ in made:
        env_rate, raw_rate, ratio = (float(np.median(c)) for c in zip(*samples[label]))
        out["cases"][label] = {
            "n_substeps": env.n_substeps,
            "env_step_per_s": env_rate,
            "raw_step_per_s": raw_rate,
            "ratio": ratio,
            "ratios": [s[2] for s in samples[label]],
        }
        env.close()
    return out


def format_bench_step(r: dict) -> str:
    """The result of :func:`bench_step` as a Markdown table, one row per case.

    Args:
        r: the dict of :func:`bench_step`.

    Returns:
        The title line and the table.
    """
    lines = [
        f"env.step of the unwrapped env vs raw mj_step(model, data, n_substeps) of the same "
        f"action, medians of {r['rounds']} interleaved rounds of {r['steps']} actions",
        "| case | substeps | env.step/s | raw mj_step/s | ratio env / raw | ratios |",
        "|---|---|---|---|---|---|",
    ]
    for label, c in r["cases"].items():
        lines.append(
            f"| {label} | {c['n_substeps']} | {c['env_step_per_s']:.0f} "
            f"| {c['raw_step_per_s']:.0f} | {c['ratio']:.3f} "
            f"| {' '.join(f'{x:.2f}' for x in c['ratios'])} |"
        )
    return "\n".join(lines)

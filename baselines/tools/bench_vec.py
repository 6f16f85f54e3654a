"""Speed of the native vector envs against one world's raw physics
(``python train.py bench vec``), in one process.

For each env id (default keywords) and each batch size N and thread count:

- the batch's world-steps per second: N x ``vec.step`` calls per second of
  ``gym.make_vec(ID, N, vectorization_mode="vector_entry_point",
  num_threads=T)`` with a fixed action (zero torques, the hover thrust for
  the quadrotor), autoresets included (they are part of the batch's cost);
- the raw rate of one action's physics of one world: ``mujoco.mj_step(model,
  data, n_substeps)`` on a fresh ``MjData`` of the same compiled model (for
  the arm, whose physics step has the task-space controller in it: its C
  substep loop ``ctrlgym_arm_steps`` of :mod:`ctrlgym.envs.compiled`), set
  to a world's state before each call (not timed);
- their ratio: 1.0 means the batch costs exactly its physics; above 1 with
  more threads than one is the thread pool's gain.

Each rate is the best of several interleaved rounds (filters out the other
core's noise without hiding a systematic cost).
"""

from __future__ import annotations

import time

import gymnasium as gym
import mujoco
import numpy as np

from ...envs.registration import ENV_IDS


def _action(vec) -> np.ndarray:
    env = vec.unwrapped.single_env
    a = np.zeros((vec.num_envs,) + vec.single_action_space.shape)
    if hasattr(env, "hover_thrust"):
        a[:] = env.hover_thrust
    return np.clip(a, vec.single_action_space.low, vec.single_action_space.high)


def _raw_rate(vec, seconds: float) -> float:
    """One world's physics of one action per second, along the batch's state."""
    base = vec.unwrapped
    env, model = base.single_env, base.model
    src, raw = base.world_data(0), mujoco.MjData(model)
    k = env.n_substeps
    clock = time.perf_counter
    if base.KIND == 2:  # the arm: its substeps with the task-space law in C
        from ...envs.compiled import arm_work_size, load_arm_loop

        loop = load_arm_loop()
        params = env.loop_params
        tau = np.zeros(model.nv)
        work = np.zeros(arm_work_size(model.nv))
        args = (k, env.site_id, env.m, params.ctypes.data, tau.ctypes.data, work.ctypes.data)

        def physics():
            loop(model._address, raw._address, *args)
    else:

        def physics():
            mujoco.mj_step(model, raw, k)

    n, spent = 0, 0.0
    while spent < seconds:
        for _ in range(20):
            mujoco.mj_copyData(raw, model, src)
            t0 = clock()
            physics()
            spent += clock() - t0
        n += 20
    return n / spent


def _batch_rate(vec, action, seconds: float) -> float:
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(10):
            vec.step(action)
        n += 10
    return n * vec.num_envs / (time.perf_counter() - t0)


def bench_vec(env_ids=(), sizes=(16, 64), threads=(1, 2), rounds: int = 5, seconds=0.3) -> dict:
    """``{"envs": {id: {"raw": rate, "batch": {(N, T): rate}}}}`` (best of ``rounds``).

    Args:
        env_ids: the env ids (empty: ctrlgym's); each must register a native
            vector env.
        sizes: the batch sizes N.
        threads: the thread counts T.
        rounds: the interleaved rounds.
        seconds: the wall-clock time of each measurement [s].

    Returns:
        ``rounds`` and ``envs``: per env id ``raw`` (one world's actions per
            second) and ``batch`` ({(N, T): world-steps per second}).
    """
    out = {"rounds": rounds, "envs": {}}
    for env_id in env_ids or ENV_IDS:
        vecs = {
            (n, t): gym.make_vec(env_id, n, vectorization_mode="vector_entry_point", num_threads=t)
            for n in sizes
            for t in threads
        }
        raw, batch = 0.0, dict.fromkeys(vecs, 0.0)
        for key, vec in vecs.items():
            vec.reset(seed=0)
        for _ in range(rounds):
            first = next(iter(vecs.values()))
            raw = max(raw, _raw_rate(first, seconds))
            for key, vec in vecs.items():
                batch[key] = max(batch[key], _batch_rate(vec, _action(vec), seconds))
        for vec in vecs.values():
            vec.close()
        out["envs"][env_id] = {"raw": raw, "batch": batch}
    return out


def format_bench_vec(r: dict) -> str:
    """The result of :func:`bench_vec` as a Markdown table, one row per env, N and T.

    Args:
        r: the dict of :func:`bench_vec`.

    Returns:
        The title line and the table.
    """
    lines = [
        "native vector envs: world-steps/s of the batch (N x vec.step/s) against one "
        f"world's raw physics of one action, best of {r['rounds']} interleaved rounds",
        "| env | raw physics of one action /s | N | threads | world-steps/s | ratio |",
        "|---|---|---|---|---|---|",
    ]
    for env_id, e in r["envs"].items():
        for (n, t), rate in e["batch"].items():
            lines.append(
                f"| {env_id} | {e['raw']:.0f} | {n} | {t} | {rate:.0f} | {rate / e['raw']:.2f} |"
            )
    return "\n".join(lines)

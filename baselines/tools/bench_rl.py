"""SB3 PPO training throughput per env (``python train.py bench rl``), in one
process: the per-env path (``DummyVecEnv`` of single envs) against the native
batch (:mod:`ctrlgym.baselines.rl.vec`), both with the same number of envs."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from ..rl import config as C

#: the yardstick of the RL throughput benchmark (pure numpy physics)
YARDSTICK = "Pendulum-v1"
#: the training paths measured: (key, label, ``make_train_env``'s ``native``,
#: the batch's physics threads ``vec_threads``)
PATHS = (
    ("old", "DummyVecEnv", False, 1),
    ("native", "native batch", True, 1),
    ("native2", "native batch, 2 physics threads", True, 2),
)


def _measure(env_id: str, cfg: dict, steps: int, run_dir: Path, native: bool) -> dict:
    from stable_baselines3.common.vec_env import VecNormalize

    from ..rl.train import make_train_env

    venv = make_train_env(env_id, cfg, 0, run_dir, None, native=native)
    nk = C.normalize_kwargs(cfg)
    if nk is not None:
        venv = VecNormalize(venv, **nk)
    try:
        rng = np.random.default_rng(0)
        venv.reset()
        n_act = venv.action_space.shape[0]
        rounds = max(steps // venv.num_envs, 1)
        t0 = time.perf_counter()
        for _ in range(rounds):
            venv.step(rng.uniform(-1, 1, (venv.num_envs, n_act)).astype(np.float32))
        env_fps = rounds * venv.num_envs / (time.perf_counter() - t0)
        model = C.algo_class("ppo")(
            cfg["policy"],
            venv,
            seed=0,
            device="cpu",
            verbose=0,
            **C.algo_kwargs("ppo", cfg, n_act),
        )
        t0 = time.perf_counter()
        model.learn(steps)
        ppo_fps = model.num_timesteps / (time.perf_counter() - t0)
    finally:
        venv.close()
    return {"ppo_fps": ppo_fps, "env_fps": env_fps, "env_share": ppo_fps / env_fps}


def bench_rl(steps: int = 20480, env_ids=(), threads: int = 1, n_envs: int = 16) -> dict:
    """SB3 PPO training throughput per env and training path, in one process.

    For each env (``YARDSTICK`` first, then ``env_ids``, each with its
    default keywords): PPO with the env's entry of ``hyperparams/ppo.yml``
    (its n_steps, network, normalisation) but ``n_envs`` envs learns for
    ``steps`` env steps (rounded up to whole rollouts; ``ppo_fps`` counts
    the steps made), once on the per-env path (``"old"``: ``DummyVecEnv``
    of Monitor + action map per env) and once on the native batch
    (``"native"``: ``NativeVecEnv`` + ``BatchMonitor`` + ``BatchLearnerAction``;
    skipped for an env without one, such as the yardstick). ``ppo_fps`` is
    steps per wall-clock second of ``learn``; ``env_fps`` the same
    vectorised, wrapped, normalised env stepped with random [-1, 1] actions
    and nothing else, so ``env_share = ppo_fps / env_fps`` is the fraction
    of training time spent in the env; each native path's ``ratio`` is its
    ``ppo_fps`` over the old path's. The native batch is measured with one and
    with two physics threads (``vec_threads``; torch keeps ``threads``).
    """
    # torch and SB3: only this benchmark needs them
    from ..rl.train import set_threads
    from ..rl.vec import has_native_batch

    set_threads(threads)
    n_envs = C.positive_int("n_envs", n_envs)
    out = {"steps": steps, "threads": threads, "n_envs": n_envs, "envs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for env_id in dict.fromkeys([YARDSTICK, *env_ids]):
            if env_id not in gym.registry:
                out["envs"][env_id] = {"skipped": "not registered"}
                continue
            cfg = C.resolve("ppo", env_id, {"n_timesteps": steps, "n_envs": n_envs})
            entry = {"n_envs": cfg["n_envs"], "n_steps": cfg["n_steps"]}
            for key, _, native, vec_threads in PATHS:
                if native and not has_native_batch(env_id):
                    entry[key] = {"skipped": "no native batch"}
                    continue
                run_dir = Path(tmp) / f"{env_id.replace('/', '_')}_{key}"
                entry[key] = _measure(
                    env_id, dict(cfg, vec_threads=vec_threads), steps, run_dir, native
                )
                if native:
                    entry[key]["ratio"] = entry[key]["ppo_fps"] / entry["old"]["ppo_fps"]
            out["envs"][env_id] = entry
    return out


def format_bench_rl(r: dict) -> str:
    lines = [
        f"SB3 PPO training throughput, {r['steps']} steps per env and path, "
        f"{r['n_envs']} envs, torch threads {r['threads']} (env-only: the same wrapped "
        "vec env with random actions only; new/old: PPO steps/s of the native batch "
        "over DummyVecEnv's)",
        "| env | path | PPO steps/s | env-only steps/s | env share of training time "
        f"| new/old PPO steps/s | vs {YARDSTICK} |",
        "|---|---|---|---|---|---|---|",
    ]
    base = r["envs"].get(YARDSTICK, {}).get("old", {}).get("ppo_fps")
    for env_id, e in r["envs"].items():
        if "skipped" in e:
            lines.append(f"| {env_id} | | skipped: {e['skipped']} | | | | |")
            continue
        for key, label, _, _ in PATHS:
            m = e[key]
            if "skipped" in m:
                lines.append(f"| {env_id} | {label} | skipped: {m['skipped']} | | | | |")
                continue
            ratio = f"{m['ratio']:.2f}" if "ratio" in m else ""
            rel = f"{m['ppo_fps'] / base:.2f}" if base else "-"
            lines.append(
                f"| {env_id} | {label} | {m['ppo_fps']:.0f} | {m['env_fps']:.0f} | "
                f"{100 * m['env_share']:.0f} % | {ratio} | {rel} |"
            )
    return "\n".join(lines)

"""SB3 PPO training throughput per env (``python train.py bench rl``), in one process."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from ..rl import config as C

#: the yardstick of the RL throughput benchmark (pure numpy physics)
YARDSTICK = "Pendulum-v1"


def bench_rl(steps: int = 20480, env_ids=(), threads: int = 1) -> dict:
    """SB3 PPO training throughput per env, in one process.

    For each env (``YARDSTICK`` first, then ``env_ids``, each with its
    default keywords): PPO with the env's entry of ``hyperparams/ppo.yml``
    (its n_envs, n_steps, network; normalisation as configured) learns for
    ``steps`` env steps; ``ppo_fps`` is steps per wall-clock second of
    ``learn``. ``env_fps`` is the same vectorised, wrapped, normalised env
    stepped with random [-1, 1] actions and nothing else, so
    ``env_share = ppo_fps / env_fps`` is the fraction of training time spent
    in the env. ``Pendulum-v1`` (Gymnasium's, pure numpy) is the yardstick.
    """
    # torch and SB3: only this benchmark needs them
    from stable_baselines3.common.vec_env import VecNormalize

    from ..rl.train import make_train_env, set_threads

    set_threads(threads)
    out = {"steps": steps, "threads": threads, "envs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for env_id in dict.fromkeys([YARDSTICK, *env_ids]):
            if env_id not in gym.registry:
                out["envs"][env_id] = {"skipped": "not registered"}
                continue
            cfg = C.resolve("ppo", env_id, {"n_timesteps": steps})
            venv = make_train_env(env_id, cfg, 0, Path(tmp) / env_id.replace("/", "_"), None)
            nk = C.normalize_kwargs(cfg)
            if nk is not None:
                venv = VecNormalize(venv, **nk)
            rng = np.random.default_rng(0)
            venv.reset()
            n_act = venv.action_space.shape[0]
            t0 = time.perf_counter()
            for _ in range(steps // venv.num_envs):
                venv.step(rng.uniform(-1, 1, (venv.num_envs, n_act)).astype(np.float32))
            env_fps = (steps // venv.num_envs) * venv.num_envs / (time.perf_counter() - t0)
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
            venv.close()
            out["envs"][env_id] = {
                "ppo_fps": ppo_fps,
                "env_fps": env_fps,
                "env_share": ppo_fps / env_fps,
                "n_envs": cfg["n_envs"],
                "n_steps": cfg["n_steps"],
            }
    return out


def format_bench_rl(r: dict) -> str:
    lines = [
        f"SB3 PPO training throughput, {r['steps']} steps per env, torch threads "
        f"{r['threads']} (env_fps: the same wrapped vec env with random actions only)",
        f"| env | PPO steps/s | env-only steps/s | env share of training time | vs {YARDSTICK} |",
        "|---|---|---|---|---|",
    ]
    base = r["envs"].get(YARDSTICK, {}).get("ppo_fps")
    for env_id, e in r["envs"].items():
        if "skipped" in e:
            lines.append(f"| {env_id} | skipped: {e['skipped']} | | | |")
            continue
        rel = f"{e['ppo_fps'] / base:.2f}" if base else "-"
        lines.append(
            f"| {env_id} | {e['ppo_fps']:.0f} | {e['env_fps']:.0f} | "
            f"{100 * e['env_share']:.0f} % | {rel} |"
        )
    return "\n".join(lines)

"""RL training throughput per env and learner (``python train.py bench rl``), in one process.

Two tables:

- **paths**: SB3 PPO with the env's ``hyperparams/ppo.yml`` entry on the
  per-env path (``DummyVecEnv`` of single envs) against the native batch
  (:mod:`ctrlgym.baselines.rl.vec`), with the same number of envs;
- **learners**: each learner of :data:`LEARNERS` (SB3 and SBX, on-policy and
  off-policy, at the settings the tables use) on the env's fastest training
  path (the native batch where the env has one).

Every row gives the training steps per second of ``learn``, the steps per
second of the same wrapped, normalised, vectorised env stepped with random
actions and nothing else (``env-only``), and the learner's own cost per
sample, ``1/fps - 1/env_fps`` [ms]: what the algorithm spends on each env
step beyond stepping the env (action selection, updates, buffers, Python).
Every learner is timed after an untimed warm-up (off-policy: past
``learning_starts``; on-policy: one rollout and update), in which SBX's JAX
compiles its update, so the rate is the steady one.
"""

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
#: the learners of the second table: (label, algo, overrides of its table entry)
LEARNERS = (
    ("SB3 PPO, ppo.yml (minibatch 128)", "ppo", {}),
    ("SB3 PPO, minibatch 1024", "ppo", {"n_steps": 256, "batch_size": 1024}),
    ("SBX PPO, sbx-ppo.yml", "sbx-ppo", {}),
    ("SB3 TD3 64x64, 0.5 updates/step", "td3", {"_offpolicy": True}),
    ("SBX TD3, sbx-td3.yml", "sbx-td3", {}),
    ("SBX SAC, sbx-sac.yml", "sbx-sac", {}),
    # the settings of the off-policy results of docs/results.md: 2 updates per 16 env steps
    ("SBX TD3, 2 updates per 16 steps", "sbx-td3", {"gradient_steps": 2}),
    ("SBX TQC, 2 updates per 16 steps", "sbx-tqc", {"gradient_steps": 2}),
)
#: the off-policy settings shared by the SB3 rows and the SBX tables (sbx-td3.yml)
OFF_POLICY_BENCH = {
    "n_envs": 16,
    "train_freq": 1,
    "gradient_steps": 8,
    "batch_size": 256,
    "policy_kwargs": {"net_arch": [64, 64]},
}
#: env steps collected before an off-policy learner is timed (> learning_starts)
WARMUP = 3000


def _venv(env_id: str, cfg: dict, run_dir: Path, native: bool):
    from stable_baselines3.common.vec_env import VecNormalize

    from ..rl.train import make_train_env

    venv = make_train_env(env_id, cfg, 0, run_dir, None, native=native)
    nk = C.normalize_kwargs(cfg)
    return VecNormalize(venv, **nk) if nk is not None else venv


def _env_fps(venv, steps: int) -> float:
    rng = np.random.default_rng(0)
    venv.reset()
    n_act = venv.action_space.shape[0]
    rounds = max(steps // venv.num_envs, 1)
    t0 = time.perf_counter()
    for _ in range(rounds):
        venv.step(rng.uniform(-1, 1, (venv.num_envs, n_act)).astype(np.float32))
    return rounds * venv.num_envs / (time.perf_counter() - t0)


def _measure(env_id: str, algo: str, cfg: dict, steps: int, run_dir: Path, native: bool) -> dict:
    from stable_baselines3.common.logger import Logger  # heavy: imported where it is used

    venv = _venv(env_id, cfg, run_dir, native)
    try:
        env_fps = _env_fps(venv, steps)
        model = C.algo_class(algo)(
            cfg["policy"],
            venv,
            seed=0,
            device="cpu",
            verbose=0,
            **C.algo_kwargs(algo, cfg, venv.action_space.shape[0]),
        )
        # no output: without a logger of its own, SB3 makes an empty SB3-<time> folder
        # in the temporary directory at every learn()
        model.set_logger(Logger(None, []))
        # untimed: off-policy, fill the buffer past learning_starts; every
        # learner, one round of updates (SBX compiles its jitted update there)
        if C.is_off_policy(algo):
            model.learn(cfg.get("learning_starts", 0) + WARMUP)
        else:
            model.learn(model.n_steps * model.n_envs)
        start = model.num_timesteps
        t0 = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        fps = (model.num_timesteps - start) / (time.perf_counter() - t0)
    finally:
        venv.close()
    return {
        "fps": fps,
        "env_fps": env_fps,
        "env_share": fps / env_fps,
        "learner_ms": 1e3 * max(1.0 / fps - 1.0 / env_fps, 0.0),
    }


def _learner_cfg(algo: str, env_id: str, over: dict, steps: int, n_envs: int) -> dict:
    over = dict(over)
    if over.pop("_offpolicy", False):
        over.update(OFF_POLICY_BENCH, noise_type="normal", learning_rate=1e-3)
    over.setdefault("n_envs", n_envs)
    if C.is_off_policy(algo):
        over["learning_starts"] = min(C.resolve(algo, env_id).get("learning_starts", 0), 2000)
    return C.resolve(algo, env_id, {"n_timesteps": steps, **over})


def bench_rl(
    steps: int = 20480, env_ids=(), threads: int = 1, n_envs: int = 16, learners=LEARNERS
) -> dict:
    """Training throughput per env (``YARDSTICK`` first, then ``env_ids``,
    each with its default keywords) in one process: SB3 PPO per training
    path (module docstring), then each of ``learners`` (label, algo,
    overrides) on the env's fastest path. Learners whose backend is not
    installed are skipped with the reason.

    Args:
        steps: the timed training steps per measurement [env steps].
        env_ids: the env ids measured after ``YARDSTICK`` (an unregistered one is
            skipped).
        threads: torch CPU threads.
        n_envs: the number of envs of each vectorised env.
        learners: (label, algo, overrides of its table entry) per learner.

    Returns:
        ``steps``, ``threads``, ``n_envs`` and ``envs`` ({env id: per path of
            :data:`PATHS` and per learner ``fps`` and ``env_fps`` [steps/s],
            ``env_share`` and ``learner_ms`` [ms/sample], or ``skipped``}).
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
            native_ok = has_native_batch(env_id)
            cfg = C.resolve("ppo", env_id, {"n_timesteps": steps, "n_envs": n_envs})
            entry = {"n_envs": cfg["n_envs"], "n_steps": cfg["n_steps"], "learners": {}}
            for key, _, native, vec_threads in PATHS:
                if native and not native_ok:
                    entry[key] = {"skipped": "no native batch"}
                    continue
                run_dir = Path(tmp) / f"{env_id.replace('/', '_')}_{key}"
                entry[key] = _measure(
                    env_id, "ppo", dict(cfg, vec_threads=vec_threads), steps, run_dir, native
                )
                if native:
                    entry[key]["ratio"] = entry[key]["fps"] / entry["old"]["fps"]
            for i, (label, algo, over) in enumerate(learners):
                try:
                    C.algo_class(algo)
                except C.ConfigError as exc:
                    entry["learners"][label] = {"skipped": str(exc).split(";")[0]}
                    continue
                lcfg = _learner_cfg(algo, env_id, over, steps, n_envs)
                run_dir = Path(tmp) / f"{env_id.replace('/', '_')}_learner{i}"
                m = _measure(env_id, algo, lcfg, steps, run_dir, native_ok)
                m.update(
                    algo=algo,
                    path="native batch" if native_ok else "DummyVecEnv",
                    n_envs=lcfg["n_envs"],
                )
                entry["learners"][label] = m
            out["envs"][env_id] = entry
    return out


def format_bench_rl(r: dict) -> str:
    """The result of :func:`bench_rl` as two Markdown tables: the training paths,
    then the learners.

    Args:
        r: the dict of :func:`bench_rl`.

    Returns:
        The titles and the tables.
    """
    lines = [
        f"SB3 PPO training throughput, {r['steps']} steps per env and path, "
        f"{r['n_envs']} envs, torch threads {r['threads']} (env-only: the same wrapped "
        "vec env with random actions only; learner: ms per sample beyond the env, "
        "1/fps - 1/env_fps; new/old: PPO steps/s of the native batch over DummyVecEnv's)",
        "| env | path | PPO steps/s | env-only steps/s | env share of training time "
        f"| learner [ms/sample] | new/old PPO steps/s | vs {YARDSTICK} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    base = r["envs"].get(YARDSTICK, {}).get("old", {}).get("fps")
    for env_id, e in r["envs"].items():
        if "skipped" in e:
            lines.append(f"| {env_id} | | skipped: {e['skipped']} | | | | | |")
            continue
        for key, label, _, _ in PATHS:
            m = e[key]
            if "skipped" in m:
                lines.append(f"| {env_id} | {label} | skipped: {m['skipped']} | | | | | |")
                continue
            ratio = f"{m['ratio']:.2f}" if "ratio" in m else ""
            rel = f"{m['fps'] / base:.2f}" if base else "-"
            lines.append(
                f"| {env_id} | {label} | {m['fps']:.0f} | {m['env_fps']:.0f} | "
                f"{100 * m['env_share']:.0f} % | {m['learner_ms']:.3f} | {ratio} | {rel} |"
            )
    lines += [
        "",
        f"Learners, {r['steps']} timed steps each after a warm-up (off-policy: {WARMUP} "
        "steps past learning_starts; on-policy: one rollout), on each env's fastest path",
        "| env | learner | path, envs | training steps/s | env-only steps/s "
        "| env share | learner [ms/sample] |",
        "|---|---|---|---|---|---|---|",
    ]
    for env_id, e in r["envs"].items():
        for label, m in e.get("learners", {}).items():
            if "skipped" in m:
                lines.append(f"| {env_id} | {label} | skipped: {m['skipped']} | | | | |")
                continue
            lines.append(
                f"| {env_id} | {label} | {m['path']}, {m['n_envs']} | {m['fps']:.0f} | "
                f"{m['env_fps']:.0f} | {100 * m['env_share']:.0f} % | {m['learner_ms']:.3f} |"
            )
    return "\n".join(lines)

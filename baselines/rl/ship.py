"""Ship a trained agent into the repository (``train.py ship RUN_DIR --name NAME``).

Run directories live under the ignored ``runs/`` and are lost with the
machine. The agents that the documentation (docs/results.md) quotes are copied into a tracked folder
(``results/agents/<NAME>/``, as rl-baselines3-zoo ships its trained agents)
with what it takes to load and evaluate them anywhere ctrlgym is installed:

    config.yaml        the run record (algo, env, seed, hyperparameters, features, ...)
    env_spec.json      the training env as a Gymnasium EnvSpec (with the agent's wrappers)
    model.zip          the model (SB3's or SBX's zip)
    vecnormalize.pkl   observation normalisation statistics (if the run used them)
    evaluation.json    the recorded evaluation: the agent's return, success and final
                       error on each of ``episodes`` seeded episodes of its evaluation
                       task (the env's defaults, or the run's ``eval_env_kwargs``; seeds
                       ``seed`` ...), with the versions it was recorded with

Checkpoints, replay buffers, logs and monitor files stay behind. Each
shipped agent must fit in ``MAX_BYTES`` (1 MB); ``tests/test_shipped_agents.py``
loads every one and reproduces its recorded evaluation.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np

from .config import ConfigError
from .rundir import ENV_SPEC, missing_dirs, read_record, remove_empty

#: the largest shipped agent [bytes]
MAX_BYTES = 1_000_000
#: the files of a shipped agent that come from its run directory
FILES = ("config.yaml", ENV_SPEC, "model.zip", "vecnormalize.pkl")
RECORD = "evaluation.json"
#: attributes of a model that only training uses, left out of a shipped
#: model.zip: SBX keeps its actor and critics both as the policy's states and
#: as aliases on the algorithm (SB3 leaves its aliases out itself), and the
#: last rollout's observations and episode buffers
TRAINING_ONLY = (
    "actor",
    "qf",
    "vf",
    "_last_obs",
    "_last_original_obs",
    "_last_episode_starts",
    "ep_info_buffer",
    "ep_success_buffer",
)
#: the longest ``--name`` (a directory name: file systems take 255 bytes)
MAX_NAME = 100
NAME_RE = re.compile(r"[a-z0-9][a-z0-9._-]*")


def evaluate_shipped(agent_dir: Path, episodes: int, seed: int) -> dict:
    """The agent of ``agent_dir`` on ``episodes`` seeded episodes of its
    evaluation task (the env's defaults, or the run's ``eval_env_kwargs``
    where it names a task, e.g. the hexarotor's tilted attitude reference; as
    train.py's own evaluation): per-episode return, success and final error
    (the env's ``ERROR_SERIES`` key).

    Args:
        agent_dir: the shipped agent's directory (a run directory's layout).
        episodes: the number of episodes.
        seed: the first reset seed (episode i: ``seed + i``).

    Returns:
        ``{"env_id", "env_kwargs", "error_key", "episodes": [{"seed",
            "return", "success", "final_error"}, ...], "mean_return",
            "success"}``.
    """
    import gymnasium as gym

    from .agent import load_agent

    record = read_record(agent_dir)
    env_kwargs = dict(record["hyperparams"].get("eval_env_kwargs") or {})
    env = gym.make(record["env_id"], **env_kwargs)
    agent = load_agent(agent_dir, env=env)
    key = env.unwrapped.ERROR_SERIES[0]
    rows = []
    for s in range(seed, seed + episodes):
        obs, _ = env.reset(seed=s)
        total, state, done, info = 0.0, None, False, {}
        while not done:
            u, state = agent.predict(obs, state)
            obs, r, term, trunc, info = env.step(u)
            total += r
            done = term or trunc
        rows.append(
            {
                "seed": s,
                "return": float(total),
                "success": bool(info.get("is_success", False)),
                "final_error": float(info[key]) if key in info else None,
            }
        )
    env.close()
    return {
        "env_id": record["env_id"],
        "env_kwargs": env_kwargs,
        "error_key": key,
        "episodes": rows,
        "mean_return": float(np.mean([r["return"] for r in rows])),
        "success": float(np.mean([r["success"] for r in rows])),
    }


def ship(run_dir, name: str, results: str | Path = "results", episodes: int = 5, seed: int = 1000):
    """Copy the agent of ``run_dir`` to ``results/agents/<name>/`` and record
    its evaluation (module docstring); returns the shipped directory. A
    ``ConfigError`` names what is wrong (bad name, a run that is not done, no
    or a damaged model, an untrusted ``env_spec.json``, too large), raised
    before anything is written; on any failure nothing is left behind (not
    even an empty ``results/agents``).

    Args:
        run_dir: the run directory (status ``done``).
        name: the shipped agent's name (lower-case letters, digits, ``.``,
            ``_``, ``-``; at most :data:`MAX_NAME` characters).
        results: the results folder (the agent goes to ``agents/<name>``).
        episodes: the episodes of the recorded evaluation.
        seed: their first reset seed.

    Returns:
        The shipped directory (an existing one of that name is replaced).

    Raises:
        ConfigError: naming what is wrong.
        UntrustedEnvSpec: for an ``env_spec.json`` naming an entry point
            ctrlgym does not vouch for.
    """
    from .agent import read_env_spec
    from .train import versions

    run_dir = Path(run_dir)
    if not isinstance(name, str) or not NAME_RE.fullmatch(name) or len(name) > MAX_NAME:
        raise ConfigError(
            f"--name {name!r}: lower-case letters, digits, '.', '_' and '-' only "
            f"(starting with a letter or digit, at most {MAX_NAME} characters)"
        )
    record = read_record(run_dir)
    status = record.get("status", "done")  # runs recorded before status: finished
    if status != "done":
        raise ConfigError(
            f"{run_dir} is {status!r} (status in config.yaml), not 'done': only a finished, "
            f"evaluated run is shipped"
        )
    model_path = run_dir / "model.zip"
    if not model_path.exists():
        raise ConfigError(
            f"{run_dir} has no model.zip (a finished run is shipped, not a checkpoint)"
        )
    for f in FILES:
        if (run_dir / f).exists() and not (run_dir / f).is_file():
            raise ConfigError(f"{run_dir / f} is not a file")
    read_env_spec(run_dir)  # an untrusted entry point (e.g. os:system) is refused
    model = _load_model(record["algo"], model_path)
    dest = Path(results) / "agents" / name
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    created = missing_dirs(tmp)
    try:
        tmp.mkdir(parents=True)
        for f in FILES:
            if f == "model.zip":
                _save_for_inference(model, tmp / f)
            elif (run_dir / f).exists():
                shutil.copyfile(run_dir / f, tmp / f)
        size = sum(f.stat().st_size for f in tmp.iterdir())
        if size > MAX_BYTES:
            raise ConfigError(
                f"{run_dir}: the agent's files take {size:,} bytes, more than the "
                f"{MAX_BYTES:,} a shipped agent may (a smaller network?)"
            )
        result = evaluate_shipped(tmp, episodes, seed)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        remove_empty(created)
        raise
    result.update(
        source=str(run_dir),
        algo=record["algo"],
        seed=record["seed"],
        num_timesteps=record.get("num_timesteps"),
        train_seconds=record.get("train_seconds"),
        versions=versions(record["algo"]),
    )
    (tmp / RECORD).write_text(json.dumps(result, indent=1) + "\n")
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    return dest


def _load_model(algo: str, src: Path):
    """The model of ``src`` (a ``ConfigError`` naming the file if it is none of ``algo``)."""
    from .config import algo_class

    cls = algo_class(algo)
    try:
        return cls.load(src, device="cpu")
    except Exception as exc:  # any failure to read the file: it is no model of this algo
        why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        raise ConfigError(f"{src}: cannot load it as a {algo} model ({why})") from None


def _save_for_inference(model, dst: Path) -> None:
    """``model`` saved to ``dst`` without its training-only attributes
    (:data:`TRAINING_ONLY`); the learner's own ``load`` reads it and predicts
    the same actions."""
    model.save(dst, exclude=[k for k in TRAINING_ONLY if k in model.__dict__])


def shipped_agents(results: str | Path = "results") -> list[Path]:
    """The shipped agent directories under ``results/agents``, sorted.

    Args:
        results: the results folder.

    Returns:
        The directories under ``results/agents`` holding ``evaluation.json``
            (empty without the folder).
    """
    root = Path(results) / "agents"
    return sorted(p for p in root.iterdir() if (p / RECORD).exists()) if root.is_dir() else []

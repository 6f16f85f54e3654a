"""Model selection on validation episodes: keep the best policy of a run.

With ``select_best: true`` (ctrlgym.yml, or ``--set select_best=true``),
:class:`BestOnValidation` scores the deterministic policy on the same
``validation_episodes`` seeded episodes (seeds ``VALIDATION_SEED`` ...,
disjoint from the evaluation's 1000-1019 of ``train.py eval`` and the
reports) at the start of training, at every checkpoint and at the end, and
keeps the best in ``best/`` (model, normalisation statistics, ``best.json``
with every score). "Best" is the highest mean return, or with
``select_on: success`` the highest success rate (the env's own
``info["is_success"]`` at each episode's end), ties broken by the mean
return: the success rate is what the targets ask for, and a mean return
over a few episodes can be swung by one crash's cost. The run's
``model.zip`` and ``vecnormalize.pkl`` are then the best one's
(``config.yaml`` records which step, ``selected``). This is
rl-baselines3-zoo's ``best_model`` (an ``EvalCallback``) on fixed episodes,
so that scores of different steps compare the same starts. The validation
episodes are those of the env the agent is evaluated on (``eval_env_kwargs``,
by default the env's defaults), not of a shaped training env: selection
measures what the evaluation measures, on other seeds.

For a residual agent whose output layer starts at zero
(``initial_action: neutral``) the start policy *is* the analytic controller,
so the selected agent is never worse than its base on the validation
episodes; ``selected.step == 0`` says that no trained policy beat it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from .agent import learner_env
from .config import SELECT_ON
from .features import FeatureSpec
from .rundir import atomic_save, atomic_write_text

#: first seed of the validation episodes (the evaluations use 1000-1019)
VALIDATION_SEED = 5000
BEST_DIR = "best"


def validation_env(env_id: str, cfg: dict, residual: str | None):
    """The env of the validation episodes: the env the agent is evaluated on
    (``eval_env_kwargs``, none by default: the env's default task and
    reward, whatever shaping the training env has) with the agent's action
    map, residual controller and features. If that env's action Box is not
    the training env's (a training keyword that changes the action bounds),
    the training env is used instead, so that the map is the one trained.

    Args:
        env_id: the env id.
        cfg: the run's resolved config (``env_kwargs``, ``eval_env_kwargs``,
            the action map's and the features' keys).
        residual: None, or the residual controller's name.

    Returns:
        The env, wrapped as the learner sees it (:func:`~.agent.learner_env`).
    """
    train_env = gym.make(env_id, **cfg["env_kwargs"])
    env = gym.make(env_id, **(cfg.get("eval_env_kwargs") or {}))
    if env.unwrapped.action_space != train_env.unwrapped.action_space:
        env.close()
        env = train_env
    else:
        train_env.close()
    return learner_env(
        env,
        residual,
        cfg["residual_scale"],
        cfg["residual_gains"],
        cfg.get("action_interface", "direct"),
        FeatureSpec.from_config(cfg).kwargs(),
    )


def validation_episodes(model, env, seeds) -> tuple[list[float], list[bool]]:
    """Undiscounted returns [env reward units] and successes of ``model``'s
    deterministic policy on the episodes ``env.reset(seed=s)``, observations
    normalised with the training statistics as they are now (not updated).

    Args:
        model: the SB3 or SBX model.
        env: the learner's env (:func:`validation_env`).
        seeds: the episodes' reset seeds.

    Returns:
        One return per seed, and whether each episode succeeded
            (``info["is_success"]`` of its last step; False without it).
    """
    norm = model.get_vec_normalize_env()
    returns, successes = [], []
    for s in seeds:
        obs, _ = env.reset(seed=int(s))
        total, done, info = 0.0, False, {}
        while not done:
            o = norm.normalize_obs(obs) if norm is not None else obs
            a, _ = model.predict(o, deterministic=True)
            obs, r, term, trunc, info = env.step(a)
            total += float(r)
            done = term or trunc
        returns.append(total)
        successes.append(bool(info.get("is_success", False)))
    return returns, successes


def _rank(score: dict, select_on: str) -> tuple:
    """The key that selection maximises (``select_on``; module docstring)."""
    if select_on == "success":
        return (score.get("success", 0.0), score["mean_return"])
    return (score["mean_return"],)


class BestOnValidation(BaseCallback):
    """Score the policy every ``every`` env steps (and at the start and the
    end); keep the best in ``run_dir/best``. A resumed run continues the
    record of ``best/best.json``."""

    def __init__(self, run_dir: Path, env, every: int, episodes: int, select_on: str = "return"):
        super().__init__()
        if select_on not in SELECT_ON:
            raise ValueError(f"select_on must be one of {SELECT_ON}, got {select_on!r}")
        self.dir = Path(run_dir) / BEST_DIR
        self.env, self.every, self.select_on = env, every, select_on
        self.seeds = range(VALIDATION_SEED, VALIDATION_SEED + episodes)
        self.record = read_best(run_dir) or {"best": None, "history": []}

    def _score(self) -> None:
        step = int(self.model.num_timesteps)
        if any(h["step"] == step for h in self.record["history"]):
            return  # this policy was scored (a resume starts where it stopped)
        returns, successes = validation_episodes(self.model, self.env, self.seeds)
        score = {
            "step": step,
            "mean_return": float(np.mean(returns)),
            "success": float(np.mean(successes)),
        }
        self.record["history"].append(score)
        self.record["select_on"] = self.select_on
        best = self.record["best"]
        self.dir.mkdir(parents=True, exist_ok=True)
        if best is None or _rank(score, self.select_on) > _rank(best, self.select_on):
            atomic_save(self.model.save, self.dir / "model.zip")
            norm = self.model.get_vec_normalize_env()
            if norm is not None:
                atomic_save(norm.save, self.dir / "vecnormalize.pkl")
            self.record["best"] = {**score, "returns": returns, "successes": successes}
        atomic_write_text(self.dir / "best.json", json.dumps(self.record, indent=1))

    def _on_training_start(self):
        self.next = int(self.model.num_timesteps) + self.every
        self._score()

    def _on_step(self):
        if self.num_timesteps >= self.next:
            self.next += self.every
            self._score()
        return True

    def _on_training_end(self):
        self._score()


def read_best(run_dir) -> dict | None:
    """The validation record of a run, ``best/best.json``.

    Args:
        run_dir: the run directory.

    Returns:
        ``{"best": {"step", "mean_return", "success", "returns",
            "successes"} or None, "history": [{"step", "mean_return",
            "success"}, ...], "select_on"}``, or None without the file
            (records written before ``success`` was scored lack it and
            ``select_on``).
    """
    path = Path(run_dir) / BEST_DIR / "best.json"
    return json.loads(path.read_text()) if path.exists() else None


def install_best(run_dir: Path) -> dict | None:
    """Make the best policy the run's ``model.zip``/``vecnormalize.pkl``;
    returns what ``config.yaml`` records (``selected``), None without a record.

    Args:
        run_dir: the run directory.

    Returns:
        ``{"step", "validation_return", "validation_success",
            "final_step", "final_validation_return", "validation_episodes",
            "validation_seed", "select_on"}``, or None.
    """
    record = read_best(run_dir)
    if record is None or record["best"] is None:
        return None
    best, src = record["best"], Path(run_dir) / BEST_DIR
    for name in ("model.zip", "vecnormalize.pkl"):
        if (src / name).exists():
            atomic_save(lambda tmp, n=name: shutil.copyfile(src / n, tmp), Path(run_dir) / name)
    final = record["history"][-1]
    return {
        "step": best["step"],
        "validation_return": best["mean_return"],
        "validation_success": best.get("success"),
        "final_step": final["step"],
        "final_validation_return": final["mean_return"],
        "validation_episodes": len(best["returns"]),
        "validation_seed": VALIDATION_SEED,
        "select_on": record.get("select_on", "return"),
    }

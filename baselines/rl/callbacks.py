"""What runs during training: checkpoints and progress (SB3 callbacks).

``save_checkpoint`` writes model, normalisation statistics and (off-policy)
the replay buffer for the current step, then points ``latest.json`` at them
(the layout is :mod:`.rundir`'s); ``Checkpointer`` (SB3's
``CheckpointCallback``) calls it every ``checkpoint_freq`` steps,
``Progress`` (SB3's ``ProgressBarCallback``) shows a bar on a terminal and
plain lines with the mean training return every 10 % otherwise. Both count
against the step budget rounded up to whole rollouts (:func:`step_budget`),
so progress never passes 100 %.
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from stable_baselines3.common import callbacks as sb3_callbacks
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CheckpointCallback,
    ProgressBarCallback,
)
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFrequencyUnit

from .config import rounded_budget
from .rundir import atomic_save, atomic_write_text


def step_budget(model, total: int) -> tuple[int, str]:
    """(the step count ``model.learn`` ends at when asked for ``total`` steps
    in all, how its steps come): SB3 collects whole rollouts of
    ``n_envs x n_steps`` (on-policy) or ``n_envs x train_freq`` steps
    (off-policy) until ``num_timesteps >= total``, so it ends at the next
    multiple past the start; episode-unit ``train_freq`` cannot be predicted
    (counted as n_envs).

    Args:
        model: the SB3 or SBX model (its ``num_timesteps`` is the start).
        total: the requested budget [env steps].

    Returns:
        ``(rounded step count [env steps], a phrase saying how it is
            collected)``.
    """
    start, n_envs = int(model.num_timesteps), model.n_envs
    if isinstance(model, OnPolicyAlgorithm):
        chunk, how = n_envs * model.n_steps, f"whole rollouts of {n_envs} x {model.n_steps}"
    else:
        freq = model.train_freq
        k = freq.frequency if freq.unit == TrainFrequencyUnit.STEP else 1
        chunk, how = n_envs * k, f"whole collection rounds of {n_envs} envs x {k} steps"
    return rounded_budget(total, chunk, start), how


def _step_of(path: Path) -> int | None:
    m = re.fullmatch(r"step_(\d+)\.zip", path.name)
    return int(m.group(1)) if m else None


def save_checkpoint(
    model, run_dir: Path, off_policy: bool, keep: int = 2, train_seconds: float | None = None
) -> dict:
    """Write checkpoint files for the current step, then point latest.json at
    them; ``train_seconds``: the run's training time up to this step [s],
    kept in the entry so that a resume after a hard kill counts it.

    Keeps the newest ``keep`` checkpoints up to this step and deletes the
    older ones.

    Args:
        model: the SB3 or SBX model.
        run_dir: the run directory.
        off_policy: also save the replay buffer.
        keep: how many checkpoints to keep.
        train_seconds: the run's training time up to this step [s], or None.

    Returns:
        The ``latest.json`` entry written (``step``, ``model``, ``time`` and,
            as saved, ``vecnormalize``, ``replay_buffer``, ``train_seconds``).
    """
    ck = run_dir / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
    n = int(model.num_timesteps)
    entry = {"step": n, "model": f"step_{n}.zip", "time": time.time()}
    if train_seconds is not None:
        entry["train_seconds"] = float(train_seconds)
    atomic_save(model.save, ck / entry["model"])
    venv = model.get_vec_normalize_env()
    if venv is not None:
        entry["vecnormalize"] = f"step_{n}_vecnormalize.pkl"
        atomic_save(venv.save, ck / entry["vecnormalize"])
    if off_policy:
        entry["replay_buffer"] = f"step_{n}_replay_buffer.pkl"
        atomic_save(model.save_replay_buffer, ck / entry["replay_buffer"])
    atomic_write_text(ck / "latest.json", json.dumps(entry, indent=1))
    # keep the newest ``keep`` checkpoints up to this one; newer files (of a
    # damaged checkpoint a resume fell back from) stay until overwritten
    steps = sorted(s for p in ck.glob("step_*.zip") if (s := _step_of(p)) is not None and s <= n)
    for old in steps[:-keep]:
        for p in ck.glob(f"step_{old}[._]*"):
            p.unlink(missing_ok=True)
    return entry


def save_final(model, run_dir: Path) -> None:
    """``model.zip`` and ``vecnormalize.pkl`` of the run.

    Args:
        model: the SB3 or SBX model.
        run_dir: the run directory.
    """
    atomic_save(model.save, run_dir / "model.zip")
    venv = model.get_vec_normalize_env()
    if venv is not None:
        atomic_save(venv.save, run_dir / "vecnormalize.pkl")


class Checkpointer(CheckpointCallback):
    """Every ``every`` steps: model, normalisation, replay buffer, then latest.json.

    SB3's ``CheckpointCallback`` gives the schedule (``save_freq`` in
    ``env.step`` calls of the vectorised env) and the save flags; the writing
    is ours (:func:`save_checkpoint`): the library saves straight to the final
    names, so a kill mid-write would leave a truncated newest file, and it has
    neither ``latest.json`` (written last) nor pruning to the newest two.
    """

    def __init__(self, run_dir: Path, every: int, off_policy: bool, seconds_before: float = 0.0):
        super().__init__(
            save_freq=1,  # set from every and n_envs in _init_callback
            save_path=str(run_dir / "checkpoints"),
            name_prefix="step",
            save_replay_buffer=off_policy,
            save_vecnormalize=True,
        )
        self.run_dir, self.every = run_dir, every
        self.seconds_before = float(seconds_before)  # training time of earlier sessions [s]
        self._t0 = time.perf_counter()

    def _init_callback(self):
        super()._init_callback()
        self._t0 = time.perf_counter()
        # every `every` env steps: the first env.step call at or past it
        self.save_freq = max(math.ceil(self.every / self.training_env.num_envs), 1)

    def _on_step(self):
        if self.n_calls % self.save_freq == 0:
            seconds = self.seconds_before + time.perf_counter() - self._t0
            save_checkpoint(
                self.model, self.run_dir, self.save_replay_buffer, train_seconds=seconds
            )
        return True


class Progress(ProgressBarCallback):
    """SB3's progress bar (tqdm.rich) on a terminal; plain lines with the mean
    training return every 10 % when stdout is not one (a rich bar draws
    nothing there until it ends).

    ``total`` is the rounded budget (:func:`step_budget`): the library's bar
    would count to the requested one and pass 100 %.
    """

    def __init__(self, total: int):
        BaseCallback.__init__(self)  # ProgressBarCallback's only checks for tqdm and rich
        self.total = total
        self.pbar = None
        self.t0 = time.perf_counter()
        self.start = 0
        self.next_line = 0

    def _mean_return(self):
        buf = self.model.ep_info_buffer
        if not buf:
            return "- (no episode finished yet)"
        return f"{float(np.mean([e['r'] for e in buf])):.4g}"

    def _on_training_start(self):
        self.t0 = time.perf_counter()
        self.start = self.num_timesteps
        if sys.stdout.isatty() and sb3_callbacks.tqdm is not None:
            with warnings.catch_warnings():  # tqdm.rich: "rich is experimental/alpha"
                warnings.simplefilter("ignore")
                self.pbar = sb3_callbacks.tqdm(total=self.total - self.num_timesteps)
        self.tenth = 10 * self.num_timesteps // max(self.total, 1)  # tenths already done
        self.next_line = self._line_at(self.tenth + 1)

    def _line_at(self, tenth: int) -> int:
        """The step of the plain line at ``tenth`` tenths (the last one at the total)."""
        return -(-tenth * self.total // 10)

    def _on_step(self):
        n, total = self.num_timesteps, self.total
        if self.pbar is not None:
            super()._on_step()
            if n % 1000 < self.training_env.num_envs:
                self.pbar.set_description(f"mean return {self._mean_return()}")
        elif n >= self.next_line:
            rate = (n - self.start) / max(time.perf_counter() - self.t0, 1e-9)
            print(
                f"  step {n}/{total} ({100 * n / total:.0f} %), mean return "
                f"{self._mean_return()}, {rate:.0f} steps/s",
                file=sys.stderr,
                flush=True,
            )
            while self.next_line <= n:
                self.tenth += 1
                self.next_line = self._line_at(self.tenth + 1)
        return True

    def _on_training_end(self):
        if self.pbar is not None:
            super()._on_training_end()


def callbacks(
    run_dir: Path,
    total: int,
    every: int,
    off_policy: bool,
    progress: bool,
    seconds_before: float = 0.0,
) -> list:
    """The callbacks of a training run (``total``: the rounded step budget;
    ``seconds_before``: its training time before this session [s]).

    Args:
        run_dir: the run directory.
        total: the rounded step budget [env steps].
        every: env steps between checkpoints.
        off_policy: the checkpoints include the replay buffer.
        progress: add the :class:`Progress` display.
        seconds_before: training time of earlier sessions [s].

    Returns:
        ``[Checkpointer]``, plus ``Progress`` with ``progress``.
    """
    cbs = [Checkpointer(run_dir, every, off_policy, seconds_before)]
    if progress:
        cbs.append(Progress(total))
    return cbs

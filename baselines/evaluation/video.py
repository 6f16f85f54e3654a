"""One episode of a policy as an MP4 (Gymnasium's ``RecordVideo``, offscreen EGL)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import gymnasium as gym
from gymnasium.wrappers import RecordVideo

from ..rollout import rollout

#: without a known episode length, a progress line every this many frames
FRAMES_PER_LINE = 100


def safe_name(spec: str) -> str:
    """A file-name-safe version of a policy spec.

    Args:
        spec: the policy spec.

    Returns:
        Letters, digits, ``-`` and ``_`` only (the others ``_``), stripped of
            leading and trailing ``_``, at most 60 characters.
    """
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in spec).strip("_")[:60]


def episode_steps(env) -> int | None:
    """The steps of a full episode of ``env``: its ``episode_seconds`` over
    its ``action_dt`` (ctrlgym's envs), else its ``max_episode_steps``, else
    None (unknown).

    Args:
        env: the env (wrapped or not).

    Returns:
        The number of steps, or None.
    """
    base = env.unwrapped
    seconds, dt = getattr(base, "episode_seconds", None), getattr(base, "action_dt", None)
    if seconds and dt:
        return max(round(seconds / dt), 1)
    return getattr(env.spec, "max_episode_steps", None) if env.spec else None


def record_video(env_id, env_kwargs, spec, policy, seed, folder: Path, progress=None) -> str:
    """The episode of ``policy`` reset with ``seed``, recorded to
    ``folder/<spec>-episode-0.mp4`` at ``1/action_dt`` frames per second;
    ``progress(message)`` is told every tenth of the episode's frames (every
    :data:`FRAMES_PER_LINE` when its length is unknown) and before the
    encoding.

    Args:
        env_id: the registered env id.
        env_kwargs: the env's keywords.
        spec: the policy spec (the file name is its :func:`safe_name`).
        policy: the policy.
        seed: the episode's reset seed.
        folder: the output directory.
        progress: called with a message, or None.

    Returns:
        The MP4 file's path.
    """
    name = safe_name(spec)
    env = gym.make(env_id, render_mode="rgb_array", **env_kwargs)
    total = episode_steps(env)
    every = math.ceil(total / 10) if total else FRAMES_PER_LINE
    of = f"/{total}" if total else ""
    with warnings.catch_warnings():  # one folder for all policies: not an overwrite
        warnings.filterwarnings("ignore", message=".*Overwriting existing videos.*")
        env = RecordVideo(
            env,
            str(folder),
            name_prefix=name,
            episode_trigger=lambda i: i == 0,
            disable_logger=True,
        )

    def on_step(step):
        if progress and step.index and step.index % every == 0:
            progress(f"{spec}: video frame {step.index}{of}")

    try:
        trace = rollout(env, policy, seed=seed, on_step=on_step)
        if progress:
            progress(f"{spec}: encoding {trace.steps + 1} frames")
    finally:
        env.close()
    return str(folder / f"{name}-episode-0.mp4")

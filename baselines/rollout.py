"""The one episode loop of ``ctrlgym.baselines``: evaluation, experiments, soak.

:func:`rollout` runs a policy on an env and returns a :class:`Trace`::

    trace = rollout(env, policy, seed=0, record=("q", "task_error"))
    trace.obs        # (N+1, obs_dim): the start observation, then one per step
    trace.actions    # (N, act_dim) float: the action given at each step
    trace.rewards    # (N,)
    trace["q"]       # an observation slice (env.unwrapped.obs_slices), (N+1, k)
    trace["task_error"]  # a recorded info key, (N+1, ...): start info, then each step's

The policy is anything with SB3's ``predict(observation, state=None,
episode_start=None, deterministic=...) -> (action, state)`` (the analytic
controllers, a loaded agent, an SB3 model). Its state is handled as SB3's
``evaluate_policy`` does: ``None`` at the start, then whatever the policy
returned, with ``episode_start`` true only for the first action.

Recording costs one list append per recorded value and step (observations
and recorded arrays are copied, nothing else is); a caller that needs more
(e.g. ``env.unwrapped.data``) records it in ``on_step``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np


class Step(NamedTuple):
    """What ``on_step`` sees: after the start ``index`` is 0 (``action`` and
    ``reward`` None), then the number of steps taken."""

    index: int
    obs: Any
    action: Any
    reward: Any
    terminated: bool
    truncated: bool
    info: dict


@dataclasses.dataclass
class Trace:
    """One rollout (see the module docstring). ``info`` holds the recorded
    info keys; ``final_info`` is the last ``info`` (the start's if no step
    was taken); ``state`` the policy's state after its last action."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    info: dict[str, np.ndarray]
    final_info: dict
    terminated: bool
    truncated: bool
    state: Any
    obs_slices: dict

    @property
    def steps(self) -> int:
        return len(self.rewards)

    @property
    def done(self) -> bool:
        """The episode ended (terminated or truncated)."""
        return self.terminated or self.truncated

    @property
    def success(self) -> bool:
        """``info["is_success"]`` at the end of the episode (False if it did not end)."""
        return bool(self.final_info.get("is_success", False))

    def slice(self, name: str) -> np.ndarray:
        """The observation slice ``name``, (N+1, k).

        Args:
            name: a key of ``obs_slices``.

        Returns:
            ``obs[:, obs_slices[name]]``, shape (N+1, k).

        Raises:
            KeyError: the env has no observation slice ``name``.
        """
        return self.obs[:, self.obs_slices[name]]

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.info:
            return self.info[name]
        if name in self.obs_slices:
            return self.slice(name)
        raise KeyError(
            f"{name!r} was not recorded (not asked for, or not in the start info); "
            f"recorded info keys: {sorted(self.info)}, observation slices: "
            f"{sorted(self.obs_slices)}"
        )


class Constant:
    """A policy that always gives ``action`` (e.g. zero torque)."""

    name = "constant"

    def __init__(self, action):
        self.action = np.asarray(action, dtype=float)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's ``predict``: the constant action, whatever the observation.

        Args:
            observation: ignored.
            state: the policy state, returned as it is.
            episode_start: ignored.
            deterministic: ignored.

        Returns:
            A copy of ``action`` and ``state``.
        """
        return self.action.copy(), state


def rollout(
    env,
    policy,
    *,
    seed=None,
    options=None,
    start=None,
    max_steps=None,
    record=(),
    on_step=None,
    deterministic=True,
) -> Trace:
    """Run ``policy`` on ``env`` until the episode ends or ``max_steps`` steps.

    Observation slices need no recording (``trace[name]``; an info key of the
    same name wins, :meth:`Trace.slice` reads the slice).

    Args:
        env: the Gymnasium env (``env.unwrapped.obs_slices``, if any, names the
            observation slices).
        policy: anything with SB3's ``predict`` (module docstring).
        seed: the seed of ``env.reset``.
        options: the options of ``env.reset``.
        start: ``(obs, info)`` to continue from that observation instead of
            resetting (the policy's state starts fresh, as at an episode start).
        max_steps: the most steps to take (None: until the episode ends).
        record: info keys to keep, read from the start info and every step's (a
            key the start info lacks is not recorded: ``trace[key]`` then raises
            ``KeyError``).
        on_step: ``on_step(step: Step)`` is called after the start and after every
            step; returning True ends the rollout there.
        deterministic: passed to ``policy.predict``.

    Returns:
        The rollout's :class:`Trace`.
    """
    if start is None:
        obs, info = env.reset(seed=seed, options=options)
    else:
        obs, info = start
    slices = dict(getattr(env.unwrapped, "obs_slices", {}) or {})
    keys = [k for k in dict.fromkeys(record) if k in info]
    obs_rows = [np.array(obs)]
    actions, rewards = [], []
    rows = [(k, [_copy(info[k])]) for k in keys]
    stop = on_step is not None and on_step(Step(0, obs, None, None, False, False, info))
    predict, step, ndarray = policy.predict, env.step, np.ndarray
    first, later = np.ones(1, dtype=bool), np.zeros(1, dtype=bool)
    state, episode_start = None, first
    terminated = truncated = False
    n = 0
    while not stop and (max_steps is None or n < max_steps):
        action, state = predict(
            obs, state=state, episode_start=episode_start, deterministic=deterministic
        )
        episode_start = later
        obs, reward, terminated, truncated, info = step(action)
        n += 1
        # copies of what is kept (an env or policy may reuse its buffers)
        obs_rows.append(obs.copy() if type(obs) is ndarray else np.array(obs))
        actions.append(
            action.copy()
            if type(action) is ndarray and action.dtype == np.float64
            else np.array(action, dtype=float)
        )
        rewards.append(reward)
        for k, row in rows:
            v = info[k]
            row.append(v.copy() if type(v) is ndarray else v)
        if on_step is not None and on_step(
            Step(n, obs, action, reward, terminated, truncated, info)
        ):
            break
        if terminated or truncated:
            break
    act_shape = getattr(env.unwrapped.action_space, "shape", None) or ()
    return Trace(
        obs=np.array(obs_rows),
        actions=np.array(actions) if actions else np.zeros((0,) + tuple(act_shape)),
        rewards=np.array(rewards, dtype=float),
        info={k: np.array(v) for k, v in rows},
        final_info=info,
        terminated=bool(terminated),
        truncated=bool(truncated),
        state=state,
        obs_slices=slices,
    )


def _copy(value):
    return value.copy() if isinstance(value, np.ndarray) else value

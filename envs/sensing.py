"""Sensor noise and actuation delay: the two pieces every env can put between
the agent and the plant (the keywords ``obs_noise`` and ``action_delay``).

Each is a small object the env owns (``env.noise``, ``env.delay``; ``None``
when off) with its episode state in public attributes, so that the native
vector envs (on :mod:`ctrlgym.envs.vector.base`) batch exactly what a single env
does.

- :class:`ObservationNoise`: at every reset a table of Gaussian noise,
  one row per step of the episode, is drawn from a child generator of the
  env's (``np_random.spawn``; the start states and in-episode draws are those
  of the noise-free env); step k's observation is the true one plus row k,
  clipped to the observation space. The rewards, termination, success and
  ``info`` are computed from the true state.
- :class:`ActionDelay`: a queue of the last k actions; the action applied is
  the one received k steps earlier, the neutral action for the first k
  steps of an episode.
"""

from __future__ import annotations

import numpy as np

#: Most noise entries an episode may draw (20e6 float64: 160 MB)
MAX_NOISE_TABLE = 20_000_000


class ObservationNoise:
    """``obs_noise={slice: std}``: one standard deviation per observation
    entry (``sigma``, from the slices' names; ``std`` one value or one per
    entry), and the episode's noise table (``table``, ``max_steps + 1`` rows;
    ``None`` before the first reset). ``episode`` describes the episode's
    length for the refusal of a table too large."""

    def __init__(
        self, env_id: str, spec: dict, slices: dict, obs_dim: int, max_steps: int, episode: str
    ):
        sigma = np.zeros(obs_dim)
        for key, std in spec.items():
            if key not in slices:
                raise ValueError(
                    f"{env_id}: obs_noise names the slice {key!r}, which the observation "
                    f"does not have; its slices: {list(slices)}"
                )
            sl = slices[key]
            n = len(range(*sl.indices(obs_dim)))
            if isinstance(std, tuple) and len(std) != n:
                raise ValueError(
                    f"{env_id}: obs_noise[{key!r}] needs one standard deviation or {n} "
                    f"(the slice's entries), got {len(std)}"
                )
            sigma[sl] = std
        entries = (max_steps + 1) * obs_dim
        if entries > MAX_NOISE_TABLE:
            raise ValueError(
                f"{env_id}: obs_noise draws the episode's noise at reset, {entries:.3g} "
                f"numbers for {episode}; at most {MAX_NOISE_TABLE:.0e} (160 MB): shorten the "
                "episode"
            )
        self.sigma = sigma
        self.rows = max_steps + 1
        self.table: np.ndarray | None = None

    def new_episode(self, rng: np.random.Generator) -> None:
        """Draw the episode's table from ``rng`` (the env's child generator).

        Args:
            rng: the numpy ``Generator`` to draw from.
        """
        self.table = rng.standard_normal((self.rows, self.sigma.size))
        self.table *= self.sigma

    def apply(self, obs: np.ndarray, step: int, space) -> np.ndarray:
        """``obs`` plus row ``step`` of the table, clipped to ``space``.

        Args:
            obs: the true observation ``(obs_dim,)``.
            step: the env's step count (row ``step`` of the table).
            space: the observation space (a ``Box``).

        Returns:
            The noisy observation, a new array.
        """
        noisy = obs + self.table[step % self.rows]
        return np.minimum(np.maximum(noisy, space.low), space.high)


class ActionDelay:
    """``action_delay=k``: the queue ``buffer`` (k rows), filled with the
    env's neutral action at every episode start (the task's: for the
    quadrotor the nominal vehicle's hover thrust, also when ``randomize``
    draws another mass)."""

    def __init__(self, k: int, neutral: np.ndarray):
        self.k = int(k)
        self.new_episode(neutral)

    def new_episode(self, neutral: np.ndarray) -> None:
        """Fill the queue with the neutral action (the start of an episode).

        Args:
            neutral: the env's neutral action
                (:meth:`ctrlgym.envs.base.MujocoControlEnv.neutral_action`).
        """
        self.buffer = np.tile(neutral, (self.k, 1))

    def push(self, action: np.ndarray, step: int) -> np.ndarray:
        """Queue ``action`` (received at ``step``); return the action
        received k steps earlier.

        Args:
            action: the action received ``(n,)``.
            step: the env's step count (the queue's slot is ``step % k``).

        Returns:
            The action to apply, a copy.
        """
        slot = step % self.k
        applied = self.buffer[slot].copy()
        self.buffer[slot] = action
        return applied

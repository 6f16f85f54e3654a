"""Learner-side observation features: what an agent sees beyond the env's observation.

The env's observation is the state a controller needs. A feed-forward policy
has no memory, so it cannot integrate an error (the steady offset that a
constant model error leaves) nor infer a lag or a disturbance from how the
plant answered its last actions. The learned controllers that work on real
vehicles add such memory to the observation (Eschmann, Albani & Loianno,
"Learning to Fly in Seconds", IEEE RA-L 2024: the last 32 actions), and an
integral is the theory's own remedy for a steady offset. These features
are part of the agent, like
the action map (:mod:`.agent`): the env is unchanged, the analytic
controllers never see them, and a run directory records them
(``config.yaml`` and ``env_spec.json``).

The augmented observation of step t, in this order (docs/theory.md §6):

    x_t = [ o_t,  o_{t-1} .. o_{t-H},  a_{t-1} .. a_{t-K},  I_t,  p_t ]

- ``o_t``: the env's observation;
- ``obs_history`` H: the H previous observations (zeros before the episode's
  first);
- ``action_history`` K: the K previous learner actions a in [-1, 1]^k
  (clipped, as the action map applies them; zeros before the first);
- ``error_integral``: I_t = clip(I_{t-1} + Δt e(o_t), -L, L), I_0 = 0, with
  e(o) the env's tracking error (its ``ERROR_SLICES``: each entry an
  observation slice, or a slice minus another), Δt = ``action_dt`` [s] and
  L = ``integral_limit`` [error unit x s] (clamping anti-windup);
- ``privileged`` (``asymmetric_critic``): the env's ``privileged_state()``
  (its plant's parameters, disturbances, rotor states); only a critic reads
  it (:mod:`.policies` masks it out of the actor), and an agent evaluated
  without the env's privileged state gets zeros there, which changes no
  action.

:class:`FeatureMap` holds this arithmetic once, on one observation or a batch
of rows, with its state in a :class:`FeatureState`; :class:`LearnerFeatures`
(a Gymnasium wrapper, recorded in ``env_spec.json``) and
:class:`~.vec.BatchLearnerFeatures` (an SB3 ``VecEnvWrapper`` over the
native batch) apply it in training, and :class:`~.agent.AgentPolicy` in
evaluation, so every path computes the same numbers. This module imports
neither SB3 nor torch (the light modules of ``train.py eval`` use it).
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np

#: the keys of a run's config that define the features (config.py validates them)
FEATURE_KEYS = ("action_history", "obs_history", "error_integral", "integral_limit")


def error_slices(env) -> tuple[tuple[slice, slice | None], ...]:
    """The tracking error of ``env`` as (slice, minus slice or None) pairs of
    its observation: its ``ERROR_SLICES`` (names of ``obs_slices``).

    Args:
        env: the env (wrapped or not).

    Returns:
        One ``(slice, slice or None)`` per entry of ``ERROR_SLICES``.

    Raises:
        ValueError: if the env declares no ``ERROR_SLICES``.
    """
    base = env.unwrapped
    names = getattr(base, "ERROR_SLICES", None)
    if not names:
        raise ValueError(
            f"error_integral: {getattr(base, 'env_id', type(base).__name__)} declares no "
            "tracking error (ERROR_SLICES)"
        )
    s = base.obs_slices
    return tuple((s[a], None if b is None else s[b]) for a, b in names)


@dataclasses.dataclass(frozen=True)
class FeatureSpec:
    """Which features an agent sees (module docstring); all off by default."""

    action_history: int = 0
    obs_history: int = 0
    error_integral: bool = False
    integral_limit: float = 1.0
    privileged: bool = False

    @classmethod
    def from_config(cls, cfg: dict) -> FeatureSpec:
        """The features of a run's config (``asymmetric_critic`` is ``privileged``).

        Args:
            cfg: a resolved config or a run's ``hyperparams`` (missing keys: off).

        Returns:
            The feature spec.
        """
        return cls(
            action_history=int(cfg.get("action_history", 0)),
            obs_history=int(cfg.get("obs_history", 0)),
            error_integral=bool(cfg.get("error_integral", False)),
            integral_limit=float(cfg.get("integral_limit", 1.0)),
            privileged=bool(cfg.get("asymmetric_critic", False)),
        )

    @property
    def any(self) -> bool:
        return bool(
            self.action_history or self.obs_history or self.error_integral or self.privileged
        )

    def kwargs(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class FeatureState:
    """The per-env memory of the features, rows = envs: previous observations
    (N, H, n_obs), previous actions (N, K, k), the error integral (N, n_e),
    and whether a row has started its episode (``started``: False until the
    first observation of an episode has been seen)."""

    obs: np.ndarray
    actions: np.ndarray
    integral: np.ndarray
    last_obs: np.ndarray
    started: np.ndarray


class FeatureMap:
    """The features of one env (module docstring), on rows of observations.

    ``env``: the env the agent acts on (its observation layout, ``action_dt``,
    ``ERROR_SLICES``, ``privileged_state()`` size); ``n_actions``: the
    learner's action size k.
    """

    def __init__(self, env, spec: FeatureSpec, n_actions: int):
        self.spec = spec
        base = env.unwrapped
        self.n_obs = int(base.observation_space.shape[0])
        self.n_actions = int(n_actions)
        self.dt = float(base.action_dt)
        self.errors = error_slices(env) if spec.error_integral else ()
        self.n_error = sum(a.stop - a.start for a, _ in self.errors)
        if spec.privileged:
            if not hasattr(base, "privileged_state"):
                raise ValueError(
                    f"asymmetric_critic: {getattr(base, 'env_id', type(base).__name__)} has no "
                    "privileged_state()"
                )
            self.n_privileged = int(np.asarray(base.privileged_state()).shape[0])
        else:
            self.n_privileged = 0
        H, K = spec.obs_history, spec.action_history
        #: layout of the augmented observation: name -> slice
        self.slices: dict[str, slice] = {}
        i = 0
        for name, n in (
            ("obs", self.n_obs),
            ("obs_history", H * self.n_obs),
            ("action_history", K * self.n_actions),
            ("error_integral", self.n_error),
            ("privileged", self.n_privileged),
        ):
            self.slices[name] = slice(i, i + n)
            i += n
        self.dim = i
        #: the entries an actor may read (all but the privileged ones)
        self.actor_dim = self.slices["privileged"].start

    def observation_space(self, space: gym.spaces.Box) -> gym.spaces.Box:
        """The augmented observation's Box, of ``space``'s dtype: the env's
        bounds, [-1, 1] for actions, ±L for the integral, unbounded else.

        Args:
            space: the env's observation Box.

        Returns:
            The Box ``(dim,)`` of the augmented observation.
        """
        low = np.full(self.dim, -np.inf)
        high = np.full(self.dim, np.inf)
        o, s = self.slices["obs"], self.slices
        low[o], high[o] = space.low, space.high
        H = self.spec.obs_history
        low[s["obs_history"]] = np.tile(np.minimum(space.low, 0.0), H)
        high[s["obs_history"]] = np.tile(np.maximum(space.high, 0.0), H)
        low[s["action_history"]], high[s["action_history"]] = -1.0, 1.0
        L = self.spec.integral_limit
        low[s["error_integral"]], high[s["error_integral"]] = -L, L
        return gym.spaces.Box(low.astype(space.dtype), high.astype(space.dtype), dtype=space.dtype)

    def initial_state(self, n: int) -> FeatureState:
        """The memories of ``n`` envs before any observation (all zero, no row
        started).

        Args:
            n: the number of envs (rows).

        Returns:
            A new :class:`FeatureState`.
        """
        return FeatureState(
            obs=np.zeros((n, self.spec.obs_history, self.n_obs)),
            actions=np.zeros((n, self.spec.action_history, self.n_actions)),
            integral=np.zeros((n, self.n_error)),
            last_obs=np.zeros((n, self.n_obs)),
            started=np.zeros(n, bool),
        )

    def error(self, obs: np.ndarray) -> np.ndarray:
        """e(o) of rows ``obs`` (N, n_obs) -> (N, n_e).

        Args:
            obs: observations ``(N, n_obs)``.

        Returns:
            The tracking errors ``(N, n_e)`` (``(N, 0)`` without error slices).
        """
        parts = [obs[:, a] if b is None else obs[:, a] - obs[:, b] for a, b in self.errors]
        return np.concatenate(parts, axis=1) if parts else np.zeros((obs.shape[0], 0))

    def observe(
        self,
        state: FeatureState,
        obs: np.ndarray,
        episode_start: np.ndarray,
        previous_action: np.ndarray | None,
        privileged: np.ndarray | None = None,
    ) -> np.ndarray:
        """The augmented observations (N, dim) of rows ``obs`` (N, n_obs), and
        ``state`` advanced in place: rows with ``episode_start`` start afresh
        (zero memories, I_0 = 0); the others push their last observation and
        ``previous_action`` (N, k; the action taken since) into the histories
        and integrate the error of ``obs``. ``privileged`` (N, n_p): the
        env's privileged state, zeros when None.

        Args:
            state: the memories (modified in place).
            obs: the observations ``(N, n_obs)``.
            episode_start: ``(N,)`` bools; true rows start afresh (also rows not
                started yet).
            previous_action: the learner actions ``(N, k)`` taken since the last
                call (may be None when every row starts).
            privileged: the privileged states ``(N, n_p)``, or None (zeros).

        Returns:
            The augmented observations ``(N, dim)``, float64.
        """
        obs = np.asarray(obs, dtype=np.float64)
        start = np.asarray(episode_start, dtype=bool) | ~state.started
        go = ~start
        spec = self.spec
        if go.any():
            rows = np.flatnonzero(go)
            if spec.obs_history:
                state.obs[rows, 1:] = state.obs[rows, :-1]
                state.obs[rows, 0] = state.last_obs[rows]
            if spec.action_history:
                a = np.clip(np.asarray(previous_action, dtype=np.float64)[rows], -1.0, 1.0)
                state.actions[rows, 1:] = state.actions[rows, :-1]
                state.actions[rows, 0] = a
            if self.n_error:
                L = spec.integral_limit
                step = state.integral[rows] + self.dt * self.error(obs[rows])
                state.integral[rows] = np.minimum(np.maximum(step, -L), L)
        if start.any():
            rows = np.flatnonzero(start)
            state.obs[rows] = 0.0
            state.actions[rows] = 0.0
            state.integral[rows] = 0.0
            state.started[rows] = True
        state.last_obs[:] = obs
        n = obs.shape[0]
        parts = [
            obs,
            state.obs.reshape(n, -1),
            state.actions.reshape(n, -1),
            state.integral,
        ]
        if self.n_privileged:
            parts.append(
                np.zeros((n, self.n_privileged))
                if privileged is None
                else np.asarray(privileged, dtype=np.float64).reshape(n, self.n_privileged)
            )
        return np.concatenate(parts, axis=1)


class LearnerFeatures(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The features (module docstring) on one env: wraps the learner's env
    (``LearnerAction``'s), so the actions it records are the learner's
    [-1, 1] ones. Recorded in ``env.spec.additional_wrappers``, so
    ``gym.make(spec)`` of a run's ``env_spec.json`` rebuilds it."""

    def __init__(
        self,
        env,
        action_history: int = 0,
        obs_history: int = 0,
        error_integral: bool = False,
        integral_limit: float = 1.0,
        privileged: bool = False,
    ):
        spec = FeatureSpec(
            int(action_history),
            int(obs_history),
            bool(error_integral),
            float(integral_limit),
            bool(privileged),
        )
        gym.utils.RecordConstructorArgs.__init__(self, **spec.kwargs())
        gym.Wrapper.__init__(self, env)
        self.features = FeatureMap(env, spec, env.action_space.shape[0])
        self.observation_space = self.features.observation_space(env.observation_space)
        self._state = self.features.initial_state(1)
        self._dtype = env.observation_space.dtype

    def _privileged(self):
        if not self.features.n_privileged:
            return None
        return self.env.unwrapped.privileged_state()[None]

    def _augment(self, obs, start: bool, action) -> np.ndarray:
        x = self.features.observe(
            self._state,
            np.asarray(obs, dtype=np.float64)[None],
            np.array([start]),
            None if action is None else np.asarray(action, dtype=np.float64).reshape(1, -1),
            self._privileged(),
        )
        return x[0].astype(self._dtype, copy=False)

    def reset(self, **kwargs):
        """Reset the env and the memories.

        Args:
            **kwargs: ``seed``, ``options``: passed to the env's ``reset``.

        Returns:
            ``(augmented obs, info)``.
        """
        obs, info = self.env.reset(**kwargs)
        return self._augment(obs, True, None), info

    def step(self, action):
        """One env step; the action enters the action history.

        Args:
            action: the learner's action in [-1, 1]^k.

        Returns:
            ``(augmented obs, reward, terminated, truncated, info)``.
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._augment(obs, False, action), reward, terminated, truncated, info

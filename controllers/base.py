"""The policy protocol shared by every analytic controller.

Every policy answers SB3's ``PolicyPredictor`` call::

    predict(observation, state=None, episode_start=None, deterministic=True)
        -> (action, state)

- ``observation`` is one observation ``(obs_dim,)`` or a batch
  ``(n_envs, obs_dim)``; the action has the same leading shape.
- ``state`` holds the per-env internal state (integrators, filters, time) as
  an array ``(n_envs, state_dim)`` (``(state_dim,)`` for a single
  observation); it is ``None`` for stateless policies. Rows where
  ``episode_start`` is true are reset before acting.
- Actions are in the env's physical units, clipped to its action space.

Model-based policies compile their own nominal copy of the env's MJCF
(``env.unwrapped.mjcf``) and never touch the env's ``MjData``; ``perturb``
scales fields of that copy (e.g. ``{"body_mass": 1.1}``) to study model error.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from ..envs.options import is_real


class Policy:
    """Base class: subclasses set ``name`` and ``Gains`` and implement
    :meth:`_act` (and :meth:`_initial_state` if they keep state)."""

    name = "policy"
    Gains = None  # a frozen dataclass type, or None for a gain-free policy
    state_dim = 0

    def __init__(self, env, gains=None):
        base = env.unwrapped
        self.env_id = getattr(base, "env_id", type(base).__name__)
        self.action_space = base.action_space
        self.observation_space = base.observation_space
        self.obs_slices = dict(getattr(base, "obs_slices", {}))
        self.action_dt = float(getattr(base, "action_dt", 0.0))
        self.gains = gains

    # --- the protocol -----------------------------------------------------

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's ``PolicyPredictor.predict``: the clipped action for one
        observation or a batch (module docstring).

        Args:
            observation: one observation ``(obs_dim,)`` or a batch
                ``(n_envs, obs_dim)``, in the env's units.
            state: the per-env internal state, ``(state_dim,)`` or
                ``(n_envs, state_dim)`` (copied, never modified); None: the
                initial state. Ignored by stateless policies.
            episode_start: one bool per observation (or None); rows where it is
                true start from the initial state.
            deterministic: unused (the policies are deterministic); kept for
                SB3's signature.

        Returns:
            ``(action, state)``: the action ``(act_dim,)`` or ``(n_envs, act_dim)``
                clipped to the action space, and the new state (None for a stateless
                policy).

        Raises:
            ValueError: if the observation, ``state`` or ``episode_start`` has the
                wrong shape (the message names the shapes).
        """
        obs = np.asarray(observation, dtype=np.float64)
        dim = self.observation_space.shape[0]
        if obs.ndim not in (1, 2) or obs.shape[-1] != dim:
            raise ValueError(
                f"{self.name}: observation must have shape ({dim},) or (n_envs, {dim}) "
                f"for {self.env_id}, got {obs.shape}"
            )
        single = obs.ndim == 1
        batch = obs[None, :] if single else obs
        k = batch.shape[0]
        st = self._state_in(state, k, single)
        if episode_start is not None and st is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.size != k:
                raise ValueError(
                    f"{self.name}: episode_start has {starts.size} entries for {k} observations"
                )
            st[starts] = self._initial_state(int(starts.sum()))
        actions, st = self._act(batch, st)
        actions = np.clip(actions, self.action_space.low, self.action_space.high)
        if single:
            return actions[0], (None if st is None else st[0])
        return actions, st

    def _state_in(self, state, k, single):
        if self.state_dim == 0:
            return None
        if state is None:
            return self._initial_state(k)
        st = np.array(state, dtype=np.float64)  # a copy: the caller's is untouched
        st = st.reshape(1, -1) if single else st
        if st.shape != (k, self.state_dim):
            raise ValueError(
                f"{self.name}: state must have shape {(self.state_dim,) if single else (k, self.state_dim)}, "
                f"got {np.shape(state)}"
            )
        return st

    def _initial_state(self, k: int) -> np.ndarray:
        return np.zeros((k, self.state_dim))

    def _act(self, obs: np.ndarray, state):
        """(n_envs, obs_dim) observations -> ((n_envs, act_dim) actions, state)."""
        raise NotImplementedError

    def __repr__(self):
        return f"{type(self).__name__}({self.gains!r})"


class ZeroPolicy(Policy):
    """The zero action (tau_null = 0 on the arm, tau_m = 0 on the FJR): the
    uncontrolled plant, every env's reference point."""

    name = "zero"

    def _act(self, obs, state):
        return np.zeros((obs.shape[0],) + self.action_space.shape), state


class ModelBasedPolicy(Policy):
    """A policy with its own nominal MuJoCo model compiled from the env's MJCF."""

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, gains)
        self.model = mujoco.MjModel.from_xml_string(env.unwrapped.mjcf)
        for field, scale in dict(perturb or {}).items():
            target = getattr(self.model, field, None)
            if not isinstance(target, np.ndarray) or target.dtype != np.float64:
                raise ValueError(f"{self.name}: perturb: {field!r} is not a float field of MjModel")
            if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
                raise ValueError(
                    f"{self.name}: perturb[{field!r}] must be a positive scale, got {scale!r}"
                )
            target *= scale
        self.perturb = dict(perturb or {})
        self.data = mujoco.MjData(self.model)


def make_gains(policy_cls, name: str, gains: dict):
    """Build ``policy_cls.Gains(**gains)`` with errors that name the bad key.

    Args:
        policy_cls: the policy class (a :class:`Policy` subclass).
        name: the policy's name, for the error messages.
        gains: gain name -> value (the fields of ``policy_cls.Gains``).

    Returns:
        The frozen ``Gains`` instance, or None for a gain-free policy.

    Raises:
        ValueError: if a gain is unknown (the known ones are listed with their
            units) or fails its check (:func:`validate_gains`), or if ``gains``
            is not empty for a gain-free policy.
    """
    cls = policy_cls.Gains
    if cls is None:
        if gains:
            raise ValueError(f"policy {name!r} takes no gains, got {sorted(gains)}")
        return None
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(gains) - set(fields)
    if unknown:
        raise ValueError(
            f"policy {name!r}: unknown gain(s) {sorted(unknown)}; known: "
            + ", ".join(f"{k} [{f.metadata.get('unit', '-')}]" for k, f in fields.items())
        )
    return cls(**gains)


def gain(default, unit: str, doc: str = "", check=None):
    """A dataclass field for a gain, with its unit (and doc) as metadata.

    ``check(value) -> (ok, what it must be)``: one of :func:`positive`,
    :func:`nonneg` (the default), :func:`flag`, :func:`choice` or a policy's own.

    Args:
        default: the gain's default value.
        unit: its unit, e.g. ``"N m/rad"`` (``"-"`` when dimensionless).
        doc: one line on what it is.
        check: the value check ``check(value) -> (ok, what it must be)``;
            None: :func:`nonneg`.

    Returns:
        A ``dataclasses.field`` with ``unit``, ``doc`` and ``check`` in its
            metadata.
    """
    return dataclasses.field(default=default, metadata={"unit": unit, "doc": doc, "check": check})


# --- gain checks (the ``check`` of :func:`gain`) -----------------------------


def _finite_number(v) -> bool:
    """A finite real number, Python or numpy (``np.float32(9.0)``), not a bool."""
    return is_real(v)


def positive(v):
    """Check: a finite number > 0.

    Args:
        v: the gain's value.

    Returns:
        ``(ok, "a finite number > 0")``.
    """
    return _finite_number(v) and v > 0, "a finite number > 0"


def nonneg(v):
    """Check: a finite number >= 0 (the default check).

    Args:
        v: the gain's value.

    Returns:
        ``(ok, "a finite number >= 0")``.
    """
    return _finite_number(v) and v >= 0, "a finite number >= 0"


def flag(v):
    """Check: True or False (numpy's too).

    Args:
        v: the gain's value.

    Returns:
        ``(ok, "True or False")``.
    """
    return isinstance(v, (bool, np.bool_)), "True or False"


def choice(*options: str):
    """Check: one of the strings ``options``.

    Args:
        *options: the allowed strings.

    Returns:
        A check ``check(v) -> (ok, the options joined by "or")``.
    """

    def check(v):
        return isinstance(v, str) and v in options, " or ".join(repr(x) for x in options)

    return check


def validate_gains(g) -> None:
    """Check every gain against its declared check (default: :func:`nonneg`);
    a numpy scalar that passes is stored as its Python value.

    Args:
        g: a frozen gains dataclass instance (modified in place: numpy
            scalars become Python values).

    Raises:
        ValueError: naming the gain, what it must be, its unit and the bad
            value.
    """
    for f in dataclasses.fields(g):
        v = getattr(g, f.name)
        ok, msg = (f.metadata.get("check") or nonneg)(v)
        if not ok:
            raise ValueError(
                f"{type(g).__name__}.{f.name} must be {msg} [{f.metadata['unit']}], got {v!r}"
            )
        if isinstance(v, np.generic):
            object.__setattr__(g, f.name, v.item())

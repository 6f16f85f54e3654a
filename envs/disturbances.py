"""External disturbances of the envs, in one place.

- :class:`Push`: a force on a point of an arm's link over a window of time
  (``RedundantArm-v0``'s ``push``);
- :class:`Wind`: a constant force plus an Ornstein-Uhlenbeck gust on a body
  (``Quadrotor-v0``'s ``wind``, ``gust``, ``gust_tau``);
- :class:`RandomWrench`: a force and a torque drawn once per episode and
  held constant over it (``Quadrotor-v0``'s ``disturbance``).

All act through MuJoCo's ``data.xfrc_applied`` (a force at the body's
centre of mass and a moment about it, world frame).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .base import dot
from .options import field_number, field_numbers


class Push:
    """An external force (fx, fy) [N] on a point of a link over a window of
    time, applied through ``data.xfrc_applied`` (force at the body's COM plus
    the moment (p - com) x F, i.e. the force acting at the point p)."""

    KEYS = {"body", "offset", "force", "start", "duration"}

    def __init__(self, spec, link_lengths, name="RedundantArm-v0: push"):
        n = len(link_lengths)
        if not isinstance(spec, dict):
            raise ValueError(f"{name} must be a dict with keys {sorted(self.KEYS)}, got {spec!r}")
        unknown = set(spec) - self.KEYS
        if unknown:
            raise ValueError(
                f"{name}: unknown key(s) {sorted(unknown)}; known: {sorted(self.KEYS)}"
            )
        bodies = [f"link{k}" for k in range(1, n + 1)]
        self.body = spec.get("body", f"link{n}")
        if self.body not in bodies:
            raise ValueError(f"{name}: body must be one of {bodies}, got {self.body!r}")
        k = bodies.index(self.body)
        self.offset = field_number(name, "offset", spec.get("offset", link_lengths[k]))
        if "force" not in spec:
            raise ValueError(f"{name}: needs a force (fx, fy) [N]")
        self.force = np.array(field_numbers(name, "force", spec["force"], 2) + (0.0,))
        self.start = field_number(name, "start", spec.get("start", 0.0))
        if self.start < 0:
            raise ValueError(f"{name}: start must be >= 0 s, got {self.start!r}")
        self.duration = field_number(name, "duration", spec.get("duration", 0.1), True)

    def active(self, t: float) -> bool:
        """Whether the push acts at time ``t``: start <= t < start + duration.

        Args:
            t: the episode time [s].

        Returns:
            True inside the window.
        """
        return self.start <= t < self.start + self.duration

    def apply(self, model, data) -> None:
        """Set (or clear) xfrc_applied for the physics step starting now.

        Args:
            model: the arm's MuJoCo model.
            data: its data, with the position stage current (``data.time`` the
                start of the step); its ``xfrc_applied`` row of the body is written.
        """
        b = model.body(self.body).id
        data.xfrc_applied[b] = 0.0
        if self.active(float(data.time)):
            p = data.xpos[b] + data.xmat[b].reshape(3, 3)[:, 0] * self.offset
            data.xfrc_applied[b, :3] = self.force
            data.xfrc_applied[b, 3:] = np.cross(p - data.xipos[b], self.force)

    def to_dict(self) -> dict:
        return {
            "body": self.body,
            "offset": self.offset,
            "force": self.force[:2].tolist(),
            "start": self.start,
            "duration": self.duration,
        }


class Wind:
    """A constant force ``wind`` [N] plus a gust g(t) [N], an
    Ornstein-Uhlenbeck process of standard deviation ``gust`` [N] and
    correlation time ``gust_tau`` [s], updated exactly once per action
    (g <- a g + gust sqrt(1 - a^2) xi, a = exp(-action_dt / gust_tau),
    xi ~ N(0, I)) and held over its physics steps, plus an optional
    per-episode constant force (``reset(offset)``: the force of a
    :class:`RandomWrench`). Forces are given in the env's world frame and
    mapped to MuJoCo's by ``to_mujoco`` (3 x 3).
    """

    def __init__(self, wind, gust: float, gust_tau: float, action_dt: float, to_mujoco):
        self.wind = np.asarray(wind, dtype=float)
        self.gust, self.gust_tau = float(gust), float(gust_tau)
        self.decay = math.exp(-action_dt / gust_tau)  # a, per action
        self._to_mujoco = np.asarray(to_mujoco, dtype=float)
        self.value = np.zeros(3)  # the gust g [N]
        self.offset = None  # the episode's constant extra force [N] (None: none)
        # without a gust the gust stays 0 and the force is constant: computed once
        self._steady = self._to_mujoco @ self.total()

    def reset(self, offset=None) -> None:
        """A new episode: the gust back to 0; ``offset`` [N] (env's world
        frame, or None) added to the force until the next reset.

        Args:
            offset: the episode's constant extra force ``(3,)`` [N] (the env's world
                frame), or None.
        """
        self.value[:] = 0.0
        self.offset = None if offset is None else np.array(offset, dtype=float)
        self._steady = self._to_mujoco @ self.total()

    def total(self) -> np.ndarray:
        """The force [N] of the current action in the env's world frame:
        (wind + gust) + offset (a new array)."""
        force = self.wind + self.value
        return force if self.offset is None else force + self.offset

    def apply(self, data, body_id: int, rng) -> None:
        """Advance the gust by one action (draws from ``rng`` only if
        ``gust`` > 0) and write the total force for the coming substeps.

        Args:
            data: the MuJoCo data; its ``xfrc_applied[body_id, :3]`` is written.
            body_id: the id of the body the force acts on.
            rng: the numpy ``Generator`` of the gust.
        """
        if self.gust > 0.0:
            a = self.decay
            self.value = a * self.value + self.gust * math.sqrt(1 - a * a) * rng.normal(size=3)
            force = self._to_mujoco @ self.total()
        else:
            force = self._steady
        data.xfrc_applied[body_id, :3] = force


class RandomWrench:
    """A constant force F [N] in the env's world frame and a constant torque
    tau [N m] about the centre of mass in the env's body frame, drawn at
    every reset and held over the whole episode (docs/theory.md (136),
    (137)):

        F ~ N(0, force_std^2 I_3),    tau ~ N(0, torque_std^2 I_3),

    from six standard normals of the generator :meth:`draw` is given (the
    env passes a child of its own, so that its other draws do not move).
    ``signs`` is the diagonal of the fixed rotation P that maps the env's
    world and body frames to MuJoCo's (the quadrotor's P = diag(1, -1, -1),
    the same for both).

    The force is the caller's to add (the quadrotor adds it to its
    :class:`Wind`). The torque is written into ``xfrc_applied[3:]``, which
    MuJoCo reads in its world frame, as R_mj (P tau), R_mj the body's
    attitude (body -> MuJoCo world) at the start of an action
    (:meth:`apply_torque`), and is held over the action's physics steps as
    the rotor thrusts are. Approximation: while the body turns by Omega
    action_dt within the action, the held torque stays fixed in the world,
    so in the body frame it deviates from tau by at most |Omega| action_dt
    |tau| (|Omega| action_dt = 0.01 at 1 rad/s and 10 ms); it is exact at the
    start of every action.
    """

    def __init__(self, force_std: float, torque_std: float, signs):
        self.force_std, self.torque_std = float(force_std), float(torque_std)
        #: whether each part acts at all (a zero standard deviation: no force
        #: or no torque written, so the env is bit-identical to one without)
        self.has_force = self.force_std > 0.0
        self.has_torque = self.torque_std > 0.0
        self._signs = np.asarray(signs, dtype=float)
        self.wrench = np.zeros(6)  # (F [N], tau [N m]) of the episode
        self._torque_mj = [0.0, 0.0, 0.0]  # P tau, MuJoCo's body frame
        self._R = np.zeros(9)

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """The episode's (F, tau): 6 standard normals of ``rng``, scaled.

        Args:
            rng: the numpy ``Generator`` to draw from (the env's child).

        Returns:
            The wrench ``(6,)``: F [N], then tau [N m] (also kept as ``wrench``).
        """
        z = rng.standard_normal(6)
        w = np.concatenate([self.force_std * z[:3], self.torque_std * z[3:]]) + 0.0  # no -0.0
        self.wrench = w
        self._torque_mj = (w[3:] * self._signs + 0.0).tolist()
        return w

    def clear(self) -> None:
        self.wrench = np.zeros(6)
        self._torque_mj = [0.0, 0.0, 0.0]

    def apply_torque(self, data, body_id: int, quat) -> None:
        """Write R_mj P tau [N m] (MuJoCo's world frame) into the body's
        ``xfrc_applied[3:]``, R_mj of the attitude quaternion ``quat`` (the
        free joint's qpos[3:7]) now. Row by row on Python floats, the
        products added in order (:func:`ctrlgym.envs.base.dot`; the native
        batch adds the same products in the same order).

        Args:
            data: the MuJoCo data; its ``xfrc_applied[body_id, 3:]`` is written.
            body_id: the id of the body the torque acts on.
            quat: the body's attitude quaternion ``(4,)`` (w, x, y, z; MuJoCo's).
        """
        mujoco.mju_quat2Mat(self._R, quat)
        r, t = self._R.tolist(), self._torque_mj
        data.xfrc_applied[body_id, 3:] = (dot(r[0:3], t), dot(r[3:6], t), dot(r[6:9], t))

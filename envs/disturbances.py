"""External disturbances of the envs, in one place.

- :class:`Push`: a force on a point of an arm's link over a window of time
  (``RedundantArm-v0``'s ``push``);
- :class:`Wind`: a constant force plus an Ornstein-Uhlenbeck gust on a body
  (``Quadrotor-v0``'s ``wind``, ``gust``, ``gust_tau``).

Both act through MuJoCo's ``data.xfrc_applied`` (a force at the body's
centre of mass and a moment about it, world frame).
"""

from __future__ import annotations

import math

import numpy as np

from .hierarchy import _num, _vec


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
        self.offset = _num(name, "offset", spec.get("offset", link_lengths[k]))
        if "force" not in spec:
            raise ValueError(f"{name}: needs a force (fx, fy) [N]")
        self.force = np.array(_vec(name, "force", spec["force"], 2) + (0.0,))
        self.start = _num(name, "start", spec.get("start", 0.0))
        if self.start < 0:
            raise ValueError(f"{name}: start must be >= 0 s, got {self.start!r}")
        self.duration = _num(name, "duration", spec.get("duration", 0.1), True)

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration

    def apply(self, model, data) -> None:
        """Set (or clear) xfrc_applied for the physics step starting now."""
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
    xi ~ N(0, I)) and held over its physics steps. Forces are given in the
    env's world frame and mapped to MuJoCo's by ``to_mujoco`` (3 x 3).
    """

    def __init__(self, wind, gust: float, gust_tau: float, action_dt: float, to_mujoco):
        self.wind = np.asarray(wind, dtype=float)
        self.gust, self.gust_tau = float(gust), float(gust_tau)
        self._a = math.exp(-action_dt / gust_tau)
        self._to_mujoco = np.asarray(to_mujoco, dtype=float)
        self.value = np.zeros(3)  # the gust g [N]
        # without a gust the gust stays 0 and the force is constant: computed once
        self._steady = self._to_mujoco @ (self.wind + self.value)

    def reset(self) -> None:
        self.value[:] = 0.0

    def apply(self, data, body_id: int, rng) -> None:
        """Advance the gust by one action (draws from ``rng`` only if
        ``gust`` > 0) and write the total force for the coming substeps."""
        if self.gust > 0.0:
            a = self._a
            self.value = a * self.value + self.gust * math.sqrt(1 - a * a) * rng.normal(size=3)
            force = self._to_mujoco @ (self.wind + self.value)
        else:
            force = self._steady
        data.xfrc_applied[body_id, :3] = force

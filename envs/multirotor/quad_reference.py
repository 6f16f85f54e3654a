"""Flat-output references of the quadrotor tasks (Lee's frame, e3 down).

Each reference is a callable ``ref(t) -> (p, v, a, j, s)`` (position [m] and
its first four time derivatives, each shape (3,)) with ``ref.yaw(t) ->
(psi, psi_dot, psi_ddot)`` [rad, rad/s, rad/s^2]; everything is analytic, so the
controllers' flatness map gets exact jerk and snap.
"""

from __future__ import annotations

import numpy as np


def flat(ref, t) -> list[float]:
    """``ref(t)`` = (p, v, a, j, s) as one list of 15 floats (the env's
    observation reads it); a reference may define ``flat(t)`` itself.

    Args:
        ref: the reference (a callable ``ref(t) -> (p, v, a, j, s)``).
        t: the time [s].

    Returns:
        A list of 15 floats: p [m], v [m/s], a [m/s^2], j [m/s^3], s [m/s^4].
    """
    own = getattr(ref, "flat", None)
    if own is not None:
        return own(t)
    return [x for arr in ref(t) for x in arr.tolist()]


class Setpoint:
    """A constant position and yaw."""

    def __init__(self, p, psi: float = 0.0):
        self.p = np.asarray(p, dtype=float)
        self.psi = float(psi)

    def __call__(self, t):
        z = np.zeros(3)
        return self.p.copy(), z, z.copy(), z.copy(), z.copy()

    def flat(self, t):
        """``ref(t)`` as the 15 floats of :func:`flat`, without the arrays.

        Args:
            t: the time [s] (unused: the setpoint is constant).

        Returns:
            p [m], then 12 zeros.
        """
        return self.p.tolist() + [0.0] * 12

    def yaw(self, t):
        """The yaw reference.

        Args:
            t: the time [s] (unused: the yaw is constant).

        Returns:
            ``(psi [rad], 0.0, 0.0)``.
        """
        return self.psi, 0.0, 0.0


class Helix:
    """Lee, Leok & McClamroch 2010, case I (docs/theory.md (119)):
    p = (0.4 t, 0.4 sin(pi t), 0.6 cos(pi t)) [m],
    b1c = (cos(pi t), sin(pi t), 0), i.e. psi = pi t."""

    def __call__(self, t):
        w = np.pi
        s, c = np.sin(w * t), np.cos(w * t)
        return (
            np.array([0.4 * t, 0.4 * s, 0.6 * c]),
            np.array([0.4, 0.4 * w * c, -0.6 * w * s]),
            np.array([0.0, -0.4 * w**2 * s, -0.6 * w**2 * c]),
            np.array([0.0, -0.4 * w**3 * c, 0.6 * w**3 * s]),
            np.array([0.0, 0.4 * w**4 * s, 0.6 * w**4 * c]),
        )

    def yaw(self, t):
        """The yaw reference psi = pi t.

        Args:
            t: the time [s].

        Returns:
            ``(psi [rad], psi_dot = pi [rad/s], psi_ddot = 0 [rad/s^2])``.
        """
        return np.pi * t, np.pi, 0.0


class Circle:
    """A horizontal circle of ``radius`` [m] at ``freq`` [Hz] around
    ``center``, started at angle 0 (p(0) = center + (radius, 0, 0)); yaw 0
    (the env's ``circle``, docs/theory.md (120), is shifted to start at the
    origin)."""

    def __init__(self, radius=1.0, freq=0.2, center=(0.0, 0.0, 0.0)):
        self.r, self.w, self.c = float(radius), 2 * np.pi * float(freq), np.asarray(center, float)

    def __call__(self, t):
        r, w = self.r, self.w
        s, c = np.sin(w * t), np.cos(w * t)
        out = [self.c + r * np.array([c, s, 0.0])]
        for k in range(1, 5):  # d^k/dt^k (cos, sin) = w^k (cos, sin) shifted by k pi/2
            ck, sk = np.cos(w * t + k * np.pi / 2), np.sin(w * t + k * np.pi / 2)
            out.append(r * w**k * np.array([ck, sk, 0.0]))
        return tuple(out)

    def yaw(self, t):
        """The yaw reference: 0.

        Args:
            t: the time [s] (unused).

        Returns:
            ``(0.0, 0.0, 0.0)`` [rad, rad/s, rad/s^2].
        """
        return 0.0, 0.0, 0.0


class Figure8:
    """Lemniscate of Gerono in the horizontal plane: p = center + (a sin wt,
    (a/2) sin 2wt, 0) with w = 2 pi ``freq``; yaw 0 (docs/theory.md (121))."""

    def __init__(self, size=1.0, freq=0.1, center=(0.0, 0.0, 0.0)):
        self.a, self.w, self.c = float(size), 2 * np.pi * float(freq), np.asarray(center, float)

    def __call__(self, t):
        a, w = self.a, self.w
        out = []
        for k in range(5):
            x = a * w**k * np.sin(w * t + k * np.pi / 2)
            y = 0.5 * a * (2 * w) ** k * np.sin(2 * w * t + k * np.pi / 2)
            out.append(np.array([x, y, 0.0]) + (self.c if k == 0 else 0.0))
        return tuple(out)

    def yaw(self, t):
        """The yaw reference: 0.

        Args:
            t: the time [s] (unused).

        Returns:
            ``(0.0, 0.0, 0.0)`` [rad, rad/s, rad/s^2].
        """
        return 0.0, 0.0, 0.0


class Offset:
    """A reference shifted by a constant position (for tasks that start at 0)."""

    def __init__(self, ref, offset):
        self.ref, self.offset = ref, np.asarray(offset, float)

    def __call__(self, t):
        p, *rest = self.ref(t)
        return (p + self.offset, *rest)

    def yaw(self, t):
        """The yaw reference: the shifted reference's.

        Args:
            t: the time [s].

        Returns:
            ``ref.yaw(t)``: (psi [rad], psi_dot [rad/s], psi_ddot [rad/s^2]).
        """
        return self.ref.yaw(t)

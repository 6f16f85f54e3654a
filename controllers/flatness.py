"""Differential flatness of the quadrotor (Mellinger & Kumar 2011;
docs/theory.md §4.6, (110)-(114)) in Lee's frame (Lee, Leok & McClamroch
2010; docs/theory.md §4.2).

Frame convention (fixed): world e3 points DOWN, gravity is +g e3, the thrust
acts along -b3 (b3 = R e3, the body's "down" axis):

    p_dot = v,   m v_dot = m g e3 - f R e3,   R_dot = R hat(Omega),
    J Omega_dot + Omega x J Omega = M         (docs/theory.md (91)-(92), F_w = 0)

From the flat output sigma = (x, y, z, psi) and its derivatives (acceleration
a, jerk j, snap s; psi, psi_dot, psi_ddot), everything follows analytically:

Thrust and b3. (91) gives f R e3 = m (g e3 - a) =: m u, hence (110)

    f = m ||u||,   b3 = u / ||u||,   u_dot = -j,   u_ddot = -s.

Derivatives of a normalised vector n = u / r, r = ||u|| (111):

    r_dot  = n . u_dot
    n_dot  = (u_dot - n r_dot) / r
    r_ddot = n_dot . u_dot + n . u_ddot
    n_ddot = (u_ddot - 2 n_dot r_dot - n r_ddot) / r

Heading (112). b1c = (cos psi, sin psi, 0),
b1c_dot = psi_dot (-sin psi, cos psi, 0),
b1c_ddot = psi_ddot (-sin psi, cos psi, 0) - psi_dot^2 (cos psi, sin psi, 0).

Lee's R_des = [b2 x b3, b2, b3] with b2 = normalise(w), w = b3 x b1c (113):

    w_dot  = b3_dot x b1c + b3 x b1c_dot
    w_ddot = b3_ddot x b1c + 2 b3_dot x b1c_dot + b3 x b1c_ddot
    b1 = b2 x b3,  b1_dot = b2_dot x b3 + b2 x b3_dot,
    b1_ddot = b2_ddot x b3 + 2 b2_dot x b3_dot + b2 x b3_ddot

(b2 and its derivatives with the normalised-vector formulas above).

Angular velocity and acceleration (108). With R_dot = R hat(Omega):

    hat(Omega)     = R^T R_dot
    hat(Omega_dot) = d/dt (R^T R_dot) = R^T R_ddot + R_dot^T R_dot
                   = R^T R_ddot - hat(Omega)^2

(R_dot^T R_dot = hat(Omega)^T hat(Omega) = -hat(Omega)^2). Both are taken
through ``vee`` of the skew-symmetric part, which is exact in exact
arithmetic and discards rounding in the symmetric part. (hat(Omega)^2 is
symmetric, so it drops out of the vee: Omega_dot = vee(R^T R_ddot) is the
same formula; it is kept for readability.) Finally
M = J Omega_dot + Omega x J Omega (114).

Singularities (raised as ValueError): free fall (||g e3 - a|| = 0, the thrust
direction is undefined) and b3 parallel to b1c (the heading is undefined).

Rotor allocation, docs/theory.md (94) in the body frame (rotor 1 on +b1, 2 on +b2,
3 on -b1, 4 on -b2; c = c_tau_f):

    [f, M1, M2, M3]^T = [[1, 1, 1, 1], [0, -d, 0, d], [d, 0, -d, 0],
                         [-c, c, -c, c]] [f1, f2, f3, f4]^T

and its exact inverse (``allocation_inverse``; docs/theory.md (95)):

    f1 = f/4 + M2/(2d) - M3/(4c),   f2 = f/4 - M1/(2d) + M3/(4c),
    f3 = f/4 - M2/(2d) - M3/(4c),   f4 = f/4 + M1/(2d) + M3/(4c).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "FlatState",
    "flat_to_state",
    "hat",
    "vee",
    "thrust_allocation",
    "allocation_inverse",
    "rotor_thrusts",
    "wrench_from_thrusts",
    "E3",
]

E3 = np.array([0.0, 0.0, 1.0])  # world "down" (Lee's frame)
_EPS = 1e-9


def hat(v) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) skew matrices: hat(v) w = v x w (batched over
    leading axes).

    Args:
        v: vectors ``(..., 3)``.

    Returns:
        The skew matrices ``(..., 3, 3)``.
    """
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def vee(S) -> np.ndarray:
    """(..., 3, 3) -> (..., 3): the inverse of ``hat`` (of the skew-symmetric
    part of S; vee(hat(v)) = v), batched over leading axes.

    Args:
        S: matrices ``(..., 3, 3)``.

    Returns:
        The vectors ``(..., 3)``.
    """
    S = np.asarray(S, dtype=float)
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


def _normalised(u, u_dot, u_ddot):
    """n = u/||u|| and its first two time derivatives (analytic)."""
    r = float(np.linalg.norm(u))
    if r < _EPS:
        raise ValueError("cannot normalise a zero vector")
    n = u / r
    r_dot = n @ u_dot
    n_dot = (u_dot - n * r_dot) / r
    r_ddot = n_dot @ u_dot + n @ u_ddot
    n_ddot = (u_ddot - 2.0 * n_dot * r_dot - n * r_ddot) / r
    return n, n_dot, n_ddot


class FlatState(NamedTuple):
    """Output of :func:`flat_to_state` (unpacks as ``f, R, Omega, Omega_dot, M``)."""

    f: float  # total thrust [N], along -b3
    R: np.ndarray  # (3, 3) desired attitude [b1, b2, b3]
    Omega: np.ndarray  # (3,) body angular velocity [rad/s]
    Omega_dot: np.ndarray  # (3,) body angular acceleration [rad/s^2]
    M: np.ndarray  # (3,) body moments [N m] = J Omega_dot + Omega x J Omega


def flat_to_state(acc, jerk, snap, psi, psi_dot, psi_ddot, m, J, g: float = 9.81) -> FlatState:
    """(f, R_des, Omega_des, Omega_des_dot, M) from the flat output's derivatives.

    acc, jerk, snap: (3,) world-frame (e3 down) derivatives of the position;
    psi, psi_dot, psi_ddot: yaw and its derivatives (b1c = (cos psi, sin psi, 0));
    m [kg]; J: (3, 3) inertia or (3,) its diagonal [kg m^2]; g [m/s^2].

    Args:
        acc: a ``(3,)`` acceleration of the position, world frame (e3 down)
            [m/s^2].
        jerk: its derivative ``(3,)`` [m/s^3].
        snap: its second derivative ``(3,)`` [m/s^4].
        psi: the yaw [rad].
        psi_dot: the yaw rate [rad/s].
        psi_ddot: the yaw acceleration [rad/s^2].
        m: the mass [kg].
        J: the inertia ``(3, 3)`` or its diagonal ``(3,)`` [kg m^2].
        g: the gravitational acceleration [m/s^2].

    Returns:
        The ``FlatState`` ``(f, R, Omega, Omega_dot, M)`` (units in
            :class:`FlatState`).

    Raises:
        ValueError: in free fall (g e3 - a = 0) or with b3 parallel to b1c
            (module docstring).
    """
    a = np.asarray(acc, dtype=float).reshape(3)
    j = np.asarray(jerk, dtype=float).reshape(3)
    s = np.asarray(snap, dtype=float).reshape(3)
    J = np.asarray(J, dtype=float)
    if J.ndim == 1:
        J = np.diag(J)

    u = g * E3 - a
    if np.linalg.norm(u) < _EPS:
        raise ValueError("free fall (g e3 - a = 0): the thrust direction is undefined")
    f = m * float(np.linalg.norm(u))
    b3, b3_dot, b3_ddot = _normalised(u, -j, -s)

    cp, sp = np.cos(psi), np.sin(psi)
    c1 = np.array([cp, sp, 0.0])
    c1p = np.array([-sp, cp, 0.0])
    b1c = c1
    b1c_dot = psi_dot * c1p
    b1c_ddot = psi_ddot * c1p - psi_dot**2 * c1

    w = np.cross(b3, b1c)
    if np.linalg.norm(w) < 1e-6:
        raise ValueError("b3 parallel to b1c: the heading is undefined")
    w_dot = np.cross(b3_dot, b1c) + np.cross(b3, b1c_dot)
    w_ddot = np.cross(b3_ddot, b1c) + 2.0 * np.cross(b3_dot, b1c_dot) + np.cross(b3, b1c_ddot)
    b2, b2_dot, b2_ddot = _normalised(w, w_dot, w_ddot)

    b1 = np.cross(b2, b3)
    b1_dot = np.cross(b2_dot, b3) + np.cross(b2, b3_dot)
    b1_ddot = np.cross(b2_ddot, b3) + 2.0 * np.cross(b2_dot, b3_dot) + np.cross(b2, b3_ddot)

    R = np.column_stack([b1, b2, b3])
    R_dot = np.column_stack([b1_dot, b2_dot, b3_dot])
    R_ddot = np.column_stack([b1_ddot, b2_ddot, b3_ddot])

    W = R.T @ R_dot
    Omega = vee(W)
    Wh = hat(Omega)
    Omega_dot = vee(R.T @ R_ddot - Wh @ Wh)
    M = J @ Omega_dot + np.cross(Omega, J @ Omega)
    return FlatState(f, R, Omega, Omega_dot, M)


def thrust_allocation(d: float, c: float) -> np.ndarray:
    """The 4x4 matrix of docs/theory.md (94): [f, M1, M2, M3] = A [f1, f2, f3, f4].

    Args:
        d: the rotor arm length [m].
        c: the drag-to-thrust ratio c_tau_f [m].

    Returns:
        A ``(4, 4)``.
    """
    return np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            [0.0, -d, 0.0, d],
            [d, 0.0, -d, 0.0],
            [-c, c, -c, c],
        ]
    )


def allocation_inverse(d: float, c: float) -> np.ndarray:
    """Exact inverse of :func:`thrust_allocation` (d, c != 0).

    Args:
        d: the rotor arm length [m].
        c: the drag-to-thrust ratio c_tau_f [m].

    Returns:
        A^-1 ``(4, 4)`` of docs/theory.md (95).

    Raises:
        ValueError: if d or c is zero.
    """
    if d == 0 or c == 0:
        raise ValueError("d and c must be non-zero")
    q, h, e = 0.25, 0.5 / d, 0.25 / c
    return np.array(
        [
            [q, 0.0, h, -e],
            [q, -h, 0.0, e],
            [q, 0.0, -h, -e],
            [q, h, 0.0, e],
        ]
    )


def rotor_thrusts(f: float, M, d: float, c: float) -> np.ndarray:
    """(f1, f2, f3, f4) [N] producing total thrust f and moments M (no saturation).

    Args:
        f: the total thrust [N].
        M: the body moments ``(3,)`` [N m].
        d: the rotor arm length [m].
        c: the drag-to-thrust ratio c_tau_f [m].

    Returns:
        The rotor thrusts ``(4,)`` [N].
    """
    return allocation_inverse(d, c) @ np.concatenate(
        [[float(f)], np.asarray(M, dtype=float).reshape(3)]
    )


def wrench_from_thrusts(thrusts, d: float, c: float):
    """(f, M) from the four rotor thrusts, docs/theory.md (94).

    Args:
        thrusts: the four rotor thrusts [N].
        d: the rotor arm length [m].
        c: the drag-to-thrust ratio c_tau_f [m].

    Returns:
        ``(f, M)``: the total thrust [N] (a float) and the moments ``(3,)``
            [N m].
    """
    w = thrust_allocation(d, c) @ np.asarray(thrusts, dtype=float).reshape(4)
    return float(w[0]), w[1:]

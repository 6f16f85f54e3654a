"""Attitude references of ``ctrlgym/Hexarotor-v0`` (docs/theory.md §4.9).

A fully actuated multirotor can follow an attitude of its own, apart from
the position reference. The references here are Euler angles in Lee's frame
(world e3 down, body b1 forward, b2 right, b3 down; ``ctrlgym.envs.multirotor.quadrotor``),
composed Z-Y-X as in aerospace practice,

    R_des = Rz(psi) Ry(theta) Rx(phi)        (roll phi, pitch theta, yaw psi)

with the yaw psi that of the position reference (its ``yaw``; b1 of a level
R_des points along (cos psi, sin psi, 0), as Lee's b1c) plus the
attitude reference's own offset. :func:`euler_zyx` gives R_des and the body
rates Omega_des (R_des^T R_des_dot = hat(Omega_des)) and Omega_des_dot in
closed form (docs/theory.md (129)); tests/test_hexarotor.py checks them
against finite differences of R_des.

Each reference maps time t [s] and the position reference's yaw
(psi, psi_dot, psi_ddot) to the angles (phi, theta, psi) [rad] and their
first and second time derivatives:

- :class:`Level`: phi = theta = 0 (a quadrotor's attitude at hover);
- :class:`Tilted`: constant phi, theta;
- :class:`Sway`: phi = a sin(w t) and a yaw offset a sin(w t / 2),
  w = 2 pi / period: a roll and a yaw that move on their own.
"""

from __future__ import annotations

import math

import numpy as np


def euler_zyx_flat(angles, rates, accels) -> list[float]:
    """R = Rz(psi) Ry(theta) Rx(phi) (9 entries, row by row), its body rate
    Omega and Omega_dot: 15 floats (docs/theory.md (129); on Python floats:
    the env calls it every step).

    (129) for the product R = Q_1 Q_2 Q_3 of rotations about fixed axes e_k
    by a_k(t), S_k = Q_{k+1} ... Q_3, Omega_{S_k} the body rate of S_k:

        Omega     = sum_k S_k^T e_k a_k_dot
        Omega_dot = sum_k (S_k^T e_k a_k_ddot - Omega_{S_k} x S_k^T e_k a_k_dot)

    which for Z-Y-X is, with c_, s_ the cosines and sines,

        Omega = (phi' - s_th psi',  c_ph th' + s_ph c_th psi',  -s_ph th' + c_ph c_th psi')

    and its time derivative (below, term by term).

    Args:
        angles: (phi, theta, psi) [rad].
        rates: their time derivatives [rad/s].
        accels: their second time derivatives [rad/s^2].

    Returns:
        15 floats: R row by row, Omega [rad/s], Omega_dot [rad/s^2].
    """
    ph, th, ps = (float(a) for a in angles)
    dph, dth, dps = (float(a) for a in rates)
    aph, ath, aps = (float(a) for a in accels)
    cph, sph = math.cos(ph), math.sin(ph)
    cth, sth = math.cos(th), math.sin(th)
    cps, sps = math.cos(ps), math.sin(ps)
    R = [
        cps * cth,
        cps * sth * sph - sps * cph,
        cps * sth * cph + sps * sph,
        sps * cth,
        sps * sth * sph + cps * cph,
        sps * sth * cph - cps * sph,
        -sth,
        cth * sph,
        cth * cph,
    ]
    w = [dph - sth * dps, cph * dth + sph * cth * dps, -sph * dth + cph * cth * dps]
    w_dot = [
        aph - sth * aps - cth * dth * dps,
        cph * ath - sph * dph * dth + sph * cth * aps + (cph * cth * dph - sph * sth * dth) * dps,
        -sph * ath - cph * dph * dth + cph * cth * aps - (sph * cth * dph + cph * sth * dth) * dps,
    ]
    return R + w + w_dot


def euler_zyx(angles, rates, accels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`euler_zyx_flat` as (R (3, 3), Omega, Omega_dot) arrays.

    Args:
        angles: (phi, theta, psi) [rad].
        rates: their time derivatives [rad/s].
        accels: their second time derivatives [rad/s^2].

    Returns:
        ``(R (3, 3), Omega (3,) [rad/s], Omega_dot (3,) [rad/s^2])``.
    """
    x = euler_zyx_flat(angles, rates, accels)
    return np.array(x[:9]).reshape(3, 3), np.array(x[9:12]), np.array(x[12:])


class Level:
    """phi = theta = 0: the attitude is the position reference's yaw alone."""

    def angles(self, t: float, yaw) -> tuple[tuple, tuple, tuple]:
        """The angles of the attitude reference and their first two derivatives.

        Args:
            t: the time [s] (unused: the reference is level at every t).
            yaw: the position reference's (psi [rad], psi_dot [rad/s], psi_ddot
                [rad/s^2]).

        Returns:
            ``((phi, theta, psi) [rad], their rates [rad/s], their accelerations
                [rad/s^2])``, tuples of floats.
        """
        return (0.0, 0.0, float(yaw[0])), (0.0, 0.0, float(yaw[1])), (0.0, 0.0, float(yaw[2]))


class Tilted:
    """Constant roll ``phi`` and pitch ``theta`` [rad] at the reference's yaw."""

    def __init__(self, phi: float, theta: float):
        self.phi, self.theta = float(phi), float(theta)

    def angles(self, t: float, yaw) -> tuple[tuple, tuple, tuple]:
        """The angles of the attitude reference and their first two derivatives.

        Args:
            t: the time [s] (unused: the tilt is constant).
            yaw: the position reference's (psi [rad], psi_dot [rad/s], psi_ddot
                [rad/s^2]).

        Returns:
            ``((phi, theta, psi) [rad], their rates [rad/s], their accelerations
                [rad/s^2])``, tuples of floats.
        """
        return (
            (self.phi, self.theta, float(yaw[0])),
            (0.0, 0.0, float(yaw[1])),
            (0.0, 0.0, float(yaw[2])),
        )


class Sway:
    """phi = a sin(w t), yaw offset a sin(w t / 2), w = 2 pi / ``period``:
    ``amplitude`` a [rad], ``period`` [s]."""

    def __init__(self, amplitude: float, period: float):
        self.a, self.w = float(amplitude), 2.0 * math.pi / float(period)

    def angles(self, t: float, yaw) -> tuple[tuple, tuple, tuple]:
        """The angles of the attitude reference and their first two derivatives.

        Args:
            t: the time [s].
            yaw: the position reference's (psi [rad], psi_dot [rad/s], psi_ddot
                [rad/s^2]), to which the yaw offset is added.

        Returns:
            ``((phi, theta, psi) [rad], their rates [rad/s], their accelerations
                [rad/s^2])``, tuples of floats.
        """
        a, w = self.a, self.w
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(0.5 * w * t), math.cos(0.5 * w * t)
        return (
            (a * s1, 0.0, float(yaw[0]) + a * s2),
            (a * w * c1, 0.0, float(yaw[1]) + 0.5 * a * w * c2),
            (-a * w * w * s1, 0.0, float(yaw[2]) - 0.25 * a * w * w * s2),
        )


def attitude_des(ref, t: float, yaw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R_des, Omega_des, Omega_des_dot) of the attitude reference ``ref``
    at time t with the position reference's yaw.

    Args:
        ref: the attitude reference (:class:`Level`, :class:`Tilted`,
            :class:`Sway`: anything with ``angles(t, yaw)``).
        t: the time [s].
        yaw: (psi [rad], psi_dot [rad/s], psi_ddot [rad/s^2]).

    Returns:
        The tuple of :func:`euler_zyx`.
    """
    return euler_zyx(*ref.angles(t, yaw))


def attitude_des_flat(ref, t: float, yaw) -> list[float]:
    """:func:`attitude_des` as 15 floats (R_des row by row, Omega_des,
    Omega_des_dot).

    Args:
        ref: the attitude reference (anything with ``angles(t, yaw)``).
        t: the time [s].
        yaw: (psi [rad], psi_dot [rad/s], psi_ddot [rad/s^2]).

    Returns:
        The 15 floats of :func:`euler_zyx_flat`.
    """
    return euler_zyx_flat(*ref.angles(t, yaw))


def attitude_error_psi(R, R_des):
    """Psi = 1/2 tr(I - R_des^T R) = 1 - cos(angle of R_des^T R), in [0, 2]. The
    entries are summed one by one in a fixed order, so that a batch and a
    single call give the same bits.

    Args:
        R: the attitude's 9 entries (row by row): floats, or for a batch
            arrays of the entry over the worlds (a (9, k) array, i.e. the
            transposed (k, 9) rows).
        R_des: the desired attitude's, in the same form.

    Returns:
        Psi, a float or an array over the worlds.
    """
    s = R_des[0] * R[0]
    for k in range(1, 9):
        s = s + R_des[k] * R[k]
    return 0.5 * (3.0 - s)

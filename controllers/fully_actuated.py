"""``fully-actuated-se3``: decoupled position and attitude control of a fully
actuated multirotor (``ctrlgym/Hexarotor-v0``; docs/theory.md §4.9,
(130)-(132)).

With an invertible 6 x 6 wrench matrix W ([F; M] = W f, F the body force
[N], M the moment [N m], Lee's body frame; ``multirotor.model.wrench_matrix`` of the
policy's own nominal model) the force need not lie along -b3, so the two
loops are independent (Rajappa, Ryll, Buelthoff & Franchi 2015 use the same
split):

- position, in the world frame (Lee's, e3 down): the force the rotors must
  exert is f_des = -k_x e_x - k_v e_v - m g e3 + m a_des, and since
  m v_dot = m g e3 + R F the body force is F = R^T f_des; then the error
  obeys m e_x_ddot + k_v e_x_dot + k_x e_x = 0 whatever the attitude (130).
  The rotor thrusts are held over the action (h = ``action_dt``) while the
  body turns and the reference accelerates, so by default
  (``hold_compensation``) the force is the one for the middle of the hold,
  F = exp(-hat(Omega) h/2) R^T f_des with a_des + j_des h/2 in f_des (130a):
  on the default circle this takes the tracking error from 0.61 mm to
  6 um, and with a swaying attitude from 1.0 mm to 11 um
  (tests/test_hexarotor.py);
- attitude, toward the env's own attitude reference (R_des, Omega_des,
  Omega_des_dot from the observation), Lee et al.'s (2010) moment (103):
  M = -k_R e_R - k_Omega e_Omega + Omega x J Omega - J (hat(Omega) R^T R_des
  Omega_des - R^T R_des Omega_des_dot) (131).

Rotor thrusts: f = W^-1 [F; M]. With ``allocation="priority"`` (default), a
command that does not fit the rotor limits [f_min, f_max] is made to fit in
priority order, attitude first (132): from the zero-moment thrusts f_c
closest to the box's centre (strictly inside it), the moment part
f_M = W^-1 [0; M] gets the largest factor beta <= 1 that fits, then the
force moves from f_c's force F_c (for the default hexarotor a vertical
n f_mid cos(tilt), about 1.08 m g) toward F by the largest alpha <= 1 that
fits:

    f = f_c + beta f_M + alpha (f_F - f_c),   f_F = W^-1 [F; 0],

so the moment is beta M and the force (1 - alpha) F_c + alpha F. Losing
attitude on a vehicle whose force is body-fixed loses the force's direction
too, hence moment first. Where W^-1 [F; M] fits, it is returned as is.
``"clip"`` clips W^-1 [F; M] to the box (for comparison).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..envs.multirotor.model import G, vehicle_parameters, wrench_matrix, wrench_rank
from .base import ModelBasedPolicy, choice, flag, gain
from .flatness import E3, hat, vee
from .geometric import IntegralGains, IntegralStep, LeeGains

ALLOCATION = ("priority", "clip")


def rotations(omega: np.ndarray, t: float) -> np.ndarray:
    """exp(hat(omega) t) for rows omega (k, 3) [rad/s] and a time t [s]
    (Rodrigues), (k, 3, 3).

    Args:
        omega: angular velocities ``(k, 3)`` [rad/s].
        t: the time [s] (negative: the inverse rotation).

    Returns:
        The rotation matrices ``(k, 3, 3)``.
    """
    theta = np.linalg.norm(omega, axis=1) * t
    with np.errstate(divide="ignore", invalid="ignore"):
        axis = np.where(theta[:, None] != 0.0, omega * t / theta[:, None], 0.0)
    K = hat(axis)
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def box_scale(base: np.ndarray, step: np.ndarray, lo, hi) -> np.ndarray:
    """Per row, the largest s in [0, 1] with lo <= base + s step <= hi (for
    a ``base`` inside the box), batched over rows (k, n).

    Args:
        base: the starting points ``(k, n)``, inside the box.
        step: the directions ``(k, n)``.
        lo: the box's lower bounds (scalar or ``(n,)``).
        hi: the box's upper bounds (scalar or ``(n,)``).

    Returns:
        s ``(k,)`` in [0, 1].
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(step > 0, (hi - base) / step, np.inf)
        down = np.where(step < 0, (lo - base) / step, np.inf)
    return np.clip(np.minimum(up.min(axis=1), down.min(axis=1)), 0.0, 1.0)


@dataclass(frozen=True)
class FullyActuatedSE3Gains(LeeGains):
    """Lee 2010's gains (its vehicle's mass and inertia are the hexarotor's)."""

    allocation: str = gain(
        "priority",
        "-",
        "'priority' (keep the moment, then the force inside the rotor limits; (132) of "
        "docs/theory.md) or 'clip' (W^-1 [F; M], then the box)",
        choice(*ALLOCATION),
    )
    hold_compensation: bool = gain(
        True,
        "-",
        "command the force for the middle of the action's hold: R exp(hat(Omega) h/2) and "
        "a_des + j_des h/2 (h = action_dt; (130a) of docs/theory.md)",
        flag,
    )


class FullyActuatedSE3(ModelBasedPolicy):
    """Position loop in the world frame, attitude loop on SO(3), wrench
    allocation through W^-1 (module docstring; docs/theory.md (130)-(132))."""

    name = "fully-actuated-se3"
    Gains = FullyActuatedSE3Gains

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, self.Gains() if gains is None else gains, perturb)
        if not isinstance(self.gains, self.Gains):
            raise ValueError(f"{self.name}: gains must be a {self.Gains.__name__}, got {gains!r}")
        for key in ("R_des", "omega_des", "omega_dot_des"):
            if key not in self.obs_slices:
                raise ValueError(
                    f"{self.name}: {self.env_id} has no attitude reference ({key!r} is not an "
                    "observation slice); the policy is for ctrlgym/Hexarotor-v0"
                )
        p = vehicle_parameters(self.model)
        self.m, self.J, self.g = p["m"], p["J"], G
        W = wrench_matrix(self.model)
        rank = wrench_rank(W)
        if W.shape != (6, 6) or rank < 6:
            tilt = getattr(env.unwrapped, "tilt", None)
            raise ValueError(
                f"{self.name}: the vehicle is not fully actuated (wrench matrix {W.shape[0]} x "
                f"{W.shape[1]} of rank {rank}"
                + (f", tilt={tilt!r} rad" if tilt is not None else "")
                + "): it cannot make a lateral body force; use se3, or tilt > 0"
            )
        self.W, self.W_inv = W, np.linalg.inv(W)
        lo, hi = self.action_space.low, self.action_space.high
        mid = 0.5 * (lo + hi)
        # the zero-moment thrusts nearest the box's centre
        self.f_c = mid - self.W_inv @ np.concatenate([np.zeros(3), W[3:] @ mid])
        if not np.all((self.f_c > lo) & (self.f_c < hi)):
            raise ValueError(
                f"{self.name}: no zero-moment thrusts inside the rotor limits ({lo.tolist()}, "
                f"{hi.tolist()}); the priority allocation needs one"
            )

    def split(self, obs):
        """The observation's fields, batched.

        Args:
            obs: one observation ``(d,)`` or a batch ``(k, d)``.

        Returns:
            ``(e_x, e_v, R, Omega, a_des, j_des, R_des, Omega_des,
                Omega_des_dot)``: R and R_des ``(k, 3, 3)``, the others ``(k, 3)``
                [m, m/s, rad/s, m/s^2, m/s^3, rad/s, rad/s^2].
        """
        s = self.obs_slices
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        return (
            obs[:, s["pos_error"]],
            obs[:, s["vel_error"]],
            obs[:, s["R"]].reshape(-1, 3, 3),
            obs[:, s["omega"]],
            obs[:, s["acc_des"]],
            obs[:, s["jerk_des"]],
            obs[:, s["R_des"]].reshape(-1, 3, 3),
            obs[:, s["omega_des"]],
            obs[:, s["omega_dot_des"]],
        )

    def commands(self, obs, integral=None):
        """(F (k, 3) body force [N], M (k, 3) moment [N m], e_R, e_Omega) for
        observations (k, d): (130) and (131). ``integral``: None, or
        ``(k_i e_i, attitude_term)`` of :class:`FullyActuatedSE3Integral`
        (docs/theory.md (142)-(143)): subtracted from f_des, and
        ``attitude_term(e_R, e_Omega)`` added to M.

        Args:
            obs: observations ``(k, d)`` (or one ``(d,)``).
            integral: None, or ``(k_i e_i (k, 3) [N], attitude_term)``.

        Returns:
            ``(F, M, e_R, e_Omega)``, each ``(k, 3)`` [N, N m, -, rad/s].
        """
        g, m = self.gains, self.m
        ex, ev, R, W, a_des, j_des, R_des, W_des, W_des_dot = self.split(obs)
        h = self.action_dt
        if g.hold_compensation:
            a_des = a_des + 0.5 * h * j_des
        f_des = -g.k_x * ex - g.k_v * ev - m * self.g * E3 + m * a_des  # world frame
        if integral is not None:
            f_des = f_des - integral[0]
        Rt = np.swapaxes(R, -1, -2)
        F = np.einsum("kij,kj->ki", Rt, f_des)
        if g.hold_compensation:  # F in the body frame of the hold's middle, R exp(hat(W) h/2)
            F = np.einsum("kij,kj->ki", rotations(W, -0.5 * h), F)
        RtRd = Rt @ R_des
        eR = 0.5 * vee(np.swapaxes(R_des, -1, -2) @ R - RtRd)
        RtRd_Wd = np.einsum("kij,kj->ki", RtRd, W_des)
        eW = W - RtRd_Wd
        JW = W @ self.J.T
        ff = np.einsum("kij,kj->ki", hat(W), RtRd_Wd) - np.einsum("kij,kj->ki", RtRd, W_des_dot)
        M = -g.k_R * eR - g.k_Omega * eW + np.cross(W, JW) - ff @ self.J.T
        if integral is not None:
            M = M + integral[1](eR, eW)
        return F, M, eR, eW

    def rotor_thrusts(self, F, M) -> np.ndarray:
        """f = W^-1 [F; M], made to fit the rotor limits in priority order
        (moment, then force; (132)) with ``allocation="priority"``.

        Args:
            F: body forces ``(k, 3)`` [N].
            M: moments ``(k, 3)`` [N m].

        Returns:
            The rotor thrusts ``(k, n_rotors)`` [N], inside the rotor limits.
        """
        lo, hi = self.action_space.low, self.action_space.high
        wrench = np.concatenate([F, M], axis=1)
        f = wrench @ self.W_inv.T
        if self.gains.allocation == "clip":
            return np.clip(f, lo, hi)
        fit = np.all((f >= lo) & (f <= hi), axis=1)
        if fit.all():
            return f
        zero = np.zeros_like(F)
        f_M = np.concatenate([zero, M], axis=1) @ self.W_inv.T
        f_F = np.concatenate([F, zero], axis=1) @ self.W_inv.T
        base = np.broadcast_to(self.f_c, f.shape)
        beta = box_scale(base, f_M, lo, hi)
        base = base + beta[:, None] * f_M
        alpha = box_scale(base, f_F - self.f_c, lo, hi)
        out = base + alpha[:, None] * (f_F - self.f_c)
        # the clip removes only the rounding of a ratio at the bound
        return np.where(fit[:, None], f, np.clip(out, lo, hi))

    def _act(self, obs, state):
        F, M, *_ = self.commands(obs)
        return self.rotor_thrusts(F, M), state


@dataclass(frozen=True)
class FullyActuatedSE3IntegralGains(IntegralGains, FullyActuatedSE3Gains):
    """``fully-actuated-se3``'s gains plus the bounded integrals of
    ``se3-integral`` (docs/theory.md (142)-(143)), with its defaults: the
    position loop's polynomial per unit mass s^3 + 5.6 s^2 + 24 s + 16, the
    attitude loop's per axis J s^3 + k_Omega s^2 + (k_R + k_I) s + c_2 k_I."""


class FullyActuatedSE3Integral(FullyActuatedSE3):
    """``fully-actuated-se3`` with the bounded, per-episode integrals of
    Goodarzi, Lee & Lee (2013) (docs/theory.md (142)-(143)): f_des -= k_i
    e_i (world frame), M -= k_I e_I; state [e_i (m s), e_I (rad s)] per env.
    With a fully actuated vehicle the force does not steer the attitude, so
    the integral needs no feed-forward model (144)."""

    name = "fully-actuated-se3-integral"
    Gains = FullyActuatedSE3IntegralGains
    state_dim = 6

    def _act(self, obs, state):
        ex, ev = self.split(obs)[:2]
        step = IntegralStep(self.gains, self.action_dt, ex, ev, state)
        F, M, *_ = self.commands(obs, (self.gains.k_i * step.ei, step.attitude))
        return self.rotor_thrusts(F, M), step.state()

"""Model-based tracking policies of the flexible-joint arm (docs/theory.md
§3.6; Spong 1987 for the model and the singular perturbation).

All three act on ``ctrlgym/FlexibleJointArm-v0`` from the observation and the
policy's own nominal model (``FJRPolicy``: M(q), h(q, q_dot) = C q_dot + g,
B, K from the env's MJCF, optionally perturbed). Notation: e = q_des - q,
e_dot = q_dot_des - q_dot (the reference q_des and its derivatives up to
q_ddddot_des are observation fields, as are q_dot and theta_dot); the
suffixes _dot, _ddot, _dddot, _ddddot are time derivatives.

- ``rigid-computed-torque``: the rigid-robot law that ignores the elasticity,
  docs/theory.md (89)-(90),
      tau_m = M(q) (q_ddot_des + K_D e_dot + K_P e) + h.
  It neither compensates the motor inertia B nor damps the joint
  oscillation: the baseline ``cascade-torque`` must beat. On the default arm
  (K = 1000 N m/rad) its feedback on the link velocity through the elastic
  joint destabilises the elastic mode: it diverges on the tracking task at
  both action_dt = 0.01 s and 1 ms.

- ``singular-perturbation``: docs/theory.md (74)-(81) (Spong 1987),
  tau_m = tau_s + tau_f with the slow control (79) on the reduced model (78),
      tau_s = (M(q) + B) (q_ddot_des + K_D e_dot + K_P e) + h,
  and the fast term tau_f = K_f (q_dot - theta_dot) [N m] (75), which damps
  the joint deflection rate: z = tau_j, z_dot = K (theta_dot - q_dot), so
  tau_f = -K_f K^-1 z_dot gives the damping term B^-1 K_f z_dot of the fast
  dynamics (76), written in measured velocities.
  The tracking error vanishes as K grows (eps = K^-1/2 -> 0; measured at
  action_dt = sim_dt = 1 ms: 6.2e-4, 2.0e-4, 7.7e-5, 2.0e-5 rad RMS at
  K = 300, 1000, 3000, 3e5 N m/rad, the last at the 1 ms hold's floor); with
  K_f = 0 the fast (elastic) mode is undamped and the closed loop diverges
  (K = 1000: at t = 3.9 s). At the env's default action_dt = 0.01 s the
  default gains track the default arm (3.4e-4 rad RMS), but the 100 Hz hold
  aliases the elastic mode for some stiffnesses (K = 3000: omega ~ 260 rad/s,
  omega action_dt ~ 2.6, 0.56 rad RMS), so the K study runs at 1 kHz.

- ``cascade-torque``: docs/theory.md (82)-(88). Inner joint-torque loop
  (83)-(84),
      tau_m = B K^-1 u - B M^-1 h + B (B^-1 + M^-1) tau_j,
      u = tau_des_ddot + L_D (tau_des_dot - tau_j_dot) + L_P (tau_des - tau_j),
  which makes tau_j_ddot = u exactly for the nominal model, so e_tau =
  tau_des - tau_j obeys e_tau_ddot + L_D e_tau_dot + L_P e_tau = 0 (85); the
  joint-torque rate is measured, tau_j_dot = K (theta_dot - q_dot). The outer
  law is the rigid computed torque (86)
  tau_des = F(q, q_dot, r) = M(q) (q_ddot_des + K_D e_dot + K_P e) + h, so the
  link side becomes M q_ddot + h = tau_des.

  The catch: tau_des_dot and tau_des_ddot contain q_ddot and q_dddot. They
  are not measured but follow from the link dynamics with the *measured*
  joint torque and its rate (docs/theory.md (87)):
      q_ddot  = M^-1 (tau_j - h)                              (link side (53))
      q_dddot = M^-1 (tau_j_dot - d/dt[M] q_ddot - d/dt[h])
  with d/dt[M] q_ddot + d/dt[h] = d/ds [M(q + s q_dot) q_ddot + h(q + s q_dot,
  q_dot + s q_ddot)] at s = 0, by a central difference over s = +-_FD_DT.
  Then tau_des_dot and tau_des_ddot are the first and second derivatives at
  s = 0 of
      Phi(s) = F(q(s), q_dot(s), r(s)),
      q(s) = q + s q_dot + s^2/2 q_ddot + s^3/6 q_dddot,   q_dot(s) = d/ds q(s),
      r(s) = the reference's own Taylor expansion to its snap (q_des, ...,
             q_ddddot_des all in the observation),
  taken by central differences over s = +-_FD_DT (88). Phi(s) agrees with
  tau_des(t + s) to O(s^3) (q(s) is exact to s^3, q_dot(s) to s^2, F depends
  on q, q_dot and q_ddot_des only), so d/ds Phi(0) = tau_des_dot and
  d^2/ds^2 Phi(0) = tau_des_ddot exactly and the central differences add only
  their O(_FD_DT^2) truncation (relative ~ (omega _FD_DT)^2 / 6 for a signal
  of frequency omega: 1.7e-5 at omega = 100 rad/s) plus round-off
  ~ 1e-16 |tau_des| / _FD_DT^2 = 1e-8 |tau_des|. The test suite checks both
  against finite differences of tau_des along a simulated trajectory.

  The inner loop needs tau_j_ddot = u to hold over a control period, i.e. a
  period well below the elastic mode's 1/omega (omega = sqrt(K (1/B + 1/M))
  ~ 150 rad/s by default): run it with ``action_dt = sim_dt`` (1 kHz). At the
  env's default action_dt = 0.01 s (omega * dt ~ 1.5) the zero-order hold
  breaks the inner loop and it is not meaningful (measured 0.19 rad RMS
  against 5.0e-4 rad at 1 kHz). At 1 kHz the residual error comes from the
  hold itself (tau_m constant over a period, a half-period lag of the torque
  loop): after the 0.5 s start transient it is 3.2e-4 rad RMS at 1 ms and
  1.6e-4 rad at 0.5 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import gain, nonneg, positive, validate_gains
from .fjr_common import FJRPolicy

#: [s] time step of the central differences along the Taylor-propagated state
_FD_DT = 1e-4


class _Tracking(FJRPolicy):
    """Shared helpers: the PD-plus-feed-forward acceleration command
    a = q_ddot_des + K_D e_dot + K_P e and the rigid outer loop at a row."""

    def _accel(self, q, q_dot, q_des, q_dot_des, q_ddot_des):
        g = self.gains
        return q_ddot_des + g.K_D * (q_dot_des - q_dot) + g.K_P * (q_des - q)

    def _outer(self, f, i):
        """(M(q), h, a) at row i of the fields ``f`` of a batch."""
        q, q_dot = f["q"][i], f["q_dot"][i]
        M, h = self.link_terms(q, q_dot)
        a = self._accel(q, q_dot, f["q_des"][i], f["q_dot_des"][i], f["q_ddot_des"][i])
        return M, h, a


# --- rigid computed torque -------------------------------------------------


@dataclass(frozen=True)
class RigidComputedTorqueGains:
    K_P: float = gain(100.0, "1/s^2", "position gain of the error dynamics", positive)
    K_D: float = gain(20.0, "1/s", "velocity gain of the error dynamics", positive)

    def __post_init__(self):
        validate_gains(self)


class RigidComputedTorque(_Tracking):
    """tau_m = M(q) (q_ddot_des + K_D e_dot + K_P e) + C q_dot + g
    (docs/theory.md (89)): the rigid-robot computed torque, blind to the joint
    elasticity and the motor inertia.

    Defaults K_P = 100 1/s^2, K_D = 20 1/s: critically damped error dynamics
    at 10 rad/s, the same outer loop as ``cascade-torque``.
    """

    name = "rigid-computed-torque"
    Gains = RigidComputedTorqueGains

    def _act(self, obs, state):
        f = self.fields(obs)
        out = np.empty((obs.shape[0], self.n))
        for i in range(obs.shape[0]):
            M, h, a = self._outer(f, i)
            out[i] = M @ a + h
        return out, state


# --- singular perturbation -------------------------------------------------


@dataclass(frozen=True)
class SingularPerturbationGains:
    K_P: float = gain(
        100.0, "1/s^2", "position gain of the reduced-model error dynamics (80)", positive
    )
    K_D: float = gain(
        20.0, "1/s", "velocity gain of the reduced-model error dynamics (80)", positive
    )
    K_f: float = gain(
        5.0,
        "N m s/rad",
        "fast term: damping of the deflection rate, tau_f = K_f (q_dot - theta_dot)",
        nonneg,
    )

    def __post_init__(self):
        validate_gains(self)


class SingularPerturbation(_Tracking):
    """docs/theory.md (75), (79) (Spong 1987):
    tau_m = (M + B)(q_ddot_des + K_D e_dot + K_P e) + C q_dot + g
    + K_f (q_dot - theta_dot).

    Defaults: K_P = 100 1/s^2, K_D = 20 1/s (critically damped (80) at
    10 rad/s). K_f = 5 N m s/rad: the fast term damps the motor relative to
    the link at rate K_f / B = 50 1/s; with the env's zero-order hold over
    action_dt = 0.01 s the discrete damping step K_f action_dt / B = 0.5 stays
    well inside its stability limit (~2). Measured at 1 kHz on the default
    arm: K_f = 5 gives 2.0e-4 rad RMS, K_f = 40 (an early prototype's value)
    1.5e-3 rad, K_f = 1 and 0 lose the elastic mode (36 rad RMS, divergence):
    a larger K_f over-damps the motor relative to the link and lags it.
    """

    name = "singular-perturbation"
    Gains = SingularPerturbationGains

    def _act(self, obs, state):
        f = self.fields(obs)
        out = np.empty((obs.shape[0], self.n))
        for i in range(obs.shape[0]):
            M, h, a = self._outer(f, i)
            tau_s = (M + np.diag(self.B)) @ a + h
            tau_f = self.gains.K_f * (f["q_dot"][i] - f["theta_dot"][i])
            out[i] = tau_s + tau_f
        return out, state


# --- cascade joint-torque control ------------------------------------------


@dataclass(frozen=True)
class CascadeTorqueGains:
    K_P: float = gain(
        100.0, "1/s^2", "outer loop: position gain of the rigid computed torque", positive
    )
    K_D: float = gain(
        20.0, "1/s", "outer loop: velocity gain of the rigid computed torque", positive
    )
    L_P: float = gain(2500.0, "1/s^2", "inner joint-torque loop: gain on tau_des - tau_j", positive)
    L_D: float = gain(
        100.0, "1/s", "inner joint-torque loop: gain on tau_des_dot - tau_j_dot", positive
    )

    def __post_init__(self):
        validate_gains(self)


class CascadeTorque(_Tracking):
    """docs/theory.md (83)-(86): a joint-torque inner loop that makes tau_j
    follow the rigid computed torque tau_des (see the module docstring for how
    tau_des_dot and tau_des_ddot are obtained from the model, (87)-(88)).

    Defaults: outer K_P = 100 1/s^2, K_D = 20 1/s (10 rad/s, critically
    damped); inner L_P = 2500 1/s^2, L_D = 100 1/s (critically damped at
    50 rad/s, five times the outer loop). Meant for action_dt = sim_dt
    (1 kHz: inner-loop omega dt = 0.05); see the module docstring.
    """

    name = "cascade-torque"
    Gains = CascadeTorqueGains

    def torque_reference(self, row: np.ndarray):
        """(tau_des, tau_des_dot, tau_des_ddot) [N m, N m/s, N m/s^2] at one
        observation row, with q_ddot, q_dddot from the model (module docstring).

        Args:
            row: one observation ``(obs_dim,)`` (q, q_dot, theta_dot, tau_j and
                the reference q_des .. q_ddddot_des).

        Returns:
            ``(tau_des, tau_des_dot, tau_des_ddot)``, each ``(n,)``
                [N m, N m/s, N m/s^2].
        """
        f = self.fields(row)
        q, q_dot, tau_j = f["q"], f["q_dot"], f["tau_j"]
        tau_j_dot = self.K * (f["theta_dot"] - q_dot)
        M, h = self.link_terms(q, q_dot)
        q_ddot = np.linalg.solve(M, tau_j - h)
        eps = _FD_DT
        Mp, hp = self.link_terms(q + eps * q_dot, q_dot + eps * q_ddot)
        Mm, hm = self.link_terms(q - eps * q_dot, q_dot - eps * q_ddot)
        dt_mq_h = ((Mp - Mm) @ q_ddot + (hp - hm)) / (2 * eps)  # d/dt[M] q_ddot + d/dt[h]
        q_dddot = np.linalg.solve(M, tau_j_dot - dt_mq_h)
        r = np.array(
            [f["q_des"], f["q_dot_des"], f["q_ddot_des"], f["q_dddot_des"], f["q_ddddot_des"]]
        )

        def phi(s):
            q_s = q + s * q_dot + s**2 / 2 * q_ddot + s**3 / 6 * q_dddot
            q_dot_s = q_dot + s * q_ddot + s**2 / 2 * q_dddot
            r_s = r[0] + s * r[1] + s**2 / 2 * r[2] + s**3 / 6 * r[3] + s**4 / 24 * r[4]
            r_dot_s = r[1] + s * r[2] + s**2 / 2 * r[3] + s**3 / 6 * r[4]
            r_ddot_s = r[2] + s * r[3] + s**2 / 2 * r[4]
            Ms, hs = (M, h) if s == 0 else self.link_terms(q_s, q_dot_s)
            return Ms @ self._accel(q_s, q_dot_s, r_s, r_dot_s, r_ddot_s) + hs

        t0, tp, tm = phi(0.0), phi(eps), phi(-eps)
        return t0, (tp - tm) / (2 * eps), (tp - 2 * t0 + tm) / eps**2

    def _act(self, obs, state):
        g = self.gains
        out = np.empty((obs.shape[0], self.n))
        Binv = 1.0 / self.B
        for i in range(obs.shape[0]):
            f = self.fields(obs[i])
            q, q_dot, tau_j = f["q"], f["q_dot"], f["tau_j"]
            tau_j_dot = self.K * (f["theta_dot"] - q_dot)
            tau_des, tau_des_dot, tau_des_ddot = self.torque_reference(obs[i])
            u = tau_des_ddot + g.L_D * (tau_des_dot - tau_j_dot) + g.L_P * (tau_des - tau_j)
            M, h = self.link_terms(q, q_dot)
            Minv = np.linalg.inv(M)
            out[i] = (
                self.B / self.K * u
                - self.B * (Minv @ h)
                + self.B * ((np.diag(Binv) + Minv) @ tau_j)
            )
        return out, state

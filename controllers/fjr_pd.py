"""PD-type policies of the flexible-joint arm (docs/theory.md §3.6):
``link-pd`` ((65)-(67)), ``motor-pd`` ((68)-(71); Tomei 1991) and
``inertia-shaping`` ((72)-(73); Ott, Albu-Schäffer, Kugi & Hirzinger 2008).

All three read q, theta_dot, theta, tau_j and q_des from the observation and
g(q_des) from their own nominal model (never the env's ``MjData``); they are
stateless. Gains are scalars applied to every joint.

Sampling. The default env acts every ``action_dt`` = 0.01 s (zero-order hold)
on a 1 kHz plant whose elastic mode is fast (omega = sqrt(K (1/B + 1/M))
~ 110-150 rad/s for K = 1000 N m/rad, B = 0.1 kg m^2), so a gain set that is
stable in continuous time need not be stable at 100 Hz. The defaults below
were chosen on the exact ZOH discretisation of the linearised one-joint loop
for link inertias M in [0.083, 0.67] kg m^2 (the range of the default 2-link
arm) and gravity stiffness |dg/dq| <= 10 N m/rad, and checked on the
nonlinear env (``tests/test_fjr_pd.py``): spectral radius per 10 ms step

- link-pd (kp 100, kd 5): 0.88-0.97;
- motor-pd (K_P 100, K_D 10): 0.80-0.94 (K_D T / B = 1; K_D >= 20 is
  unstable at 100 Hz: K_D T / B >= 2). On the 2-link arm at 100 Hz it
  stays stable only up to K ~1.25 x the default: beyond, the elastic mode
  nears the Nyquist frequency and the loop is unstable at some targets
  (docs/theory.md (71a)-(71c); at 200 Hz it is stable up to x1.5);
- inertia-shaping (B_theta 0.09, K_P 100, K_D 12): <= 0.95. The law feeds
  the sampled joint torque back with gain 1 - B/B_theta < 0, and at 100 Hz
  the 2-link loop is unstable for B_theta <= 0.07 kg m^2 whatever K_D
  (B_theta 0.08 is stable only near K_D = 12; 0.09 for K_D in ~[9.5, 14]).
  Real shaping (B_theta/B = 0.5 or less) needs ``action_dt=0.001``: at
  1 kHz B_theta = 0.05, K_P 100, K_D 8 gives spectral radius <= 0.996 per
  step (the friction and equivalence tests run there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import flag, gain, positive, validate_gains
from .fjr_common import FJRPolicy


def stiffness_matrix(K, K_P) -> np.ndarray:
    """K_E = [[K + K_P, -K], [-K, K]] of docs/theory.md (69) (K, K_P diagonal, n joints).

    Args:
        K: joint stiffnesses, a scalar or ``(n,)`` [N m/rad].
        K_P: the motor-PD stiffness, a scalar [N m/rad].

    Returns:
        K_E ``(2n, 2n)`` [N m/rad].
    """
    K = np.diag(np.atleast_1d(np.asarray(K, float)))
    K_P = np.eye(len(K)) * np.asarray(K_P, float)
    return np.block([[K + K_P, -K], [-K, K]])


def lambda_min_KE(K, K_P) -> float:
    """lambda_min(K_E) [N m/rad] of docs/theory.md (69); it is below min(K) for every K_P.

    Args:
        K: joint stiffnesses, a scalar or ``(n,)`` [N m/rad].
        K_P: the motor-PD stiffness, a scalar [N m/rad].

    Returns:
        The smallest eigenvalue of K_E [N m/rad].
    """
    return float(np.linalg.eigvalsh(stiffness_matrix(K, K_P))[0])


# --------------------------------------------------------------------------
# link-pd
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class LinkPDGains:
    kp: float = gain(
        100.0, "N m/rad", "stiffness on the link error q_des - q (must be < K)", positive
    )
    kd: float = gain(5.0, "N m s/rad", "damping on the motor velocity theta_dot", positive)
    gravity_comp: bool = gain(True, "-", "add g(q_des) of the nominal model", flag)

    def __post_init__(self):
        validate_gains(self)


class LinkPD(FJRPolicy):
    """tau_m = k_p (q_des - q) - k_d theta_dot (+ g(q_des) if ``gravity_comp``),
    docs/theory.md (65).

    Non-collocated: the position fed back is the link's, across the spring.
    For one joint without gravity (link inertia M, motor inertia B, stiffness
    K) the closed loop is

        (B M / K) s^4 + (k_d M / K) s^3 + (B + M) s^2 + k_d s + k_p = 0,

    whose Routh column is BM/K, k_d M/K, M, k_d (1 - k_p/K), k_p: it is
    asymptotically stable iff k_d > 0 and 0 < k_p < K (docs/theory.md
    (66)-(67)). Above K the elastic mode grows (tested at k_p = 0.9 K and
    1.1 K). With gravity and ``gravity_comp`` the equilibrium is q = q_des,
    unique when k_p > max ||dg/dq||.
    """

    name = "link-pd"
    Gains = LinkPDGains

    def _act(self, obs, state):
        g, f = self.gains, self.fields(obs)
        tau = g.kp * (f["q_des"] - f["q"]) - g.kd * f["theta_dot"]
        if g.gravity_comp:
            tau = tau + np.array([self.gravity(q_des) for q_des in f["q_des"]])
        return tau, state


# --------------------------------------------------------------------------
# motor-pd
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class MotorPDGains:
    K_P: float = gain(100.0, "N m/rad", "stiffness on the motor error theta_des - theta", positive)
    K_D: float = gain(10.0, "N m s/rad", "damping on the motor velocity theta_dot", positive)
    offset_comp: bool = gain(
        True, "-", "theta_des = q_des + K^-1 g(q_des) (True) or q_des (False)", flag
    )

    def __post_init__(self):
        validate_gains(self)


class MotorPD(FJRPolicy):
    """docs/theory.md (68) (Tomei 1991):
    tau_m = K_P (theta_des - theta) - K_D theta_dot + g(q_des),
    theta_des = q_des + K^-1 g(q_des) (``offset_comp=True``; with False,
    theta_des = q_des, and a steady-state error remains: at rest
    g(q) = K (theta - q) and theta ~ q_des, so q - q_des ~ -K^-1 g(q_des),
    docs/theory.md (70)-(71)).

    Collocated, so stable for any K_P, K_D > 0 without gravity. With gravity,
    (theta_des, 0, q_des, 0) is globally asymptotically stable (Tomei 1991)
    if, docs/theory.md (69),

        lambda_min(K_E) > alpha,  K_E = [[K + K_P, -K], [-K, K]],
        alpha >= max_q ||dg/dq||   (a Lipschitz constant of g).

    Since lambda_min(K_E) < K, a joint softer than the gravity stiffness
    (K < alpha) fails it for every K_P: the arm can then rest at a spurious
    equilibrium q != q_des. :meth:`stability_condition` returns both sides.
    """

    name = "motor-pd"
    Gains = MotorPDGains

    def theta_des(self, q_des) -> tuple[np.ndarray, np.ndarray]:
        """(theta_des, g(q_des)) for one q_des.

        Args:
            q_des: the link target ``(n,)`` [rad].

        Returns:
            ``(theta_des, g(q_des))``: the motor target ``(n,)`` [rad] (q_des +
                K^-1 g(q_des) with ``offset_comp``, q_des otherwise) and the nominal
                gravity ``(n,)`` [N m].
        """
        gq = self.gravity(q_des)
        th = q_des + gq / self.K if self.gains.offset_comp else np.array(q_des, float)
        return th, gq

    def inner(self, obs) -> np.ndarray:
        """u = K_P (theta_des - theta) - K_D theta_dot + g(q_des), rows of obs.

        Args:
            obs: observations ``(k, obs_dim)``.

        Returns:
            u ``(k, n)`` [N m].
        """
        g, f = self.gains, self.fields(obs)
        out = np.empty_like(f["q"])
        for i in range(obs.shape[0]):
            th_des, gq = self.theta_des(f["q_des"][i])
            out[i] = g.K_P * (th_des - f["theta"][i]) - g.K_D * f["theta_dot"][i] + gq
        return out

    def _act(self, obs, state):
        return self.inner(obs), state

    def gravity_lipschitz(self, points: int = 24) -> float:
        """alpha = max ||dg/dq||_2 [N m/rad] of the nominal model over a grid of
        ``points`` angles in [-pi, pi) per joint (central differences).

        A grid maximum is a lower bound of the true one; with ``points`` a
        multiple of 4 the grid holds 0, +-pi/2 and pi, where the gravity
        Jacobian of the arm peaks (links horizontal, outer joint straight), so
        for this arm it is the maximum (1 link: m g l_c exactly).

        Args:
            points: grid angles per joint (``points``^n grid points).

        Returns:
            alpha [N m/rad].
        """
        grid = np.linspace(-np.pi, np.pi, points, endpoint=False)
        mesh = np.meshgrid(*([grid] * self.n), indexing="ij")
        alpha = 0.0
        for q in np.stack([m.ravel() for m in mesh], axis=1):
            J = self.gravity_jacobian(q)
            alpha = max(alpha, float(np.linalg.norm(J, 2)))
        return alpha

    def stability_condition(self, points: int = 24) -> dict:
        """docs/theory.md (69): {"lambda_min": lambda_min(K_E), "alpha": alpha,
        "holds": bool}.

        Args:
            points: grid angles per joint of :meth:`gravity_lipschitz`.

        Returns:
            ``{"lambda_min": [N m/rad], "alpha": [N m/rad], "holds":
                lambda_min > alpha}``.
        """
        lam = lambda_min_KE(self.K, self.gains.K_P)
        alpha = self.gravity_lipschitz(points)
        return {"lambda_min": lam, "alpha": alpha, "holds": lam > alpha}


# --------------------------------------------------------------------------
# online-gravity-pd
# --------------------------------------------------------------------------

#: fixed-point iterations of q_bar(theta) at most, and their tolerance [rad]
ONLINE_ITERATIONS, ONLINE_TOL = 100, 1e-13


@dataclass(frozen=True)
class OnlineGravityGains:
    K_P: float = gain(100.0, "N m/rad", "stiffness on the motor error theta_des - theta", positive)
    K_D: float = gain(10.0, "N m s/rad", "damping on the motor velocity theta_dot", positive)

    def __post_init__(self):
        validate_gains(self)


class OnlineGravityPD(MotorPD):
    """PD with on-line gravity compensation (De Luca, Siciliano & Zollo,
    Automatica 41(10), 2005), docs/theory.md (145)-(146)::

        tau_m = K_P (theta_des - theta) - K_D theta_dot + g(q_bar(theta)),
        theta_des = q_des + K^-1 g(q_des),
        q_bar(theta) = theta - K^-1 g(q_bar(theta))   (a fixed point)

    q_bar(theta) is the link position in static balance with the motor at
    theta, computed by iterating q <- theta - K^-1 g(q): a contraction of
    rate alpha / min(K) when the joints are stiffer than gravity (min K >
    alpha, the paper's condition; refused otherwise). The gravity term then
    depends on the motor side only, and at rest g(q) = K (theta - q) means
    q = q_bar(theta), so the closed loop's only equilibrium is theta =
    theta_des, q = q_des, for every K_P > 0, where ``motor-pd``'s
    constant g(q_des) needs lambda_min(K_E) > alpha (69)."""

    name = "online-gravity-pd"
    Gains = OnlineGravityGains

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, gains, perturb)
        self.alpha = self.gravity_lipschitz()
        if not float(np.min(self.K)) > self.alpha:
            raise ValueError(
                f"{self.name}: the on-line gravity compensation needs joints stiffer than "
                f"gravity, min K = {float(np.min(self.K)):g} N m/rad > alpha = {self.alpha:g} "
                "N m/rad (the fixed point q_bar(theta) is a contraction only then)"
            )

    def theta_des(self, q_des) -> tuple[np.ndarray, np.ndarray]:
        """(theta_des, g(q_des)) for one q_des: theta_des = q_des + K^-1 g(q_des)
        always (these gains have no ``offset_comp``).

        Args:
            q_des: the link target ``(n,)`` [rad].

        Returns:
            ``(theta_des, g(q_des))``: ``(n,)`` [rad] and ``(n,)`` [N m].
        """
        gq = self.gravity(q_des)
        return q_des + gq / self.K, gq

    def q_bar(self, theta) -> np.ndarray:
        """The fixed point q = theta - K^-1 g(q) [rad] for one theta.

        Iterates q <- theta - K^-1 g(q) from q = theta until two iterates differ
        by at most ``ONLINE_TOL`` (at most ``ONLINE_ITERATIONS`` times).

        Args:
            theta: motor positions ``(n,)`` [rad].

        Returns:
            q_bar(theta) ``(n,)`` [rad] (the last iterate if the tolerance was
                not reached).
        """
        q = np.array(theta, dtype=float)
        for _ in range(ONLINE_ITERATIONS):
            q_new = theta - self.gravity(q) / self.K
            if np.max(np.abs(q_new - q)) <= ONLINE_TOL:
                return q_new
            q = q_new
        return q

    def inner(self, obs) -> np.ndarray:
        """u = K_P (theta_des - theta) - K_D theta_dot + g(q_bar(theta)), rows of obs.

        Args:
            obs: observations ``(k, obs_dim)``.

        Returns:
            u ``(k, n)`` [N m].
        """
        g, f = self.gains, self.fields(obs)
        out = np.empty_like(f["q"])
        for i in range(obs.shape[0]):
            th_des, _ = self.theta_des(f["q_des"][i])
            th = f["theta"][i]
            out[i] = (
                g.K_P * (th_des - th) - g.K_D * f["theta_dot"][i] + self.gravity(self.q_bar(th))
            )
        return out


# --------------------------------------------------------------------------
# inertia-shaping
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class InertiaShapingGains:
    B_theta: float = gain(0.09, "kg m^2", "desired (apparent) motor inertia", positive)
    K_P: float = gain(100.0, "N m/rad", "inner law: stiffness on theta_des - theta", positive)
    K_D: float = gain(12.0, "N m s/rad", "inner law: damping on theta_dot", positive)
    offset_comp: bool = gain(
        True, "-", "theta_des = q_des + K^-1 g(q_des) (True) or q_des (False)", flag
    )

    def __post_init__(self):
        validate_gains(self)


class InertiaShaping(MotorPD):
    """docs/theory.md (72)-(73) (Ott, Albu-Schäffer, Kugi & Hirzinger 2008):
    tau_m = tau_j + B B_theta^-1 (u - tau_j), with the motor-pd
    law as inner input u = K_P (theta_des - theta) - K_D theta_dot + g(q_des).

    With the motor side B theta_ddot + tau_j = tau_m + tau_f this gives

        B_theta theta_ddot + tau_j = u + (B_theta / B) tau_f,

    i.e. the motor behaves as if its inertia were B_theta and the friction
    tau_f is scaled by B_theta / B (the link side is unchanged). B is the
    nominal model's; tau_j is the measured joint torque. B_theta < B needs a
    fast loop (see the module docstring on sampling).
    """

    name = "inertia-shaping"
    Gains = InertiaShapingGains

    def _act(self, obs, state):
        tau_j = obs[:, self.obs_slices["tau_j"]]
        u = self.inner(obs)
        return tau_j + (self.B / self.gains.B_theta) * (u - tau_j), state

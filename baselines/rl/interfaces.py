"""Learner-side action interfaces of the multirotors: what an agent's
[-1, 1]^4 action means before it becomes the env's rotor thrusts.

The env's action is always its rotor thrusts f_1..f_n [N]. Kaufmann,
Bauersfeld & Scaramuzza ("A Benchmark Comparison of Learned Control Policies
for Agile Quadrotor Flight", ICRA 2022) found single-rotor thrusts the
hardest action space to learn, and a collective thrust with body rates the
easiest. These maps let an agent act in those terms while the env, its
reward and its evaluation stay the same; they are part of the agent (its
run directory records the interface), not of the env:

``direct`` (every env; :class:`~.agent.ActionMap`'s own affine map)
    u = c + h a, the env's Box.

``wrench`` (collective thrust and body moments)
    f = c_f + h_f a_0 over the collective range [A_0 low, A_0 high] (A_0 the
    first row of the allocation, theory (94)/(128)); M_j = h_Mj a_j, with
    h_Mj the largest moment about body axis j the rotors can add to hover
    thrust without leaving their limits; u = clip(B [f; M], low, high) with
    B = :func:`~ctrlgym.envs.quadrotor.allocation_inverse_matrix` (the
    inverse (95) for four rotors).

``rates`` (collective thrust and body rates; the flight stacks' "acro" mode)
    f as in ``wrench``; Ω_cmd = RATE_MAX a_{1:3} [rad/s], and a proportional
    rate loop on the observed body rate Ω (Lee's body frame)
    M = J (Ω_cmd − Ω)/RATE_TAU + Ω × J Ω, each M_j clipped to ±h_Mj, then
    the thrusts as in ``wrench``. J is the nominal model's inertia. The rate
    loop is a fixed part of the agent, as a flight controller's is.

All three are pure numpy on one observation or a batch (rows). The
equations are docs/theory.md (133)-(135).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ...envs.quadrotor import allocation_inverse_matrix, allocation_matrix, vehicle_parameters

INTERFACES = ("direct", "wrench", "rates")
#: ``rates``: the commanded body rate at a learner action of ±1 [rad/s]
RATE_MAX = 3.0
#: ``rates``: time constant of the rate loop [s] (5 control steps at 100 Hz)
RATE_TAU = 0.05


def _apply(M, x) -> np.ndarray:
    """M x for x (k,) or each row of x (N, k), summed term by term in a fixed
    order, so that a batch gives bit for bit what its rows give one by one
    (BLAS rounds a matrix product and a vector product differently)."""
    out = x[..., 0, None] * M[:, 0]
    for k in range(1, M.shape[1]):
        out = out + x[..., k, None] * M[:, k]
    return out


def check_interface(name) -> str:
    if name not in INTERFACES:
        raise ValueError(f"action_interface must be one of {INTERFACES}, got {name!r}")
    return name


def hover_moment_margin(B, hover, low, high) -> np.ndarray:
    """h_M [N m], (3,): per body axis j, the largest |M_j| with which the
    thrusts ``hover`` + M_j B[:, 1 + j] stay inside [low, high] (the other
    moments zero, the collective unchanged)."""
    margin = np.empty(3)
    for j in range(3):
        col = B[:, 1 + j]
        room = np.where(col > 0, high - hover, hover - low)
        with np.errstate(divide="ignore"):
            margin[j] = np.min(np.where(np.abs(col) > 1e-12, room / np.abs(col), np.inf))
    return margin


class MultirotorInterface:
    """The ``wrench`` or ``rates`` map of one multirotor env (module docstring).

    Built from the env's nominal model (``env.unwrapped.mjcf``), its thrust
    limits, its neutral (hover) thrusts and its observation slices.
    """

    def __init__(self, env, name: str, low, high):
        self.name = check_interface(name)
        if name == "direct":
            raise ValueError("MultirotorInterface is for 'wrench' or 'rates'")
        base = env.unwrapped
        if not hasattr(base, "n_rotors") or not hasattr(base, "neutral_action"):
            raise ValueError(
                f"action_interface={name!r} is for the multirotors (their action is rotor "
                f"thrusts); {getattr(base, 'env_id', type(base).__name__)} has none"
            )
        model = mujoco.MjModel.from_xml_string(base.mjcf)
        self.A = A = allocation_matrix(model)  # (4, n)
        self.B = allocation_inverse_matrix(model)  # (n, 4)
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        a0 = A[0]
        f_lo = float(np.sum(np.where(a0 > 0, a0 * self.low, a0 * self.high)))
        f_hi = float(np.sum(np.where(a0 > 0, a0 * self.high, a0 * self.low)))
        hover = np.asarray(base.neutral_action(), float)
        h_M = hover_moment_margin(self.B, hover, self.low, self.high)
        if not np.all(h_M > 0):
            raise ValueError(
                f"action_interface={name!r}: hover thrust {hover.tolist()} N leaves no room "
                f"for a moment within the limits ({self.low.tolist()}, {self.high.tolist()}) N"
            )
        self.h_M = h_M
        self.center = np.array([0.5 * (f_lo + f_hi), 0.0, 0.0, 0.0])
        self.half = np.array([0.5 * (f_hi - f_lo), *h_M])
        self.J = vehicle_parameters(model)["J"]
        self.omega = base.obs_slices["omega"]

    def wrench(self, obs, a) -> np.ndarray:
        """[f, M1, M2, M3] (rows) of learner action(s) ``a`` in [-1, 1]."""
        w = self.center + self.half * a
        if self.name == "rates":
            omega = np.asarray(obs, float)[..., self.omega]
            Jw = _apply(self.J, omega)
            gyro = np.stack(
                [
                    omega[..., 1] * Jw[..., 2] - omega[..., 2] * Jw[..., 1],
                    omega[..., 2] * Jw[..., 0] - omega[..., 0] * Jw[..., 2],
                    omega[..., 0] * Jw[..., 1] - omega[..., 1] * Jw[..., 0],
                ],
                axis=-1,
            )
            M = _apply(self.J, RATE_MAX * a[..., 1:] - omega) / RATE_TAU + gyro
            w[..., 1:] = np.clip(M, -self.h_M, self.h_M)
        return w

    def thrusts(self, obs, a) -> np.ndarray:
        """The env's rotor thrusts [N] of learner action(s) ``a`` in [-1, 1]."""
        return np.clip(_apply(self.B, self.wrench(obs, a)), self.low, self.high)

    def learner_action(self, u) -> np.ndarray:
        """The learner action of thrusts ``u`` at rest (Ω = 0): the inverse
        of :meth:`thrusts` where no limit is active (``rates``: the moment's
        part maps to Ω_cmd = 0 when M = 0, the hover)."""
        w = np.asarray(u, float) @ self.A.T
        a = (w - self.center) / self.half
        if self.name == "rates":
            a[..., 1:] = w[..., 1:] @ np.linalg.inv(self.J).T * RATE_TAU / RATE_MAX
        return a

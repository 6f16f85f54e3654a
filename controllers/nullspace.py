"""Reference null-space policies for ``ctrlgym/RedundantArm-v0``.

Each returns tau_null [N m]; the env adds it through N^T = I - J^T J_bar^T, so
the task is untouched whatever the policy does (Khatib 1987; docs/theory.md
(10)-(13)). The laws are those of docs/theory.md §2.6:

- ``zero``:          tau_null = 0 (28) (in the horizontal plane the
                     self-motion then never stops, docs/theory.md §2.5).
- ``joint-damping``: tau_null = -D q_dot (29)-(30).
- ``nullspace-pi``:  (31)-(36): eta = Lambda_n (u_n - Zbar_dot q_dot) + Z h,
                     u_n = -K_nd n_dot - K_np int n_dot dt, tau_null = Zbar^T eta,
                     which makes n_ddot = u_n exactly (see below).
- ``gradient``:      tau_null = kappa grad V(q) - D q_dot (37)-(38), the V(q)
                     of a secondary objective: manipulability or posture.

Derivation of ``nullspace-pi`` (docs/theory.md (31)-(34), in the env's
coordinates (20) and with the env's law (10), (24)):
with n_dot = Zbar q_dot and M q_ddot + h = tau, n_ddot = Zbar M^-1 (tau - h) +
Zbar_dot q_dot = Lambda_n^-1 Z (tau - h) + Zbar_dot q_dot. The built-in task
controller gives Z tau = Z tau_null (Z J^T = 0 and Z N^T = Z), and
tau_null = Zbar^T eta gives Z tau_null = eta. So eta = Lambda_n (u_n -
Zbar_dot q_dot) + Z h yields n_ddot = u_n. The null-space "Coriolis" term
Zbar_dot q_dot is the derivative of Zbar(q) along q_dot, computed by a
central difference of the nominal model over a joint displacement of 1e-6 rad
(truncation error ~1e-12 relative; docs/theory.md (35)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..envs.arm import dynamics
from .base import ModelBasedPolicy, Policy, choice, gain, positive, validate_gains

_FD_STEP = 1e-6  # [rad] joint displacement of the central differences


@dataclass(frozen=True)
class DampingGains:
    D: float = gain(1.0, "N m s/rad", "joint damping")

    def __post_init__(self):
        validate_gains(self)


class JointDamping(Policy):
    """tau_null = -D q_dot, docs/theory.md (29): joint damping, which the env
    projects into the null space (the null force (30))."""

    name = "joint-damping"
    Gains = DampingGains

    def _act(self, obs, state):
        return -self.gains.D * obs[:, self.obs_slices["q_dot"]], state


class _ArmModel(ModelBasedPolicy):
    """Nominal-model helpers: M, h, J, Z, Zbar, Lambda_n at an observed state."""

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, gains, perturb)
        base = env.unwrapped
        if getattr(base, "task_stack", None):
            raise ValueError(
                f"policy {self.name!r} works on the env's single built-in task; with a "
                "task_stack use 'hierarchical', 'joint-damping' or 'zero'"
            )
        self.m = base.m
        self.site_id = self.model.site("ee").id
        self._M = np.zeros((self.model.nv, self.model.nv))
        self._J = np.zeros((3, self.model.nv))

    def _terms(self, q, q_dot):
        dynamics.set_state(self.model, self.data, q, q_dot)
        M = dynamics.mass_matrix(self.model, self.data, self._M)
        J = dynamics.site_jacobian(self.model, self.data, self.site_id, self._J)[: self.m]
        return M, self.data.qfrc_bias.copy(), J

    def _zbar(self, q):
        M, _, J = self._terms(q, np.zeros_like(q))
        return dynamics.null_coordinates(J, M)[1]

    def _split(self, obs):
        s = self.obs_slices
        return obs[:, s["q"]], obs[:, s["q_dot"]], obs[:, s["null_dot"]]


@dataclass(frozen=True)
class NullspacePIGains:
    K_nd: float = gain(10.0, "1/s", "null-space velocity gain", positive)
    K_np: float = gain(10.0, "1/s^2", "gain on the integral of the null-space velocity")

    def __post_init__(self):
        validate_gains(self)


class NullspacePI(_ArmModel):
    """docs/theory.md (31)-(36): inverse dynamics in the null space with a PI
    law on n_dot.

    State: the integral of n_dot [units of n], one row per env, reset at
    episode start; integrated with the env's ``action_dt`` (36).
    """

    name = "nullspace-pi"
    Gains = NullspacePIGains

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, gains, perturb)
        self.state_dim = self.model.nv - self.m

    def _act(self, obs, state):
        q, q_dot, n_dot = self._split(obs)
        out = np.zeros((obs.shape[0], self.model.nv))
        g = self.gains
        for i in range(obs.shape[0]):
            M, h, J = self._terms(q[i], q_dot[i])
            Z, Z_bar, Lambda_n = dynamics.null_coordinates(J, M)
            speed = np.linalg.norm(q_dot[i])
            if speed > 0:
                eps = _FD_STEP / speed
                Z_bar_dot = (
                    self._zbar(q[i] + eps * q_dot[i]) - self._zbar(q[i] - eps * q_dot[i])
                ) / (2 * eps)
                zbar_dot_q_dot = Z_bar_dot @ q_dot[i]
            else:
                zbar_dot_q_dot = np.zeros(self.state_dim)
            u_n = -g.K_nd * n_dot[i] - g.K_np * state[i]
            eta = Lambda_n @ (u_n - zbar_dot_q_dot) + Z @ h
            out[i] = Z_bar.T @ eta
            state[i] = state[i] + n_dot[i] * self.action_dt
        return out, state


@dataclass(frozen=True)
class GradientGains:
    kappa: float = gain(5.0, "N m per unit of V/rad", "gradient step on V(q)")
    D: float = gain(1.0, "N m s/rad", "joint damping")
    V: str = gain(
        "manipulability",
        "-",
        "'manipulability' (sqrt det J J^T) or 'posture'",
        choice("manipulability", "posture"),
    )

    def __post_init__(self):
        validate_gains(self)


class Gradient(_ArmModel):
    """tau_null = kappa grad V(q) - D q_dot (docs/theory.md (37)-(38)): climbs
    V along the self-motion.

    V = "manipulability": V(q) = sqrt(det(J J^T)) [m^m], gradient by central
    differences of the nominal model. V = "posture": V(q) = -1/2
    ||wrap(q - q_p)||^2 [rad^2] with q_p the env's ``posture``, gradient
    -wrap(q - q_p) in closed form.
    """

    name = "gradient"
    Gains = GradientGains

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, gains, perturb)
        self.posture = np.array(env.unwrapped.posture, dtype=float)

    def value(self, q) -> float:
        """V(q) of this policy on its nominal model.

        Args:
            q: joint positions ``(n,)`` [rad].

        Returns:
            V(q) [m^m for manipulability, rad^2 for posture].
        """
        if self.gains.V == "posture":
            e = dynamics.wrap_angle(np.asarray(q) - self.posture)
            return -0.5 * float(e @ e)
        dynamics.set_state(self.model, self.data, q, np.zeros(self.model.nv))
        J = dynamics.site_jacobian(self.model, self.data, self.site_id, self._J)[: self.m]
        return dynamics.manipulability(J)

    def gradient(self, q) -> np.ndarray:
        """grad V(q): central differences of :meth:`value` (manipulability) or
        -wrap(q - q_p) in closed form (posture).

        Args:
            q: joint positions ``(n,)`` [rad].

        Returns:
            grad V(q) ``(n,)`` [units of V per rad].
        """
        if self.gains.V == "posture":
            return -dynamics.wrap_angle(np.asarray(q) - self.posture)
        grad = np.zeros(self.model.nv)
        for j in range(self.model.nv):
            dq = np.zeros(self.model.nv)
            dq[j] = _FD_STEP
            grad[j] = (self.value(q + dq) - self.value(q - dq)) / (2 * _FD_STEP)
        return grad

    def _act(self, obs, state):
        q, q_dot, _ = self._split(obs)
        out = np.empty((obs.shape[0], self.model.nv))
        for i in range(obs.shape[0]):
            out[i] = self.gains.kappa * self.gradient(q[i]) - self.gains.D * q_dot[i]
        return out, state

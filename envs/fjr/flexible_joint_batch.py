"""``ctrlgym/FlexibleJointArm-v0`` as a native vector env (:mod:`ctrlgym.envs.vector.base`).

The substeps of every world run in C: ``mj_step`` with the motor torque held
(and, with Coulomb friction, the smoothed friction torque
-c tanh(theta_dot / v_s) set before each physics step, as the single env does
in Python). The observation, ``info`` and reward are the single env's
(:class:`ctrlgym.envs.fjr.flexible_joint.FlexibleJointArmEnv`) computed over the
batch with the same elementwise expressions; the squared norms are summed per
row (the single env uses dot products of 1-2 entries, which round the same).
Every entry is bit-identical to the single env's (tests/test_vector_envs.py).
``privileged_state()`` is the plant part only (the FJR has no other), the
same row for every world: the batch steps one compiled model.
"""

from __future__ import annotations

import numpy as np

from ..vector.base import KIND_COULOMB, KIND_PLAIN, BatchedEnv
from . import flexible_joint as F
from .flexible_joint import FlexibleJointArmEnv


class FlexibleJointArmVectorEnv(BatchedEnv):
    """N flexible-joint arms of one model; keywords as the single env, plus
    ``num_envs``, ``autoreset_mode``, ``num_threads`` (:mod:`ctrlgym.envs.vector.base`)."""

    SINGLE = FlexibleJointArmEnv

    def _world_setup(self) -> None:
        env, N = self._env, self.num_envs
        n = env.n
        self.KIND = KIND_COULOMB if env.has_coulomb else KIND_PLAIN
        self._params = np.concatenate(
            [[env.coulomb_smoothing, n], env.coulomb_friction, env.theta_dofs.astype(float)]
        )
        self._theta, self._phi = env.theta_dofs, env.phi_dofs
        self._ref = np.zeros((4, N, n))  # q_c, A, omega, phase per world
        self._tau_m = np.zeros((N, n))

    def _import_world(self, i: int) -> None:
        for k, x in enumerate(self._env.reference_params):
            self._ref[k, i] = x
        self._tau_m[i] = self._env.tau_m

    def _controls(self, actions):
        self._tau_m[:] = actions
        return actions, None

    def reference(self, t: np.ndarray) -> np.ndarray:
        """q_des and its first four time derivatives per world, shape (5, N, n).

        Args:
            t: each world's episode time ``(N,)`` [s].

        Returns:
            The rows q_des [rad], q_dot_des [rad/s], q_ddot_des [rad/s^2],
                q_dddot_des [rad/s^3], q_ddddot_des [rad/s^4], a ``(5, N, n)``
                array.
        """
        q_c, A, w, ph = self._ref
        arg = w * t[:, None] + ph
        s, c = np.sin(arg), np.cos(arg)
        return np.array([q_c + A * s, A * w * c, -A * w**2 * s, -A * w**3 * c, A * w**4 * s])

    def _observe_batch(self):
        env, N = self._env, self.num_envs
        qpos, qvel = self._rows("qpos"), self._rows("qvel")
        t = self._rows("time")[:, 0].copy()
        theta, phi = qpos[:, self._theta], qpos[:, self._phi]
        q = theta + phi
        theta_dot = qvel[:, self._theta]
        q_dot = theta_dot + qvel[:, self._phi]
        tau_j = -env.K * phi
        ref = self.reference(t)
        obs = np.concatenate(
            [q, q_dot, theta, theta_dot, tau_j, ref.transpose(1, 0, 2).reshape(N, -1)], 1
        )
        err = q - ref[0]
        energy = self._rows("energy")
        sq = err * err
        self._err2 = sq.sum(1)  # shared by info and the reward
        self._err2_capped = F.capped_error_sq(self._err2, err, env.error_cap_sq)
        info = {
            "tracking_error": np.sqrt(self._err2),
            "tau_j": tau_j,
            "deflection": theta - q,
            "tau_m": self._tau_m.copy(),
            "energy": energy[:, 0] + energy[:, 1],
            "time": t,
        }
        return obs, info

    def _reward_terms_batch(self, obs, info, tau_m) -> dict:
        env = self._env
        return F.reward_terms(env.w_error, env.w_torque, self._err2_capped, (tau_m * tau_m).sum(1))

    def _is_success_batch(self, info) -> np.ndarray:
        return F.is_success(info["tracking_error"])

"""``ctrlgym/FlexibleJointArm-v0`` as a native vector env (:mod:`ctrlgym.envs.vector.base`).

The substeps of every world run in C: ``mj_step`` with the motor torque held
(and, with Coulomb friction, the smoothed friction torque
-c tanh(theta_dot / v_s) set before each physics step, as the single env does
in Python). The observation, ``info``, reward and success are the single env's
functions (:func:`ctrlgym.envs.fjr.flexible_joint.observe`, ``reward_terms``,
``is_success``) called on one ``(N,)`` column per joint instead of one float
(:mod:`ctrlgym.envs.columns`), so every entry is bit-identical to the
single env's (tests/test_vector_envs.py).
``privileged_state()`` is the plant part only (the FJR has no other), the
same row for every world: the batch steps one compiled model.
"""

from __future__ import annotations

import numpy as np

from ..columns import COLUMNS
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
        env = self._env
        qpos, qvel = self._rows("qpos"), self._rows("qvel")
        t = self._rows("time")[:, 0].copy()
        ref = self.reference(t)  # (5, N, n)
        obs, err, self._err2, info = F.observe(
            list(qpos[:, self._theta].T), list(qpos[:, self._phi].T),
            list(qvel[:, self._theta].T), list(qvel[:, self._phi].T),
            (-env.K).tolist(), [row for r in ref for row in r.T],
            self._tau_m, list(self._rows("energy").T), t, COLUMNS,
        )  # fmt: skip
        self._err2_capped = F.capped_error_sq(self._err2, err, env.error_cap_sq, COLUMNS)
        return obs, info

    def _reward_terms_batch(self, obs, info, tau_m) -> dict:
        env = self._env
        torque_sq = (tau_m * tau_m).sum(1)
        return F.reward_terms(
            env.w_error,
            env.w_torque,
            self._err2_capped,
            torque_sq,
            env.precision,
            self._err2,
            COLUMNS,
        )

    def _is_success_batch(self, info) -> np.ndarray:
        return F.is_success(info["tracking_error"])

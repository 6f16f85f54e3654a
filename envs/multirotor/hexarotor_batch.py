"""``ctrlgym/Hexarotor-v0`` as a native vector env (:mod:`ctrlgym.envs.vector.base`).

The quadrotor's batch (:mod:`.quadrotor_batch`) with six rotors, plus the
attitude reference: R_des, Omega_des, Omega_des_dot are evaluated per world
by the single env's own function on that world's time and yaw, and the
attitude term of the reward (the quadrotor's reward function with Psi in
place of 1 - R33), ``info["att_error"]`` and the success use the single
env's functions, so every entry is bit-identical to the single env's
(tests/test_vector_envs.py). The ``disturbance`` wrench (six rotors, the
same force and torque) and ``privileged_state()`` are the quadrotor batch's
(tests/test_disturbance.py).
"""

from __future__ import annotations

import numpy as np

from ..columns import COLUMNS
from . import attitude_reference as att
from . import hexarotor as H
from .hexarotor import HexarotorEnv
from .quadrotor_batch import QuadrotorVectorEnv


class HexarotorVectorEnv(QuadrotorVectorEnv):
    """N hexarotors of one model; keywords as the single env, plus
    ``num_envs``, ``autoreset_mode``, ``num_threads`` (:mod:`ctrlgym.envs.vector.base`)."""

    SINGLE = HexarotorEnv

    def _observe_batch(self):
        obs, info = super()._observe_batch()
        env, s = self._env, self._env.obs_slices
        yaw = obs[:, s["yaw_des"]]
        rows = [
            att.attitude_des_flat(env.attitude_reference, t, y)
            for t, y in zip(info["time"].tolist(), yaw.tolist())
        ]
        rows = np.array(rows)
        self._att_psi, info["att_error"] = H.attitude_terms(
            list(obs[:, s["R"]].T), list(rows[:, :9].T), COLUMNS
        )
        obs = np.concatenate([obs, rows], 1)
        return obs, info

    def _attitude_cost_batch(self, obs) -> np.ndarray:
        return self._att_psi

    def _is_success_batch(self, info) -> np.ndarray:
        return H.is_success(
            info["pos_error"], info["ground_contact"], info["out_of_box"], info["att_error"]
        )

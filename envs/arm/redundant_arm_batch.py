"""``ctrlgym/RedundantArm-v0`` as a native vector env (:mod:`ctrlgym.envs.vector.base`).

The built-in task-space controller runs inside the substep loop of every
world in C (``csrc/arm_loop.c``, the loop of ``backend="compiled"``; docs/
theory.md (14), (17)), whatever the single env's ``backend``: world i is
bit-identical to the single env with ``backend="compiled"`` except for the
reductions named below, and agrees with the numpy backend (the reference
implementation) to the rounding of the control law, as the two single-env
backends do (tests/test_vector_envs.py). The null-space coordinates of the
observation are :func:`ctrlgym.envs.arm.dynamics.null_coordinates_batch` over
the worlds; the norms, energies, x_dot, n_dot and the reward's squared
norms are computed as stacked products (another summation order than the
single env's dot products: at most 1e-12 relative).

``push`` is applied inside the C loop (as the compiled single env does).
``task_stack`` and a ``controller_model`` other than ``"exact"`` have no C
loop: with either, the worlds are stepped one after the other through the
single env's numpy path (on their own ``MjData``), which is correct and as
slow as N single envs.

``privileged_state()`` is the plant part only (the arm has no other), the
same row for every world: the batch steps one compiled model.
"""

from __future__ import annotations

import numpy as np

from .. import compiled
from ..vector.base import KIND_ARM, BatchedEnv, _put_info, _with_masks
from . import dynamics
from . import redundant_arm as A
from .redundant_arm import RedundantArmEnv


class RedundantArmVectorEnv(BatchedEnv):
    """N redundant arms of one model; keywords as the single env, plus
    ``num_envs``, ``autoreset_mode``, ``num_threads`` (:mod:`ctrlgym.envs.vector.base`)."""

    SINGLE = RedundantArmEnv
    KIND = KIND_ARM

    def _world_setup(self) -> None:
        env, N = self._env, self.num_envs
        # the C loop runs the exact model's single task; anything else steps the worlds
        # through the single env's numpy path
        self.native = env.task_stack is None and env.controller_model == "exact"
        self._site, self._mdim = env.site_id, env.m
        self._params = env.loop_params.copy()
        self._tau_null = np.zeros((N, env.n))
        self._sigmas = [None] * N  # the stack controller's last Phi_i eigenvalues

    def _n_input(self) -> int:
        return self.model.nv  # tau_null

    def _import_world(self, i: int) -> None:
        self._tau_null[i] = self._env.tau_null
        if self._env.stack_controller is not None:
            self._sigmas[i] = self._env.stack_controller.sigmas

    def _controls(self, tau_null):
        self._tau_null[:] = tau_null
        return self._tau_null, None

    def step(self, actions):
        """One step of every world: in the C loop (:meth:`BatchedEnv.step`), or,
        with a ``task_stack`` or a ``controller_model`` other than ``"exact"``,
        world by world through the single env's numpy path.

        Args:
            actions: the null-space torques ``(num_envs, n)`` [N m].

        Returns:
            ``(obs, reward, terminated, truncated, info)``, as
                :meth:`BatchedEnv.step`.

        Raises:
            gymnasium.error.ResetNeeded: if a world has had no ``reset()``.
            ValueError: for an action batch the single env would refuse.
            RuntimeError: with ``autoreset_mode="Disabled"`` and a world whose
                episode ended.
        """
        if self.native:
            return super().step(actions)
        self._require_reset()
        return self._step_worlds(actions)

    def _observe_batch(self):
        env, N, n, m = self._env, self.num_envs, self._env.n, self._env.m
        qpos, qvel = self._rows("qpos"), self._rows("qvel")
        M = self._rows("M").reshape(N, n, n)
        J = self._rows("jac").reshape(N, 3, n)[:, :m]
        _, Z_bar, Lambda_n = dynamics.null_coordinates_batch(J, M)
        n_dot = (Z_bar @ qvel[:, :, None])[:, :, 0]
        err = self._rows("site_xpos")[:, :m] - env.target[:m]
        x_dot = (J @ qvel[:, :, None])[:, :, 0]
        parts = [dynamics.wrap_angle(qpos), qvel, err, x_dot, n_dot]
        lim = env.joint_limits
        if lim.low is not None:  # the single env's _limit_observation, row by row
            parts.append(2.0 * (qpos - lim.low) / (lim.high - lim.low) - 1.0)
        if lim.speed is not None:
            parts.append(qvel / lim.speed)
        obs = np.concatenate(parts, 1)
        if m == 1:
            w = np.sqrt((J[:, 0] * J[:, 0]).sum(1))
        else:
            w = np.sqrt(np.maximum(np.linalg.det(J @ np.swapaxes(J, 1, 2)), 0.0))
        Mq = (M @ qvel[:, :, None])[:, :, 0]
        info = {
            "task_error": np.sqrt((err * err).sum(1)),
            "null_energy": 0.5 * (n_dot * (Lambda_n @ n_dot[:, :, None])[:, :, 0]).sum(1),
            "null_speed": np.sqrt((n_dot * n_dot).sum(1)),
            "joint_speed": np.sqrt((qvel * qvel).sum(1)),
            "kinetic_energy": 0.5 * (qvel * Mq).sum(1),
            "joint_torque": self._rows("qfrc_applied").copy(),
            "tau_null": self._tau_null.copy(),
            "manipulability": w,
            "time": self._rows("time")[:, 0].copy(),
        }
        if env.push is not None:
            info["push_active"] = self._rows("xfrc_active")[:, 0] != 0.0
        rec, srec = compiled.arm_records(self._work, n)
        active = self._active[:, None] != 0
        if lim.any:  # the C loop's joint-limit record (compiled.ARM_LIMIT_RECORD)
            srec = np.where(active, srec, [-1.0, 0.0, 1.0, 1.0] + [0.0] * n)
            info["limit_scales"] = srec[:, 2:4].copy()
            info["limit_level"] = srec[:, 0].astype(int)
            info["saturated_joints"] = srec[:, 4:] != 0.0
            info["limit_violated"] = srec[:, 1] != 0.0
        if env.joint_torque_limit is not None:  # the C loop's saturation record
            rec = np.where(active, rec, [1.0, 1.0, 0.0])
            info["torque_scales"] = rec[:, :2].copy()
            info["torque_clipped"] = rec[:, 2] != 0.0
        return obs, info

    def _reward_terms_batch(self, obs, info, tau_null) -> dict:
        env = self._env
        posture_sq = None
        if env.objective == "posture":
            e = dynamics.wrap_angle(self._rows("qpos") - env.posture)
            posture_sq = (e * e).sum(1)
        return A.reward_terms(
            env.objective,
            env.w_objective,
            info["null_energy"],
            posture_sq,
            info["manipulability"],
            env.w_torque,
            (tau_null * tau_null).sum(1),
        )

    def _is_success_batch(self, info) -> np.ndarray:
        return A.is_success(info["joint_speed"], info["task_error"])

    # --- task_stack: world by world through the single env ----------------------

    def _step_worlds(self, actions):
        """One step of every world through the template single env's own
        ``step`` (the numpy path), with the same autoreset rules."""
        from gymnasium.vector import AutoresetMode

        N, mode = self.num_envs, self.autoreset_mode
        a, _ = self._check_actions(actions)  # refuse the whole batch first
        if mode == AutoresetMode.DISABLED and self._needs_reset.any():
            raise RuntimeError(
                f"{self.env_id}: worlds {np.flatnonzero(self._needs_reset).tolist()} ended their "
                "episodes; reset them first (reset(options={'reset_mask': mask}))"
            )
        rewards, term, trunc = np.zeros(N), np.zeros(N, bool), np.zeros(N, bool)
        info: dict = {}
        masks: dict = {}
        for i in range(N):
            if mode == AutoresetMode.NEXT_STEP and self._needs_reset[i]:
                ((_, inf),) = self._reset_worlds([i], [None] * N, {})
                _put_info(info, masks, inf, i, N)
                continue
            env = self.world_env(i)
            env.generator = self._rngs[i]
            env.steps = int(self._steps[i])
            env.tau_null[:] = self._tau_null[i]
            if self._noise is not None:
                env.noise.table = self._noise[i]
            if self._delay:
                env.delay.buffer = self._delay_buf[i]  # a view: the queue is updated in place
            if env.stack_controller is not None:
                env.stack_controller.sigmas = self._sigmas[i]
            obs, r, te, tr, inf = env.step(actions[i])
            self._steps[i] = env.steps
            self._tau_null[i] = env.tau_null
            if env.stack_controller is not None:
                self._sigmas[i] = env.stack_controller.sigmas
            rewards[i], term[i], trunc[i] = r, te, tr
            self._obs[i] = obs
            if mode == AutoresetMode.SAME_STEP and (te or tr):
                final = dict(final_obs=obs.copy(), final_info=inf)
                ((_, inf),) = self._reset_worlds([i], [None] * N, {})
                _put_info(info, masks, final, i, N)
            _put_info(info, masks, inf, i, N)
        done = term | trunc
        self._needs_reset = done if mode != AutoresetMode.SAME_STEP else np.zeros(N, bool)
        return self._obs.copy(), rewards, term, trunc, _with_masks(info, masks)

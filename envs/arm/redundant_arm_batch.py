"""``ctrlgym/RedundantArm-v0`` as a native vector env (:mod:`ctrlgym.envs.vector.base`).

The built-in task-space controller runs inside the substep loop of every
world in C (``csrc/arm_loop.c``, the loop of ``backend="compiled"``; docs/
theory.md (14), (17)), whatever the single env's ``backend``: world i is
bit-identical to the single env with ``backend="compiled"``, and agrees with
the numpy backend (the reference implementation) to the rounding of the
control law, as the two single-env backends do (tests/test_vector_envs.py).
The observation and ``info`` are the single env's functions: for two links
:func:`ctrlgym.envs.arm.redundant_arm.observe_two_link` on one ``(N,)``
column per entry (:mod:`ctrlgym.envs.columns`), for more
:func:`ctrlgym.envs.arm.redundant_arm.observe_general` on arrays with a
leading axis of worlds (the null-space coordinates from
:func:`ctrlgym.envs.arm.dynamics.null_coordinates_batch`).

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
from ..columns import COLUMNS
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
        env, n = self._env, self._env.n
        qpos, qvel = self._rows("qpos"), self._rows("qvel")
        if n == 2:
            obs, info = A.observe_two_link(
                list(self._rows("M").T), list(self._rows("jac")[:, :2].T), list(qpos.T),
                list(qvel.T), self._rows("site_xpos")[:, 0] - env.target[0],
                self._rows("qfrc_applied"), self._tau_null, self._rows("time")[:, 0].copy(),
                COLUMNS,
            )  # fmt: skip
        else:
            obs, info = self._observe_general(qpos, qvel)
        lim = env.joint_limits
        if lim.any:
            obs = np.concatenate([obs, *A.limit_observation(qpos, qvel, lim)], 1)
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

    def _observe_general(self, qpos, qvel):
        env, N, n, m = self._env, self.num_envs, self._env.n, self._env.m
        M = self._rows("M").reshape(N, n, n)
        J = self._rows("jac").reshape(N, 3, n)[:, :m]
        _, Z_bar, Lambda_n = dynamics.null_coordinates_batch(J, M)
        return A.observe_general(
            qpos, qvel, M, J, self._rows("site_xpos")[:, :m] - env.target[:m], Z_bar, Lambda_n,
            self._rows("qfrc_applied"), self._tau_null, self._rows("time")[:, 0].copy(),
        )  # fmt: skip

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

"""The arm's built-in task-space inverse-dynamics controller: Khatib's (1987)
operational-space formulation, docs/theory.md (7)-(17).

With M(q) the joint inertia, h = C q_dot + g (MuJoCo ``qfrc_bias``), J the
m x n task Jacobian of the end-effector and J_dot q_dot its drift,

    Lambda = (J M^-1 J^T)^-1                       task-space inertia [kg]  (7)
    J_bar  = M^-1 J^T Lambda                       dyn. consistent inverse  (8)
    u      = x_ddot_des + K_D (x_dot_des - x_dot) + K_P (x_des - x)  [m/s^2] (9)
    tau    = J^T [Lambda (u - J_dot q_dot) + J_bar^T h] + N^T tau_null     (10)
    N^T    = I - J^T J_bar^T                       null-space projector    (11)

so that the task obeys x_ddot = u exactly whatever tau_null is (13) (the
env's target is fixed: x_dot_des = x_ddot_des = 0). Writing A = M^-1 J^T
this is computed as (14)

    tau = tau_null + J^T Lambda (u - J_dot q_dot + A^T (h - tau_null)),

which needs one solve with MuJoCo's factorised M (``mj_solveM``) and no
explicit projector.

Singularities, docs/theory.md (15)-(18): where the manipulability
w = sqrt(det(J J^T)) falls below ``singularity_threshold`` w_0, Lambda is
regularised to (J M^-1 J^T + lambda^2 I)^-1 with
lambda^2 = damping_max (1 - (w/w_0)^2) (a damped least-squares schedule:
zero at w = w_0, damping_max at w = 0). There x_ddot = u holds only
approximately; ``info["manipulability"]`` tells.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from itertools import repeat
from math import sqrt

import mujoco
import numpy as np

from . import saturation

_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


@dataclass(frozen=True)
class TaskGains:
    """PD gains of the task law u = K_P (x_des - x) - K_D x_dot (scalar gains).

    kp: stiffness K_P [1/s^2]; kd: damping K_D [1/s]. The defaults give a
    critically damped task (natural frequency 10 rad/s).
    """

    kp: float = 100.0
    kd: float = 20.0


def singular_damping(w: float, threshold: float, damping_max: float) -> float:
    """lambda^2 of the regularisation schedule above [1/kg].

    Args:
        w: the manipulability sqrt(det(J J^T)) [m^m].
        threshold: w_0, below which the damping starts [m^m].
        damping_max: the damping at w = 0 [1/kg].

    Returns:
        lambda^2 >= 0 [1/kg] (0 for w >= w_0).
    """
    if w >= threshold:
        return 0.0
    return damping_max * (1.0 - (w / threshold) ** 2)


def task_space_torque(M, h, J, Jdot_qdot, u, tau_null, damping=0.0):
    """Reference (dense) implementation of the control law above.

    Used to check the preallocated in-loop version and by analyses.

    Args:
        M: the joint inertia ``(n, n)`` [kg m^2].
        h: the bias forces ``(n,)`` [N m].
        J: the task Jacobian ``(m, n)`` [m/rad].
        Jdot_qdot: the drift J_dot q_dot ``(m,)`` [m/s^2].
        u: the commanded task acceleration ``(m,)`` [m/s^2].
        tau_null: the null-space torque ``(n,)`` [N m].
        damping: lambda^2 added to J M^-1 J^T [1/kg] (:func:`singular_damping`).

    Returns:
        tau ``(n,)`` [N m].
    """
    A = np.linalg.solve(M, J.T)
    Lam = np.linalg.inv(J @ A + damping * np.eye(J.shape[0]))
    return tau_null + J.T @ (Lam @ (u - Jdot_qdot + A.T @ (h - tau_null)))


class TaskSpaceController:
    """In-loop, allocation-free version of :func:`task_space_torque`.

    Bound to one (model, data) pair: reads M (factorised), h, J and J_dot from
    ``data`` (whose position and velocity stages must be current) and writes
    the joint torque into ``data.qfrc_applied``. Buffers are preallocated;
    for the 1-D task (m = 1) the scalar products are done on Python floats,
    because at this size numpy's dispatch, not arithmetic, is the cost.
    :meth:`run` is the env's substep loop. Call :meth:`bind` again after
    ``data`` is replaced (unpickling).
    """

    def __init__(
        self,
        model,
        data,
        site_id,
        m,
        gains: TaskGains,
        target,
        singularity_threshold,
        singularity_damping,
        ctrl_model=None,
        torque_limit=None,
        u_max=None,
        joint_limits=None,
        dt=None,
    ):
        # the model the law computes with (M, h, J, J_dot): the plant's own
        # (exact), or ``ctrl_model``, a model of the same structure with other
        # parameters, on a private MjData that mirrors the plant's state
        self.model = model if ctrl_model is None else ctrl_model
        self.plant_model = model
        self.exact = ctrl_model is None
        self._cdata = None if ctrl_model is None else mujoco.MjData(ctrl_model)
        self.site_id = int(site_id)
        self.body_id = int(model.site_bodyid[site_id])
        self.m = int(m)
        self.kp, self.kd = float(gains.kp), float(gains.kd)
        self.target = np.array(target[: self.m], dtype=float)
        self.w0 = float(singularity_threshold)
        self.damp = float(singularity_damping)
        # bounded effort (docs/theory.md §2.8): |u| <= u_max [m/s^2] and
        # |tau_j| <= torque_limit_j [N m] by prioritised saturation
        self.u_max = None if u_max is None else float(u_max)
        self.torque_limit = None if torque_limit is None else np.asarray(torque_limit, float)
        # joint position/speed limits by SNS (docs/theory.md (51d)-(51h))
        self.guard = None
        if joint_limits is not None and joint_limits.any:
            from .joint_limits import LimitGuard

            self.guard = LimitGuard(joint_limits, dt, self.torque_limit, 2, model.nv)
            self._Mbuf = np.zeros((model.nv, model.nv))
        self.reset_saturation()
        nv = model.nv
        # rows 0-2: position Jacobian, 3-5: its time derivative, 6..6+m: A^T
        self._B = np.zeros((6 + self.m, nv))
        self.manipulability = 0.0
        self.bind(data)

    def bind(self, data) -> None:
        """Attach to ``data``: cache views of its arrays and of our buffers.

        Views do not survive pickling (they come back as copies), so this is
        called again after unpickling.

        Args:
            data: the plant's ``MjData`` (the torque is written into its
                ``qfrc_applied``; with a ``ctrl_model`` the law reads the private
                data that :meth:`sync` fills from it).

        Raises:
            ValueError: if ``ctrl_model`` and the plant differ in structure.
        """
        B, m = self._B, self.m
        self._jacp, self._jdot, self._AT = B[0:3], B[3:6], B[6:]
        self._J = B[0:m]
        self._j, self._a = B[0], B[6]
        self.plant_data = data
        if self._cdata is not None and self._cdata.qpos.shape != data.qpos.shape:
            raise ValueError("TaskSpaceController: ctrl_model and the plant differ in structure")
        self.data = cdata = data if self._cdata is None else self._cdata
        self._qvel = cdata.qvel
        self._bias = cdata.qfrc_bias
        self._out = data.qfrc_applied  # the torque acts on the plant
        self._ee = cdata.site_xpos[self.site_id]
        self._xt = float(self.target[0])

    def sync(self) -> None:
        """With a ``ctrl_model``: copy the plant's state (time, q, q_dot) into
        the controller's data and run its position and velocity stages, so
        that M, h, J, J_dot are the model's at the measured state. A no-op
        for the exact model (the plant's stages are current)."""
        if self._cdata is None:
            return
        c, d = self._cdata, self.plant_data
        c.time = d.time
        c.qpos[:] = d.qpos
        c.qvel[:] = d.qvel
        mujoco.mj_fwdPosition(self.model, c)
        mujoco.mj_fwdVelocity(self.model, c)

    def reset_saturation(self) -> None:
        """Forget the saturation record (``scales``: the smallest factor of
        the task acceleration and of tau_null since the last reset;
        ``clipped``: whether the hold torque alone exceeded the limit)."""
        self.scales = [1.0, 1.0]
        self.clipped = False
        if self.guard is not None:
            self.guard.reset()

    def _saturate(self, levels) -> None:
        """Write the prioritised saturation of (hold, acceleration, null)
        torques into qfrc_applied and record the factors."""
        tau, (a_acc, a_null), clipped = saturation.saturate(levels, self.torque_limit)
        self._out[:] = tau
        self.scales = [min(self.scales[0], a_acc), min(self.scales[1], a_null)]
        self.clipped = self.clipped or clipped

    def apply(self, tau_null) -> None:
        """Compute tau for the current state and write it to qfrc_applied.

        Args:
            tau_null: the null-space torque ``(n,)`` [N m], a numpy array.
        """
        self.sync()
        if self.m == 1:
            self._core_1d(tau_null.tolist())
        else:
            self._apply_nd(tau_null)

    def _core_1d(
        self,
        tn,
        _jac=mujoco.mj_jacSite,
        _jacdot=mujoco.mj_jacDot,
        _solve=mujoco.mj_solveM,
        _mul=operator.mul,
        _sub=operator.sub,
        _add=operator.add,
    ) -> None:
        # m = 1: after the three MuJoCo calls everything is a handful of
        # scalar products of length-n rows, done on Python floats (cheaper
        # than numpy dispatch at this size); the rows j, j_dot and a of the
        # buffer come out of one tolist()
        model, data = self.model, self.data
        _jac(model, data, self._jacp, None, self.site_id)
        _jacdot(model, data, self._jdot, None, self._ee, self.body_id)
        _solve(model, data, self._AT, self._J)
        rows = self._B.tolist()
        j, jd, a = rows[0], rows[3], rows[6]
        qv = self._qvel.tolist()
        hmt = list(map(_sub, self._bias.tolist(), tn))
        x_dot = sum(map(_mul, j, qv))
        jj = sum(map(_mul, j, j))
        jdot_qdot = sum(map(_mul, jd, qv))
        ahmt = sum(map(_mul, a, hmt))
        aj = sum(map(_mul, a, j))
        w = sqrt(jj)
        lam2 = 0.0 if w >= self.w0 else singular_damping(w, self.w0, self.damp)
        u = self.kp * (self._xt - self._ee.item(0)) - self.kd * x_dot
        if self.u_max is not None:
            u = max(-self.u_max, min(self.u_max, u))
        s = (u - jdot_qdot + ahmt) / (aj + lam2)
        self._out[:] = list(map(_add, map(_mul, j, repeat(s)), tn))
        self.manipulability = w
        if self.guard is not None and self._joint_limits([u], [jdot_qdot], tn):
            return
        lim = self.torque_limit
        if lim is not None and np.any(np.abs(self._out) > lim):
            D = aj + lam2
            jv = np.array(j)
            s_hold = (sum(map(_mul, a, self._bias.tolist())) - jdot_qdot) / D
            s_null = -sum(map(_mul, a, tn)) / D
            tnv = np.array(tn)
            self._saturate([jv * s_hold, jv * (u / D), tnv + jv * s_null])

    def _apply_nd(self, tau_null) -> None:
        model, data, m = self.model, self.data, self.m
        mujoco.mj_jacSite(model, data, self._jacp, None, self.site_id)
        mujoco.mj_jacDot(model, data, self._jdot, None, self._ee, self.body_id)
        J = self._J
        mujoco.mj_solveM(model, data, self._AT, J)
        qvel = self._qvel
        w = sqrt(max(np.linalg.det(J @ J.T), 0.0))
        lam2 = singular_damping(w, self.w0, self.damp)
        u = self.kp * (self.target - self._ee[:m]) - self.kd * (J @ qvel)
        if self.u_max is not None:
            norm = sqrt(float(u @ u))
            if norm > self.u_max:
                u = u * (self.u_max / norm)
        rhs = u - self._jdot[:m] @ qvel + self._AT @ (self._bias - tau_null)
        G = self._AT @ J.T
        if lam2:
            G = G + lam2 * np.eye(m)
        np.dot(J.T, np.linalg.solve(G, rhs), out=self._out)
        np.add(self._out, tau_null, out=self._out)
        self.manipulability = w
        if self.guard is not None and self._joint_limits(u, self._jdot[:m] @ qvel, tau_null):
            return
        lim = self.torque_limit
        if lim is not None and np.any(np.abs(self._out) > lim):
            hold = self._AT @ self._bias - self._jdot[:m] @ qvel
            null = -(self._AT @ tau_null)
            self._saturate(
                [
                    J.T @ np.linalg.solve(G, hold),
                    J.T @ np.linalg.solve(G, u),
                    tau_null + J.T @ np.linalg.solve(G, null),
                ]
            )

    def _joint_limits(self, u, drift, tau_null) -> bool:
        """SNS when the torque just written leaves the joint-acceleration
        box: write its levels' sum (through the torque saturation if the
        limit binds) and return True; False if the torque fits. When SNS
        binds, task 1's Lambda is the exact (rank-truncated) inverse of (48),
        without the singularity damping of the unconstrained law."""
        model, data = self.model, self.data
        mujoco.mj_fullM(model, data, self._Mbuf)
        levels = self.guard.enforce(
            data.qpos,
            data.qvel,
            self._Mbuf,
            self._bias,
            self._out,
            [(self._J.copy(), np.asarray(drift, float), np.asarray(u, float), 0.0)],
            np.asarray(tau_null, float),
        )
        if levels is None:
            return False
        tau = levels[0] + levels[1] + levels[2]
        lim = self.torque_limit
        if lim is not None and np.any(np.abs(tau) > lim):
            self._saturate(levels)
        else:
            self._out[:] = tau
        return True

    def run(self, n: int, tau_null) -> None:
        """``n`` physics steps with tau_null held: the loop of
        :func:`physics_step` with everything bound to locals (the env's
        substep loop).

        Args:
            n: the number of physics steps.
            tau_null: the null-space torque ``(nv,)`` [N m], a numpy array.
        """
        model, data = self.plant_model, self.plant_data
        fwd_pos, fwd_vel = mujoco.mj_fwdPosition, mujoco.mj_fwdVelocity
        fwd_skip, rk = mujoco.mj_forwardSkip, mujoco.mj_RungeKutta
        if self.m == 1:
            core, arg = self._core_1d, tau_null.tolist()
        else:
            core, arg = self._apply_nd, tau_null
        sync = None if self._cdata is None else self.sync
        for _ in range(n):
            fwd_pos(model, data)
            fwd_vel(model, data)
            if sync is not None:
                sync()
            core(arg)
            fwd_skip(model, data, _STAGE_VEL, 0)
            rk(model, data, 4)


def physics_step(model, data, controller: TaskSpaceController, tau_null) -> None:
    """One physics step of sim_dt with the controller in the loop.

    Equivalent to ``mj_step`` with the controller's torque held over the step
    (RK4 only): position and velocity stages at the current state, the control
    law, the acceleration stage with that torque, then MuJoCo's RK4. The same
    MuJoCo work as one ``mj_step``, and bit-identical to setting
    ``qfrc_applied`` first and calling ``mj_step`` (tested).

    Args:
        model: the plant's MuJoCo model.
        data: its data, advanced by sim_dt in place.
        controller: the controller bound to ``data``.
        tau_null: the null-space torque ``(n,)`` [N m], a numpy array.
    """
    mujoco.mj_fwdPosition(model, data)
    mujoco.mj_fwdVelocity(model, data)
    controller.apply(tau_null)
    mujoco.mj_forwardSkip(model, data, _STAGE_VEL, 0)
    mujoco.mj_RungeKutta(model, data, 4)

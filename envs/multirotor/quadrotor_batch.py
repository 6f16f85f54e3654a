"""``ctrlgym/Quadrotor-v0`` as a native vector env (:mod:`ctrlgym.envs.vector.base`).

The rotor thrusts are held over ``mj_step`` in C for every world, with the
wind (constant plus gust) written into the body's ``xfrc_applied`` row for
the action, as the single env does. The observation, ``info``, reward and
success are the single env's functions (:func:`ctrlgym.envs.multirotor.model.lee_state`,
:func:`ctrlgym.envs.multirotor.quadrotor.observe`, ``reward_terms``,
``is_success``) called on one ``(N,)`` column per coordinate instead of one
float (:mod:`ctrlgym.envs.columns`); R comes from ``mju_quat2Mat`` of the
free joint's quaternion as in the single env, and the time-varying
references (helix, circle, figure 8) are evaluated on the array of the
worlds' times with the single env's expressions. Every entry is
bit-identical to the single env's (tests/test_vector_envs.py).

The ``disturbance`` wrench of each world is drawn by the single env's
reset (imported per world, :meth:`QuadrotorVectorEnv._import_world`): its
force is added to the wind, (wind + gust) + F, in the single env's order;
its torque R_mj (P tau) [N m] (MuJoCo's world frame, R_mj of the world's
attitude at the start of the action) is written into the torque half of
the ``xfrc_applied`` row, the products added in the single env's order
(:meth:`ctrlgym.envs.disturbances.RandomWrench.apply_torque`), so that it is
bit-identical. ``privileged_state()`` is the single env's over the batch
(the plant, ``external_force``, ``disturbance_torque``, ``thrust``).

Not vectorised over worlds: the gust (``gust`` > 0) draws 3 normals per
world and action from that world's generator (so that world i's draws are
the single env's), and the minimum-snap reference is evaluated per world.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..columns import COLUMNS
from ..vector.base import KIND_PLAIN, BatchedEnv
from . import quad_reference as refs
from . import quadrotor as Q
from .model import lee_state
from .quadrotor import QuadrotorEnv

_S = np.array([1.0, -1.0, -1.0])  # P = diag(_S): MuJoCo (z up) <-> Lee's frame (e3 down)


class QuadrotorVectorEnv(BatchedEnv):
    """N quadrotors of one model; keywords as the single env, plus
    ``num_envs``, ``autoreset_mode``, ``num_threads`` (:mod:`ctrlgym.envs.vector.base`)."""

    SINGLE = QuadrotorEnv
    KIND = KIND_PLAIN
    _uses_xfrc = True

    def _world_setup(self) -> None:
        env, N = self._env, self.num_envs
        self._xfrc_body = env.body_id
        self._geom = env.hull_id
        self._thrust_cmd = np.zeros((N, env.n_rotors))
        self._gust = np.zeros((N, 3))
        self._xfrc = np.zeros((N, 6))
        self._refs = [None] * N
        self._setpoint = np.zeros((N, 3))
        self._psi = np.zeros(N)
        self._a = float(env.wind_model.decay)
        self._gust_scale = env.gust * np.sqrt(1 - self._a * self._a)
        # the disturbance wrench (F, tau) of each world's episode, tau in
        # MuJoCo's body frame (P tau) and the attitude R_mj (row by row) at
        # the start of the coming action; the rotors' actual thrusts
        dist = env.disturbance_model
        self._force_on = dist is not None and dist.has_force
        self._torque_on = dist is not None and dist.has_torque
        self._wrench = np.zeros((N, 6))
        self._tau_mj = np.zeros((N, 3))
        self._R_mj = np.zeros((N, 9))
        self._thrust = np.zeros((N, env.n_rotors))

    def _import_world(self, i: int) -> None:
        env = self._env
        self._refs[i] = ref = env.reference
        if isinstance(ref, refs.Setpoint):
            self._setpoint[i], self._psi[i] = ref.p, ref.psi
        self._gust[i] = env.wind_model.value
        self._thrust_cmd[i] = env.thrust_command
        d = self._datas[i]
        self._wrench[i] = env.disturbance_wrench
        if self._torque_on:
            self._tau_mj[i] = self._wrench[i, 3:] * _S + 0.0  # as RandomWrench.draw
            mujoco.mju_quat2Mat(self._R_mj[i], d.qpos[3:7])
        self._thrust[i] = d.actuator_force

    @property
    def disturbance_wrench(self) -> np.ndarray:
        """(N, 6): each world's ``disturbance_wrench`` (F [N] in Lee's world
        frame, tau [N m] in Lee's body frame; zeros without ``disturbance``)."""
        return self._wrench.copy()

    def _force_lee(self) -> np.ndarray:
        """(N, 3) wind + gust + disturbance force [N] in Lee's world frame,
        added in the single env's order (``Wind.total``)."""
        force = self._env.wind + self._gust
        return force + self._wrench[:, :3] if self._force_on else force

    def _controls(self, thrust):
        env = self._env
        self._thrust_cmd[:] = thrust
        if env.gust > 0.0:
            a, g = self._a, self._gust
            for i in np.flatnonzero(self._active):
                # exactly Wind.apply's update, from world i's own generator
                g[i] = a * g[i] + env.gust * np.sqrt(1 - a * a) * self._rngs[i].normal(size=3)
        self._xfrc[:, :3] = self._force_lee() * _S
        if self._torque_on:  # R_mj (P tau): RandomWrench.apply_torque's sums, per row
            R, t = self._R_mj.reshape(-1, 3, 3), self._tau_mj
            self._xfrc[:, 3:] = (
                0.0 + R[:, :, 0] * t[:, :1] + R[:, :, 1] * t[:, 1:2] + R[:, :, 2] * t[:, 2:]
            )
        return thrust, self._xfrc

    def _privileged_extra_batch(self) -> np.ndarray:
        return np.concatenate([self._force_lee(), self._wrench[:, 3:], self._thrust], axis=1)

    def reference(self, t: np.ndarray):
        """(p, v, a, j, s) each (N, 3) and yaw (N, 3) of every world at its time.

        Args:
            t: each world's time ``(N,)`` [s].

        Returns:
            ``((p, v, a, j, s), yaw)``: p [m], v [m/s], a [m/s^2], j [m/s^3],
                s [m/s^4] each ``(N, 3)``; yaw ``(N, 3)`` rows (psi [rad], psi_dot
                [rad/s], psi_ddot [rad/s^2]).
        """
        task, N = self._env.task, self.num_envs
        z = np.zeros((N, 3))
        if task in ("hover", "recovery", "setpoint"):
            yaw = np.zeros((N, 3))
            yaw[:, 0] = self._psi
            return (self._setpoint.copy(), z, z.copy(), z.copy(), z.copy()), yaw
        if task == "minsnap":
            vals = [r(ti) for r, ti in zip(self._refs, t)]
            out = tuple(np.array([v[k] for v in vals]) for k in range(5))
            yaw = np.array([self._refs[i].yaw(t[i]) for i in range(N)], dtype=float)
            return out, yaw
        return _time_reference(self._refs[0], t), _time_yaw(self._refs[0], t)

    def _observe_batch(self):
        qpos, qvel = self._rows("qpos"), self._rows("qvel")
        t = self._rows("time")[:, 0].copy()
        rmat = self._rows("rmat")
        # the worlds' state for the next action and the privileged state (the
        # worlds reset after this are imported over it, _import_world)
        self._thrust[:] = self._rows("actuator_force")
        if self._torque_on:
            self._R_mj[:] = rmat
        x = lee_state(list(qpos[:, :3].T), list(qvel[:, :6].T), list(rmat.T), COLUMNS)
        ref, yaw = self.reference(t)
        obs, self._sq, info = Q.observe(
            x, [c for r in ref for c in r.T], list(yaw.T), self._thrust, self._thrust_cmd, t,
            COLUMNS,
        )  # fmt: skip
        return obs, info

    def _terminated_batch(self, obs, info) -> np.ndarray:
        ground = self._rows("contact")[:, 0] != 0.0
        out = np.abs(info["position"]).max(1) > self._env.box
        info["ground_contact"], info["out_of_box"] = ground, out
        return self._crashed_batch(info)

    def _crashed_batch(self, info) -> np.ndarray:
        """The single env's ``_crashed``, per row."""
        return Q.crashed(info["ground_contact"], info["out_of_box"], self._env.floor_ends_episode)

    def _attitude_cost_batch(self, obs) -> np.ndarray:
        """The single env's ``_attitude_cost``, per row: 1 - R33."""
        return 1.0 - obs[:, self._env.obs_slices["R"]][:, 8]

    def _reward_terms_batch(self, obs, info, thrust) -> dict:
        env = self._env
        h, sq = env.hover_thrust, self._sq
        df = (thrust - h) / h
        # the single env's steps left: this step is counted after the reward
        # here, in the single env before
        left = (self._max_steps - (self._steps + 1)) if env.crash_cost_to_go else None
        return Q.reward_terms(
            env.weights,
            info["pos_error"],
            sq[1],
            self._attitude_cost_batch(obs),
            sq[2],
            (df * df).sum(1),
            self._crashed_batch(info),
            env.crash_penalty,
            left,
            env.precision,
            COLUMNS,
        )

    def _is_success_batch(self, info) -> np.ndarray:
        return Q.is_success(info["pos_error"], info["ground_contact"], info["out_of_box"])


def _time_yaw(ref, t: np.ndarray) -> np.ndarray:
    """(psi, psi_dot, psi_ddot) of a closed-form reference per time, (len(t), 3)."""
    while isinstance(ref, refs.Offset):
        ref = ref.ref
    yaw = np.zeros((len(t), 3))
    if isinstance(ref, refs.Helix):
        yaw[:, 0], yaw[:, 1] = np.pi * t, np.pi
    elif not isinstance(ref, (refs.Circle, refs.Figure8)):
        raise TypeError(f"no array form of the reference {type(ref).__name__}")
    return yaw


def _time_reference(ref, t: np.ndarray):
    """The closed-form references of :mod:`ctrlgym.envs.multirotor.quad_reference` on an
    array of times: (p, v, a, j, s), each (len(t), 3)."""
    N = len(t)
    zero = np.zeros(N)
    if isinstance(ref, refs.Offset):
        p, *rest = _time_reference(ref.ref, t)
        return (p + ref.offset, *rest)
    if isinstance(ref, refs.Helix):
        w = np.pi
        s, c = np.sin(w * t), np.cos(w * t)
        return (
            np.stack([0.4 * t, 0.4 * s, 0.6 * c], 1),
            np.stack([np.full(N, 0.4), 0.4 * w * c, -0.6 * w * s], 1),
            np.stack([zero, -0.4 * w**2 * s, -0.6 * w**2 * c], 1),
            np.stack([zero, -0.4 * w**3 * c, 0.6 * w**3 * s], 1),
            np.stack([zero, 0.4 * w**4 * s, 0.6 * w**4 * c], 1),
        )
    if isinstance(ref, refs.Circle):
        r, w = ref.r, ref.w
        s, c = np.sin(w * t), np.cos(w * t)
        out = [ref.c + r * np.stack([c, s, zero], 1)]
        for k in range(1, 5):
            ck, sk = np.cos(w * t + k * np.pi / 2), np.sin(w * t + k * np.pi / 2)
            out.append(r * w**k * np.stack([ck, sk, zero], 1))
        return tuple(out)
    if isinstance(ref, refs.Figure8):
        a, w = ref.a, ref.w
        out = []
        for k in range(5):
            x = a * w**k * np.sin(w * t + k * np.pi / 2)
            y = 0.5 * a * (2 * w) ** k * np.sin(2 * w * t + k * np.pi / 2)
            out.append(np.stack([x, y, zero], 1) + (ref.c if k == 0 else 0.0))
        return tuple(out)
    raise TypeError(f"no array form of the reference {type(ref).__name__}")

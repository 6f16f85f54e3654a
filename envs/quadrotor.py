"""``ctrlgym/Quadrotor-v0``: a quadrotor on SE(3) with rotor-thrust actions.

The plant (DESIGN.md §6, the notes' (51)-(53)) is a rigid body on a free
joint with four thrust actuators (``assets/quadrotor.xml``, Lee 2010's
vehicle by default). The action is the four rotor thrusts f_1..f_4 [N],
held over ``action_dt``.

Frames, in one place. MuJoCo's world is z-up and its body frame is x
forward, y left, z up. The notes (and Lee, Leok & McClamroch 2010) put e3
DOWN: world (x, y, z down), body b1 forward, b2 right, b3 down, thrust along
-b3, m v_d = m g e3 - f R e3. The two are related by the fixed rotation
P = diag(1, -1, -1) (pi about x):

    p = P p_mj,   v = P v_mj,   R = P R_mj P,   Omega = P omega_mj

(omega_mj: MuJoCo's body-frame angular velocity). Everything the env
exposes -- observation, reference, info, reset options, wind -- is in the
notes' frame, so the controllers are the notes' equations verbatim. The
notes' origin is ``floor_depth`` above the floor. Rotors 1..4 sit on +b1,
+b2, -b1, -b2 and spin so that (53) holds as written:
[f, M1, M2, M3] = [[1,1,1,1],[0,-d,0,d],[d,0,-d,0],[-c,c,-c,c]] f_i.

Observation (float64, ``env.obs_slices``): ``pos_error`` p - p_d [m],
``vel_error`` v - v_d [m/s], ``R`` (rotation body -> world, 9 entries row by
row), ``omega`` Omega [rad/s], and the reference's feed-forward ``acc_d``
[m/s^2], ``jerk_d`` [m/s^3], ``snap_d`` [m/s^4], ``yaw_d`` (psi, psi_d,
psi_dd) [rad, rad/s, rad/s^2] -- jerk, snap and the yaw rates are what the
geometric controller's Omega_d and Omega_d_dot feed-forward needs.

Tasks (``task``): ``"hover"`` (hold the origin from a random nearby start),
``"setpoint"`` (fly to a random point in [-2, 2]^3 m, kept 1 m above the
floor), ``"helix"`` (Lee 2010 case I),
``"circle"`` (1 m radius, 0.2 Hz), ``"figure8"``, ``"minsnap"`` (a
minimum-snap trajectory from the origin through three random waypoints,
drawn like the setpoint, 1 m/s average speed, redrawn until the whole path
stays 0.5 m above the floor), ``"recovery"`` (hold the
origin from a large attitude error, up to ``recovery_angle``; Lee's case II
is 178 degrees). ``reset(options={"p", "v", "R", "omega"})`` sets the state.

Reward (terms in ``info``): -w_pos ||e_x||^2 - w_vel ||e_v||^2 - w_att (1 -
b3 . e3) - w_rate ||Omega||^2 - w_thrust ||(f - f_hover) / f_hover||^2.
Episodes end on ground contact (``info["ground_contact"]``), on leaving the
box |p_i| <= ``box`` (``info["out_of_box"]``), or on divergence; truncated
after ``episode_seconds``. The step that ends an episode early by floor
contact or leaving the box also pays ``-crash_penalty`` (default 0), so that
an RL agent cannot gain by crashing early out of negative per-step rewards
(``info["reward_crash"]``).
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from importlib import resources

import gymnasium as gym
import mujoco
import numpy as np

from . import quad_reference as refs
from . import validation
from .base import MujocoControlEnv

NAME = "Quadrotor-v0"
P = np.diag([1.0, -1.0, -1.0])  # MuJoCo (z up) <-> notes (e3 down), both frames
G = 9.81
#: default per-rotor thrust limit as a multiple of the hover thrust m g / 4
THRUST_MAX_HOVER_MULTIPLE = 2.5
#: thrust limits [N] of the "lee2010" preset. The paper's simulations have no
#: rotor saturation: its case II needs rotor forces down to about -11 N (a
#: reversible rotor), and case I's yaw rate of pi rad/s needs rotor forces of
#: about +-195 N (measured), because c_tf = 8e-4 m makes yaw authority small
LEE2010_THRUST_LIMITS = (-200.0, 200.0)
TASKS = ("hover", "setpoint", "helix", "circle", "figure8", "minsnap", "recovery")
OBS_LAYOUT = (("pos_error", 3), ("vel_error", 3), ("R", 9), ("omega", 3), ("acc_d", 3),
              ("jerk_d", 3), ("snap_d", 3), ("yaw_d", 3))


def obs_layout() -> dict[str, slice]:
    out, i = {}, 0
    for k, n in OBS_LAYOUT:
        out[k] = slice(i, i + n)
        i += n
    return out


# --- frames -----------------------------------------------------------------


def state_in_notes_frame(data) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(p, v, R, Omega) of the free joint in the notes' frame (module doc)."""
    R_mj = np.zeros(9)
    mujoco.mju_quat2Mat(R_mj, data.qpos[3:7])
    R_mj = R_mj.reshape(3, 3)
    return P @ data.qpos[:3], P @ data.qvel[:3], P @ R_mj @ P, P @ data.qvel[3:6]


def set_state_from_notes_frame(data, p, v, R, omega) -> None:
    """Write a notes'-frame state (p, v, R, Omega) into the free joint."""
    R_mj = P @ np.asarray(R, float) @ P
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R_mj.ravel())
    data.qpos[:3] = P @ np.asarray(p, float)
    data.qpos[3:7] = quat
    data.qvel[:3] = P @ np.asarray(v, float)
    data.qvel[3:6] = P @ np.asarray(omega, float)


def rotation(axis, angle) -> np.ndarray:
    """Rotation matrix about a unit ``axis`` by ``angle`` [rad] (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def vehicle_parameters(model) -> dict:
    """m [kg], J [kg m^2] (notes' body frame), d [m], c [m] from the model."""
    body = model.body("quad").id
    sites = [model.site(f"rotor{i}").id for i in range(1, 5)]
    return {
        "m": float(model.body_mass[body]),
        "J": P @ np.diag(model.body_inertia[body]) @ P,
        "d": float(np.linalg.norm(model.site_pos[sites[0]])),
        "c": float(abs(model.actuator_gear[0, 5])),
    }


_positive = functools.partial(validation.positive, NAME)
_nonneg = functools.partial(validation.nonneg, NAME)


class QuadrotorEnv(MujocoControlEnv):
    """Quadrotor; see the module docstring for frames, spaces, tasks, reward.

    Keyword arguments (units; defaults are those of this signature):

    - ``task``: one of ``TASKS`` ("hover").
    - ``vehicle``: ``"default"`` or ``"lee2010"`` (the same airframe, Lee's;
      the preset widens the thrust limits to ``LEE2010_THRUST_LIMITS``).
    - ``thrust_limits`` (f_min, f_max) [N] per rotor, inside [-1e12, 1e12];
      None: (0, 2.5 m g / 4) for "default", ``LEE2010_THRUST_LIMITS`` for
      "lee2010".
    - ``motor_tau`` [s]: first-order rotor lag (None: thrust = command).
    - ``wind`` (3,) [N]: constant force on the vehicle (notes' frame);
      ``gust`` [N]: standard deviation of an Ornstein-Uhlenbeck gust added
      to it, with correlation time ``gust_tau`` [s]. Both off by default.
    - ``sim_dt`` [s] (0.001), ``action_dt`` [s] (0.01), ``episode_seconds``
      [s] (10), ``box`` [m] (10: |p_i| larger ends the episode),
      ``floor_depth`` [m] (2: the floor is this far below the origin);
      ``task="minsnap"`` needs a floor and box that a waypoint path fits
      (checked at construction: floor_depth >= 0.5, box >= 1 and one drawn
      path that fits).
    - ``hover_radius`` [m] (0.5, < box), ``recovery_angle`` [rad] (178 deg):
      reset ranges; ``w_pos``, ``w_vel``, ``w_att``, ``w_rate``,
      ``w_thrust``: reward weights (each in [0, 1e6]); ``crash_penalty``
      (0): paid once on floor contact or leaving the box.
    - ``max_qvel``, ``render_mode``, ``width``, ``height``.
    """

    env_id = "ctrlgym/Quadrotor-v0"

    def __init__(
        self,
        *,
        task: str = "hover",
        vehicle: str = "default",
        thrust_limits=None,
        motor_tau: float | None = None,
        wind=None,
        gust: float = 0.0,
        gust_tau: float = 1.0,
        sim_dt: float = 0.001,
        action_dt: float = 0.01,
        episode_seconds: float = 10.0,
        box: float = 10.0,
        floor_depth: float = 2.0,
        hover_radius: float = 0.5,
        recovery_angle: float = math.radians(178.0),
        w_pos: float = 1.0,
        w_vel: float = 0.1,
        w_att: float = 1.0,
        w_rate: float = 0.01,
        w_thrust: float = 0.01,
        crash_penalty: float = 0.0,
        max_qvel: float = 1e3,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ):
        if task not in TASKS:
            raise ValueError(f"{NAME}: task must be one of {list(TASKS)}, got {task!r}")
        if vehicle not in ("default", "lee2010"):
            raise ValueError(f"{NAME}: vehicle must be 'default' or 'lee2010', got {vehicle!r}")
        self.task, self.vehicle = task, vehicle
        sim_dt = _positive("sim_dt", sim_dt)
        self.motor_tau = None if motor_tau is None else _positive("motor_tau", motor_tau)
        if self.motor_tau is not None and self.motor_tau < sim_dt / 2.5:
            raise ValueError(f"{NAME}: motor_tau={motor_tau} s is too fast for sim_dt={sim_dt} s "
                             f"(RK4 needs sim_dt / motor_tau < 2.78; use motor_tau >= {sim_dt / 2.5:g})")
        try:
            self.wind = np.zeros(3) if wind is None else np.asarray(wind, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{NAME}: wind must be 3 finite forces [N], got {wind!r}") from None
        if self.wind.shape != (3,) or not np.all(np.isfinite(self.wind)):
            raise ValueError(f"{NAME}: wind must be 3 finite forces [N], got {wind!r}")
        self.gust = _nonneg("gust", gust)
        self.gust_tau = _positive("gust_tau", gust_tau)
        self.episode_seconds = _positive("episode_seconds", episode_seconds)
        self.box = _positive("box", box)
        self.floor_depth = _positive("floor_depth", floor_depth)
        self.hover_radius = _nonneg("hover_radius", hover_radius)
        if self.hover_radius >= self.box:
            raise ValueError(f"{NAME}: hover_radius={hover_radius!r} m must be < box={box!r} m "
                             "(the hover start must be inside the box)")
        self.recovery_angle = _nonneg("recovery_angle", recovery_angle)
        if self.recovery_angle > math.pi:
            raise ValueError(f"{NAME}: recovery_angle must be <= pi, got {recovery_angle!r}")
        self.weights = {k: _nonneg(k, v, validation.MAX_WEIGHT) for k, v in (
            ("w_pos", w_pos), ("w_vel", w_vel), ("w_att", w_att), ("w_rate", w_rate),
            ("w_thrust", w_thrust))}
        self.crash_penalty = _nonneg("crash_penalty", crash_penalty)
        xml = self._xml(sim_dt)
        super().__init__(xml, sim_dt, action_dt, render_mode, width, height, "chase", max_qvel)
        self.params = vehicle_parameters(self.model)
        self.hover_thrust = self.params["m"] * G / 4.0
        if thrust_limits is None:
            thrust_limits = ((0.0, THRUST_MAX_HOVER_MULTIPLE * self.hover_thrust)
                             if vehicle == "default" else LEE2010_THRUST_LIMITS)
        try:
            lo, hi = (float(x) for x in thrust_limits)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{NAME}: thrust_limits must be (f_min, f_max) [N], got {thrust_limits!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"{NAME}: thrust_limits must be finite with f_min < f_max, got {thrust_limits!r}")
        if max(abs(lo), abs(hi)) > validation.MAX_ACTION:
            raise ValueError(f"{NAME}: thrust_limits must lie in [-{validation.MAX_ACTION:g}, "
                             f"{validation.MAX_ACTION:g}] N, got {thrust_limits!r}")
        self.thrust_limits = (lo, hi)
        self._max_steps = max(1, int(round(self.episode_seconds / self.action_dt)))
        self.body_id = self.model.body("quad").id
        self.hull_id = self.model.geom("hull").id
        self.obs_slices = obs_layout()
        dim = sum(n for _, n in OBS_LAYOUT)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float64)
        self.action_space = gym.spaces.Box(lo, hi, (4,), np.float64)
        self.reference = refs.Setpoint(np.zeros(3))
        self._gust = np.zeros(3)
        self._thrust_cmd = np.zeros(4)
        self._steps = 0
        if task == "minsnap":  # refuse a floor/box that no waypoint path fits, at construction
            if self.floor_depth < 0.5 or self.box < 1.0:  # the path starts at the origin
                raise ValueError(f"{NAME}: task='minsnap' needs floor_depth >= 0.5 m and box >= 1 m "
                                 f"(0.5 m clearance from the floor, 1 m from the box at the "
                                 f"origin), got floor_depth={floor_depth!r}, box={box!r}")
            try:
                self._make_reference(np.random.default_rng(0))
            except RuntimeError as exc:
                raise ValueError(f"{NAME}: task='minsnap' with floor_depth={floor_depth!r} m, "
                                 f"box={box!r} m: {exc}") from None

    def _xml(self, sim_dt) -> str:
        root = ET.fromstring(resources.files(__package__).joinpath("assets/quadrotor.xml").read_text())
        root.find("option").set("timestep", repr(float(sim_dt)))
        floor = root.find("worldbody").find("geom[@name='floor']")
        floor.set("pos", f"0 0 {-self.floor_depth!r}")
        if self.motor_tau is not None:
            # "filter" (not "filterexact"): under RK4 MuJoCo integrates the
            # plain first-order filter to x^5/120 per step (x = h/tau), while
            # its exact-filter factor compounds with RK4's averaging and
            # makes the time constant too slow (2x at tau = sim_dt)
            for act in root.find("actuator"):
                act.set("dyntype", "filter")
                act.set("dynprm", repr(self.motor_tau))
        return ET.tostring(root, encoding="unicode")

    # --- references -----------------------------------------------------------

    def _make_reference(self, rng):
        t = self.task
        if t in ("hover", "recovery"):
            return refs.Setpoint(np.zeros(3))
        if t == "setpoint":
            return refs.Setpoint(self._random_points(rng, 1)[0], psi=float(rng.uniform(-np.pi, np.pi)))
        if t == "helix":
            return refs.Helix()
        if t == "circle":
            return refs.Offset(refs.Circle(1.0, 0.2), (-1.0, 0.0, 0.0))  # starts at the origin
        if t == "figure8":
            return refs.Figure8(1.0, 0.1)
        from .minsnap import MinSnapTrajectory

        # a minimum-snap path can overshoot its waypoints (by ~2 m when a short
        # segment precedes a long one): draw until the whole path keeps 0.5 m
        # from the floor and 1 m inside the box
        for _ in range(100):
            waypoints = np.vstack([np.zeros(3), self._random_points(rng, 3)])
            traj = MinSnapTrajectory(waypoints, avg_speed=1.0)
            path = np.array([traj(t)[0] for t in np.linspace(0.0, traj.T, 200)])
            if (path[:, 2].max() <= self.floor_depth - 0.5
                    and np.abs(path).max() <= self.box - 1.0):
                return traj
        raise RuntimeError(f"{self.env_id}: no minimum-snap path fits above the floor "
                           f"(floor_depth={self.floor_depth} m, box={self.box} m)")

    def _random_points(self, rng, k):
        """k points in [-2, 2]^2 x [-2, z_low] m (z down): at least 1 m above
        the floor, so that tracking them perfectly never touches it."""
        pts = rng.uniform(-2.0, 2.0, (k, 3))
        pts[:, 2] = rng.uniform(-2.0, min(2.0, self.floor_depth - 1.0), k)
        return pts

    # --- gym API ----------------------------------------------------------------

    def _get_obs_info(self):
        p, v, R, omega = state_in_notes_frame(self.data)
        t = float(self.data.time)
        p_d, v_d, a_d, j_d, s_d = self.reference(t)
        yaw = np.array(self.reference.yaw(t), dtype=float)
        e_x, e_v = p - p_d, v - v_d
        obs = np.concatenate([e_x, e_v, R.ravel(), omega, a_d, j_d, s_d, yaw])
        thrust = self.data.actuator_force.copy()
        info = {
            "pos_error": math.sqrt(float(e_x @ e_x)),
            "vel_error": math.sqrt(float(e_v @ e_v)),
            "tilt": math.acos(max(-1.0, min(1.0, float(R[2, 2])))),
            "omega_norm": math.sqrt(float(omega @ omega)),
            "position": p,
            "thrust": thrust,
            "thrust_cmd": self._thrust_cmd.copy(),
            "time": t,
        }
        return obs, info

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"p", "v", "R", "omega"}
        if unknown:
            raise ValueError(f"{self.env_id}: unknown reset options {sorted(unknown)}; known: p, v, R, omega")
        rng = self.np_random
        mujoco.mj_resetData(self.model, self.data)
        self.reference = self._make_reference(rng)
        p0, v0 = self.reference(0.0)[:2]
        R0, w0 = np.eye(3), np.zeros(3)
        if self.task == "hover":
            r = self.hover_radius
            p0 = p0 + rng.uniform(-r, r, 3)
            v0 = rng.uniform(-r, r, 3)
            axis = rng.normal(size=3)
            R0 = rotation(axis, rng.uniform(0, math.radians(30.0)))
            w0 = rng.uniform(-r, r, 3)
        elif self.task == "setpoint":
            p0, v0 = np.zeros(3), np.zeros(3)
        elif self.task == "recovery":
            phi = rng.uniform(0.0, 2 * np.pi)
            R0 = rotation((math.cos(phi), math.sin(phi), 0.0),
                          rng.uniform(0.5, 1.0) * self.recovery_angle)
        elif self.task == "helix":
            p0, v0 = np.zeros(3), np.zeros(3)  # Lee's case I starts at rest at the origin
        p0 = self._vec(options, "p", p0)
        v0 = self._vec(options, "v", v0)
        w0 = self._vec(options, "omega", w0)
        if "R" in options:
            R0 = np.asarray(options["R"], dtype=float)
            if R0.shape != (3, 3) or not np.allclose(R0.T @ R0, np.eye(3), atol=1e-9) \
                    or np.linalg.det(R0) < 0:
                raise ValueError(f"{self.env_id}: reset option R must be a rotation matrix, got {options['R']!r}")
        set_state_from_notes_frame(self.data, p0, v0, R0, w0)
        mujoco.mj_forward(self.model, self.data)
        self._gust[:] = 0.0
        self._thrust_cmd[:] = 0.0
        self._steps = 0
        obs, info = self._get_obs_info()
        info.update(clipped_fraction=0.0, diverged=False, ground_contact=False, out_of_box=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _vec(self, options, key, default):
        if key not in options:
            return default
        v = np.asarray(options[key], dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{self.env_id}: reset option {key} must be 3 finite numbers, got {options[key]!r}")
        return v

    def step(self, action):
        thrust, clipped = self._check_action(action)
        saved = self._save_state()
        d, m = self.data, self.model
        self._thrust_cmd[:] = thrust
        d.ctrl[:] = thrust
        if self.gust > 0.0:  # exact OU update over one action step
            a = math.exp(-self.action_dt / self.gust_tau)
            self._gust = a * self._gust + self.gust * math.sqrt(1 - a * a) * self.np_random.normal(size=3)
        d.xfrc_applied[self.body_id, :3] = P @ (self.wind + self._gust)
        mujoco.mj_step(m, d, self.n_substeps)
        diverged = self._finish_physics(saved)
        obs, info = self._get_obs_info()
        ground = bool(d.ncon) and bool(np.any(d.contact.geom == self.hull_id))
        out = bool(np.max(np.abs(info["position"])) > self.box)
        w = self.weights
        s = self.obs_slices
        e_x, e_v, om = obs[s["pos_error"]], obs[s["vel_error"]], obs[s["omega"]]
        up = obs[s["R"]][8]  # R33 = b3 . e3 (1 when level)
        df = (thrust - self.hover_thrust) / self.hover_thrust
        terms = {
            "reward_pos": -w["w_pos"] * float(e_x @ e_x),
            "reward_vel": -w["w_vel"] * float(e_v @ e_v),
            "reward_att": -w["w_att"] * (1.0 - float(up)),
            "reward_rate": -w["w_rate"] * float(om @ om),
            "reward_thrust": -w["w_thrust"] * float(df @ df),
            "reward_crash": -self.crash_penalty if (ground or out) else 0.0,
        }
        info.update(terms, clipped_fraction=clipped, diverged=diverged, ground_contact=ground,
                    out_of_box=out)
        terminated = diverged or ground or out
        return obs, float(sum(terms.values())), terminated, self._truncated(terminated), info

"""``ctrlgym/Quadrotor-v0``: a quadrotor on SE(3) with rotor-thrust actions.

The plant (Lee, Leok & McClamroch 2010; docs/theory.md (91)-(97)) is a
rigid body on a free joint with four thrust actuators
(``assets/quadrotor.xml``, Lee 2010's vehicle by default). The action is the
four rotor thrusts f_1..f_4 [N], held over ``action_dt``.

Frames, in one place. MuJoCo's world is z-up and its body frame is x
forward, y left, z up. Lee, Leok & McClamroch (2010) put e3 DOWN: world
(x, y, z down), body b1 forward, b2 right, b3 down, thrust along -b3,
m v_dot = m g e3 - f R e3 ("Lee's frame"). The two are related by the fixed
rotation P = diag(1, -1, -1) (pi about x; docs/theory.md (93)):

    p = P p_mj,   v = P v_mj,   R = P R_mj P,   Omega = P omega_mj

(omega_mj: MuJoCo's body-frame angular velocity). Everything the env
exposes -- observation, reference, info, reset options, wind -- is in Lee's
frame, so the controllers are the paper's equations verbatim. Its origin is
``floor_depth`` above the floor. Rotors 1..4 sit on +b1, +b2, -b1, -b2 and
spin so that the allocation holds as written:
[f, M1, M2, M3] = [[1,1,1,1],[0,-d,0,d],[d,0,-d,0],[-c,c,-c,c]] f_i
(docs/theory.md (94)). ``vehicle="crazyflie"`` is the Crazyflie 2.x of
RotorPy's parameters (:data:`ctrlgym.envs.multirotor.model.CRAZYFLIE`),
rotors on the diagonals; the controllers read the allocation of either
layout from the compiled model
(:func:`ctrlgym.envs.multirotor.model.allocation_matrix`).

Observation (float64, ``env.obs_slices``): ``pos_error`` p - p_des [m],
``vel_error`` v - v_des [m/s], ``R`` (rotation body -> world, 9 entries row
by row), ``omega`` Omega [rad/s], and the reference's feed-forward
``acc_des`` [m/s^2], ``jerk_des`` [m/s^3], ``snap_des`` [m/s^4], ``yaw_des``
(psi, psi_dot, psi_ddot) [rad, rad/s, rad/s^2] -- jerk, snap and the yaw
rates are what the geometric controller's Omega_des and Omega_des_dot
feed-forward needs.

Tasks (``task``): ``"hover"`` (hold the origin from a random nearby start),
``"setpoint"`` (fly to a random point in [-2, 2]^3 m, kept 1 m above the
floor), ``"helix"`` (Lee 2010 case I),
``"circle"`` (1 m radius, 0.2 Hz), ``"figure8"``, ``"minsnap"`` (a
minimum-snap trajectory from the origin through three random waypoints,
drawn like the setpoint, 1 m/s average speed, redrawn until the whole path
stays 0.5 m above the floor), ``"recovery"`` (hold the
origin from a large attitude error, up to ``recovery_angle``; Lee's case II
is 178 degrees). ``reset(options={"p", "v", "R", "omega"})`` sets the state.

Reward (terms in ``info``): -w_pos ||e_x|| - w_vel ||e_v||^2 - w_att (1 -
b3 . e3) - w_rate ||Omega||^2 - w_thrust ||(f - f_hover) / f_hover||^2. The
position term is the distance, not its square, so that the last centimetres
to the reference are still worth flying (a squared error makes a 0.2 m
offset nearly free, and RL agents hovered there). With ``w_precision`` > 0
(default 0: no term) the reward also has + w_precision exp(-||e_x||^2 /
s^2), s = ``precision_scale`` [m]: a reward that is steep within a few s
of the reference, for training (``info["reward_precision"]``; the crash's
cost-to-go counts it too). Episodes end on ground
contact (``info["ground_contact"]``; with ``floor_ends_episode=False`` the
hull rests on the floor instead and may take off again; docs/theory.md
(123)), on leaving the box |p_i| <= ``box``
(``info["out_of_box"]``), or on divergence; truncated after
``episode_seconds``. The step that ends an episode early by floor contact or
leaving the box also pays its own reward once more for every step left in
the episode (``crash_cost_to_go``, on by default: a crash costs what staying
at the crash state to the end would, so an RL agent cannot gain by crashing
early out of negative per-step rewards) and ``-crash_penalty`` (default 0)
(``info["reward_crash"]``: both together).

Disturbances (Lee's frames, all off by default): ``wind`` (a constant force
[N], world frame), ``gust`` (an Ornstein-Uhlenbeck gust on top of it) and
``disturbance=(force_std, torque_std)``: at every reset a constant force
F ~ N(0, force_std^2 I_3) [N] (world frame, e3 down; added to the wind) and
a constant torque tau ~ N(0, torque_std^2 I_3) [N m] about the centre of
mass (body frame: b1 forward, b2 right, b3 down) are drawn from a child of
the env's generator, so that the start states and the gusts are those of
the env without it, and held for the episode (``env.disturbance_wrench``;
``info["disturbance_force"]``, ``info["disturbance_torque"]`` at reset;
docs/theory.md (136), (137)). MuJoCo's ``xfrc_applied`` takes the torque in
its world frame: the env writes R_mj P tau with the attitude at the start
of each action and holds it over the action's physics steps, as it holds
the thrusts (an approximation: within an action the held torque drifts in
the body frame from tau by at most |Omega| action_dt |tau|).

Privileged state (``env.privileged_state()``, ``env.privileged_slices``;
:meth:`ctrlgym.envs.base.MujocoControlEnv.privileged_state`): the plant's
parameters, then ``external_force`` (wind + gust + disturbance force [N],
world frame), ``disturbance_torque`` tau [N m] (body frame) and ``thrust``
(the rotors' actual thrusts [N], which lag the command under ``motor_tau``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from operator import sub as _sub

import gymnasium as gym
import mujoco
import numpy as np

from .. import disturbances, options, plant, registration
from ..base import Metric, MujocoControlEnv, dot
from ..columns import FLOATS, Elements, precision_term, sum_sq
from ..mjcf import load_asset
from . import quad_reference as refs
from .model import (
    ARM_LENGTH_RANGE,
    C_TF_RANGE,
    CRAZYFLIE,
    INERTIA_RANGE,
    LEE2010_THRUST_LIMITS,
    MASS_RANGE,
    MOTOR_TAU_MAX,
    P_SIGNS,
    THRUST_MAX_HOVER_MULTIPLE,
    G,
    P,
    crazyflie_thrust_limits,
    lee_state,
    rotation,
    set_crazyflie,
    set_motor_lag,
    set_state_from_lee_frame,
    set_vehicle,
    vehicle_parameters,
)

#: bounds of the external force [N] (wind, gust, disturbance) and torque
#: [N m] keywords: 1000 N accelerates the 4.34 kg vehicle at 230 m/s^2, out
#: of the default 10 m box in 0.3 s at 70 m/s, well below max_qvel
MAX_FORCE = 1e3
MAX_TORQUE = 100.0
#: success radius [m]: |p - p_des| below it at the end of the episode
SUCCESS_RADIUS = 0.05


# --- the per-step math, written once: the single env calls these on Python
# floats, the native batch (envs/multirotor/quadrotor_batch.py) on (N,)
# columns of worlds (envs/columns.py) ---


def crashed(ground_contact, out_of_box, floor_ends_episode: bool):
    """The steps that end an episode early and pay the crash terms: leaving
    the box, or floor contact if ``floor_ends_episode`` (bools or bool
    arrays).

    Args:
        ground_contact: whether the hull touches the floor (a bool or an
            array of worlds).
        out_of_box: whether |p_i| > box for some i (the same form).
        floor_ends_episode: whether floor contact is a crash.

    Returns:
        A bool, or a bool array over the worlds.
    """
    return out_of_box | (ground_contact & floor_ends_episode)


def reward_terms(
    weights,
    pos_error,
    vel_sq,
    attitude,
    rate_sq,
    thrust_sq,
    crash,
    crash_penalty,
    steps_left,
    precision=None,
    el: Elements = FLOATS,
) -> dict:
    """The reward terms of the module docstring, on floats or on arrays of
    worlds (the same operations in the same order: the same bits).

    Args:
        weights: ``{"w_pos", "w_vel", "w_att", "w_rate", "w_thrust"}``.
        pos_error: ||e_x|| [m].
        vel_sq: ||e_v||^2 [m^2/s^2].
        attitude: the attitude term's error [-]: 1 - b3 . e3 (the
            quadrotor), Psi(R, R_des) (the hexarotor's attitude reference).
        rate_sq: ||Omega||^2 [rad^2/s^2].
        thrust_sq: ||(f - f_hover) / f_hover||^2 [-].
        crash: whether this step crashed (:func:`crashed`).
        crash_penalty: paid once by a crash step [-].
        steps_left: the steps the crash cuts off, each paid at this step's
            reward (``crash_cost_to_go``), or None.
        precision: ``(w_precision, precision_scale)`` [-, m] of the term
            w exp(-||e_x||^2 / s^2), or None (no term).
        el: the items' kind (:mod:`ctrlgym.envs.columns`; read with
            ``precision``).

    Returns:
        ``{"pos", "vel", "att", "rate", "thrust", "crash"}``, and
            ``"precision"`` with ``precision``; ``crash`` is 0 where no crash
            happened.
    """
    terms = {
        "pos": -weights["w_pos"] * pos_error,
        "vel": -weights["w_vel"] * vel_sq,
        "att": -weights["w_att"] * attitude,
        "rate": -weights["w_rate"] * rate_sq,
        "thrust": -weights["w_thrust"] * thrust_sq,
    }
    if precision is not None:
        terms["precision"] = precision_term(precision, pos_error * pos_error, el)
    if isinstance(crash, np.ndarray):  # a batch: every world's cost, kept where it crashed
        terms["crash"] = np.where(crash, _crash_cost(terms, crash_penalty, steps_left), 0.0)
    else:  # one env on Python floats: computed only on a crash step
        terms["crash"] = _crash_cost(terms, crash_penalty, steps_left) if crash else 0.0
    return terms


def _crash_cost(terms, crash_penalty, steps_left):
    """-crash_penalty, plus this step's reward for each of ``steps_left``."""
    cost = -crash_penalty
    if steps_left is not None:
        r = terms["pos"] + terms["vel"] + terms["att"] + terms["rate"] + terms["thrust"]
        if "precision" in terms:
            r = r + terms["precision"]
        cost = cost + steps_left * r
    return cost


def is_success(pos_error, ground_contact, out_of_box):
    """Still flying (no floor contact, inside the box) within
    :data:`SUCCESS_RADIUS` of the reference (floats or arrays).

    Args:
        pos_error: |p - p_des| [m], a float or an array of worlds.
        ground_contact: floor contact (a bool, or a bool array).
        out_of_box: outside the box (a bool, or a bool array).

    Returns:
        A numpy bool (an array of bools for arrays).
    """
    return np.logical_and(pos_error < SUCCESS_RADIUS, np.logical_not(ground_contact | out_of_box))


TASKS = ("hover", "setpoint", "helix", "circle", "figure8", "minsnap", "recovery")
OBS_LAYOUT = (
    ("pos_error", 3),
    ("vel_error", 3),
    ("R", 9),
    ("omega", 3),
    ("acc_des", 3),
    ("jerk_des", 3),
    ("snap_des", 3),
    ("yaw_des", 3),
)


def observe(x, ref, yaw, thrust, thrust_cmd, t, el: Elements = FLOATS):
    """The observation and ``info`` from Lee's state, written once for the
    single env and the native batch.

    Each sequence holds one item per coordinate, Python floats (the single
    env) or ``(N,)`` columns (the batch); see :mod:`ctrlgym.envs.columns`.

    Args:
        x: Lee's state, 18 items (:func:`lee_state`): p [m], v [m/s], R
            row by row, Omega [rad/s].
        ref: the reference p, v, a, j, s at t, 15 items ([m], [m/s],
            [m/s^2], [m/s^3], [m/s^4]).
        yaw: (psi, psi_dot, psi_ddot) at t [rad, rad/s, rad/s^2], 3 items.
        thrust: the rotors' actual thrusts [N], an array (copied).
        thrust_cmd: the commanded thrusts [N], an array (copied).
        t: the time [s], an item.
        el: the items' kind.

    Returns:
        ``(obs, sq, info)``: the observation (e_x, e_v, R, Omega, a_des,
        j_des, s_des, yaw: 30 wide), the squared norms (||e_x||^2,
        ||e_v||^2, ||Omega||^2) the reward reads, and the step's ``info``
        terms (without the contact flags of the termination).
    """
    e = list(map(_sub, x[:6], ref[:6]))  # (e_x, e_v)
    obs = el.pack(e + x[6:] + ref[6:] + yaw)
    sq = (sum_sq(e[:3]), sum_sq(e[3:]), sum_sq(x[15:18]))
    info = {
        "pos_error": el.sqrt(sq[0]),
        "vel_error": el.sqrt(sq[1]),
        "tilt": el.acos(x[14]),  # the angle between b3 and e3: acos(R33)
        "omega_norm": el.sqrt(sq[2]),
        "position": el.pack(x[:3]),
        "thrust": thrust.copy(),
        "thrust_cmd": thrust_cmd.copy(),
        "time": t,
    }
    return obs, sq, info


def obs_layout() -> dict[str, slice]:
    out, i = {}, 0
    for k, n in OBS_LAYOUT:
        out[k] = slice(i, i + n)
        i += n
    return out


# --- frames -----------------------------------------------------------------


O = options
QUAD_OPTIONS = (
    O.Option("task", "hover", "", O.choice(*TASKS), "the reference (module docstring)"),
    O.Option(
        "vehicle",
        "default",
        "",
        O.choice("default", "lee2010", "crazyflie"),
        "'default' and 'lee2010': Lee 2010's airframe ('lee2010' widens the thrust limits to "
        "LEE2010_THRUST_LIMITS); 'crazyflie': the Crazyflie 2.x of RotorPy's parameters "
        "(CRAZYFLIE; rotors on the diagonals)",
    ),
    O.Option(
        "thrust_limits",
        None,
        "N",
        O.optional(O.pair(-O.MAX_ACTION, O.MAX_ACTION, "N")),
        "(f_min, f_max) per rotor; None: (0, 2.5 m g / 4) for 'default', "
        "LEE2010_THRUST_LIMITS for 'lee2010', k_eta w^2 at the rotor speed limits for "
        "'crazyflie'",
    ),
    O.Option(
        "motor_tau",
        None,
        "s",
        O.optional(O.positive(MOTOR_TAU_MAX)),
        "first-order rotor lag (None: thrust = command)",
    ),
    O.Option(
        "wind",
        None,
        "N",
        O.optional(O.vector(3, "forces [N]", MAX_FORCE)),
        "constant force on the vehicle (Lee's frame, e3 down); None: none",
        count=3,
    ),
    O.Option(
        "gust", 0.0, "N", O.nonneg(MAX_FORCE), "standard deviation of an Ornstein-Uhlenbeck gust"
    ),
    O.Option("gust_tau", 1.0, "s", O.positive(), "correlation time of the gust"),
    O.Option(
        "disturbance",
        None,
        "N, N m",
        # at most 1000 N and 100 N m: far past any vehicle here (the quadrotor
        # weighs 43 N; its rotors give about 8.5 N m), yet simulable: 100 N m
        # on J ~ 0.08 kg m^2 takes 0.8 s to pass max_qvel's default 1e3 rad/s
        O.optional(
            O.nonneg_tuple(("force_std", "torque_std"), "N, N m", hi=(MAX_FORCE, MAX_TORQUE))
        ),
        "per-episode constant force F ~ N(0, force_std^2 I) (Lee's world frame, e3 down, added "
        "to the wind) and torque tau ~ N(0, torque_std^2 I) about the centre of mass (Lee's "
        "body frame), drawn at reset from a child of the env's generator "
        "(env.disturbance_wrench); None: none",
    ),
    O.Option("box", 10.0, "m", O.positive(), "|p_i| beyond this ends the episode"),
    O.Option("floor_depth", 2.0, "m", O.positive(), "the floor is this far below the origin"),
    O.Option("hover_radius", 0.5, "m", O.nonneg(), "hover reset range (< box)"),
    O.Option(
        "recovery_angle",
        math.radians(178.0),
        "rad",
        O.real(0.0, math.pi),
        "largest initial attitude error of the recovery task",
    ),
    O.Option("w_pos", 1.0, "1/m", O.nonneg(O.MAX_WEIGHT), "weight of -||e_x||"),
    O.Option("w_vel", 0.1, "s^2/m^2", O.nonneg(O.MAX_WEIGHT), "weight of -||e_v||^2"),
    O.Option("w_att", 1.0, "-", O.nonneg(O.MAX_WEIGHT), "weight of -(1 - b3 . e3)"),
    O.Option("w_rate", 0.01, "s^2/rad^2", O.nonneg(O.MAX_WEIGHT), "weight of -||Omega||^2"),
    O.Option(
        "w_thrust", 0.01, "-", O.nonneg(O.MAX_WEIGHT), "weight of -||(f - f_hover) / f_hover||^2"
    ),
    *O.precision_options("m", "||e_x||", "reference"),
    O.Option(
        "crash_penalty", 0.0, "-", O.nonneg(), "paid once on floor contact or leaving the box"
    ),
    O.Option(
        "crash_cost_to_go",
        True,
        "",
        O.boolean(),
        "a crash also pays the crashing step's reward once per step left in the episode",
    ),
    O.Option(
        "floor_ends_episode",
        True,
        "",
        O.boolean(),
        "floor contact is a crash; False: the vehicle may rest on the floor and take off again",
    ),
)


class QuadrotorEnv(MujocoControlEnv):
    """Quadrotor; see the module docstring for frames, spaces, tasks, reward.

    ``task="minsnap"`` needs a floor and box that a waypoint path fits
    (checked at construction: floor_depth >= 0.5, box >= 1 and one drawn
    path that fits).
    """

    env_id = registration.QUAD_ID
    OPTIONS = QUAD_OPTIONS
    RESET_OPTIONS = ("p", "v", "R", "omega")
    CAMERA = "chase"
    ACTION_UNIT = "N"
    SUCCESS = (
        "still flying at the end of the episode (no floor contact, inside the box, "
        "not diverged) within 5 cm of the reference (|p - p_des| < 0.05 m)"
    )
    METRICS = (
        Metric(
            "final_pos_error", "m", "position error |p - p_des| at the end", "pos_error", "final"
        ),
        Metric("rms_pos_error", "m", "RMS position error over the episode", "pos_error", "rms"),
        Metric("max_tilt", "rad", "largest angle between b3 and e3", "tilt", "max"),
        Metric(
            "ground_contact",
            "-",
            "fraction of episodes that hit the floor",
            "ground_contact",
            "max",
        ),
        Metric("out_of_box", "-", "fraction of episodes that left the box", "out_of_box", "max"),
    )
    ERROR_SERIES = ("pos_error", "position error |p - p_des| [m]")
    ERROR_SLICES = (("pos_error", None),)  # p - p_des [m]
    VARIANTS = {
        "default": {},
        "lee2010-helix": {"vehicle": "lee2010", "task": "helix"},
        "circle": {"task": "circle"},
        "minsnap": {"task": "minsnap"},
        "recovery": {"task": "recovery", "vehicle": "lee2010"},
        "motor-lag-wind": {"motor_tau": 0.02, "wind": (1.0, 0.0, 0.0), "gust": 0.5},
        "crazyflie": {"vehicle": "crazyflie", "motor_tau": CRAZYFLIE["tau_m"]},
    }

    def _configure(self, cfg) -> str:
        env = self.env_id
        self.task, self.vehicle = cfg["task"], cfg["vehicle"]
        sim_dt = cfg["sim_dt"]
        self.motor_tau = cfg["motor_tau"]
        if self.motor_tau is not None and self.motor_tau < sim_dt / 2.5:
            raise ValueError(
                f"{env}: motor_tau={self.motor_tau} s is too fast for sim_dt={sim_dt} "
                f"s (RK4 needs sim_dt / motor_tau < 2.78; use motor_tau >= "
                f"{sim_dt / 2.5:g})"
            )
        self.wind = np.zeros(3) if cfg["wind"] is None else cfg["wind"]
        self.gust, self.gust_tau = cfg["gust"], cfg["gust_tau"]
        self.disturbance = cfg["disturbance"]
        self.box, self.floor_depth = cfg["box"], cfg["floor_depth"]
        self.hover_radius = cfg["hover_radius"]
        if self.hover_radius >= self.box:
            raise ValueError(
                f"{env}: hover_radius={self.hover_radius!r} m must be < "
                f"box={self.box!r} m (the hover start must be inside the box)"
            )
        self.recovery_angle = cfg["recovery_angle"]
        self.weights = {k: cfg[k] for k in ("w_pos", "w_vel", "w_att", "w_rate", "w_thrust")}
        #: (w_precision, precision_scale), or None without the term
        self.precision = O.precision(cfg)
        self.crash_penalty = cfg["crash_penalty"]
        self.crash_cost_to_go = cfg["crash_cost_to_go"]
        self.floor_ends_episode = cfg["floor_ends_episode"]
        if cfg["thrust_limits"] is not None:
            lo, hi = cfg["thrust_limits"]
            if not lo < hi:
                raise ValueError(
                    f"{env}: thrust_limits must be finite with f_min < f_max, "
                    f"got {cfg['thrust_limits']!r}"
                )
        return self._xml(sim_dt)

    # the ranges span the Crazyflie (0.03 kg, J ~ 1.4e-5 kg m^2, d = 0.046 m)
    # to vehicles far heavier than Lee 2010's 4.34 kg, by decades each way
    PLANT = {
        "mass": plant.Parameter("kg", "m, the vehicle's mass", *MASS_RANGE),
        "J": plant.Parameter(
            "kg m^2",
            "the principal moments of inertia J_11, J_22, J_33 (Lee's b1, b2, b3)",
            *INERTIA_RANGE,
        ),
        "arm_length": plant.Parameter(
            "m", "d, the distance of each rotor from the centre", *ARM_LENGTH_RANGE
        ),
        "c_tf": plant.Parameter(
            "m", "c_tf, the rotor's reaction torque per newton of thrust", *C_TF_RANGE
        ),
        "motor_tau": plant.Parameter(
            "s", "the rotor time constant (only with motor_tau set)", 0.0, MOTOR_TAU_MAX
        ),
    }

    def _plant_constraints(self):
        return (
            plant.Constraint("sim_dt / motor_tau < 2.5 (RK4 on the rotor lag)", {"motor_tau": -1}),
        )

    PLANT_SHARED = frozenset({"J"})

    def _plant_nominal(self) -> dict:
        p = vehicle_parameters(mujoco.MjModel.from_xml_string(self.mjcf))
        out = {"mass": p["m"], "J": np.diag(p["J"]).copy(), "arm_length": p["d"], "c_tf": p["c"]}
        if self.motor_tau is not None:
            out["motor_tau"] = float(self.motor_tau)
        return out

    def _plant_xml(self, values) -> str:
        # before MuJoCo's compiler, which refuses such an inertia less clearly
        J = np.sort(values["J"])
        if J[0] + J[1] < J[2]:
            raise ValueError(
                f"{self.env_id}: the plant's inertia J={np.asarray(values['J']).tolist()} kg m^2 "
                "is no rigid body's (each principal moment must be at most the sum of the "
                "other two)"
            )
        return self._xml(self.sim_dt, values)

    def _check_plant(self, values, model) -> None:
        tau, sim_dt = values.get("motor_tau"), self.sim_dt
        if tau is not None and tau < sim_dt / 2.5:
            raise ValueError(
                f"{self.env_id}: the plant's motor_tau={tau!r} s is too fast for sim_dt="
                f"{sim_dt} s (RK4 needs sim_dt / motor_tau < 2.78)"
            )

    def _setup(self) -> None:
        env = self.env_id
        # the nominal vehicle (the reward's hover thrust and the neutral action
        # are the task's, whatever the simulated plant: env.plant)
        nom = self.plant_nominal
        self.params = {
            "m": nom["mass"],
            "J": np.diag(nom["J"]),
            "d": nom["arm_length"],
            "c": nom["c_tf"],
        }
        self.n_rotors = self.model.nu
        self.hover_thrust = self._hover_thrust()
        lim = self.config["thrust_limits"]
        if lim is None:
            lim = self._default_thrust_limits()
        lo, hi = (float(x) for x in lim)
        self.thrust_limits = (lo, hi)
        self.body_id = self.model.body("quad").id
        self.hull_id = self.model.geom("hull").id
        self.obs_slices = obs_layout()
        dim = sum(n for _, n in OBS_LAYOUT)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float64)
        self.action_space = gym.spaces.Box(lo, hi, (self.n_rotors,), np.float64)
        self.reference = refs.Setpoint(np.zeros(3))
        self.wind_model = disturbances.Wind(self.wind, self.gust, self.gust_tau, self.action_dt, P)
        self.disturbance_model = (
            None
            if self.disturbance is None
            else disturbances.RandomWrench(*self.disturbance, P_SIGNS)
        )
        self.thrust_command = np.zeros(self.n_rotors)  # the last commanded thrusts [N]
        self._obs_sq = (None, ())  # (obs, ||e_x||^2, ||e_v||^2, ||Omega||^2) of the last _observe
        if self.task == "minsnap":  # refuse a floor/box that no waypoint path fits, at construction
            if self.floor_depth < 0.5 or self.box < 1.0:  # the path starts at the origin
                raise ValueError(
                    f"{env}: task='minsnap' needs floor_depth >= 0.5 m and box >= 1 m "
                    f"(0.5 m clearance from the floor, 1 m from the box at the "
                    f"origin), got floor_depth={self.floor_depth!r}, box={self.box!r}"
                )
            try:
                self._make_reference(np.random.default_rng(0))
            except RuntimeError as exc:
                raise ValueError(
                    f"{env}: task='minsnap' with floor_depth={self.floor_depth!r} m, "
                    f"box={self.box!r} m: {exc}"
                ) from None

    def _hover_thrust(self) -> float:
        """The thrust per rotor [N] that holds the nominal vehicle level: m g / 4."""
        return self.params["m"] * G / 4.0

    def _default_thrust_limits(self) -> tuple[float, float]:
        """(f_min, f_max) [N] per rotor when ``thrust_limits`` is None."""
        return {
            "default": (0.0, THRUST_MAX_HOVER_MULTIPLE * self.hover_thrust),
            "lee2010": LEE2010_THRUST_LIMITS,
            "crazyflie": crazyflie_thrust_limits(),
        }[self.vehicle]

    def _xml(self, sim_dt, values=None) -> str:
        """The MJCF: the asset's vehicle, or one with the plant ``values``
        (mass, J, arm_length, c_tf, motor_tau; :attr:`PLANT`)."""
        root = load_asset(__package__, "quadrotor.xml", sim_dt)
        world = root.find("worldbody")
        world.find("geom[@name='floor']").set("pos", f"0 0 {-self.floor_depth!r}")
        self._set_airframe(root, values)
        motor_tau = self.motor_tau if values is None else values.get("motor_tau", self.motor_tau)
        set_motor_lag(root, motor_tau)
        return ET.tostring(root, encoding="unicode")

    def _set_airframe(self, root, values) -> None:
        """Make the parsed asset's vehicle this env's: the preset, then the
        plant ``values`` (None: the nominal vehicle)."""
        if self.vehicle == "crazyflie":
            set_crazyflie(root)
        if values is not None:
            set_vehicle(root, values)

    # --- references -----------------------------------------------------------

    def _make_reference(self, rng):
        t = self.task
        if t in ("hover", "recovery"):
            return refs.Setpoint(np.zeros(3))
        if t == "setpoint":
            return refs.Setpoint(
                self._random_points(rng, 1)[0], psi=float(rng.uniform(-np.pi, np.pi))
            )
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
            if path[:, 2].max() <= self.floor_depth - 0.5 and np.abs(path).max() <= self.box - 1.0:
                return traj
        raise RuntimeError(
            f"{self.env_id}: no minimum-snap path fits above the floor "
            f"(floor_depth={self.floor_depth} m, box={self.box} m)"
        )

    def _random_points(self, rng, k):
        """k points in [-2, 2]^2 x [-2, z_low] m (z down): at least 1 m above
        the floor, so that tracking them perfectly never touches it."""
        pts = rng.uniform(-2.0, 2.0, (k, 3))
        pts[:, 2] = rng.uniform(-2.0, min(2.0, self.floor_depth - 1.0), k)
        return pts

    # --- hooks of the template (reset, step) ---------------------------------------

    def _observe(self):
        t = self.data.time
        mujoco.mju_quat2Mat(self._R_mj, self._quat)
        x = lee_state(self._qpos.tolist(), self._qvel.tolist(), self._R_mj.tolist())
        yaw = list(map(float, self.reference.yaw(t)))
        obs, sq, info = observe(
            x, refs.flat(self.reference, t), yaw, self._actuator_force, self.thrust_command, t
        )
        self._obs_sq = (obs, sq)  # reused by _reward_terms
        return obs, info

    def _bind(self) -> None:
        super()._bind()
        d = self.data
        self._quat, self._actuator_force = d.qpos[3:7], d.actuator_force
        self._R_mj = np.zeros(9)

    def _reset_info(self) -> dict:
        info = {"ground_contact": False, "out_of_box": False}
        if self.disturbance_model is not None:
            w = self.disturbance_model.wrench
            info.update(disturbance_force=w[:3].copy(), disturbance_torque=w[3:].copy())
        return info

    @property
    def disturbance_wrench(self) -> np.ndarray:
        """The episode's disturbance (``disturbance``), shape (6,): the force
        F [N] in Lee's world frame (e3 down), then the torque tau [N m] about
        the centre of mass in Lee's body frame (b1 forward, b2 right, b3
        down); zeros without ``disturbance`` (a copy)."""
        dist = self.disturbance_model
        return np.zeros(6) if dist is None else dist.wrench.copy()

    def _draw_disturbance(self):
        """Draw the episode's disturbance wrench from a child of the env's
        generator (spawning draws nothing from its own stream: the start
        state and the gusts are those of the env without ``disturbance``);
        returns the force to add to the wind (None: none)."""
        dist = self.disturbance_model
        if dist is None:
            return None
        w = dist.draw(self.np_random.spawn(1)[0])
        return w[:3] if dist.has_force else None

    def _privileged_extra_layout(self) -> tuple[tuple[str, int], ...]:
        return (("external_force", 3), ("disturbance_torque", 3), ("thrust", self.n_rotors))

    def _privileged_extra(self) -> np.ndarray:
        """``external_force``: wind + gust + disturbance force [N] acting over
        the last action (at a reset: the wind and the disturbance force, the
        gust being 0), Lee's world frame; ``disturbance_torque`` tau [N m],
        Lee's body frame; ``thrust``: the rotors' actual thrusts [N]
        (``data.actuator_force``: behind the command under ``motor_tau``)."""
        return np.concatenate(
            [self.wind_model.total(), self.disturbance_wrench[3:], self._actuator_force]
        )

    def _reset_state(self, options) -> None:
        rng = self.np_random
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
            R0 = rotation(
                (math.cos(phi), math.sin(phi), 0.0), rng.uniform(0.5, 1.0) * self.recovery_angle
            )
        elif self.task == "helix":
            p0, v0 = np.zeros(3), np.zeros(3)  # Lee's case I starts at rest at the origin
        # a start beyond the box or faster than max_qvel would end at once
        if "p" in options:
            p0 = self.vector_option("p", options["p"], 3, limit=self.box)
        if "v" in options:
            v0 = self.vector_option("v", options["v"], 3, limit=self.max_qvel)
        if "omega" in options:
            w0 = self.vector_option("omega", options["omega"], 3, limit=self.max_qvel)
        if "R" in options:
            R0 = np.asarray(options["R"], dtype=float)
            if (
                R0.shape != (3, 3)
                or not np.allclose(R0.T @ R0, np.eye(3), atol=1e-9)
                or np.linalg.det(R0) < 0
            ):
                raise ValueError(
                    f"{self.env_id}: reset option R must be a rotation matrix, got {options['R']!r}"
                )
        set_state_from_lee_frame(self.data, p0, v0, R0, w0)
        mujoco.mj_forward(self.model, self.data)
        self.wind_model.reset(self._draw_disturbance())
        self.thrust_command[:] = 0.0

    def _simulate(self, thrust) -> None:
        d = self.data
        self.thrust_command[:] = thrust
        d.ctrl[:] = thrust
        self.wind_model.apply(d, self.body_id, self.np_random)
        dist = self.disturbance_model
        if dist is not None and dist.has_torque:  # held over the substeps, as the thrusts
            dist.apply_torque(d, self.body_id, self._quat)
        mujoco.mj_step(self.model, d, self.n_substeps)

    def _terminated(self, obs, info) -> bool:
        d = self.data
        ground = bool(d.ncon) and bool(np.any(d.contact.geom == self.hull_id))
        out = max(map(abs, info["position"].tolist())) > self.box
        info.update(ground_contact=ground, out_of_box=out)
        return self._crashed(info)

    def _crashed(self, info) -> bool:
        """Leaving the box, or floor contact if ``floor_ends_episode``: the
        steps that end the episode and pay the crash terms (:func:`crashed`)."""
        return crashed(info["ground_contact"], info["out_of_box"], self.floor_ends_episode)

    def _attitude_cost(self, obs) -> float:
        """The attitude term's error, 1 - R33 = 1 - b3 . e3 (0 when level)."""
        return 1.0 - obs.item(self.obs_slices["R"].start + 8)

    def _reward_terms(self, obs, info, thrust) -> dict[str, float]:
        s = self.obs_slices
        if self._obs_sq[0] is obs:  # the observation just made: its squares, reused
            sq = self._obs_sq[1]
        else:
            o = obs.tolist()
            sq = [dot(o[s[k]], o[s[k]]) for k in ("pos_error", "vel_error", "omega")]
        f0 = self.hover_thrust
        df = [(f - f0) / f0 for f in thrust.tolist()]
        left = (self._max_steps - self._steps) if self.crash_cost_to_go else None
        return reward_terms(
            self.weights,
            math.sqrt(sq[0]),
            sq[1],
            self._attitude_cost(obs),
            sq[2],
            dot(df, df),
            self._crashed(info),
            self.crash_penalty,
            left,
            self.precision,
        )

    def neutral_action(self) -> np.ndarray:
        """The hover thrust (m g / 4 [N] for a quadrotor) on each rotor,
        clipped to the limits."""
        lo, hi = self.thrust_limits
        return np.full(self.n_rotors, min(max(self.hover_thrust, lo), hi))

    def _is_success(self, info) -> bool:
        return is_success(info["pos_error"], info["ground_contact"], info["out_of_box"])

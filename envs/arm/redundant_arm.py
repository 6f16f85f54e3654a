"""``ctrlgym/RedundantArm-v0``: null-space control of a planar redundant arm.

The plant is a planar serial arm of ``n_links`` revolute joints (uniform-rod
links, RK4 at ``sim_dt``); its end-effector task x (task ``"x"``, m = 1) or
(x, y) (task ``"xy"``, m = 2) is held at the target by the built-in task-space
inverse-dynamics controller of :mod:`ctrlgym.envs.arm.task_space`, recomputed at
every physics step. The agent's action is the null-space torque tau_null [N m],
held over ``action_dt`` and added through the dynamically consistent
projector N^T, so it can shape the self-motion but never the task
(Khatib 1987; docs/theory.md (7)-(14)).

Observation (float64, layout in ``env.obs_slices``):

==============  ======  =====================================================
slice           size    meaning [unit]
==============  ======  =====================================================
``q``           n       joint angles q, wrapped to [-pi, pi) [rad]
``q_dot``       n       joint velocities [rad/s]
``task_error``  m       x - x_des [m]
``task_dot``    m       end-effector velocity x_dot [m/s]
``null_dot``    n - m   null-space velocity n_dot = Z_bar q_dot (Z of
                        :func:`ctrlgym.envs.arm.dynamics.nullspace_basis`)
==============  ======  =====================================================

With ``joint_position_limits`` the observation adds ``q_limit`` (n,
2 (q - q_min) / (q_max - q_min) - 1: -1 and 1 at the limits) and with
``joint_speed_limit`` ``q_dot_limit`` (n, q_dot / v_max); the built-in
controller keeps both by saturation in the null space (SNS;
:mod:`ctrlgym.envs.arm.joint_limits`, docs/theory.md (51d)-(51h)) and ``info``
adds ``saturated_joints``, ``limit_level``, ``limit_scales`` and
``limit_violated`` (over the action).

With ``task_stack`` (see :class:`RedundantArmEnv`) ``task_error`` and
``task_dot`` hold the stacked coordinates of all tasks (m = sum m_i; per-task
slices ``task<i>_error``, ``task<i>_dot``) and ``null_dot`` the
max(0, n - m) null coordinates of the whole stack.

Reward (terms also in ``info``): ``w_objective * r_objective + w_torque *
r_torque`` with r_torque = -||tau_null||^2 [N^2 m^2] and r_objective chosen by
``objective``:

- ``"null_energy"`` (default): -1/2 n_dot^T Lambda_n n_dot [J], the null-space
  kinetic energy: "stop the self-motion without touching the task";
- ``"posture"``: -1/2 ||wrap(q - posture)||^2 [rad^2];
- ``"manipulability"``: +sqrt(det(J J^T)) [m^m].

``info`` keys: ``task_error`` [m] (norm), ``null_energy`` [J], ``null_speed``
(||n_dot||), ``joint_speed`` [rad/s] (||q_dot||), ``kinetic_energy`` [J],
``joint_torque`` [N m] (total torque of the last physics step),
``tau_null`` [N m] (the applied, clipped action), ``manipulability`` [m^m],
``clipped_fraction``, ``diverged``, ``time`` [s], ``reward_<term>``, and on
the last step of an episode ``is_success`` (:attr:`RedundantArmEnv.SUCCESS`).

Model error (docs/theory.md §5): ``controller_model`` gives the built-in
controller a model of its own (``"exact"``: the simulated plant's, the
default; ``"nominal"``: the keywords' arm whatever ``plant``/``randomize``
make the plant; or scale factors of the nominal ``link_masses`` and
``link_lengths``). It then computes M, h, J and J_dot on a private
``MjData`` of that model at the measured state, every physics step, and
tau_null leaks into the task by J M^-1 N_hat^T (docs/theory.md (125)).
``reset`` adds ``info["controller_<name>"]`` (the controller model's
values) when it is not exact.

Reset: a uniformly random configuration moved onto the task manifold
(|x - x_des| <= ``init_task_error``, away from singularities), at rest in the
task and with a random null-space velocity of joint speed in
``init_null_speed``. ``reset(options={"q": q0, "q_dot": q_dot0})`` starts from
a given state instead. Episodes are truncated after ``episode_seconds``;
they terminate only on divergence.
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np

from .. import compiled, disturbances, options, plant, registration
from ..base import Metric, MujocoControlEnv, dot
from ..columns import FLOATS, Elements
from . import dynamics, hierarchy, joint_limits
from .model import build_arm_xml
from .task_space import TaskGains, TaskSpaceController

TASK_DIMS = {"x": 1, "xy": 2}
#: Largest joint speed of the initial null motion [rad/s] (``init_null_speed``)
MAX_INIT_SPEED = 1e6
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
OBJECTIVES = ("null_energy", "posture", "manipulability")

#: success at the end of an episode: joint speed ||q_dot|| [rad/s] and task
#: error |x - x_des| [m] below these
SUCCESS_JOINT_SPEED = 0.05
SUCCESS_TASK_ERROR = 1e-3


# --- the per-step math, written once: the single env calls these on Python
# floats, the native batch (envs/arm/redundant_arm_batch.py) on arrays ---


def reward_terms(
    objective, w_objective, null_energy, posture_sq, manipulability, w_torque, torque_sq
) -> dict:
    """``{objective: w_objective * value, "torque": -w_torque ||tau_null||^2}``
    with value -E_null (``"null_energy"``), -1/2 ||wrap(q - q_posture)||^2
    (``"posture"``) or the manipulability w (``"manipulability"``), on floats
    or arrays of worlds.

    Args:
        objective: one of :data:`OBJECTIVES`.
        w_objective: the objective's weight [-].
        null_energy: E_null = 1/2 n_dot^T Lambda_n n_dot [J].
        posture_sq: ||wrap(q - q_posture)||^2 [rad^2] (read for ``"posture"`` only).
        manipulability: w = sqrt(det(J J^T)) [m^m].
        w_torque: the torque weight [1/(N m)^2].
        torque_sq: ||tau_null||^2 [(N m)^2].

    Returns:
        The two reward terms by name (floats, or arrays of the inputs' shape).
    """
    if objective == "null_energy":
        value = -null_energy
    elif objective == "posture":
        value = -0.5 * posture_sq
    else:
        value = manipulability
    return {objective: w_objective * value, "torque": -w_torque * torque_sq}


def is_success(joint_speed, task_error):
    """The null motion stopped and the task held (floats or arrays):
    ||q_dot|| < :data:`SUCCESS_JOINT_SPEED` and |x - x_des| <
    :data:`SUCCESS_TASK_ERROR`.

    Args:
        joint_speed: ||q_dot|| [rad/s], a float or an array of worlds.
        task_error: |x - x_des| [m], of the same shape.

    Returns:
        A numpy bool (an array of bools for arrays).
    """
    return np.logical_and(joint_speed < SUCCESS_JOINT_SPEED, task_error < SUCCESS_TASK_ERROR)


def observe_two_link(M, J, qpos, qvel, err, joint_torque, tau_null, t, el: Elements = FLOATS):
    """The observation and ``info`` of the two-link arm (n = 2, m = 1, the
    default), written once for the single env and the native batch.

    Each argument but the arrays is a list with one item per entry, Python
    floats (the single env) or ``(N,)`` columns (the batch;
    :mod:`ctrlgym.envs.columns`). The math is that of the general case
    (docs/theory.md (19)-(21)) written out for 2 x 2: Z = (J_2, -J_1)
    (:func:`ctrlgym.envs.arm.dynamics.nullspace_basis`), Lambda_n = Z M Z^T,
    Z_bar = Lambda_n^-1 Z M, and 0 where Lambda_n is not positive and finite
    (:func:`ctrlgym.envs.arm.dynamics.null_coordinates`); each product is
    summed in order from 0.0, which is numpy's sum at these sizes (checked
    against the general path with random and signed-zero entries).

    Args:
        M: the joint-space inertia's entries m00, m01, m10, m11 [kg m^2].
        J: the task Jacobian's entries j0, j1 [m/rad].
        qpos: the joint angles q [rad], 2 items.
        qvel: the joint velocities q_dot [rad/s], 2 items.
        err: the task error x - x_des [m], an item.
        joint_torque: the joint torque applied over the last action [N m],
            an array (copied).
        tau_null: the last action [N m], an array (copied).
        t: the time [s], an item.
        el: the items' kind.

    Returns:
        ``(obs, info)``: the observation (wrapped q, q_dot, e, x_dot, n_dot)
        and the step's ``info`` terms.
    """
    m00, m01, m10, m11 = M
    j0, j1 = J
    v0, v1 = qvel
    z0, z1 = j1, -j0
    zm0, zm1 = 0.0 + z0 * m00 + z1 * m10, 0.0 + z0 * m01 + z1 * m11  # Z M
    lam = 0.0 + zm0 * z0 + zm1 * z1  # Lambda_n
    ok = el.positive_finite(lam)
    safe = el.where(ok, lam, 1.0)
    n_dot = el.where(ok, 0.0 + zm0 / safe * v0 + zm1 / safe * v1, 0.0 + 0.0 * v0 + 0.0 * v1)
    x_dot = 0.0 + j0 * v0 + j1 * v1
    two_pi = 2.0 * math.pi
    q = [(x + math.pi) % two_pi - math.pi for x in qpos]  # dynamics.wrap_angle
    obs = el.pack(q + list(qvel) + [err, x_dot, n_dot])
    Mq0, Mq1 = 0.0 + v0 * m00 + v1 * m10, 0.0 + v0 * m01 + v1 * m11  # q_dot^T M
    info = {
        "task_error": el.sqrt(0.0 + err * err),
        "null_energy": 0.5 * (0.0 + (0.0 + n_dot * lam) * n_dot),
        "null_speed": el.sqrt(0.0 + n_dot * n_dot),
        "joint_speed": el.sqrt(0.0 + v0 * v0 + v1 * v1),
        "kinetic_energy": 0.5 * (0.0 + Mq0 * v0 + Mq1 * v1),
        "joint_torque": joint_torque.copy(),
        "tau_null": tau_null.copy(),
        "manipulability": el.sqrt(0.0 + j0 * j0 + j1 * j1),
        "time": t,
    }
    return obs, info


def observe_general(qpos, qvel, M, J, err, Z_bar, Lambda_n, joint_torque, tau_null, t):
    """The observation and ``info`` of the arm with n links and an m-D task
    (docs/theory.md (19)-(21)), written once for the single env (arrays of
    one world) and the native batch (a leading axis of N worlds).

    Args:
        qpos: the joint angles q [rad], ``(..., n)``.
        qvel: the joint velocities q_dot [rad/s], ``(..., n)``.
        M: the joint-space inertia [kg m^2], ``(..., n, n)``.
        J: the task Jacobian [m/rad], ``(..., m, n)``.
        err: the task error x - x_des [m], ``(..., m)``.
        Z_bar: the null-space coordinates' map, ``(..., n - m, n)``
            (:func:`ctrlgym.envs.arm.dynamics.null_coordinates`).
        Lambda_n: the null-space inertia, ``(..., n - m, n - m)``.
        joint_torque: the joint torque applied over the last action [N m]
            (copied).
        tau_null: the last action [N m] (copied).
        t: the time [s].

    Returns:
        ``(obs, info)``: the observation (wrapped q, q_dot, e, x_dot,
        n_dot) and the step's ``info`` terms (floats for one world, arrays
        over a batch).
    """
    n_dot = (Z_bar @ qvel[..., None])[..., 0]
    x_dot = (J @ qvel[..., None])[..., 0]
    obs = np.concatenate([dynamics.wrap_angle(qpos), qvel, err, x_dot, n_dot], -1)
    if J.shape[-2] == 1:
        w = np.sqrt((J[..., 0, :] * J[..., 0, :]).sum(-1))
    else:
        w = np.sqrt(np.maximum(np.linalg.det(J @ np.swapaxes(J, -1, -2)), 0.0))
    info = {
        "task_error": np.sqrt((err * err).sum(-1)),
        "null_energy": 0.5 * (n_dot * (Lambda_n @ n_dot[..., None])[..., 0]).sum(-1),
        "null_speed": np.sqrt((n_dot * n_dot).sum(-1)),
        "joint_speed": np.sqrt((qvel * qvel).sum(-1)),
        "kinetic_energy": 0.5 * (qvel * (M @ qvel[..., None])[..., 0]).sum(-1),
        "joint_torque": joint_torque.copy(),
        "tau_null": tau_null.copy(),
        "manipulability": w,
        "time": t,
    }
    if qpos.ndim == 1:  # one world: Python floats, as the other envs' info
        for k in ("task_error", "null_energy", "null_speed", "joint_speed", "kinetic_energy"):
            info[k] = float(info[k])
        info["manipulability"] = float(w)
    return obs, info


def limit_observation(qpos, qvel, limits) -> list:
    """The observation's joint-limit entries, those of the limits given:
    ``q_limit`` 2 (q - q_min) / (q_max - q_min) - 1 (-1 and 1 at the
    limits) and ``q_dot_limit`` q_dot / v_max (+-1 at the limit).

    Args:
        qpos: the joint angles [rad], ``(n,)`` or ``(N, n)`` over worlds.
        qvel: the joint velocities [rad/s], of ``qpos``'s shape.
        limits: the env's :class:`ctrlgym.envs.arm.joint_limits.JointLimits`.

    Returns:
        A list of 0-2 arrays of ``qpos``'s shape.
    """
    out = []
    if limits.low is not None:
        out.append(2.0 * (qpos - limits.low) / (limits.high - limits.low) - 1.0)
    if limits.speed is not None:
        out.append(qvel / limits.speed)
    return out


def _consecutive(sizes) -> dict[str, slice]:
    """(name, size) pairs -> consecutive slices."""
    out, i = {}, 0
    for name, k in sizes:
        out[name] = slice(i, i + k)
        i += k
    return out


def check_sampled_pd(env: str, kp: float, kd: float, h: float) -> None:
    """The task loop is stable at the physics step: the built-in controller
    makes the task error a double integrator, e_ddot = -K_P e - K_D e_dot,
    with the torque held over each step h = sim_dt. Its sampled
    characteristic polynomial z^2 + (K_D h + K_P h^2/2 - 2) z + (1 - K_D h +
    K_P h^2/2) has both roots inside the unit circle (Jury's test) if and
    only if K_D h < 2 and K_P h < 2 K_D (docs/theory.md (14a)).

    Args:
        env: the env id (or the task's name) the error message starts with.
        kp: the stiffness K_P [1/s^2].
        kd: the damping K_D [1/s].
        h: the physics step sim_dt [s].

    Raises:
        ValueError: naming the gains, when the sampled loop is not stable.
    """
    if not (kd * h < 2.0 and kp * h < 2.0 * kd):
        raise ValueError(
            f"{env}: the gains kp={kp!r} 1/s^2 and kd={kd!r} 1/s are unstable at sim_dt={h!r} s: "
            f"the sampled task loop needs kd * sim_dt < 2 (it is {kd * h:.3g}) and "
            f"kp * sim_dt < 2 kd (it is {kp * h:.3g} against {2 * kd:.3g})"
        )


def _controller_model(env, name, value, n=None):
    """'exact', 'nominal' or a scale table (:func:`options.scale_table`)."""
    if isinstance(value, str):
        if value not in ("exact", "nominal"):
            raise ValueError(
                f"{env}: {name} must be 'exact', 'nominal' or a dict of scale factors, "
                f"got {value!r}"
            )
        return value
    return options.scale_table()(env, name, value)


def obs_layout(n_links: int, task: str) -> dict[str, slice]:
    """Observation slices of an arm with ``n_links`` joints and ``task``.

    Args:
        n_links: the number of joints n.
        task: ``"x"`` or ``"xy"`` (:data:`TASK_DIMS`).

    Returns:
        ``{name: slice}`` of ``q``, ``q_dot``, ``task_error``, ``task_dot``,
            ``null_dot``, consecutive.
    """
    n, m = n_links, TASK_DIMS[task]
    return _consecutive(
        (("q", n), ("q_dot", n), ("task_error", m), ("task_dot", m), ("null_dot", n - m))
    )


def stack_obs_layout(n_links: int, dims, null_dim: int) -> dict[str, slice]:
    """Observation slices with a task stack of task dimensions ``dims``.

    ``task_error`` / ``task_dot`` hold the stacked task coordinates of tasks
    1..r in priority order (sum(dims) entries each); ``task<i>_error`` and
    ``task<i>_dot`` (i = 1..r) are the per-task sub-slices of them;
    ``null_dot`` has the ``null_dim`` = max(0, n - sum(dims)) null
    coordinates of the whole stack.

    Args:
        n_links: the number of joints n.
        dims: the task dimensions m_1..m_r, in priority order.
        null_dim: the number of null coordinates of the whole stack.

    Returns:
        ``{name: slice}``: the five slices of :func:`obs_layout`, then the
            per-task ``task<i>_error`` and ``task<i>_dot``.
    """
    n, S = n_links, int(sum(dims))
    out = _consecutive(
        (("q", n), ("q_dot", n), ("task_error", S), ("task_dot", S), ("null_dot", null_dim))
    )
    off = 0
    for j, d in enumerate(dims, start=1):
        out[f"task{j}_error"] = slice(
            out["task_error"].start + off, out["task_error"].start + off + d
        )
        out[f"task{j}_dot"] = slice(out["task_dot"].start + off, out["task_dot"].start + off + d)
        off += d
    return out


def _raw(env, name, value, n=None):
    """Plain data checked by the env itself (it needs the arm's links)."""
    return value


O = options
ARM_OPTIONS = (
    O.Option("n_links", 2, "", O.integer(1, 12), "number of revolute joints n"),
    *O.link_options(1.5),
    O.Option(
        "task",
        "x",
        "",
        O.choice(*TASK_DIMS),
        "end-effector x (m = 1) or (x, y) (m = 2, needs n_links >= 3)",
    ),
    O.Option("x_target", 1.5, "m", O.real(), "task target x_des (inside the reach)"),
    O.Option("y_target", 0.0, "m", O.real(), "task target y_des (task 'xy')"),
    O.Option("task_kp", 100.0, "1/s^2", O.positive(), "task stiffness K_P"),
    O.Option("task_kd", 20.0, "1/s", O.positive(), "task damping K_D"),
    O.Option(
        "singularity_threshold",
        0.05,
        "m^m",
        O.positive(),
        "manipulability w_0 below which Lambda is damped (docs/theory.md)",
    ),
    O.Option(
        "singularity_damping",
        0.1,
        "1/kg",
        O.positive(),
        "largest damping lambda^2 of Lambda (at w = 0)",
    ),
    O.Option(
        "tau_max", 10.0, "N m", O.positive(O.MAX_ACTION), "the action box is [-tau_max, tau_max]^n"
    ),
    O.Option(
        "gravity",
        False,
        "",
        O.boolean(),
        "False: horizontal plane; True: vertical plane (gravity -9.81 m/s^2 along world y)",
    ),
    O.Option("objective", "null_energy", "", O.choice(*OBJECTIVES), "reward objective"),
    O.Option("w_objective", 1.0, "-", O.nonneg(O.MAX_WEIGHT), "weight of the objective term"),
    O.Option(
        "w_torque",
        1e-3,
        "1/(N m)^2",
        O.nonneg(O.MAX_WEIGHT),
        "weight of the torque cost -||tau_null||^2",
    ),
    O.Option(
        "posture",
        None,
        "rad",
        O.vector("n_links", "angles [rad]"),
        "posture of the 'posture' objective and posture tasks (None: zeros)",
        count="n_links",
    ),
    O.Option("init_task_error", 0.05, "m", O.nonneg(), "reset: |x - x_des| at most this"),
    O.Option(
        "init_null_speed",
        (0.5, 2.0),
        "rad/s",
        O.pair(min_low=0.0),
        f"reset: range of the joint speed of the initial null motion (high <= "
        f"min(max_qvel, {MAX_INIT_SPEED:g}))",
    ),
    O.Option(
        "task_stack",
        None,
        "",
        O.Check(_raw, "None | list of task dicts"),
        "a prioritised stack replacing the single task (see the class docstring)",
    ),
    O.Option(
        "push",
        None,
        "",
        O.Check(_raw, "None | dict"),
        "an external force on a link (:class:`ctrlgym.envs.disturbances.Push`)",
    ),
    O.Option(
        "joint_torque_limit",
        None,
        "N m",
        O.optional(O.per_item("joint")),
        "|tau_j| of the built-in controller's total torque, one value or one per joint; "
        "beyond it the lower levels (tau_null, then lower tasks, then the top task's "
        "acceleration) are scaled first (docs/theory.md §2.8). None: no limit",
        count="n_links",
    ),
    O.Option(
        "joint_position_limits",
        None,
        "rad",
        O.optional(O.pair_per_item("joint", "rad", joint_limits.MAX_POSITION)),
        "(q_min, q_max) of every joint or one pair per joint, kept by the built-in controller "
        "with priority-preserving saturation in the null space (SNS; docs/theory.md (51d)-(51h)); "
        "also the MJCF joint range (without a hard stop). None: no limit",
        count="n_links",
    ),
    O.Option(
        "joint_speed_limit",
        None,
        "rad/s",
        O.optional(O.per_item("joint")),
        "|q_dot_j| kept by the built-in controller (SNS, as joint_position_limits), one value "
        "or one per joint. None: no limit",
        count="n_links",
    ),
    O.Option(
        "u_max",
        None,
        "m/s^2",
        O.optional(O.positive()),
        "bound on the norm of the single task's commanded acceleration u (a task_stack "
        "takes u_max per task). None: no bound",
    ),
    O.Option(
        "controller_model",
        "exact",
        "-",
        O.Check(_controller_model, "'exact' | 'nominal' | {parameter: scale > 0}"),
        "the built-in task controller's model of the arm: 'exact' (the simulated plant's, "
        "randomised or not), 'nominal' (the keywords' arm, whatever plant/randomize say) or "
        "scale factors of the nominal link_masses/link_lengths as in plant; any model but the "
        "plant's lets tau_null leak into the task. Not with task_stack or backend='compiled'",
    ),
    O.Option(
        "backend",
        "auto",
        "",
        O.choice("auto", "numpy", "compiled"),
        "where the built-in task-space law runs: 'compiled' (all substeps of an action in C, "
        "built on first use; a clear error without a C compiler), 'numpy' (in Python) or "
        "'auto': 'compiled' for the single built-in task with controller_model='exact', "
        "'numpy' for a task_stack or another controller_model. The choice depends on the "
        "keywords only, never on the machine",
    ),
)


def resolve_backend(cfg) -> str:
    """The backend that ``backend="auto"`` names for the keywords ``cfg``:
    ``"compiled"`` where the C loop runs the same law (the single built-in
    task, ``controller_model="exact"``), ``"numpy"`` otherwise. An explicit
    ``"numpy"`` or ``"compiled"`` is returned as given (a ``"compiled"`` the C
    loop cannot run is refused by the env).

    Args:
        cfg: the env's keywords (with ``backend``, ``task_stack`` and
            ``controller_model``).

    Returns:
        ``"numpy"`` or ``"compiled"``.
    """
    if cfg["backend"] != "auto":
        return cfg["backend"]
    if cfg["task_stack"] is not None or cfg["controller_model"] != "exact":
        return "numpy"
    return "compiled"


class RedundantArmEnv(MujocoControlEnv):
    """Planar redundant arm; see the module docstring for spaces and reward.

    With ``task_stack`` (a sequence of dicts parsed by
    :func:`ctrlgym.envs.arm.hierarchy.parse_stack`, e.g. ``[{"kind": "position",
    "body": "link4", "axes": "xy", "target": (2.5, 1.0)}, {"kind":
    "position", "body": "link2", "axes": "y", "target": (1.2,)}, {"kind":
    "posture"}]``) the built-in controller is the prioritised inverse
    dynamics of :mod:`ctrlgym.envs.arm.hierarchy` (numpy, slower than the
    single-task loop; ``task``, ``x_target``, ``y_target``, ``task_kp``,
    ``task_kd`` are then unused) and tau_null enters through the projector
    N_r^T of the whole stack. The observation's ``task_error`` and
    ``task_dot`` hold the stacked task coordinates (per-task slices
    ``task<i>_error``/``task<i>_dot``), ``null_dot`` the max(0, n - sum m_i)
    null coordinates of the whole stack; ``info`` adds ``task_errors`` (norm
    per task, priority order), ``stack_sigma_min`` (smallest eigenvalue of
    each Phi_i above the rank tolerance: the distance to an algorithmic
    singularity, damped below :data:`ctrlgym.envs.arm.hierarchy.SIGMA_MIN`) and
    ``stack_rank`` (the numerical rank of each Phi_i), both of the last
    physics step; ``info["task_error"]`` is task 1's. Reset: task 1 (if a
    position task) is put within ``init_task_error`` of its target, with a
    random velocity in the null space of task 1. Strict priority holds to
    the integration error of the torque held over a step
    (tests/test_hierarchy.py). ``env.stack_controller`` is that controller
    (:class:`ctrlgym.envs.arm.hierarchy.StackController`; ``None`` without a
    stack); its ``sigma_min``, ``feedforward`` and ``saturation_mode`` may be
    set between steps.

    ``push``: a dict ``{"body": "link2", "offset": 1.5 (m along the link,
    default its length), "force": (fx, fy) [N], "start": 0.0 [s],
    "duration": 0.1 [s]}`` applied through ``data.xfrc_applied`` at that
    point during every physics step that starts in [start, start +
    duration) (episode time); ``info["push_active"]``.

    ``backend="compiled"`` runs all substeps of an action in C
    (:mod:`ctrlgym.envs.compiled`; needs a C compiler on first use); both
    backends compute the same law (tested to agree). It runs the single
    built-in task, with or without a push (applied in C as in the numpy
    path). The default ``backend="auto"`` is ``"compiled"`` wherever the C
    loop runs the configured law and ``"numpy"`` where it does not (a
    ``task_stack``, a ``controller_model`` other than ``"exact"``):
    :func:`resolve_backend`. ``self.backend`` holds the resolved name.

    A keyword set for which the reset's search finds no start (a
    ``singularity_threshold`` beyond the arm's manipulability, a target or
    ``init_task_error`` at the edge of the reach) is refused at construction.
    """

    env_id = registration.ARM_ID
    OPTIONS = ARM_OPTIONS
    RESET_OPTIONS = ("q", "q_dot")
    CAMERA = "top"
    ACTION_UNIT = "N m"
    SUCCESS = (
        "the null motion has stopped (||q_dot|| < 0.05 rad/s) with the task held "
        "(|x - x_des| < 1 mm) at the end of the episode"
    )
    METRICS = (
        Metric("final_task_error", "m", "task error |x - x_des| at the end", "task_error", "final"),
        Metric(
            "mean_task_error", "m", "task error averaged over the episode", "task_error", "mean"
        ),
        Metric(
            "final_null_speed",
            "-",
            "||n_dot|| at the end (null-space velocity)",
            "null_speed",
            "final",
        ),
        Metric("final_joint_speed", "rad/s", "||q_dot|| at the end", "joint_speed", "final"),
        Metric("rms_joint_torque", "N m", "RMS of the total joint torque", "joint_torque", "rms"),
    )
    ERROR_SERIES = ("task_error", "task error |x - x_des| [m]")
    #: x - x_des [m] and the null-space velocity n_dot, whose integral is the
    #: null-space displacement that nullspace-pi feeds back (theory (13)-(15))
    ERROR_SLICES = (("task_error", None), ("null_dot", None))
    VARIANTS = {
        "default": {},
        "xy": {"n_links": 3, "task": "xy", "x_target": 1.0, "y_target": 0.5, "link_lengths": 1.0},
        "gravity": {"gravity": True, "n_links": 3, "link_lengths": 1.0, "x_target": 1.5},
        "compiled": {"backend": "compiled"},
        "stack": {
            "n_links": 4,
            "link_lengths": 1.0,
            "task_stack": [
                {"kind": "position", "body": "link4", "axes": "xy", "target": (2.0, 1.0)},
                {"kind": "position", "body": "link2", "axes": "y", "target": (0.5,)},
            ],
        },
    }

    def _configure(self, cfg) -> str:
        env = self.env_id
        n_links, task, backend = cfg["n_links"], cfg["task"], resolve_backend(cfg)
        m = TASK_DIMS[task]
        if n_links <= m:
            raise ValueError(
                f"{env}: task={task!r} has m={m}; a redundant arm needs n_links > m, "
                f"got n_links={n_links}"
            )
        lengths, masses = cfg["link_lengths"], cfg["link_masses"]
        x_target, y_target = cfg["x_target"], cfg["y_target"]
        target = np.array([x_target, y_target], dtype=float)
        reach = sum(lengths)
        if math.hypot(*target[:m]) > reach or (m == 1 and abs(x_target) >= reach):
            raise ValueError(
                f"{env}: target (x_target, y_target) {target[:m].tolist()} m is outside "
                f"the reach {reach} m of link_lengths {lengths}"
            )
        self.task, self.m, self.n = task, m, n_links
        self.link_lengths, self.link_masses = lengths, masses
        self.target = target
        self.gains = TaskGains(kp=cfg["task_kp"], kd=cfg["task_kd"])
        check_sampled_pd(f"{env}: task_kp, task_kd", cfg["task_kp"], cfg["task_kd"], cfg["sim_dt"])
        self.singularity_threshold = cfg["singularity_threshold"]
        self.singularity_damping = cfg["singularity_damping"]
        self.tau_max = cfg["tau_max"]
        self.gravity = cfg["gravity"]
        self.objective = cfg["objective"]
        self.w_objective, self.w_torque = cfg["w_objective"], cfg["w_torque"]
        self.posture = np.zeros(n_links) if cfg["posture"] is None else cfg["posture"]
        self.init_task_error = cfg["init_task_error"]
        lo, hi = cfg["init_null_speed"]
        # the reset must be a state that is not already a divergence
        speed_cap = min(MAX_INIT_SPEED, self.max_qvel)
        if hi > speed_cap:
            raise ValueError(
                f"{env}: init_null_speed must stay below max_qvel={self.max_qvel!r} "
                f"and {MAX_INIT_SPEED:g} rad/s, got {cfg['init_null_speed']!r}"
            )
        self.init_null_speed = (lo, hi)
        self.task_stack = None
        if cfg["task_stack"] is not None:
            if backend == "compiled":
                raise ValueError(
                    f"{env}: backend='compiled' runs only the single built-in task; "
                    "task_stack needs backend='numpy'"
                )
            self.task_stack = hierarchy.parse_stack(
                cfg["task_stack"], lengths, self.posture, f"{env}: task_stack"
            )
            for i, t in enumerate(self.task_stack):  # each level's loop, as (14a)
                check_sampled_pd(f"{env}: task_stack[{i}]", t.kp, t.kd, cfg["sim_dt"])
        self.push = None
        if cfg["push"] is not None:
            self.push = disturbances.Push(cfg["push"], lengths, f"{env}: push")
        self.backend = backend
        limit = cfg["joint_torque_limit"]
        self.joint_torque_limit = None if limit is None else np.array(limit, dtype=float)
        self.u_max = cfg["u_max"]
        if self.u_max is not None and cfg["task_stack"] is not None:
            raise ValueError(
                f"{env}: u_max bounds the single built-in task; with task_stack give u_max "
                "in each task's dict"
            )
        pos, speed = cfg["joint_position_limits"], cfg["joint_speed_limit"]
        self.joint_limits = joint_limits.JointLimits(
            None if pos is None else np.array([p[0] for p in pos]),
            None if pos is None else np.array([p[1] for p in pos]),
            None if speed is None else np.array(speed, dtype=float),
        )
        self.controller_model = cfg["controller_model"]
        if self.controller_model != "exact" and (self.task_stack is not None or backend != "numpy"):
            raise ValueError(
                f"{env}: controller_model={self.controller_model!r} runs the single built-in "
                "task on the numpy backend only (no task_stack, backend='numpy')"
            )
        return build_arm_xml(
            lengths,
            masses,
            self.gravity,
            cfg["sim_dt"],
            (x_target, y_target),
            m == 2,
            self._joint_ranges(),
        )

    def _joint_ranges(self):
        """The MJCF joint ranges [rad] of the position limits (None: none)."""
        lim = self.joint_limits
        return None if lim.low is None else list(zip(lim.low.tolist(), lim.high.tolist()))

    PLANT = {
        "link_masses": plant.Parameter("kg", "m_i, the link masses", *options.LINK_MASS_RANGE),
        "link_lengths": plant.Parameter("m", "l_i, the link lengths", *options.LINK_LENGTH_RANGE),
    }

    def _plant_constraints(self):
        return (plant.Constraint("the target inside the reach sum(l_i)", {"link_lengths": -1}),)

    def _plant_nominal(self) -> dict:
        return {
            "link_masses": np.array(self.link_masses, dtype=float),
            "link_lengths": np.array(self.link_lengths, dtype=float),
        }

    def _plant_xml(self, values) -> str:
        x, y = self.target.tolist()
        return build_arm_xml(
            tuple(values["link_lengths"].tolist()),
            tuple(values["link_masses"].tolist()),
            self.gravity,
            self.sim_dt,
            (x, y),
            self.m == 2,
            self._joint_ranges(),
        )

    def _reset_info(self) -> dict:
        if self.controller_values is None:
            return {}
        return {f"controller_{k}": np.array(v) for k, v in self.controller_values.items()}

    def _check_plant(self, values, model) -> None:
        """The task's target must stay inside the plant's reach."""
        reach = float(values["link_lengths"].sum())
        target, m = self._goal_dim()
        if self.task_stack is None and (
            math.hypot(*target) > reach or (m == 1 and abs(target[0]) >= reach)
        ):
            raise ValueError(
                f"{self.env_id}: the target {target.tolist()} m is outside the reach {reach!r} m "
                f"of the plant's link_lengths {values['link_lengths'].tolist()} m"
            )

    def _setup(self) -> None:
        n_links, target = self.n, self.target
        self.site_id = self.model.site("ee").id
        self.controller_values = None  # the controller model's parameters (None: exact)
        ctrl_model = None
        if self.controller_model != "exact":
            nominal = self.plant_nominal
            scales = {}
            if self.controller_model != "nominal":
                scales = plant.resolve(
                    self.env_id, "controller_model", self.controller_model, nominal
                )
            self.controller_values = plant.scaled(nominal, scales)
            if scales:
                self._check_plant_ranges(
                    self.controller_values, "controller_model", self.controller_model
                )
            ctrl_model = mujoco.MjModel.from_xml_string(self._plant_xml(self.controller_values))
        self._ctrl = TaskSpaceController(
            self.model,
            self.data,
            self.site_id,
            self.m,
            self.gains,
            target,
            self.singularity_threshold,
            self.singularity_damping,
            ctrl_model,
            self.joint_torque_limit,
            self.u_max,
            self.joint_limits,
            self.sim_dt,
        )
        #: the compiled loop's parameters (csrc/arm_loop.c): [kp, kd, x_target,
        #: y_target, w0, damping_max]; read by the native batch and ``bench vec``
        self.loop_params = np.array(
            [
                self.gains.kp,
                self.gains.kd,
                target[0],
                target[1],
                self.singularity_threshold,
                self.singularity_damping,
                *self._push_params(),
                math.inf if self.u_max is None else self.u_max,
                0.0 if self.joint_torque_limit is None else 1.0,
                *(
                    np.zeros(n_links)
                    if self.joint_torque_limit is None
                    else self.joint_torque_limit
                ),
                *self._limit_params(),
            ]
        )
        # scratch of the C loop, then its saturation record (compiled.ARM_WORK)
        self._loop_work = np.zeros(compiled.arm_work_size(self.model.nv))
        self._loop = None
        self.stack_controller = None
        if self.task_stack is not None:
            dims = [t.dim for t in self.task_stack]
            self.m = int(sum(dims))
            self.null_dim = max(0, n_links - self.m)
            self.stack_controller = hierarchy.StackController(
                self.model,
                self.data,
                self.task_stack,
                torque_limit=self.joint_torque_limit,
                joint_limits=self.joint_limits,
                dt=self.sim_dt,
            )
            self.obs_slices = stack_obs_layout(n_links, dims, self.null_dim)
            obs_dim = 2 * n_links + 2 * self.m + self.null_dim
        else:
            self.null_dim = n_links - self.m
            self.obs_slices = obs_layout(n_links, self.task)
            obs_dim = 3 * n_links + self.m
        # where each joint is within its limits, for a learner to respect them
        lim = self.joint_limits
        for key, given in (
            ("q_limit", lim.low is not None),
            ("q_dot_limit", lim.speed is not None),
        ):
            if given:
                self.obs_slices[key] = slice(obs_dim, obs_dim + n_links)
                obs_dim += n_links
        low = np.full(obs_dim, -np.inf)
        high = np.full(obs_dim, np.inf)
        low[self.obs_slices["q"]], high[self.obs_slices["q"]] = -np.pi, np.pi
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float64)
        self.action_space = gym.spaces.Box(-self.tau_max, self.tau_max, (n_links,), np.float64)
        self._M = np.zeros((n_links, n_links))
        self._J = np.zeros((3, n_links))
        self.tau_null = np.zeros(n_links)  # the last applied null-space torque [N m]
        self._check_reset_feasible()

    def _limit_params(self) -> list[float]:
        """The joint limits for the C loop: [flag, sim_dt, position flag,
        low (n), high (n), speed flag, speed (n)] (flag 0: none)."""
        lim, n = self.joint_limits, self.n
        zeros = [0.0] * n
        pos = lim.low is not None
        return [
            1.0 if lim.any else 0.0,
            self.sim_dt,
            1.0 if pos else 0.0,
            *(lim.low.tolist() if pos else zeros),
            *(lim.high.tolist() if pos else zeros),
            1.0 if lim.speed is not None else 0.0,
            *(lim.speed.tolist() if lim.speed is not None else zeros),
        ]

    def _push_params(self) -> list[float]:
        """The push for the C loop: [flag, body id, offset, F (3), start,
        duration] (flag 0: no push)."""
        if self.push is None:
            return [0.0] * 8
        p = self.push
        body = self.model.body(p.body).id
        return [1.0, float(body), p.offset, *p.force.tolist(), p.start, p.duration]

    def _check_reset_feasible(self) -> None:
        """Refuse keyword sets for which reset can find no start (e.g. a
        singularity_threshold beyond the arm's manipulability, a target or
        init_task_error at the edge of the reach): one reset search with a
        private generator, at construction."""
        try:
            with np.errstate(all="ignore"):  # e.g. init_task_error=1e300 overflows the search
                self._random_configuration(np.random.default_rng(0))
        except RuntimeError:
            raise ValueError(
                f"{self.env_id}: reset finds no start on the task that keeps manipulability "
                f"> 3 singularity_threshold = {3 * self.singularity_threshold:g}: check "
                f"x_target/y_target (or task_stack[0]'s target), init_task_error="
                f"{self.init_task_error!r} and singularity_threshold={self.singularity_threshold!r} "
                f"against link_lengths={self.link_lengths}"
                + (
                    ""
                    if self.joint_limits.low is None
                    else f", and joint_position_limits={self._joint_ranges()!r} rad, which "
                    "every start must lie inside"
                )
            ) from None
        finally:
            mujoco.mj_resetData(self.model, self.data)

    # --- state-derived quantities (at action rate) -----------------------

    def _refresh(self) -> None:
        """Position and velocity stages at the current state (for obs/render)."""
        mujoco.mj_fwdPosition(self.model, self.data)
        mujoco.mj_fwdVelocity(self.model, self.data)

    def _task_terms(self):
        """(J, Z_bar, Lambda_n) at the current state; M into ``self._M``."""
        d, m = self.data, self.m
        dynamics.mass_matrix(self.model, d, self._M)
        dynamics.site_jacobian(self.model, d, self.site_id, self._J)
        J = self._J[:m]
        _, Z_bar, Lambda_n = dynamics.null_coordinates(J, self._M)
        return J, Z_bar, Lambda_n

    def _observe_stack(self):
        d = self.data
        dynamics.mass_matrix(self.model, d, self._M)
        terms = hierarchy.stack_terms(self.model, d, self.task_stack)
        errs = [hierarchy.task_error(t, x) for t, (x, *_r) in zip(self.task_stack, terms)]
        vels = [tm[3] for tm in terms]
        if self.null_dim > 0:
            J_aug = np.vstack([tm[1] for tm in terms])
            _, Z_bar, Lambda_n = dynamics.null_coordinates(J_aug, self._M)
            n_dot = Z_bar @ d.qvel
        else:
            n_dot, Lambda_n = np.zeros(0), np.zeros((0, 0))
        obs = np.concatenate([dynamics.wrap_angle(d.qpos), d.qvel, *errs, *vels, n_dot])
        norms = np.array([math.sqrt(float(e @ e)) for e in errs])
        info = {
            "task_error": float(norms[0]),
            "task_errors": norms,
            "stack_sigma_min": self.stack_controller.sigma_kept(),
            "stack_rank": self.stack_controller.ranks(),
            "null_energy": 0.5 * float(n_dot @ Lambda_n @ n_dot),
            "null_speed": math.sqrt(float(n_dot @ n_dot)),
            "joint_speed": math.sqrt(float(d.qvel @ d.qvel)),
            "kinetic_energy": 0.5 * float(d.qvel @ self._M @ d.qvel),
            "joint_torque": d.qfrc_applied.copy(),
            "tau_null": self.tau_null.copy(),
            "manipulability": dynamics.manipulability(terms[0][1]),
            "time": float(d.time),
        }
        return obs, info

    def _observe(self):
        if self.task_stack is not None:
            obs, info = self._observe_stack()
        elif self.n == 2:
            obs, info = self._observe_two_link()
        else:
            obs, info = self._observe_task()
        if self.push is not None:
            info["push_active"] = bool(np.any(self.data.xfrc_applied != 0.0))
        if self.joint_limits.any:
            obs = np.concatenate(
                [obs, *limit_observation(self.data.qpos, self.data.qvel, self.joint_limits)]
            )
            ctrl = self.stack_controller if self.stack_controller is not None else self._ctrl
            info.update(ctrl.guard.info())
        if self.joint_torque_limit is not None:
            ctrl = self.stack_controller if self.stack_controller is not None else self._ctrl
            # per level below the top task's hold torque, the smallest factor
            # of the action's physics steps (1: untouched)
            info["torque_scales"] = np.array(ctrl.scales)
            info["torque_clipped"] = bool(ctrl.clipped)
        return obs, info

    def _observe_two_link(self):
        d = self.data
        mujoco.mj_fullM(self.model, d, self._M)
        mujoco.mj_jacSite(self.model, d, self._J, None, self.site_id)
        return observe_two_link(
            self._M.ravel().tolist(), self._J[0].tolist(), self._qpos.tolist(),
            self._qvel.tolist(), self._ee_x.item() - self._target_x, self._qfrc_applied,
            self.tau_null, d.time,
        )  # fmt: skip

    def _observe_task(self):
        d, m = self.data, self.m
        J, Z_bar, Lambda_n = self._task_terms()
        return observe_general(
            d.qpos, d.qvel, self._M, J, d.site_xpos[self.site_id, :m] - self.target[:m],
            Z_bar, Lambda_n, d.qfrc_applied, self.tau_null, float(d.time),
        )  # fmt: skip

    # --- hooks of the template (reset, step) ---------------------------------

    def _reset_state(self, options) -> None:
        if "q" in options:
            q = self.vector_option("q", options["q"], self.n)
        else:
            q = self._random_configuration()
        if "q_dot" in options:
            q_dot = self.vector_option("q_dot", options["q_dot"], self.n, limit=self.max_qvel)
        else:
            q_dot = self._random_null_velocity(q)
        dynamics.set_state(self.model, self.data, q, q_dot)
        self._ctrl.reset_saturation()
        if self.stack_controller is not None:
            self.stack_controller.reset_saturation()
        self.tau_null[:] = 0.0
        self.data.qfrc_applied[:] = 0.0
        if self.stack_controller is not None:  # no physics step yet: no last Phi_i
            self.stack_controller.sigmas = [np.zeros(t.dim) for t in self.task_stack]

    def _fk(self, q):
        dynamics.set_state(self.model, self.data, q, np.zeros(self.n))
        if self.task_stack is not None:
            x, J, _ = hierarchy.task_terms(self.model, self.data, self.task_stack[0])
            return x, J
        x = self.data.site_xpos[self.site_id, : self.m].copy()
        J = dynamics.site_jacobian(self.model, self.data, self.site_id)[: self.m]
        return x, J

    def _goal_dim(self):
        """Target and dimension of the task that reset puts on its manifold."""
        if self.task_stack is not None:
            t = self.task_stack[0]
            return np.asarray(t.target, float), t.dim
        return self.target[: self.m], self.m

    def _random_configuration(self, rng=None):
        """Uniform q, then Newton steps onto |x - x_des| <= init_task_error."""
        rng = self.np_random if rng is None else rng
        target, m = self._goal_dim()
        if self.task_stack is not None and self.task_stack[0].kind == "posture":
            return dynamics.wrap_angle(target + rng.uniform(-1, 1, self.n) * self.init_task_error)
        w_min = 3.0 * self.singularity_threshold
        for _ in range(200):
            q = rng.uniform(-np.pi, np.pi, self.n)
            goal = target + rng.uniform(-1, 1, m) * self.init_task_error
            for _ in range(30):
                x, J = self._fk(q)
                err = goal - x
                if np.linalg.norm(err) < 1e-10:
                    break
                q = q + np.linalg.pinv(J) @ err
            x, J = self._fk(q)
            q = dynamics.wrap_angle(q)
            if (
                np.linalg.norm(goal - x) < 1e-8
                and dynamics.manipulability(J) > w_min
                and self._inside_position_limits(q)
            ):
                return q
        raise RuntimeError(f"{self.env_id}: no reachable start found for target {target}")

    def _inside_position_limits(self, q) -> bool:
        lim = self.joint_limits
        return lim.low is None or bool(np.all(q >= lim.low) and np.all(q <= lim.high))

    def _random_null_velocity(self, q):
        lo, hi = self.init_null_speed
        _, J = self._fk(q)
        Z = dynamics.nullspace_basis(J)
        if Z.shape[0] == 0:
            return np.zeros(self.n)
        direction = Z.T @ self.np_random.standard_normal(Z.shape[0])
        speed = self.np_random.uniform(lo, hi)
        norm = np.linalg.norm(direction)
        q_dot = direction * (speed / norm) if norm > 0 else direction
        if self.joint_limits.speed is not None:  # a start inside the speed limit
            q_dot = q_dot / max(1.0, float(np.max(np.abs(q_dot) / self.joint_limits.speed)))
        return q_dot

    def _simulate(self, tau_null) -> None:
        self.tau_null[:] = tau_null
        limited = self.joint_torque_limit is not None
        ctrl = self.stack_controller if self.stack_controller is not None else self._ctrl
        if limited or self.joint_limits.any:  # the records are per action
            ctrl.reset_saturation()
        if self.stack_controller is not None or (self.push is not None and self._loop is None):
            self._run_python(self.n_substeps)
        elif self._loop is not None:
            self._ctrl.manipulability = self._loop(*self._loop_args)
            rec, srec = compiled.arm_records(self._loop_work, self.n)
            if limited:  # the C loop's saturation record (compiled.ARM_RECORD)
                rec = rec.tolist()
                self._ctrl.scales, self._ctrl.clipped = rec[:2], rec[2] != 0.0
            if self.joint_limits.any:  # and its joint-limit record
                self._ctrl.guard.load_record(srec)
        else:
            self._ctrl.run(self.n_substeps, self.tau_null)

    def _reward_terms(self, obs, info, tau_null) -> dict[str, float]:
        tau = tau_null.tolist()
        posture_sq = None
        if self.objective == "posture":
            e = dynamics.wrap_angle(self.data.qpos - self.posture)
            posture_sq = float(e @ e)
        return reward_terms(
            self.objective,
            self.w_objective,
            info["null_energy"],
            posture_sq,
            info["manipulability"],
            self.w_torque,
            dot(tau, tau),
        )

    def _is_success(self, info) -> bool:
        return is_success(info["joint_speed"], info["task_error"])

    def _run_python(self, k: int) -> None:
        """k physics steps with the stack controller and/or the push (the
        loop of :func:`ctrlgym.envs.arm.task_space.physics_step`)."""
        model, data = self.model, self.data
        ctrl = self.stack_controller if self.stack_controller is not None else self._ctrl
        for _ in range(k):
            mujoco.mj_fwdPosition(model, data)
            mujoco.mj_fwdVelocity(model, data)
            ctrl.apply(self.tau_null)
            if self.push is not None:
                self.push.apply(model, data)
            mujoco.mj_forwardSkip(model, data, _STAGE_VEL, 0)
            mujoco.mj_RungeKutta(model, data, 4)

    def _bind(self) -> None:
        super()._bind()
        d = self.data
        self._qfrc_applied = d.qfrc_applied
        self._ee_x = d.site_xpos[self.site_id, 0:1]
        self._target_x = float(self.target[0])
        self._ctrl.bind(d)
        if self.stack_controller is not None:
            self.stack_controller.bind(self.data)
        if self.backend == "compiled":
            from ..compiled import load_arm_loop

            self._loop = load_arm_loop()
            self._model_ptr, self._data_ptr = self.model._address, self.data._address
            # the C loop's arguments, addresses included (the buffers are
            # written in place, never replaced: cached here, not per step)
            self._loop_args = (
                self._model_ptr,
                self._data_ptr,
                self.n_substeps,
                self.site_id,
                self.m,
                self.loop_params.ctypes.data,
                self.tau_null.ctypes.data,
                self._loop_work.ctypes.data,
            )

    def __getstate__(self):
        state = super().__getstate__()
        state["_loop"] = None  # a ctypes function: re-loaded by _bind()
        return state

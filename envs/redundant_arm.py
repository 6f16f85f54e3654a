"""``ctrlgym/RedundantArm-v0``: null-space control of a planar redundant arm.

The plant is a planar serial arm of ``n_links`` revolute joints (uniform-rod
links, RK4 at ``sim_dt``); its end-effector task x (task ``"x"``, m = 1) or
(x, y) (task ``"xy"``, m = 2) is held at the target by the built-in task-space
inverse-dynamics controller of :mod:`ctrlgym.envs.task_space`, recomputed at
every physics step. The agent's action is the null-space torque tau_null [N m],
held over ``action_dt`` and added through the dynamically consistent
projector N^T, so it can shape the self-motion but never the task
(DESIGN.md §4, the seed's §I-II).

Observation (float64, layout in ``env.obs_slices``):

=============  ======  =====================================================
slice          size    meaning [unit]
=============  ======  =====================================================
``qpos``       n       joint angles q, wrapped to [-pi, pi) [rad]
``qvel``       n       joint velocities q_d [rad/s]
``task_error`` m       x - x_d [m]
``task_vel``   m       x_d (end-effector velocity) [m/s]
``null_vel``   n - m   null-space velocity n_d = Z_bar q_d (Z of
                       :func:`ctrlgym.envs.dynamics.nullspace_basis`)
=============  ======  =====================================================

With ``task_stack`` (see :class:`RedundantArmEnv`) ``task_error`` and
``task_vel`` hold the stacked coordinates of all tasks (m = sum m_i; per-task
slices ``task<i>_error``, ``task<i>_vel``) and ``null_vel`` the
max(0, n - m) null coordinates of the whole stack.

Reward (terms also in ``info``): ``w_objective * r_objective + w_torque *
r_torque`` with r_torque = -||tau_null||^2 [N^2 m^2] and r_objective chosen by
``objective``:

- ``"null_energy"`` (default): -1/2 n_d^T Lambda_n n_d [J], the null-space
  kinetic energy: "stop the self-motion without touching the task";
- ``"posture"``: -1/2 ||wrap(q - posture)||^2 [rad^2];
- ``"manipulability"``: +sqrt(det(J J^T)) [m^m] (the seed's V(q)).

``info`` keys: ``task_error`` [m] (norm), ``null_energy`` [J], ``null_speed``
(||n_d||), ``joint_speed`` [rad/s] (||q_d||), ``kinetic_energy`` [J],
``joint_torque`` [N m] (total torque of the last physics step),
``tau_null`` [N m] (the applied, clipped action), ``manipulability`` [m^m],
``clipped_fraction``, ``diverged``, ``time`` [s], and ``reward_<term>``.

Reset: a uniformly random configuration moved onto the task manifold
(|x - x_d| <= ``init_task_error``, away from singularities), at rest in the
task and with a random null-space velocity of joint speed in
``init_null_speed``. ``reset(options={"qpos": q0, "qvel": qd0})`` starts from
a given state instead. Episodes are truncated after ``episode_seconds``;
they terminate only on divergence.
"""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import mujoco
import numpy as np

from . import dynamics, hierarchy, validation
from .arm_model import build_arm_xml
from .base import MujocoControlEnv
from .task_space import TaskGains, TaskSpaceController

TASK_DIMS = {"x": 1, "xy": 2}
#: Largest joint speed of the initial null motion [rad/s] (``init_null_speed``)
MAX_INIT_SPEED = 1e6
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
OBJECTIVES = ("null_energy", "posture", "manipulability")


def obs_layout(n_links: int, task: str) -> dict[str, slice]:
    """Observation slices of an arm with ``n_links`` joints and ``task``."""
    n, m = n_links, TASK_DIMS[task]
    sizes = (("qpos", n), ("qvel", n), ("task_error", m), ("task_vel", m), ("null_vel", n - m))
    out, i = {}, 0
    for name, k in sizes:
        out[name] = slice(i, i + k)
        i += k
    return out


def stack_obs_layout(n_links: int, dims, null_dim: int) -> dict[str, slice]:
    """Observation slices with a task stack of task dimensions ``dims``.

    ``task_error`` / ``task_vel`` hold the stacked task coordinates of tasks
    1..r in priority order (sum(dims) entries each); ``task<i>_error`` and
    ``task<i>_vel`` (i = 1..r) are the per-task sub-slices of them;
    ``null_vel`` has the ``null_dim`` = max(0, n - sum(dims)) null
    coordinates of the whole stack.
    """
    n, S = n_links, int(sum(dims))
    sizes = (("qpos", n), ("qvel", n), ("task_error", S), ("task_vel", S), ("null_vel", null_dim))
    out, i = {}, 0
    for name, k in sizes:
        out[name] = slice(i, i + k)
        i += k
    off = 0
    for j, d in enumerate(dims, start=1):
        out[f"task{j}_error"] = slice(out["task_error"].start + off, out["task_error"].start + off + d)
        out[f"task{j}_vel"] = slice(out["task_vel"].start + off, out["task_vel"].start + off + d)
        off += d
    return out


_ENV = "RedundantArm-v0"
_positive = functools.partial(validation.positive, _ENV)
_nonneg = functools.partial(validation.nonneg, _ENV)


def _per_link(name, value, n):
    return validation.per_item(_ENV, name, value, n, "link")


class RedundantArmEnv(MujocoControlEnv):
    """Planar redundant arm; see the module docstring for spaces and reward.

    Keyword arguments (units; defaults are the ones in this signature):

    - ``n_links`` (2), ``link_lengths`` [m] (1.5, scalar or per link, each
      in [0.01, 100]), ``link_masses`` [kg] (1.0, each in [0.001, 1000]):
      the arm; uniform rods, no friction.
    - ``task``: ``"x"`` (end-effector x, m = 1) or ``"xy"`` (m = 2, needs
      ``n_links`` >= 3); ``x_target``, ``y_target`` [m]: the target x_d.
    - ``task_kp`` [1/s^2], ``task_kd`` [1/s]: the task PD law.
    - ``singularity_threshold`` [m^m], ``singularity_damping`` [1/kg]: the
      regularisation of Lambda (see :mod:`ctrlgym.envs.task_space`).
    - ``sim_dt`` [s] (0.001, 1 kHz as in the seed), ``action_dt`` [s]
      (0.01; an integer multiple of ``sim_dt``, at most
      :data:`ctrlgym.envs.base.MAX_SUBSTEPS` = 100000 of them),
      ``episode_seconds`` [s].
    - ``tau_max`` [N m] (<= 1e12): the action box is [-tau_max, tau_max]^n.
    - ``gravity``: False: horizontal plane; True: vertical plane (gravity
      -9.81 m/s^2 along world y).
    - ``objective``, ``w_objective``, ``w_torque`` (each in [0, 1e6]),
      ``posture`` [rad]: reward.
    - ``init_task_error`` [m], ``init_null_speed`` [rad/s] (low, high; high
      <= min(max_qvel, 1e6)): reset. A keyword set for which the reset's
      search finds no start (a ``singularity_threshold`` beyond the arm's
      manipulability, a target or ``init_task_error`` at the edge of the
      reach) is refused at construction.
    - ``max_qvel`` [rad/s]: a joint faster than this counts as divergence.
    - ``task_stack`` (None): a prioritised stack of tasks replacing the
      single built-in task (``task``, ``x_target``, ``y_target``,
      ``task_kp``, ``task_kd`` are then unused): a sequence of dicts parsed
      by :func:`ctrlgym.envs.hierarchy.parse_stack`, e.g. ``[{"kind":
      "position", "body": "link4", "axes": "xy", "target": (2.5, 1.0)},
      {"kind": "position", "body": "link2", "axes": "y", "target": (1.2,)},
      {"kind": "posture"}]``. The built-in controller is then the
      prioritised inverse dynamics of :mod:`ctrlgym.envs.hierarchy` (numpy,
      slower than the single-task loop) and tau_null enters through the
      projector N_r^T of the whole stack. The observation's ``task_error``
      and ``task_vel`` hold the stacked task coordinates (per-task slices
      ``task<i>_error``/``task<i>_vel``), ``null_vel`` the
      max(0, n - sum m_i) null coordinates of the whole stack; ``info``
      adds ``task_errors`` (norm per task, priority order) and
      ``stack_sigma_min`` (smallest eigenvalue of each Phi_i above the rank
      tolerance: the distance to an algorithmic singularity, damped below
      :data:`ctrlgym.envs.hierarchy.SIGMA_MIN`) and ``stack_rank`` (the
      numerical rank of each Phi_i), both of the last physics step; ``info["task_error"]`` is task 1's.
      Reset: task 1 (if a position task) is put within ``init_task_error``
      of its target, with a random velocity in the null space of task 1.
      The regularisation threshold of algorithmic singularities is
      :data:`ctrlgym.envs.hierarchy.SIGMA_MIN`. Strict priority holds to the
      integration error of the torque held over a step (tests/test_hierarchy.py).
    - ``push`` (None): an external force, a dict ``{"body": "link2",
      "offset": 1.5 (m along the link, default its length), "force": (fx,
      fy) [N], "start": 0.0 [s], "duration": 0.1 [s]}`` applied through
      ``data.xfrc_applied`` at that point (force plus moment about the
      body's COM) during every physics step that starts in
      [start, start + duration) (episode time); ``info["push_active"]``.
    - ``backend``: ``"numpy"`` (default) runs the control law in Python;
      ``"compiled"`` runs all substeps of an action in C
      (:mod:`ctrlgym.envs.compiled`; needs a C compiler on first use). Both
      compute the same law (tested to agree).
    - ``render_mode``, ``width``, ``height`` [px].
    """

    env_id = "ctrlgym/RedundantArm-v0"

    def __init__(
        self,
        *,
        n_links: int = 2,
        link_lengths=1.5,
        link_masses=1.0,
        task: str = "x",
        x_target: float = 1.5,
        y_target: float = 0.0,
        task_kp: float = 100.0,
        task_kd: float = 20.0,
        singularity_threshold: float = 0.05,
        singularity_damping: float = 0.1,
        sim_dt: float = 0.001,
        action_dt: float = 0.01,
        episode_seconds: float = 10.0,
        tau_max: float = 10.0,
        gravity: bool = False,
        objective: str = "null_energy",
        w_objective: float = 1.0,
        w_torque: float = 1e-3,
        posture=None,
        init_task_error: float = 0.05,
        init_null_speed=(0.5, 2.0),
        max_qvel: float = 1e3,
        task_stack=None,
        push=None,
        backend: str = "numpy",
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ):
        name = "RedundantArm-v0"
        if not (isinstance(n_links, int) and not isinstance(n_links, bool) and 1 <= n_links <= 12):
            raise ValueError(f"{name}: n_links must be an int in [1, 12], got {n_links!r}")
        if not isinstance(task, str) or task not in TASK_DIMS:
            raise ValueError(f"{name}: task must be one of {list(TASK_DIMS)}, got {task!r}")
        m = TASK_DIMS[task]
        if n_links <= m:
            raise ValueError(
                f"{name}: task={task!r} has m={m}; a redundant arm needs n_links > m, "
                f"got n_links={n_links}"
            )
        if objective not in OBJECTIVES:
            raise ValueError(f"{name}: objective must be one of {list(OBJECTIVES)}, got {objective!r}")
        if backend not in ("numpy", "compiled"):
            raise ValueError(f"{name}: backend must be 'numpy' or 'compiled', got {backend!r}")
        if not isinstance(gravity, bool):
            raise ValueError(f"{name}: gravity must be True or False, got {gravity!r}")
        lengths = _per_link("link_lengths", link_lengths, n_links)
        masses = _per_link("link_masses", link_masses, n_links)
        validation.within(name, "link_lengths", lengths, *validation.LINK_LENGTH_RANGE, "m")
        validation.within(name, "link_masses", masses, *validation.LINK_MASS_RANGE, "kg")
        x_target = validation.finite(name, "x_target", x_target)
        y_target = validation.finite(name, "y_target", y_target)
        _positive("sim_dt", sim_dt)  # before it is written into the MJCF
        target = np.array([x_target, y_target], dtype=float)
        reach = sum(lengths)
        if math.hypot(*target[:m]) > reach or (m == 1 and abs(x_target) >= reach):
            raise ValueError(
                f"{name}: target (x_target, y_target) {target[:m].tolist()} m is outside "
                f"the reach {reach} m of link_lengths {lengths}"
            )
        self.task, self.m, self.n = task, m, n_links
        self.link_lengths, self.link_masses = lengths, masses
        self.target = target
        self.gains = TaskGains(kp=_positive("task_kp", task_kp), kd=_positive("task_kd", task_kd))
        self.singularity_threshold = _positive("singularity_threshold", singularity_threshold)
        self.singularity_damping = _positive("singularity_damping", singularity_damping)
        self.tau_max = _positive("tau_max", tau_max, validation.MAX_ACTION)
        self.episode_seconds = _positive("episode_seconds", episode_seconds)
        self.gravity = gravity
        self.objective = objective
        self.w_objective = _nonneg("w_objective", w_objective, validation.MAX_WEIGHT)
        self.w_torque = _nonneg("w_torque", w_torque, validation.MAX_WEIGHT)
        try:
            self.posture = np.zeros(n_links) if posture is None else np.asarray(posture, float)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{name}: posture must be {n_links} finite angles [rad], got {posture!r}") from None
        if self.posture.shape != (n_links,) or not np.all(np.isfinite(self.posture)):
            raise ValueError(f"{name}: posture must be {n_links} finite angles [rad], got {posture!r}")
        self.init_task_error = _nonneg("init_task_error", init_task_error)
        try:
            lo, hi = (float(v) for v in init_null_speed)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{name}: init_null_speed must be (low, high) [rad/s], got {init_null_speed!r}") from None
        if not (0 <= lo <= hi and math.isfinite(hi)):
            raise ValueError(f"{name}: init_null_speed must satisfy 0 <= low <= high, got {init_null_speed!r}")
        # the reset must be a state that is not already a divergence
        speed_cap = (min(MAX_INIT_SPEED, max_qvel) if validation._is_number(max_qvel) and max_qvel > 0
                     else MAX_INIT_SPEED)
        if hi > speed_cap:
            raise ValueError(f"{name}: init_null_speed must stay below max_qvel={max_qvel!r} and "
                             f"{MAX_INIT_SPEED:g} rad/s, got {init_null_speed!r}")
        self.init_null_speed = (lo, hi)
        self.task_stack = None
        if task_stack is not None:
            if backend == "compiled":
                raise ValueError(f"{name}: backend='compiled' runs only the single built-in task; "
                                 "task_stack needs backend='numpy'")
            self.task_stack = hierarchy.parse_stack(task_stack, lengths, self.posture,
                                                    f"{name}: task_stack")
        self.push = None
        if push is not None:
            if backend == "compiled":
                raise ValueError(f"{name}: push needs backend='numpy' (the compiled loop "
                                 "applies no external force)")
            self.push = hierarchy.Push(push, lengths, f"{name}: push")

        xml = build_arm_xml(lengths, masses, gravity, sim_dt, (x_target, y_target), m == 2)
        super().__init__(xml, sim_dt, action_dt, render_mode, width, height, "top", max_qvel)
        self._max_steps = max(1, int(round(self.episode_seconds / self.action_dt)))
        self.site_id = self.model.site("ee").id
        self._ctrl = TaskSpaceController(
            self.model, self.data, self.site_id, m, self.gains, target,
            self.singularity_threshold, self.singularity_damping,
        )
        self.backend = backend
        # [kp, kd, x_target, y_target, w0, damping_max] for the compiled loop
        self._loop_params = np.array([self.gains.kp, self.gains.kd, target[0], target[1],
                                      self.singularity_threshold, self.singularity_damping])
        self._loop_work = np.zeros(8 * self.model.nv)
        self._loop = None
        self._stack_ctrl = None
        if self.task_stack is not None:
            dims = [t.dim for t in self.task_stack]
            self.m = int(sum(dims))
            self.null_dim = max(0, n_links - self.m)
            self._stack_ctrl = hierarchy.StackController(self.model, self.data, self.task_stack)
            self.obs_slices = stack_obs_layout(n_links, dims, self.null_dim)
            obs_dim = 2 * n_links + 2 * self.m + self.null_dim
        else:
            self.null_dim = n_links - m
            self.obs_slices = obs_layout(n_links, task)
            obs_dim = 3 * n_links + m
        self._bind()
        low = np.full(obs_dim, -np.inf)
        high = np.full(obs_dim, np.inf)
        low[self.obs_slices["qpos"]], high[self.obs_slices["qpos"]] = -np.pi, np.pi
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float64)
        self.action_space = gym.spaces.Box(-self.tau_max, self.tau_max, (n_links,), np.float64)
        self._M = np.zeros((n_links, n_links))
        self._J = np.zeros((3, n_links))
        self._steps = 0
        self._tau_null = np.zeros(n_links)
        self._check_reset_feasible()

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
            ) from None
        finally:
            mujoco.mj_resetData(self.model, self.data)

    # --- state-derived quantities (at action rate) -----------------------

    def _refresh(self) -> None:
        """Position and velocity stages at the current state (for obs/render)."""
        mujoco.mj_fwdPosition(self.model, self.data)
        mujoco.mj_fwdVelocity(self.model, self.data)

    def _task_terms(self):
        d, m = self.data, self.m
        dynamics.mass_matrix(self.model, d, self._M)
        dynamics.site_jacobian(self.model, d, self.site_id, self._J)
        J = self._J[:m]
        _, Z_bar, Lambda_n = dynamics.null_coordinates(J, self._M)
        n_d = Z_bar @ d.qvel
        return J, n_d, Lambda_n

    def _get_obs_info_stack(self):
        d = self.data
        dynamics.mass_matrix(self.model, d, self._M)
        terms = hierarchy.stack_terms(self.model, d, self.task_stack)
        errs = [hierarchy.task_error(t, x) for t, (x, *_r) in zip(self.task_stack, terms)]
        vels = [tm[3] for tm in terms]
        if self.null_dim > 0:
            J_aug = np.vstack([tm[1] for tm in terms])
            _, Z_bar, Lambda_n = dynamics.null_coordinates(J_aug, self._M)
            n_d = Z_bar @ d.qvel
        else:
            n_d, Lambda_n = np.zeros(0), np.zeros((0, 0))
        obs = np.concatenate([dynamics.wrap_angle(d.qpos), d.qvel, *errs, *vels, n_d])
        norms = np.array([math.sqrt(float(e @ e)) for e in errs])
        info = {
            "task_error": float(norms[0]),
            "task_errors": norms,
            "stack_sigma_min": self._stack_ctrl.sigma_kept(),
            "stack_rank": self._stack_ctrl.ranks(),
            "null_energy": 0.5 * float(n_d @ Lambda_n @ n_d),
            "null_speed": math.sqrt(float(n_d @ n_d)),
            "joint_speed": math.sqrt(float(d.qvel @ d.qvel)),
            "kinetic_energy": 0.5 * float(d.qvel @ self._M @ d.qvel),
            "joint_torque": d.qfrc_applied.copy(),
            "tau_null": self._tau_null.copy(),
            "manipulability": dynamics.manipulability(terms[0][1]),
            "time": float(d.time),
        }
        return obs, info

    def _get_obs_info(self):
        if self.task_stack is not None:
            obs, info = self._get_obs_info_stack()
        else:
            obs, info = self._get_obs_info_task()
        if self.push is not None:
            info["push_active"] = bool(np.any(self.data.xfrc_applied != 0.0))
        return obs, info

    def _get_obs_info_task(self):
        d, m = self.data, self.m
        J, n_d, Lambda_n = self._task_terms()
        err = d.site_xpos[self.site_id, :m] - self.target[:m]
        xd = J @ d.qvel
        obs = np.concatenate([dynamics.wrap_angle(d.qpos), d.qvel, err, xd, n_d])
        e_null = 0.5 * float(n_d @ Lambda_n @ n_d)
        w = math.sqrt(float(J[0] @ J[0])) if self.m == 1 else dynamics.manipulability(J)
        info = {
            "task_error": math.sqrt(float(err @ err)),
            "null_energy": e_null,
            "null_speed": math.sqrt(float(n_d @ n_d)),
            "joint_speed": math.sqrt(float(d.qvel @ d.qvel)),
            "kinetic_energy": 0.5 * float(d.qvel @ self._M @ d.qvel),
            "joint_torque": d.qfrc_applied.copy(),
            "tau_null": self._tau_null.copy(),
            "manipulability": w,
            "time": float(d.time),
        }
        return obs, info

    def _objective(self, info) -> float:
        if self.objective == "null_energy":
            return -info["null_energy"]
        if self.objective == "posture":
            e = dynamics.wrap_angle(self.data.qpos - self.posture)
            return -0.5 * float(e @ e)
        return info["manipulability"]

    # --- gym API ----------------------------------------------------------

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"qpos", "qvel"}
        if unknown:
            raise ValueError(f"{self.env_id}: unknown reset options {sorted(unknown)}; known: qpos, qvel")
        mujoco.mj_resetData(self.model, self.data)
        if "qpos" in options:
            q = self._vector_option("qpos", options["qpos"])
        else:
            q = self._random_configuration()
        if "qvel" in options:
            qd = self._vector_option("qvel", options["qvel"])
        else:
            qd = self._random_null_velocity(q)
        dynamics.set_state(self.model, self.data, q, qd)
        self._steps = 0
        self._tau_null[:] = 0.0
        self.data.qfrc_applied[:] = 0.0
        obs, info = self._get_obs_info()
        info.update(clipped_fraction=0.0, diverged=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _vector_option(self, key, value):
        v = np.asarray(value, dtype=float)
        if v.shape != (self.n,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{self.env_id}: reset option {key} must be {self.n} finite numbers, got {value!r}")
        return v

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
        """Uniform q, then Newton steps onto |x - x_d| <= init_task_error."""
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
            if np.linalg.norm(goal - x) < 1e-8 and dynamics.manipulability(J) > w_min:
                return dynamics.wrap_angle(q)
        raise RuntimeError(f"{self.env_id}: no reachable start found for target {target}")

    def _random_null_velocity(self, q):
        lo, hi = self.init_null_speed
        _, J = self._fk(q)
        Z = dynamics.nullspace_basis(J)
        if Z.shape[0] == 0:
            return np.zeros(self.n)
        direction = Z.T @ self.np_random.standard_normal(Z.shape[0])
        speed = self.np_random.uniform(lo, hi)
        norm = np.linalg.norm(direction)
        return direction * (speed / norm) if norm > 0 else direction

    def step(self, action):
        tau_null, clipped = self._check_action(action)
        saved = self._save_state()
        self._tau_null[:] = tau_null
        if self._stack_ctrl is not None or self.push is not None:
            self._run_python(self.n_substeps)
        elif self._loop is not None:
            self._ctrl.manipulability = self._loop(
                self._model_ptr, self._data_ptr, self.n_substeps, self.site_id, self.m,
                self._loop_params.ctypes.data, self._tau_null.ctypes.data,
                self._loop_work.ctypes.data)
        else:
            self._ctrl.run(self.n_substeps, self._tau_null)
        diverged = self._finish_physics(saved)
        obs, info = self._get_obs_info()
        r_obj = self.w_objective * self._objective(info)
        r_tau = -self.w_torque * float(tau_null @ tau_null)
        reward = r_obj + r_tau
        info.update(
            {f"reward_{self.objective}": r_obj, "reward_torque": r_tau,
             "clipped_fraction": clipped, "diverged": diverged}
        )
        terminated = diverged
        return obs, float(reward), terminated, self._truncated(terminated), info

    def _run_python(self, k: int) -> None:
        """k physics steps with the stack controller and/or the push (the
        loop of :func:`ctrlgym.envs.task_space.physics_step`)."""
        model, data = self.model, self.data
        ctrl = self._stack_ctrl if self._stack_ctrl is not None else self._ctrl
        for _ in range(k):
            mujoco.mj_fwdPosition(model, data)
            mujoco.mj_fwdVelocity(model, data)
            ctrl.apply(self._tau_null)
            if self.push is not None:
                self.push.apply(model, data)
            mujoco.mj_forwardSkip(model, data, _STAGE_VEL, 0)
            mujoco.mj_RungeKutta(model, data, 4)

    def _bind(self) -> None:
        self._ctrl.bind(self.data)
        if self._stack_ctrl is not None:
            self._stack_ctrl.bind(self.data)
        if self.backend == "compiled":
            from .compiled import load_arm_loop

            self._loop = load_arm_loop()
            self._model_ptr, self._data_ptr = self.model._address, self.data._address

    def __getstate__(self):
        state = super().__getstate__()
        state["_loop"] = None  # a ctypes function: re-loaded by _bind()
        return state

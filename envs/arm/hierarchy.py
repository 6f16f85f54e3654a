"""Prioritised task stacks for the planar arm (docs/theory.md §2.7, (39)-(51);
Khatib 1987, Sentis & Khatib 2005).

A *task stack* is a sequence of tasks 1..r in decreasing priority, each a
Jacobian J_i (m_i x n) and a PD law u_i for its acceleration. Tasks are given
as plain data (dicts, e.g. from the command line; nothing is ``eval``-ed) and
parsed by :func:`parse_stack` into frozen dataclasses:

- ``{"kind": "position", "body": "link4", "offset": 1.0, "axes": "xy",
  "target": (x, y), "kp": 100.0, "kd": 20.0}``: the world x and/or y of the
  point ``offset`` [m] along the x axis of link ``body`` (default: the link's
  length, i.e. its tip); ``axes`` ``"x"``, ``"y"`` or ``"xy"``; ``target``
  [m], one value per axis; u = kp (x_des - x) - kd x_dot [m/s^2]
  (docs/theory.md (39));
- ``{"kind": "posture", "target": (q_1..q_n) or None, "kp": 25.0, "kd":
  10.0}``: the joint angles (J = I), u = kp wrap(q_des - q) - kd q_dot;
  target None means the env's ``posture`` (zeros by default).

``kp`` [1/s^2] and ``kd`` [1/s] default to 100 and 20 (position) and 25 and
10 (posture).

Prioritised inverse dynamics, docs/theory.md (41)-(46) (Khatib 1987; Sentis &
Khatib 2005). With M q_ddot + h = tau, N_0 = I and, for i = 1..r,

    J_{i|p}   = J_i N_{i-1}                          task i restricted to the
                                                     null space of tasks < i
    Phi_i     = J_{i|p} M^-1 J_{i|p}^T,  Lambda_i = Phi_i^-1 (regularised, below)
    F_i       = Lambda_i (u_i - J_dot,i q_dot + J_i M^-1 (h - sum_{k<i} tau_k))
    tau_i     = J_{i|p}^T F_i  ( = N_{i-1}^T J_i^T F_i )
    J_bar_i   = M^-1 J_{i|p}^T Phi_i^+
    N_i       = N_{i-1} - J_bar_i J_{i|p}

    tau = sum_i tau_i + N_r^T tau_null.

N_i equals the dynamically consistent projector I - J_bar^aug J^aug of the
augmented Jacobian (40) of tasks 1..i; the recursion is the same matrix
without inverting the augmented Phi. Then J_k M^-1 N_{i}^T = 0 for k <= i
(docs/theory.md (47)), so tau_i (and tau_null) produce no acceleration of
any higher task: strict priority. Task i's own acceleration is
x_ddot,i = u_i exactly in the range of Phi_i, its "null-space-restricted
coordinates" (everything it can do without touching tasks < i). The bias h
is distributed over the tasks; grouping it instead as tau = h + sum_i tau'_i
gives the same accelerations for all tasks; the null motion of the whole
stack is left with N_r^T h uncompensated, as in the env's single-task law.

Written in the velocity coordinates v = [J_1; J_{2|1}; ...; J_{r|r-1}] q_dot
(completed by the null coordinates of the whole stack; docs/theory.md (49)),
the inertia is blockdiag(Lambda_1, ..., Lambda_r) (Sentis & Khatib 2005) and
J^aug maps to them by a block lower-triangular matrix (50), so a wrench on
the point of task j enters the equations of tasks 1..j (51); the same force
produced by task j's own control torque tau_j is projected by N_{j-1}^T and
does not.

Conflicts and algorithmic singularities. When task i asks for a motion that
tasks < i already fix (J_i rows in the span of the higher rows), Phi_i loses
rank: J_{i|p} has fewer than m_i independent rows. With Phi_i = V diag(s) V^T,
the regularised inverse is V diag(g(s)) V^T with (docs/theory.md (48))

    g(s) = 1/s            for s >= sigma_min              (exact)
    g(s) = s / sigma_min^2  for rank_tol < s < sigma_min  (damped, <= 1/sigma_min)
    g(s) = 0              for s <= rank_tol = 1e-9 max(s)  (direction dropped)

so the conflicting directions of task i get a bounded force (at most
|rhs| / sigma_min, and tau_i ~ sqrt(s) g(s) |rhs| -> 0) that goes
continuously to zero, instead of the unbounded 1/s of the exact inverse:
in the damped band task i achieves only the fraction (s / sigma_min)^2 of
its commanded acceleration, so it degrades (it settles with a bounded error
near the best compatible configuration) and nothing blows up. The
projector N_i, in contrast, always uses the rank-truncated pseudo-inverse
Phi_i^+ (J_bar_i = M^-1 J_{i|p}^T Phi_i^+): it stays an exact dynamically
consistent projector (bounded even as s -> 0, since J_{i|p} ~ sqrt(s)), so
strict priority holds for every task in every case, and lower tasks never
see a nearly-removed direction of a higher task (which would make their own
Phi nearly singular). The only discontinuity is where an eigenvalue crosses
rank_tol, i.e. at the exact algorithmic singularity. ``sigma_min`` is in the
units of Phi: 1/kg for position tasks, 1/(kg m^2) for posture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..options import field_number, field_numbers
from . import dynamics, saturation

#: Default regularisation threshold sigma_min on the eigenvalues of Phi_i.
SIGMA_MIN = 0.1
#: Relative numerical-rank tolerance of the regularised inverse.
RANK_RTOL = 1e-9

_POSITION_KEYS = {"kind", "body", "offset", "axes", "target", "kp", "kd", "u_max"}
_POSTURE_KEYS = {"kind", "target", "kp", "kd", "u_max"}
_AXES = {"x": (0,), "y": (1,), "xy": (0, 1)}


@dataclass(frozen=True)
class PositionTask:
    """World x and/or y of a point on a link (see the module docstring)."""

    body: str
    offset: float
    axes: str
    target: tuple
    kp: float = 100.0
    kd: float = 20.0
    kind: str = "position"
    u_max: float | None = None

    @property
    def dim(self) -> int:
        return len(self.axes)

    @property
    def rows(self) -> tuple:
        return _AXES[self.axes]


@dataclass(frozen=True)
class PostureTask:
    """Joint posture, J = I (see the module docstring)."""

    target: tuple
    kp: float = 25.0
    kd: float = 10.0
    kind: str = "posture"
    n: int = 0
    u_max: float | None = None

    @property
    def dim(self) -> int:
        return self.n


def _u_max(where, item):
    v = item.get("u_max")
    return None if v is None else field_number(where, "u_max", v, True)


def parse_stack(spec, link_lengths, posture=None, name="RedundantArm-v0: task_stack"):
    """Plain data -> tuple of task dataclasses, validated for an arm with
    ``link_lengths``.

    Args:
        spec: a non-empty sequence of task dicts (the module docstring's keys) or
            task dataclasses (taken as :func:`task_to_dict` of them).
        link_lengths: the arm's n link lengths [m] (the default ``offset`` of a
            position task, the reach its target must lie in).
        posture: the target of a posture task that gives none, n angles [rad]
            (None: zeros).
        name: what the error messages call the stack.

    Returns:
        A tuple of :class:`PositionTask` and :class:`PostureTask`, in priority
            order.

    Raises:
        ValueError: naming the bad entry (not a sequence of dicts, an unknown
            kind or key, a bad body, axes or number, a 2-D target outside the
            point's reach).
    """
    n = len(link_lengths)
    if isinstance(spec, (str, bytes, dict)) or not hasattr(spec, "__iter__"):
        raise ValueError(f"{name} must be a sequence of task dicts, got {spec!r}")
    items = list(spec)
    if not items:
        raise ValueError(f"{name} must contain at least one task, got {spec!r}")
    out = []
    for i, item in enumerate(items):
        where = f"{name}[{i}]"
        if isinstance(item, (PositionTask, PostureTask)):
            item = task_to_dict(item)
        if not isinstance(item, dict):
            raise ValueError(f"{where} must be a dict, got {item!r}")
        kind = item.get("kind")
        if kind == "position":
            unknown = set(item) - _POSITION_KEYS
            if unknown:
                raise ValueError(
                    f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_POSITION_KEYS)}"
                )
            body = item.get("body", f"link{n}")
            bodies = [f"link{k}" for k in range(1, n + 1)]
            if body not in bodies:
                raise ValueError(f"{where}: body must be one of {bodies}, got {body!r}")
            k = bodies.index(body)
            offset = field_number(where, "offset", item.get("offset", link_lengths[k]))
            axes = item.get("axes", "xy")
            if axes not in _AXES:
                raise ValueError(f"{where}: axes must be 'x', 'y' or 'xy', got {axes!r}")
            if "target" not in item:
                raise ValueError(
                    f"{where}: a position task needs a target ({len(axes)} numbers [m])"
                )
            target = item["target"]
            if isinstance(target, (int, float)) and not isinstance(target, bool):
                target = (target,)
            target = field_numbers(where, "target", target, len(axes))
            reach = sum(link_lengths[:k]) + abs(offset)
            if math.hypot(*target) > reach + 1e-12 and len(axes) == 2:
                raise ValueError(
                    f"{where}: target {list(target)} m is outside the point's reach {reach} m"
                )
            out.append(
                PositionTask(
                    body,
                    offset,
                    axes,
                    target,
                    field_number(where, "kp", item.get("kp", 100.0), True),
                    field_number(where, "kd", item.get("kd", 20.0), True),
                    u_max=_u_max(where, item),
                )
            )
        elif kind == "posture":
            unknown = set(item) - _POSTURE_KEYS
            if unknown:
                raise ValueError(
                    f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_POSTURE_KEYS)}"
                )
            target = item.get("target")
            if target is None:
                target = np.zeros(n) if posture is None else posture
            target = field_numbers(where, "target", target, n)
            out.append(
                PostureTask(
                    target,
                    field_number(where, "kp", item.get("kp", 25.0), True),
                    field_number(where, "kd", item.get("kd", 10.0), True),
                    n=n,
                    u_max=_u_max(where, item),
                )
            )
        else:
            raise ValueError(f"{where}: kind must be 'position' or 'posture', got {kind!r}")
    return tuple(out)


def task_to_dict(task) -> dict:
    """A task dataclass back to plain data (JSON-serialisable).

    Args:
        task: a :class:`PositionTask` or :class:`PostureTask`.

    Returns:
        The dict :func:`parse_stack` takes back (``u_max`` only when set).
    """
    if isinstance(task, PositionTask):
        out = {
            "kind": "position",
            "body": task.body,
            "offset": task.offset,
            "axes": task.axes,
            "target": list(task.target),
            "kp": task.kp,
            "kd": task.kd,
        }
    else:
        out = {"kind": "posture", "target": list(task.target), "kp": task.kp, "kd": task.kd}
    if task.u_max is not None:
        out["u_max"] = task.u_max
    return out


# --- kinematics of a task on (model, data) ---------------------------------


def task_point(model, data, task: PositionTask) -> np.ndarray:
    """World position [m] of a position task's point (position stage current).

    Args:
        model: the arm's MuJoCo model.
        data: its data, with the position stage current.
        task: the position task.

    Returns:
        The point's world position ``(3,)`` [m].
    """
    b = model.body(task.body).id
    return data.xpos[b] + data.xmat[b].reshape(3, 3)[:, 0] * task.offset


def task_terms(model, data, task, jac_buf=None):
    """(x, J, J_dot q_dot) of one task at the current state of ``data``.

    Needs the position and velocity stages of ``data`` to be current.

    Args:
        model: the arm's MuJoCo model.
        data: its data.
        task: a :class:`PositionTask` or :class:`PostureTask`.
        jac_buf: a ``(6, nv)`` scratch array for the point's Jacobian and its
            derivative (None: a new one).

    Returns:
        ``(x, J, drift)``: x the task coordinates ``(m,)`` (position [m] or joint
            angles [rad]); J ``(m, nv)`` [m/rad] (the identity for posture); drift
            J_dot q_dot ``(m,)`` [m/s^2] (``mj_jacDot`` at the point; zero for
            posture). New arrays.
    """
    nv = model.nv
    if task.kind == "posture":
        return data.qpos.copy(), np.eye(nv), np.zeros(nv)
    buf = np.zeros((6, nv)) if jac_buf is None else jac_buf
    b = model.body(task.body).id
    p = task_point(model, data, task)
    mujoco.mj_jac(model, data, buf[0:3], None, p, b)
    mujoco.mj_jacDot(model, data, buf[3:6], None, p, b)
    rows = list(task.rows)
    return p[rows].copy(), buf[rows].copy(), buf[3:6][rows] @ data.qvel


def task_error(task, x) -> np.ndarray:
    """x - x_des (angles wrapped to [-pi, pi) for posture).

    Args:
        task: a :class:`PositionTask` or :class:`PostureTask`.
        x: the task coordinates ``(m,)`` [m or rad].

    Returns:
        x - x_des ``(m,)`` [m or rad].
    """
    e = np.asarray(x, float) - np.asarray(task.target, float)
    return dynamics.wrap_angle(e) if task.kind == "posture" else e


def pd_law(task, x, x_dot) -> np.ndarray:
    """u_i = -kp (x - x_des) - kd x_dot, the task's commanded acceleration,
    scaled to the norm ``task.u_max`` if it is larger (docs/theory.md §2.8).

    Args:
        task: a :class:`PositionTask` or :class:`PostureTask` (its ``kp``
            [1/s^2], ``kd`` [1/s], ``u_max``).
        x: the task coordinates ``(m,)`` [m or rad].
        x_dot: their velocity ``(m,)`` [m/s or rad/s].

    Returns:
        u_i ``(m,)`` [m/s^2 or rad/s^2].
    """
    u = -task.kp * task_error(task, x) - task.kd * np.asarray(x_dot, float)
    if task.u_max is not None:
        norm = float(np.sqrt(u @ u))
        if norm > task.u_max:
            u = u * (task.u_max / norm)
    return u


# --- pure functions of the matrices -----------------------------------------


def regularised_inverse(Phi, sigma_min=SIGMA_MIN, rank_atol=0.0):
    """The regularised inverse of a symmetric PSD Phi (module docstring).

    Args:
        Phi: the symmetric PSD matrix ``(m, m)`` [1/kg for position tasks,
            1/(kg m^2) for posture].
        sigma_min: the threshold of the damped band of (48), in Phi's units
            (<= 0: no damped band, the rank-truncated inverse).
        rank_atol: an absolute floor of the rank tolerance (0: the relative
            :data:`RANK_RTOL` only).

    Returns:
        ``(Lambda, Phi_pinv, s)``: the damped inverse (for the task force), the
            rank-truncated pseudo-inverse (for the projector) and the eigenvalues
            s of Phi (ascending).
    """
    s, V = np.linalg.eigh(Phi)
    smax = float(s[-1]) if s.size else 0.0
    tol = max(RANK_RTOL * max(smax, 1e-300), rank_atol)
    kept = s > tol
    inv = np.where(kept, 1.0 / np.where(kept, s, 1.0), 0.0)
    if sigma_min <= 0.0:  # no damped band: the rank-truncated inverse
        return (V * inv) @ V.T, (V * inv) @ V.T, s
    g = np.where(s >= sigma_min, inv, np.where(kept, s / sigma_min**2, 0.0))
    return (V * g) @ V.T, (V * inv) @ V.T, s


def prioritized_torque(
    M, h, Js, drifts, us, tau_null=None, sigma_min=SIGMA_MIN, feedforward=None, rank_atol=0.0
):
    """Prioritised inverse dynamics (module docstring).

    Args:
        M: the inertia ``(n, n)`` of M q_ddot + h = tau [kg m^2].
        h: the bias ``(n,)`` [N m].
        Js: per task (priority order) J_i ``(m_i, n)`` [m/rad, or 1 for posture].
        drifts: per task J_dot,i q_dot ``(m_i,)`` [m/s^2 or rad/s^2].
        us: per task the commanded acceleration u_i ``(m_i,)`` [m/s^2 or
            rad/s^2].
        tau_null: torque ``(n,)`` added through N_r^T [N m] (None: zero).
        sigma_min: the threshold of (48), one value or one per task.
        feedforward: optional {task index: F} extra task force [N or N m]
            added to F_i (a control torque J_{i|p}^T F through task i's own
            projector; used to contrast it with an external wrench).
        rank_atol: an absolute floor of the rank tolerance of (48) (0: the
            relative one only), so that a task left with no freedom at all
            (Phi_i numerically zero) gets no force.

    Returns:
        A dict with ``tau`` (n) [N m], ``taus`` (per task), ``forces`` (F_i),
            ``NT`` (N_r^T), ``Lambdas``, ``J_restricted`` (J_{i|p}), ``N``
            (N_0..N_r, q_dot-space projectors) and ``sigmas`` (eigenvalues of
            each Phi_i).
    """
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    Minv = 0.5 * (Minv + Minv.T)
    N = np.eye(n)
    total = np.zeros(n)
    taus, Lams, Jrs, Ns, sig, forces = [], [], [], [N.copy()], [], []
    per_task = np.ndim(sigma_min) == 1
    for i, (J, drift, u) in enumerate(zip(Js, drifts, us)):
        Jr = J @ N
        Phi = Jr @ Minv @ Jr.T
        s_min = sigma_min[i] if per_task else sigma_min
        Lam, Pinv, s = regularised_inverse(0.5 * (Phi + Phi.T), s_min, rank_atol)
        F = Lam @ (u - drift + J @ (Minv @ (h - total)))
        if feedforward and i in feedforward:
            F = F + np.asarray(feedforward[i], float)
        tau_i = Jr.T @ F
        total = total + tau_i
        N = N - (Minv @ Jr.T @ Pinv) @ Jr
        taus.append(tau_i)
        forces.append(F)
        Lams.append(Lam)
        Jrs.append(Jr)
        Ns.append(N.copy())
        sig.append(s)
    tau = total.copy()
    if tau_null is not None:
        tau = tau + N.T @ np.asarray(tau_null, float)
    return {
        "tau": tau,
        "taus": taus,
        "forces": forces,
        "NT": N.T,
        "Lambdas": Lams,
        "J_restricted": Jrs,
        "N": Ns,
        "sigmas": sig,
    }


def stack_terms(model, data, tasks):
    """Per-task (x, J, J_dot q_dot, x_dot, u) at the current state of ``data``.

    Args:
        model: the arm's MuJoCo model.
        data: its data, with the position and velocity stages current.
        tasks: the parsed tasks (:func:`parse_stack`).

    Returns:
        A list, per task, of ``(x, J, drift, x_dot, u)``: :func:`task_terms`,
            the task velocity J q_dot and :func:`pd_law`.
    """
    buf = np.zeros((6, model.nv))
    out = []
    for t in tasks:
        x, J, drift = task_terms(model, data, t, buf)
        x_dot = J @ data.qvel
        out.append((x, J, drift, x_dot, pd_law(t, x, x_dot)))
    return out


def stack_solution(model, data, tasks, tau_null=None, sigma_min=SIGMA_MIN, feedforward=None):
    """(:func:`prioritized_torque` at the current state of ``data``, the
    per-task terms of :func:`stack_terms` it was computed from).

    Args:
        model: the arm's MuJoCo model.
        data: its data, with the position and velocity stages current.
        tasks: the parsed tasks (:func:`parse_stack`).
        tau_null: as :func:`prioritized_torque` [N m].
        sigma_min: as :func:`prioritized_torque`.
        feedforward: as :func:`prioritized_torque`.

    Returns:
        ``(solution, terms)``: the dict of :func:`prioritized_torque` and the
            list of :func:`stack_terms`.
    """
    M = dynamics.mass_matrix(model, data)
    terms = stack_terms(model, data, tasks)
    r = prioritized_torque(
        M,
        data.qfrc_bias.copy(),
        [t[1] for t in terms],
        [t[2] for t in terms],
        [t[4] for t in terms],
        tau_null,
        sigma_min,
        feedforward,
    )
    return r, terms


def stack_torque(model, data, tasks, tau_null=None, sigma_min=SIGMA_MIN, feedforward=None):
    """:func:`prioritized_torque` at the current state of ``data``.

    Args:
        model: the arm's MuJoCo model.
        data: its data, with the position and velocity stages current.
        tasks: the parsed tasks (:func:`parse_stack`).
        tau_null: as :func:`prioritized_torque` [N m].
        sigma_min: as :func:`prioritized_torque`.
        feedforward: as :func:`prioritized_torque`.

    Returns:
        The dict of :func:`prioritized_torque` (the torque: its ``"tau"``).
    """
    return stack_solution(model, data, tasks, tau_null, sigma_min, feedforward)[0]


class StackController:
    """The env's built-in controller for a task stack (numpy, not
    allocation-free; ``RedundantArmEnv.stack_controller``). Writes tau into
    ``data.qfrc_applied``. What a caller may set between steps:

    - ``sigma_min``: the damping threshold of each Phi_i (default
      :data:`SIGMA_MIN`);
    - ``feedforward``: ``{task index: F}``, a force added through that
      task's own projector (empty: none);
    - ``saturation_mode``: ``"priority"`` (docs/theory.md (51b)) or
      ``"clip"``, a plain clip of the summed torque, kept only to show what
      the priorities buy (``train.py reproduce hierarchy``).
    """

    def __init__(
        self, model, data, tasks, sigma_min=SIGMA_MIN, torque_limit=None, joint_limits=None, dt=None
    ):
        self.model, self.data = model, data
        self.tasks = tuple(tasks)
        self.sigma_min = float(sigma_min)
        self.feedforward = {}
        self.sigmas = [np.zeros(t.dim) for t in self.tasks]
        self.manipulability = 0.0
        self.torque_limit = None if torque_limit is None else np.asarray(torque_limit, float)
        self.saturation_mode = "priority"
        #: joint position/speed limits by SNS (docs/theory.md (51d)-(51h))
        self.guard = None
        if joint_limits is not None and joint_limits.any:
            from .joint_limits import LimitGuard

            self.guard = LimitGuard(
                joint_limits, dt, self.torque_limit, len(self.tasks) + 1, model.nv
            )
        self.reset_saturation()

    def reset_saturation(self) -> None:
        """Forget the saturation record: ``scales`` holds, per level below
        the top task's hold torque (task 1's acceleration, tasks 2..r,
        tau_null), the smallest factor since the last reset; ``clipped``
        whether task 1's hold torque alone exceeded the limit."""
        self.scales = [1.0] * (len(self.tasks) + 1)
        self.clipped = False
        if self.guard is not None:
            self.guard.reset()

    def bind(self, data) -> None:
        """Control ``data`` from now on (the env's ``_bind``, after its data is
        replaced).

        Args:
            data: an ``MjData`` of the controller's model.
        """
        self.data = data

    def _kept(self, s):
        return s[s > RANK_RTOL * max(float(s[-1]), 1e-300)] if len(s) else s

    def sigma_kept(self) -> np.ndarray:
        """Per task: the smallest eigenvalue of Phi_i above the rank
        tolerance (0 if none) at the last physics step."""
        return np.array([float(k[0]) if len(k) else 0.0 for k in map(self._kept, self.sigmas)])

    def ranks(self) -> np.ndarray:
        """Per task: the numerical rank of Phi_i at the last physics step."""
        return np.array([len(self._kept(s)) for s in self.sigmas])

    def apply(self, tau_null) -> None:
        """The stack's torque at the current state of ``data`` (position and
        velocity stages current), written into ``data.qfrc_applied``: saturated
        by priority (or clipped, ``saturation_mode``) to ``torque_limit`` and
        limited by the joint-limit guard if the controller has them; zero where
        q or q_dot is not finite. Updates ``sigmas``, ``scales`` and ``clipped``.

        Args:
            tau_null: the null-space torque ``(n,)`` [N m].

        Raises:
            ValueError: with a ``feedforward`` and joint limits together.
        """
        d = self.data
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            d.qfrc_applied[:] = 0.0  # diverged: the env detects it after the step
            return
        r, terms = stack_solution(
            self.model, d, self.tasks, tau_null, self.sigma_min, self.feedforward or None
        )
        tau = r["tau"]
        levels = None
        if self.guard is not None:
            levels = self._joint_limits(d, r, terms, tau, tau_null)
            if levels is not None:
                tau = sum(levels[1:], levels[0])
        lim = self.torque_limit
        if lim is not None and self.saturation_mode == "clip" and np.any(np.abs(tau) > lim):
            tau = np.clip(tau, -lim, lim)
            self.clipped = True
        elif lim is not None and np.any(np.abs(tau) > lim):
            if levels is None:
                # task 1 = hold (its bias and drift compensation) + acceleration
                F_acc = r["Lambdas"][0] @ terms[0][4]
                if self.feedforward and 0 in self.feedforward:
                    F_acc = F_acc + np.asarray(self.feedforward[0], float)
                acc = r["J_restricted"][0].T @ F_acc
                null = r["NT"] @ np.asarray(tau_null, float)
                levels = [r["taus"][0] - acc, acc, *r["taus"][1:], null]
            tau, scales, clipped = saturation.saturate(levels, lim)
            self.scales = [min(a, b) for a, b in zip(self.scales, scales)]
            self.clipped = self.clipped or clipped
        self.data.qfrc_applied[:] = tau
        self.sigmas = r["sigmas"]

    def _joint_limits(self, d, r, terms, tau, tau_null):
        """SNS levels for the joint limits (None: the torque fits the box);
        in ``"clip"`` mode instead the plain clip of the joint accelerations
        to the box, tau = M clip(M^-1 (tau - h)) + h, as one level."""
        if self.feedforward:
            raise ValueError("StackController: feedforward is not combined with joint limits")
        M = dynamics.mass_matrix(self.model, d)
        h = d.qfrc_bias.copy()
        if self.saturation_mode == "clip":
            lo, hi = self.guard.box(d.qpos, d.qvel, M, h)
            a = np.linalg.solve(M, tau - h)
            if np.all(a >= lo) and np.all(a <= hi):
                return None
            return [M @ np.clip(a, lo, hi) + h]
        tasks = [(t[1], t[2], t[4], self.sigma_min) for t in terms]
        return self.guard.enforce(d.qpos, d.qvel, M, h, tau, tasks, tau_null)

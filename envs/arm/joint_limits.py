"""Joint position and speed limits that keep the task priorities: Saturation
in the Null Space (SNS) at the acceleration level, for the arm's built-in
controllers (docs/theory.md §2.8, (51d)-(51h)).

After Flacco, De Luca & Khatib, "Control of redundant robots under hard
joint constraints: saturation in the null space", IEEE T-RO 31(3), 2015, and
their ICRA 2012 paper, in the dynamically consistent torque form of the
arm's stack (docs/theory.md (41)-(46)).

1. **The box.** At each control step of length T [s] the position limits
   [q_min, q_max] [rad], the speed limit v_max [rad/s] and the deceleration
   A [rad/s^2] that the torque limit can always supply become one box
   lo <= q_ddot <= hi on the joint accelerations (:func:`acceleration_box`):
   the largest speed that can still be braked to rest before the position
   limit, sqrt(2 A (q_max - q)), then the speed limit, then the position
   reached over one step with the acceleration held.
2. **The saturation.** The controller's torque is a sum of levels in
   priority order (the top task's hold and acceleration, the lower tasks,
   the null-space torque). Going down the levels, a level whose
   accelerations leave the box gets its most violating joint fixed at the
   bound: a joint task q_ddot_j = bound_j is inserted just above the level,
   so that the level (and every level below) acts in its null space and the
   other joints take over the level's motion. Joints are added one at a
   time until the level fits; if it still does not, the level is scaled by
   the largest factor that fits the box and, with a torque limit, keeps
   |sum tau| <= tau_max (keeping the joint set that allowed the largest
   factor), and every level below it is dropped.
   Each level acts through the projector of the levels above it
   (docs/theory.md (47)), so neither step moves a higher task.

:func:`sns_torque` is used only when the controller's unconstrained torque
leaves the box (or the torque limit), so a limit that does not bind changes
nothing, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import hierarchy, saturation

#: largest |q| of a position limit [rad] (the arm's angles are unwrapped)
MAX_POSITION = 100.0


@dataclass(frozen=True)
class JointLimits:
    """Position limits ``low``, ``high`` [rad] (None: none) and a speed limit
    ``speed`` [rad/s] (None: none), one entry per joint."""

    low: np.ndarray | None = None
    high: np.ndarray | None = None
    speed: np.ndarray | None = None

    @property
    def any(self) -> bool:
        return self.low is not None or self.speed is not None


def braking_acceleration(M, h, torque_limit) -> float:
    """A [rad/s^2]: the largest a such that every joint acceleration with
    |q_ddot_i| <= a is reachable within the torque limit at this state,
    min_j (tau_max,j - |h_j|)_+ / max_j sum_i |M_ji| (docs/theory.md (51d));
    inf without a torque limit.

    Args:
        M: the joint-space inertia ``(n, n)`` [kg m^2].
        h: the bias forces ``(n,)`` [N m].
        torque_limit: tau_max per joint ``(n,)`` [N m] (None: none).

    Returns:
        A [rad/s^2] (>= 0; ``math.inf`` without a torque limit).
    """
    if torque_limit is None:
        return math.inf
    slack = float(np.min(np.maximum(np.asarray(torque_limit) - np.abs(h), 0.0)))
    return slack / float(np.max(np.abs(M).sum(axis=1)))


def acceleration_box(q, q_dot, dt, limits: JointLimits, a_brake=math.inf):
    """The joint-acceleration box (lo, hi) [rad/s^2] of one control step of
    ``dt`` [s] (docs/theory.md (51e)-(51f)).

    With position limits: the braking speed bound
    v_hi = sqrt(2 a_brake (q_max - q)), v_lo = -sqrt(2 a_brake (q - q_min))
    (0 beyond the limit), and the one-step position bound
    q + q_dot dt + q_ddot dt^2 / 2 in [q_min, q_max]; with a speed limit,
    |q_dot + q_ddot dt| <= v_max. Where the bounds cross (a state already
    past a limit), the box collapses to the bound of the position (else the
    speed) limit that is violated: (lo + hi) / 2.

    Args:
        q: the joint positions ``(n,)`` [rad].
        q_dot: the joint velocities ``(n,)`` [rad/s].
        dt: the control step [s].
        limits: the position and speed limits.
        a_brake: the braking acceleration A [rad/s^2]
            (:func:`braking_acceleration`; inf: no braking speed bound).

    Returns:
        ``(lo, hi)``, two ``(n,)`` arrays [rad/s^2] (infinite where a joint has
            no limit).
    """
    q = np.asarray(q, float)
    q_dot = np.asarray(q_dot, float)
    n = q.shape[0]
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    v_lo = np.full(n, -np.inf)
    v_hi = np.full(n, np.inf)
    if limits.speed is not None:
        v_lo, v_hi = -limits.speed, limits.speed.copy()
    if limits.low is not None:
        if math.isfinite(a_brake):
            v_hi = np.minimum(v_hi, np.sqrt(2.0 * a_brake * np.maximum(limits.high - q, 0.0)))
            v_lo = np.maximum(v_lo, -np.sqrt(2.0 * a_brake * np.maximum(q - limits.low, 0.0)))
        lo = 2.0 * (limits.low - q - q_dot * dt) / dt**2
        hi = 2.0 * (limits.high - q - q_dot * dt) / dt**2
    lo = np.maximum(lo, (v_lo - q_dot) / dt)
    hi = np.minimum(hi, (v_hi - q_dot) / dt)
    crossed = lo > hi
    if crossed.any():
        mid = 0.5 * (lo + hi)
        lo = np.where(crossed, mid, lo)
        hi = np.where(crossed, mid, hi)
    return lo, hi


#: relative agreement of a task's acceleration with and without a joint task
#: for the joint task to be kept (rounding of the solves)
TASK_RTOL = 1e-7

#: rank floor of the stack with joint tasks, relative to ||M^-1|| max ||J_i row||^2
RANK_ATOL = 1e-9

#: relative slack of the box inside SNS: a joint task meets its bound only
#: to the rounding of the solve
BOX_RTOL = 1e-9


def box_scale(rest, level, lo, hi) -> float:
    """The largest alpha in [0, 1] with lo <= rest + alpha level <= hi for
    every joint, for a ``rest`` inside the box (-1 if it is not), the box
    widened by :data:`BOX_RTOL` (1 + |bound|).

    Args:
        rest: the accelerations of the levels above ``(n,)`` [rad/s^2].
        level: the level's own accelerations ``(n,)`` [rad/s^2].
        lo: the box's lower bounds ``(n,)`` [rad/s^2].
        hi: its upper bounds ``(n,)`` [rad/s^2].

    Returns:
        alpha in [0, 1], or -1.0 for a ``rest`` outside the box.
    """
    lo = lo - BOX_RTOL * (1.0 + np.abs(lo))
    hi = hi + BOX_RTOL * (1.0 + np.abs(hi))
    if not (np.all(rest >= lo) and np.all(rest <= hi)):
        return -1.0
    alpha = 1.0
    for r, t, a, b in zip(rest.tolist(), level.tolist(), lo.tolist(), hi.tolist()):
        if t > 0.0:
            alpha = min(alpha, (b - r) / t)
        elif t < 0.0:
            alpha = min(alpha, (a - r) / t)
    return max(0.0, alpha)


def inside(a, lo, hi) -> bool:
    """Whether lo <= a <= hi for every joint.

    Args:
        a: the joint accelerations ``(n,)`` [rad/s^2].
        lo: the box's lower bounds ``(n,)`` [rad/s^2].
        hi: its upper bounds ``(n,)`` [rad/s^2].

    Returns:
        True when every entry of ``a`` is inside.
    """
    return bool(np.all(a >= lo) and np.all(a <= hi))


@dataclass
class SNSResult:
    """What :func:`sns_torque` decided: ``levels`` (torques [N m] in
    priority order: task 1's hold with the joint tasks above it, task 1's
    acceleration, then each lower level with the joint tasks inserted above
    it, the null-space torque last), ``scales`` (the factor of each level
    below task 1's hold), ``saturated`` (bool per joint: fixed at a bound by
    a joint task) and ``scaled_level`` (the index into ``scales`` of the
    level that was scaled, -1 if none)."""

    levels: list
    scales: list
    saturated: np.ndarray
    scaled_level: int
    #: True when task 1's hold torque alone leaves the box (then it is kept
    #: and every other level dropped)
    box_violated: bool = False

    @property
    def tau(self) -> np.ndarray:
        tau = self.levels[0].copy()
        for a, t in zip(self.scales, self.levels[1:]):
            if a:
                tau = tau + a * t
        return tau


def _solve(M, h, tasks, tau_null, joints, bounds):
    """The stack with the joint tasks of ``joints[k]`` (at ``bounds[k]``)
    inserted above level k (level r: the null-space torque); returns the
    levels [hold_1, acc_1, level 2, ..., null] of the module docstring."""
    n = M.shape[0]
    Js, drifts, us, sigmas, owner = [], [], [], [], []
    for k in range(len(tasks) + 1):
        if joints[k]:
            E = np.zeros((len(joints[k]), n))
            E[np.arange(len(joints[k])), joints[k]] = 1.0
            Js.append(E)
            drifts.append(np.zeros(len(joints[k])))
            us.append(np.asarray(bounds[k], float))
            sigmas.append(0.0)  # exact: only the rank truncation of (48)
            owner.append(k)
        if k < len(tasks):
            J, drift, u, s = tasks[k]
            Js.append(J)
            drifts.append(drift)
            us.append(u)
            sigmas.append(s)
            owner.append(k)
    # a level left without freedom by the joint tasks has Phi ~ rounding:
    # dropped below 1e-9 of the largest Phi a row of J_i could have
    Minv_norm = float(np.linalg.norm(np.linalg.inv(M), 2))
    atol = RANK_ATOL * Minv_norm * max(float(np.max(np.sum(J * J, axis=1))) for J in Js)
    r = hierarchy.prioritized_torque(M, h, Js, drifts, us, tau_null, sigmas, rank_atol=atol)
    levels = [np.zeros(n) for _ in range(len(tasks) + 2)]  # hold, acc, 2..r, null
    for i, (k, tau_i) in enumerate(zip(owner, r["taus"])):
        levels[k + 1 if k else 0] += tau_i
    # task 1's acceleration part (linear in u_1), split from its hold
    first = 1 if joints[0] else 0  # task 1's index in the stack
    acc = r["J_restricted"][first].T @ (r["Lambdas"][first] @ us[first])
    levels[0] -= acc
    levels[1] = acc
    if tau_null is not None:
        levels[-1] += r["NT"] @ np.asarray(tau_null, float)
    return levels


def torque_scale(rest, level, limit) -> float:
    """The largest alpha in [0, 1] with |rest + alpha level| <= limit for
    every joint: the torque limit's own factor (51b), taken with the box's
    in (51h). 1 for a ``rest`` already past the limit (task 1's hold alone:
    nothing below can help; the torque saturation clips it afterwards).

    Args:
        rest: the summed torque of the levels above ``(n,)`` [N m].
        level: the level's own torque ``(n,)`` [N m].
        limit: tau_max per joint ``(n,)`` [N m].

    Returns:
        alpha in [0, 1].
    """
    if not np.all(np.abs(rest) <= limit * (1.0 + BOX_RTOL)):
        return 1.0
    return saturation.level_scale(rest, level, limit)


def sns_torque(M, h, tasks, tau_null, lo, hi, torque_limit=None) -> SNSResult:
    """SNS of the module docstring (docs/theory.md (51g)-(51h)).

    Args:
        M: the inertia ``(n, n)`` of M q_ddot + h = tau [kg m^2].
        h: the bias ``(n,)`` [N m].
        tasks: per task, in priority order, (J_i, J_dot,i q_dot, u_i, sigma_i)
            (sigma_i: the regularisation threshold of (48) for task i).
        tau_null: the null-space torque [N m] (None: zero).
        lo: the lower bounds of the acceleration box [rad/s^2]
            (:func:`acceleration_box`).
        hi: its upper bounds [rad/s^2].
        torque_limit: tau_max per joint [N m] (None: none); a level's factor
            then also keeps the summed torque inside it.

    Returns:
        The levels, factors and saturated joints chosen.
    """
    n, r = M.shape[0], len(tasks)
    Minv = np.linalg.inv(M)
    joints = [[] for _ in range(r + 1)]
    bounds = [[] for _ in range(r + 1)]
    taken = np.zeros(n, bool)
    scales = [1.0] * (r + 1)
    scaled = -1
    violated = False
    levels = _solve(M, h, tasks, tau_null, joints, bounds)
    for k in range(r + 1):
        # level k of the loop: rest = everything above it, ``lvl`` its own
        # torque (k = 0: task 1's acceleration over its hold). A joint task
        # is kept only if the level's own task and the tasks above it still
        # get the accelerations they got without it (it must not take a
        # task's freedom, nor leak into a higher task through an
        # ill-conditioned solve), else that joint is skipped
        best, goal = None, None
        skip = taken.copy()
        while True:
            rest = sum(levels[: k + 1])
            lvl = levels[k + 1]
            a_rest = Minv @ (rest - h)
            a_lvl = Minv @ lvl
            a = a_rest + a_lvl
            # the accelerations of this level's task and of the tasks above,
            # with every level (a lower level that a joint task left without
            # freedom must not leak into them either)
            a_all = Minv @ (sum(levels) - h)
            got = np.concatenate([t[0] @ a_all for t in tasks[: k + 1]])
            if goal is None:
                goal = got
            if not np.allclose(got, goal, rtol=TASK_RTOL, atol=TASK_RTOL):
                joints[k].pop()
                bounds[k].pop()
                levels = _solve(M, h, tasks, tau_null, joints, bounds)
                continue
            alpha = box_scale(a_rest, a_lvl, lo, hi)
            if torque_limit is not None:
                alpha = min(alpha, torque_scale(rest, lvl, torque_limit))
            if best is None or alpha > best[0]:
                best = (alpha, list(joints[k]), list(bounds[k]), levels)
            if alpha >= 1.0:
                break
            over = np.maximum(a - hi, lo - a)
            over[skip] = -np.inf
            j = int(np.argmax(over))
            if not over[j] > 0.0:
                break
            joints[k].append(j)
            bounds[k].append(float(hi[j] if a[j] > hi[j] else lo[j]))
            skip[j] = True
            levels = _solve(M, h, tasks, tau_null, joints, bounds)
        alpha, joints[k], bounds[k], levels = best
        taken[:] = False
        for js in joints[: k + 1]:
            taken[js] = True
        if alpha < 1.0:
            violated = alpha < 0.0
            scales[k] = max(alpha, 0.0)
            for i in range(k + 1, r + 1):
                scales[i] = 0.0
            scaled = k
            break
    return SNSResult(levels, scales, taken.copy(), scaled, violated)


class LimitGuard:
    """The joint limits of one controller, and what they did over an action.

    :meth:`enforce` takes the controller's torque at the current state and
    returns None when its accelerations stay inside the box (the torque is
    then used as it is), else the SNS levels with their factors applied
    (task 1's hold first), for the controller's torque saturation to sum.
    The record since :meth:`reset`: ``scales`` (the smallest factor per
    level below task 1's hold), ``scaled_level`` (the highest-priority
    level scaled, -1 if none), ``saturated`` (joints fixed at a bound in
    any physics step), ``violated`` (task 1's hold alone left the box).
    """

    def __init__(self, limits: JointLimits, dt: float, torque_limit, n_levels: int, n: int):
        self.limits = limits
        self.dt = float(dt)
        self.torque_limit = torque_limit
        self.n_levels, self.n = n_levels, n
        self.reset()

    def reset(self) -> None:
        self.scales = [1.0] * self.n_levels
        self.scaled_level = -1
        self.saturated = np.zeros(self.n, bool)
        self.violated = False

    def box(self, q, q_dot, M, h):
        """The joint-acceleration box of this state: :func:`acceleration_box` over
        the guard's ``dt`` with the :func:`braking_acceleration` of its torque
        limit.

        Args:
            q: the joint positions ``(n,)`` [rad].
            q_dot: the joint velocities ``(n,)`` [rad/s].
            M: the joint-space inertia ``(n, n)`` [kg m^2].
            h: the bias forces ``(n,)`` [N m].

        Returns:
            ``(lo, hi)``, two ``(n,)`` arrays [rad/s^2].
        """
        a_brake = braking_acceleration(M, h, self.torque_limit)
        return acceleration_box(q, q_dot, self.dt, self.limits, a_brake)

    def enforce(self, q, q_dot, M, h, tau, tasks, tau_null):
        """The controller's torque kept inside the box: None when its
        accelerations M^-1 (tau - h) fit the box (and tau the torque limit),
        else :func:`sns_torque`'s levels with their factors applied; updates the
        record.

        Args:
            q: the joint positions ``(n,)`` [rad].
            q_dot: the joint velocities ``(n,)`` [rad/s].
            M: the joint-space inertia ``(n, n)`` [kg m^2].
            h: the bias forces ``(n,)`` [N m].
            tau: the controller's unconstrained torque ``(n,)`` [N m].
            tasks: per task, as :func:`sns_torque`.
            tau_null: the null-space torque ``(n,)`` [N m] (None: zero).

        Returns:
            None, or the list of levels [N m] (task 1's hold first), for the
                controller's torque saturation to sum.
        """
        lo, hi = self.box(q, q_dot, M, h)
        lim = self.torque_limit
        if inside(np.linalg.solve(M, tau - h), lo, hi) and (
            lim is None or np.all(np.abs(tau) <= lim)
        ):
            return None
        res = sns_torque(M, h, tasks, tau_null, lo, hi, lim)
        self.scales = [min(a, b) for a, b in zip(self.scales, res.scales)]
        if res.scaled_level >= 0 and (
            self.scaled_level < 0 or res.scaled_level < self.scaled_level
        ):
            self.scaled_level = res.scaled_level
        self.saturated |= res.saturated
        self.violated = self.violated or res.box_violated
        return [res.levels[0]] + [a * t for a, t in zip(res.scales, res.levels[1:])]

    def load_record(self, rec) -> None:
        """Take the record of the C loop (``compiled.ARM_LIMIT_RECORD`` + n
        doubles: level, violated, two factors, saturated flags).

        Args:
            rec: the ``4 + n`` doubles of the record (e.g. the second view of
                :func:`ctrlgym.envs.compiled.arm_records`).
        """
        r = np.asarray(rec, float)
        self.scaled_level = int(r[0])
        self.violated = bool(r[1] != 0.0)
        self.scales = r[2:4].tolist()
        self.saturated = r[4:] != 0.0

    def info(self) -> dict:
        return {
            "limit_scales": np.array(self.scales),
            "limit_level": self.scaled_level,
            "saturated_joints": self.saturated.copy(),
            "limit_violated": self.violated,
        }

"""Learner-side action interfaces: what an agent's [-1, 1]^k action means
before it becomes the env's action (the multirotors' rotor thrusts, the
flexible-joint arm's motor torques).

A multirotor's action is always its rotor thrusts f_1..f_n [N]. Kaufmann,
Bauersfeld & Scaramuzza ("A Benchmark Comparison of Learned Control Policies
for Agile Quadrotor Flight", ICRA 2022) found single-rotor thrusts the
hardest action space to learn, and a collective thrust with body rates the
easiest. These maps let an agent act in those terms while the env, its
reward and its evaluation stay the same; they are part of the agent (its
run directory records the interface), not of the env:

``direct`` (every env; :class:`~.agent.ActionMap`'s own affine map)
    u = c + h a, the env's Box.

``wrench`` (collective thrust and body moments)
    f = c_f + h_f a_0 over the collective range [A_0 low, A_0 high] (A_0 the
    first row of the allocation, theory (94)/(128)); M_j = h_Mj a_j, with
    h_Mj the largest moment about body axis j the rotors can add to hover
    thrust without leaving their limits; u = clip(B [f; M], low, high) with
    B = :func:`~ctrlgym.envs.multirotor.model.allocation_inverse_matrix` (the
    inverse (95) for four rotors).

``wrench6`` (a fully actuated multirotor's whole body wrench)
    [F; M] = w_h + h ⊙ a, a ∈ [-1, 1]^6, about the hover wrench w_h = W u_h
    (W the 6 x n wrench matrix (128), u_h the hover thrusts): the body force
    in all three directions and the three moments, each ±1 the largest the
    rotors can add to hover within their limits; u = clip(W⁺ [F; M], low,
    high). Only for a vehicle whose W has rank 6 (the hexarotor's tilted
    rotors); a tilted attitude held in hover needs the lateral body force,
    which ``wrench`` and ``rates`` (no lateral force) cannot command.

``rates`` (collective thrust and body rates; the flight stacks' "acro" mode)
    f as in ``wrench``; Ω_cmd = RATE_MAX a_{1:3} [rad/s], and a proportional
    rate loop on the observed body rate Ω (Lee's body frame)
    M = J (Ω_cmd − Ω)/RATE_TAU + Ω × J Ω, each M_j clipped to ±h_Mj, then
    the thrusts as in ``wrench``. J is the nominal model's inertia. The rate
    loop is a fixed part of the agent, as a flight controller's is.

``rates6`` (a fully actuated multirotor's body force and body rates)
    [F; M] as in ``wrench6`` with M from the rate loop of ``rates`` on the
    commanded body rates Ω_cmd = RATE_MAX a_{4:6}, each M_j clipped to the
    ``wrench6`` moment range h_Mj; the hexarotor's acro mode.

``wrench-priority``, ``rates-priority``
    ``wrench`` and ``rates`` with the thrusts allocated as ``se3``'s own
    default: a demand [f, M] whose thrusts leave the limits is desaturated
    before the inverse (:func:`~ctrlgym.envs.multirotor.model.desaturate`,
    ``"priority"``, docs/theory.md (109), (109a), with no idle collective):
    roll and pitch first, then the collective (only lowered), the yaw moment
    last. Plain ``wrench`` and ``rates`` clip each moment to its hover
    margin and then the thrusts, so that a yaw demand takes the thrust
    differences that roll and pitch need; and the margins are the nominal
    hover's, so that below the nominal collective (a lighter vehicle) a
    full yaw demand's clip adds up to 2 f_h (1 - s) to the collective at
    s times the hover collective (f_h = m g / 4), 21 % of the weight at
    s = 0.7 (docs/theory.md (134b)).

    ``rates-priority``'s rate loop is also limited by each axis's authority:
    M = J ((Ω_cmd − Ω) ⊘ τ) + Ω × J Ω with τ_j = max(RATE_TAU, J_jj RATE_MAX
    / h_Mj), the time constant at which a full-range rate step from rest
    asks for at most the axis's moment margin. A quadrotor's yaw margin is
    small (the drag ratio c_tf): Lee's vehicle has h_M3 = 0.034 N m for
    J_33 = 0.138 kg m², so at RATE_TAU its yaw loop saturates at a yaw-rate
    error of 0.012 rad/s and every yaw command is bang-bang, with two rotors
    at zero (τ_3 = 12 s instead; roll and pitch keep RATE_TAU).

``wrench-yaw-last``, ``rates-yaw-last``
    ``wrench`` and ``rates`` (RATE_TAU on every axis) whose yaw moment
    alone is limited, to the interval that keeps every rotor inside its
    limits given f, M1 and M2 (``desaturate``'s ``"yaw-last"``, docs/theory.md
    (109)); then the thrusts are clipped as plain ``wrench``'s. Inside the
    limits this is plain ``wrench``; where a yaw demand is what leaves them,
    the yaw moment gives way, not the collective and the roll and pitch
    moments (unlike ``-priority``, roll, pitch and the collective are not
    desaturated, and the rate loop keeps RATE_TAU on every axis).

``pd-target`` (the flexible-joint arm: a motor-angle target for a fixed PD loop)
    theta_ref = q_des + PD_TARGET_RANGE a [rad], a ∈ [-1, 1]^n, and
    tau_m = clip(PD_TARGET_KP (theta_ref − theta) − PD_TARGET_KD theta_dot,
    low, high) [N m] on the observed motor angles and rates. The learner
    picks where the motors go, relative to the link target, as legged
    robots' learned policies pick joint position targets for their PD loops
    (Peng & van de Panne, "Learning locomotion skills using DeepRL: does
    the choice of action space matter?", SCA 2017, found such targets easier
    to learn than torques). At rest K (theta − q) = g(q) and
    PD_TARGET_KP (theta_ref − theta) = g(q), so holding q = q_des takes
    theta_ref = q_des + (K⁻¹ + PD_TARGET_KP⁻¹) g(q_des) (docs/theory.md
    (135c)): the gravity offset the learner has to find (the PD loop has no
    gravity term; ``motor-pd`` adds g(q_des) and K⁻¹ g(q_des) from its
    model, docs/theory.md (68)).
    The loop is collocated, so stable for any positive gains without
    gravity (docs/theory.md (68)-(69)); it is a fixed part of the agent.

All are pure numpy on one observation or a batch (rows). The equations
are docs/theory.md (133)-(135), (134a), (135a) and (135b)-(135c).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ...envs.multirotor.model import (
    allocation_inverse_matrix,
    allocation_matrix,
    check_symmetric_collective,
    desaturate,
    vehicle_parameters,
    wrench_matrix,
    wrench_rank,
)

#: the plain names allocate by clipping; "-priority" desaturates as ``se3`` does,
#: "-yaw-last" limits only the yaw moment
INTERFACES = (
    "direct",
    "wrench",
    "rates",
    "wrench6",
    "rates6",
    "wrench-priority",
    "rates-priority",
    "wrench-yaw-last",
    "rates-yaw-last",
    "pd-target",
)
PRIORITY = "-priority"
YAW_LAST = "-yaw-last"
#: an interface name's suffix -> its allocation (:func:`~.model.desaturate`'s names)
SUFFIX_ALLOCATION = {"": "clip", PRIORITY: "priority", YAW_LAST: "yaw-last"}
#: ``pd-target``: the motor target's range about q_des at a learner action of ±1 [rad]:
#: about twice the default arm's largest gravity offset (K⁻¹ + K_P⁻¹) g(q_des), 0.108 rad,
#: so that the 10 mrad of the success test is 5 % of it. A run records the interface's
#: name, not this number: changing it changes every pd-target agent
PD_TARGET_RANGE = 0.2
#: ``pd-target``: the PD loop's stiffness [N m/rad] and damping [N m s/rad]
#: (``motor-pd``'s defaults)
PD_TARGET_KP = 100.0
PD_TARGET_KD = 10.0
#: ``rates``: the commanded body rate at a learner action of ±1 [rad/s]
RATE_MAX = 3.0
#: ``rates``: time constant of the rate loop [s] (5 control steps at 100 Hz)
RATE_TAU = 0.05


def _apply(M, x) -> np.ndarray:
    """M x for x (k,) or each row of x (N, k), summed term by term in a fixed
    order, so that a batch gives bit for bit what its rows give one by one
    (BLAS rounds a matrix product and a vector product differently)."""
    out = x[..., 0, None] * M[:, 0]
    for k in range(1, M.shape[1]):
        out = out + x[..., k, None] * M[:, k]
    return out


def check_interface(name) -> str:
    """The interface ``name``, if it is one of :data:`INTERFACES`.

    Args:
        name: the interface name.

    Returns:
        ``name``.

    Raises:
        ValueError: naming the known interfaces.
    """
    if name not in INTERFACES:
        raise ValueError(f"action_interface must be one of {INTERFACES}, got {name!r}")
    return name


def hover_moment_margin(B, hover, low, high) -> np.ndarray:
    """h_M [N m], (3,): per body axis j, the largest |M_j| with which the
    thrusts ``hover`` + M_j B[:, 1 + j] stay inside [low, high] (the other
    moments zero, the collective unchanged).

    Args:
        B: the allocation inverse ``(n, 4)`` (thrusts of [f, M1, M2, M3]).
        hover: the hover thrusts ``(n,)`` [N].
        low: the lower thrust limits ``(n,)`` [N].
        high: the upper thrust limits ``(n,)`` [N].

    Returns:
        h_M ``(3,)`` [N m].
    """
    return column_margins(B[:, 1:], hover, low, high)


def column_margins(B, hover, low, high) -> np.ndarray:
    """Per column j of B (n x k), the largest |x| with which the thrusts
    ``hover`` + x B[:, j] stay inside [low, high] (the other entries zero).

    Args:
        B: the matrix ``(n, k)`` mapping a demand to thrusts.
        hover: the hover thrusts ``(n,)`` [N].
        low: the lower thrust limits ``(n,)`` [N].
        high: the upper thrust limits ``(n,)`` [N].

    Returns:
        The margins ``(k,)`` in the units of the demand's entries (inf for a
            zero column).
    """
    margin = np.empty(B.shape[1])
    for j in range(B.shape[1]):
        col = B[:, j]
        room = np.where(col > 0, high - hover, hover - low)
        with np.errstate(divide="ignore"):
            margin[j] = np.min(np.where(np.abs(col) > 1e-12, room / np.abs(col), np.inf))
    return margin


class MultirotorInterface:
    """The ``wrench`` or ``rates`` map of one multirotor env (module docstring).

    Built from the env's nominal model (``env.unwrapped.mjcf``), its thrust
    limits, its neutral (hover) thrusts and its observation slices.
    """

    def __init__(self, env, name: str, low, high):
        self.name = check_interface(name)
        #: "wrench", "rates", "wrench6" or "rates6", and how the thrusts are allocated
        suffix = next((x for x in SUFFIX_ALLOCATION if x and name.endswith(x)), "")
        self.kind = name.removesuffix(suffix)
        #: how a demand that leaves the limits is allocated (model.desaturate's names)
        self.allocation = SUFFIX_ALLOCATION[suffix]
        if name in ("direct", "pd-target"):
            raise ValueError("MultirotorInterface is for 'wrench' or 'rates'")
        base = env.unwrapped
        if not hasattr(base, "n_rotors") or not hasattr(base, "neutral_action"):
            raise ValueError(
                f"action_interface={name!r} is for the multirotors (their action is rotor "
                f"thrusts); {getattr(base, 'env_id', type(base).__name__)} has none"
            )
        model = mujoco.MjModel.from_xml_string(base.mjcf)
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        self.omega = base.obs_slices["omega"]
        self.J = vehicle_parameters(model)["J"]
        if self.kind in ("wrench6", "rates6"):
            W = wrench_matrix(model)
            if wrench_rank(W) < 6:
                raise ValueError(
                    f"action_interface={name!r} needs a fully actuated vehicle (a wrench matrix "
                    f"of rank 6); {getattr(base, 'env_id', '')} has rank {wrench_rank(W)}"
                )
            self.A, self.B = W, np.linalg.pinv(W)  # (6, n), (n, 6)
            hover = np.asarray(base.neutral_action(), float)
            self.center = _apply(W, hover)
            self.half = column_margins(self.B, hover, self.low, self.high)
            if not np.all(self.half > 0):
                raise ValueError(
                    f"action_interface={name!r}: hover thrust {hover.tolist()} N leaves no room "
                    f"for a wrench within the limits ({self.low.tolist()}, "
                    f"{self.high.tolist()}) N"
                )
            self.h_M = self.half[3:]
            self.tau = None
            return
        self.A = A = allocation_matrix(model)  # (4, n)
        self.B = allocation_inverse_matrix(model)  # (n, 4)
        a0 = A[0]
        f_lo = float(np.sum(np.where(a0 > 0, a0 * self.low, a0 * self.high)))
        f_hi = float(np.sum(np.where(a0 > 0, a0 * self.high, a0 * self.low)))
        hover = np.asarray(base.neutral_action(), float)
        h_M = hover_moment_margin(self.B, hover, self.low, self.high)
        if not np.all(h_M > 0):
            raise ValueError(
                f"action_interface={name!r}: hover thrust {hover.tolist()} N leaves no room "
                f"for a moment within the limits ({self.low.tolist()}, {self.high.tolist()}) N"
            )
        self.h_M = h_M
        if self.allocation == "priority":
            check_symmetric_collective(self.B, f"action_interface={name!r}")
        #: ``rates-priority``: the rate loop's time constant per axis [s] (None: RATE_TAU)
        self.tau = None
        if self.kind == "rates" and self.allocation == "priority":
            self.tau = np.maximum(RATE_TAU, np.diag(self.J) * RATE_MAX / h_M)
        self.center = np.array([0.5 * (f_lo + f_hi), 0.0, 0.0, 0.0])
        self.half = np.array([0.5 * (f_hi - f_lo), *h_M])

    @property
    def n_actions(self) -> int:
        """The learner's action size: 4 (``wrench``, ``rates``) or 6 (``wrench6``,
        ``rates6``)."""
        return self.half.shape[0]

    def wrench(self, obs, a) -> np.ndarray:
        """[f, M1, M2, M3] (``wrench6``, ``rates6``: [F1, F2, F3, M1, M2, M3])
        (rows) of learner action(s) ``a`` in [-1, 1].

        Args:
            obs: the observation(s) (``omega`` read by the rate loop).
            a: the learner action(s) ``(4,)`` or ``(6,)``, or rows of them.

        Returns:
            The wrench demand(s) [N, N m].
        """
        w = self.center + self.half * a
        if self.kind in ("rates", "rates6"):
            k = self.n_actions - 3  # where the moments start
            omega = np.asarray(obs, float)[..., self.omega]
            Jw = _apply(self.J, omega)
            gyro = np.stack(
                [
                    omega[..., 1] * Jw[..., 2] - omega[..., 2] * Jw[..., 1],
                    omega[..., 2] * Jw[..., 0] - omega[..., 0] * Jw[..., 2],
                    omega[..., 0] * Jw[..., 1] - omega[..., 1] * Jw[..., 0],
                ],
                axis=-1,
            )
            if self.tau is None:
                M = _apply(self.J, RATE_MAX * a[..., k:] - omega) / RATE_TAU + gyro
            else:
                M = _apply(self.J, (RATE_MAX * a[..., k:] - omega) / self.tau) + gyro
            w[..., k:] = np.clip(M, -self.h_M, self.h_M)
        return w

    def env_action(self, obs, a) -> np.ndarray:
        """The env's action of learner action(s) ``a``: :meth:`thrusts`.

        Args:
            obs: the observation(s).
            a: the learner action(s), or rows of them.

        Returns:
            The thrusts [N].
        """
        return self.thrusts(obs, a)

    def thrusts(self, obs, a) -> np.ndarray:
        """The env's rotor thrusts [N] of learner action(s) ``a`` in [-1, 1].

        Args:
            obs: the observation(s).
            a: the learner action(s), or rows of them.

        Returns:
            The thrusts ``(n,)`` or ``(N, n)`` [N], inside [low, high].
        """
        w = self.wrench(obs, a)
        u = _apply(self.B, w)
        if self.allocation != "clip":  # desaturate the demands that do not fit
            out = np.any((u < self.low) | (u > self.high), axis=-1)
            if np.any(out):
                w2, u2, out2 = np.atleast_2d(w), np.atleast_2d(u).copy(), np.atleast_1d(out)
                w_fit = desaturate(w2[out2], self.B, self.low, self.high, self.allocation)
                u2[out2] = _apply(self.B, w_fit)
                u = u2.reshape(u.shape)
        return np.clip(u, self.low, self.high)

    def learner_action(self, u) -> np.ndarray:
        """The learner action of thrusts ``u`` at rest (Ω = 0): the inverse
        of :meth:`thrusts` where no limit is active (``rates``: the moment's
        part maps to Ω_cmd = 0 when M = 0, the hover).

        Args:
            u: the rotor thrusts ``(n,)`` or rows of them [N].

        Returns:
            The learner action(s), not clipped to [-1, 1].
        """
        w = _apply(self.A, np.asarray(u, float))
        a = (w - self.center) / self.half
        if self.kind in ("rates", "rates6"):
            k = self.n_actions - 3
            tau = RATE_TAU if self.tau is None else self.tau
            a[..., k:] = w[..., k:] @ np.linalg.inv(self.J).T * tau / RATE_MAX
        return a


class PDTargetInterface:
    """The ``pd-target`` map of the flexible-joint arm (module docstring):
    learner action(s) -> the motor torques of a PD loop on the motor angles."""

    def __init__(self, env, low, high):
        base = env.unwrapped
        slices = getattr(base, "obs_slices", {})
        if not all(k in slices for k in ("theta", "theta_dot", "q_des")):
            raise ValueError(
                "action_interface='pd-target' is for the flexible-joint arm (it observes "
                f"theta, theta_dot and q_des); {getattr(base, 'env_id', type(base).__name__)} "
                "does not"
            )
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        self.theta, self.theta_dot, self.q_des = (
            slices["theta"],
            slices["theta_dot"],
            slices["q_des"],
        )

    @property
    def n_actions(self) -> int:
        """The learner's action size: one motor target per joint."""
        return self.low.shape[0]

    def env_action(self, obs, a) -> np.ndarray:
        """tau_m [N m] of learner action(s) ``a`` in [-1, 1] at observation(s) ``obs``.

        Args:
            obs: the observation(s) (theta, theta_dot and q_des read).
            a: the learner action(s) ``(n,)`` or rows of them.

        Returns:
            The motor torques ``(n,)`` or ``(N, n)`` [N m], inside [low, high].
        """
        o = np.asarray(obs, float)
        target = o[..., self.q_des] + PD_TARGET_RANGE * a
        tau = PD_TARGET_KP * (target - o[..., self.theta]) - PD_TARGET_KD * o[..., self.theta_dot]
        return np.clip(tau, self.low, self.high)

    def learner_action(self, u) -> np.ndarray:
        """Not defined: a torque is a target only given the state (the PD loop's
        inverse needs theta and theta_dot), so ``initial_action`` is refused.

        Args:
            u: motor torques [N m].

        Raises:
            ValueError: always, naming the interface.
        """
        raise ValueError(
            "initial_action is not defined for action_interface='pd-target' (a motor "
            "torque maps to a target only given the state); its zero action already "
            "holds the motors at q_des"
        )


def interface_map(env, name: str, low, high):
    """The map of interface ``name`` on ``env`` with the action bounds
    (low, high): a :class:`PDTargetInterface` or a :class:`MultirotorInterface`.

    Args:
        env: the env (its unwrapped observation slices and model are read).
        name: one of :data:`INTERFACES` other than ``"direct"``.
        low: the env action's lower bounds.
        high: the env action's upper bounds.

    Returns:
        The map (``n_actions``, ``env_action(obs, a)``, ``learner_action(u)``).

    Raises:
        ValueError: for an unknown name, ``"direct"``, or an env the interface is not for.
    """
    if check_interface(name) == "pd-target":
        return PDTargetInterface(env, low, high)
    return MultirotorInterface(env, name, low, high)

"""Geometric SE(3) controllers for ``ctrlgym/Quadrotor-v0`` (Lee, Leok &
McClamroch 2010; docs/theory.md §4.5, (98)-(109)).

Everything is in Lee's frame (docs/theory.md §4.2): world e3 down, body b3
down, thrust along -b3, m v_dot = m g e3 - f R e3. The env exposes exactly
this frame (see ``ctrlgym.envs.multirotor.quadrotor``), so the equations below are the
paper's as written. Both policies are stateless: the reference's derivatives
(acc_des, jerk_des, snap_des, psi, psi_dot, psi_ddot) come from the
observation; m, J, d, c come from the policy's own nominal model
(``vehicle_parameters`` of the compiled ``env.unwrapped.mjcf``, optionally
``perturb``-ed), never from the env's MjData.

Position loop and desired attitude, docs/theory.md (98)-(101), shared by
both::

    e_x = p - p_des,  e_v = v - v_des            (observation slices)
    f_des = -k_x e_x - k_v e_v - m g e3 + m a_des
    b3_des = -f_des / |f_des|,   b1c = (cos psi, sin psi, 0)
    b2_des = b3_des x b1c / |b3_des x b1c|,
    R_des = [b2_des x b3_des, b2_des, b3_des]
    f = -f_des . R e3

Attitude loop, with e_R = 1/2 (R_des^T R - R^T R_des)^v and
e_Omega = Omega - R^T R_des Omega_des (102):

- ``se3`` (103): M = -k_R e_R - k_Omega e_Omega + Omega x J Omega
  - J (hat(Omega) R^T R_des Omega_des - R^T R_des Omega_des_dot).
- ``se3-simple`` (106): M = -k_R e_R - k_Omega e_Omega (the same e_Omega;
  no gyroscopic or feed-forward terms).

Rotor thrusts: f_i = A^-1 [f, M1, M2, M3] with A the allocation matrix (94)
built from the nominal d and c (its inverse (95)); the base class clips them
to the action box.

Omega_des and Omega_des_dot (the ``feedforward`` gain; analytic, no finite
differences; docs/theory.md (107)-(108)). Lee's R_des is built from the
*commanded* f_des, which contains feedback, so Omega_des =
(R_des^T R_des_dot)^v needs the time derivatives of f_des, i.e. of e_x and
e_v. The default ``"commanded"`` computes them exactly as Lee et al. do,
from the model (the nominal m and the plant (91)) at the observed state and
the thrust f being commanded::

    A = -f_des = k_x e_x + k_v e_v + m g e3 - m a_des
    e_v_dot  = g e3 - f R e3 / m - a_des
    A_dot    = k_x e_v + k_v e_v_dot - m j_des
    f_dot    = A_dot . R e3 + A . R hat(Omega) e3
    e_v_ddot = -(f_dot R e3 + f R hat(Omega) e3) / m - j_des
    A_ddot   = k_x e_v_dot + k_v e_v_ddot - m s_des

then b3_des = A/|A|, b2_des, b1_des and their first and second derivatives
by the product and quotient rules (with psi_dot, psi_ddot for b1c; the
formulas of the flatness map, docs/theory.md (111)-(113)),
R_des_dot = R_des hat(Omega_des) and
Omega_des_dot = (R_des^T R_des_ddot - hat(Omega_des)^2)^v. This is
the R_des actually tracked, so e_Omega -> 0 means R -> R_des with no lag even
while the feedback part of f_des changes (e.g. Lee's case II, where R_des
itself moves as the position error builds during the flip). The prediction
uses the nominal model and the commanded (not the clipped, or lagged)
thrust, the only model error it carries.

``"reference"`` instead takes Omega_des, Omega_des_dot from the flatness map
of the reference alone (docs/theory.md §4.6; f_des without the feedback
terms: A = m g e3 - m a_des, A_dot = -m j_des, A_ddot = -m s_des; the same
R_des as ``flat_to_state`` of the reference; the batched ``desired_frame``
below computes it, and the tests check it against
``flatness.flat_to_state``, which is per-sample). It is exact once the
errors have decayed, but it is the rate of the reference attitude applied to
the commanded R_des, so it mismatches during
transients. ``"off"`` sets Omega_des = Omega_des_dot = 0 (a pure attitude
regulator toward a moving R_des): the comparison that shows the feed-forward
matters (the tests measure it).

Measured (tests/test_quad_control.py): only ``"commanded"`` makes Lee's
gains work. With ``"reference"`` or ``"off"`` hover and the circle settle
into a limit cycle of several cm and Lee's two cases diverge: the feedback
part of f_des moves R_des at rates comparable to the attitude loop's slow
pole (k_R / k_Omega = 3.5 rad/s versus the position loop's 4 rad/s), and
only the commanded derivative feeds that motion forward.

Bounded force command (gains ``tilt_max``, ``lift_min``; docs/theory.md
(99a)). Before R_des is built, A = -f_des is bounded to at least
``lift_min`` m g upward and to a tilt of at most ``tilt_max`` (45 deg, as
PX4's default) from e3, with the derivatives of the bounded A in the
feed-forward. A start above the target and climbing otherwise asks for an
almost zero A, whose direction b3_des = A/|A| turns at tens of rad/s: the
default env's hover seed 16 flipped and crashed that way.

Allocation (the ``allocation`` gain; docs/theory.md (109), (109a)). With
c = 8e-4 m the yaw authority is tiny (|M3| <= 4 c f_max), so an infeasible
yaw demand clipped rotor by rotor would wreck f, M1 and M2 (Lee's case I
diverges that way at the "lee2010" limits). ``"priority"`` (default) keeps
the roll and pitch moments (scaled down, direction kept, only if no
collective at or below the commanded one fits them), lowers f only as far
as the rotors' upper limits need (never raises it: a flight stack's mixer
with "air mode" off), then limits M3 to the interval that keeps all four
rotors inside the action box; ``"yaw-last"`` does the last step only; ``"clip"`` is the plain
inverse (95) followed by the box. Where the commanded rotor thrusts fit the
box all three are the plain inverse.

b3_des x b1c vanishes when the commanded thrust axis is horizontal along b1c;
|.| is then floored at 1e-9 (the yaw is undefined there, as in Lee's paper).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..envs.multirotor.model import (
    ALLOCATIONS,
    G,
    allocation_inverse_matrix,
    check_symmetric_collective,
    desaturate,
    vehicle_parameters,
)
from ..envs.multirotor.model import matvec as _mv
from .base import ModelBasedPolicy, choice, gain, positive, validate_gains
from .flatness import E3, allocation_inverse, hat, thrust_allocation, vee

FEEDFORWARD = ("commanded", "reference", "off")
_EPS = 1e-9
_feedforward = choice(*FEEDFORWARD)
_allocation = choice(*ALLOCATIONS)


def _tilt(v):
    ok = isinstance(v, int | float | np.floating) and 0.0 < v < np.pi / 2
    return bool(ok), "a number in (0, pi/2)"


def _fraction(v):
    ok = isinstance(v, int | float | np.floating) and 0.0 <= v < 1.0
    return bool(ok), "a number in [0, 1)"


_TILT_DOC = "largest commanded tilt of b3_des from e3 (PX4's default MPC_TILTMAX_AIR is 45 deg)"
_LIFT_DOC = "smallest commanded upward force A . e3, as a fraction of m g"


# --- SO(3) helpers (batched: leading axis k; hat and vee from .flatness) ------


def _cross(a, b):
    """Row-wise a x b for (k, 3) arrays (np.cross is ~10x slower on small rows)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _mm(A, B):
    """Batched A @ B by explicit sums: row i's result never depends on the
    batch size (BLAS picks different kernels for different k)."""
    return np.sum(A[..., :, :, None] * B[..., None, :, :], axis=-2)


def _unit_with_derivatives(x, x_dot, x_ddot):
    """u = x/|x| and its first two time derivatives, batched over rows (|x|
    floored at 1e-9; the per-sample ``flatness._normalised`` raises instead)."""
    n = np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), _EPS)
    u = x / n
    n_dot = np.sum(u * x_dot, axis=-1, keepdims=True)  # d|x|/dt
    u_dot = (x_dot - u * n_dot) / n
    # n_ddot = (|x_dot|^2 + x . x_ddot - n_dot^2) / n
    n_ddot = (
        np.sum(x_dot * x_dot, -1, keepdims=True) + np.sum(x * x_ddot, -1, keepdims=True) - n_dot**2
    ) / n
    u_ddot = (x_ddot - 2 * u_dot * n_dot - u * n_ddot) / n
    return u, u_dot, u_ddot


def desired_frame(A, A_dot, A_ddot, yaw):
    """R_des, Omega_des, Omega_des_dot from A = -f_des, its two time
    derivatives and yaw = (psi, psi_dot, psi_ddot) (all batched (k, 3)):
    Lee's construction.

    Args:
        A: the force command -f_des ``(k, 3)`` [N].
        A_dot: its time derivative ``(k, 3)`` [N/s].
        A_ddot: its second time derivative ``(k, 3)`` [N/s^2].
        yaw: ``(k, 3)`` rows (psi [rad], psi_dot [rad/s], psi_ddot [rad/s^2]).

    Returns:
        ``(R_des (k, 3, 3), Omega_des (k, 3) [rad/s], Omega_des_dot (k, 3)
            [rad/s^2])``.
    """
    b3, b3_dot, b3_ddot = _unit_with_derivatives(A, A_dot, A_ddot)
    psi, psi_dot, psi_ddot = yaw[:, 0:1], yaw[:, 1:2], yaw[:, 2:3]
    cs = np.concatenate([np.cos(psi), np.sin(psi), np.zeros_like(psi)], -1)
    perp = np.concatenate([-np.sin(psi), np.cos(psi), np.zeros_like(psi)], -1)
    b1c, b1c_dot, b1c_ddot = cs, psi_dot * perp, psi_ddot * perp - psi_dot**2 * cs
    # the product rule's six cross products of each frame vector in one call each
    # (the same products, summed in the same order, as one by one)
    X = _cross(
        np.stack([b3, b3_dot, b3, b3_ddot, b3_dot, b3]),
        np.stack([b1c, b1c, b1c_dot, b1c, b1c_dot, b1c_ddot]),
    )
    C, C_dot, C_ddot = X[0], X[1] + X[2], X[3] + 2 * X[4] + X[5]
    b2, b2_dot, b2_ddot = _unit_with_derivatives(C, C_dot, C_ddot)
    X = _cross(
        np.stack([b2, b2_dot, b2, b2_ddot, b2_dot, b2]),
        np.stack([b3, b3, b3_dot, b3, b3_dot, b3_ddot]),
    )
    b1, b1_dot, b1_ddot = X[0], X[1] + X[2], X[3] + 2 * X[4] + X[5]
    R_des = np.stack([b1, b2, b3], axis=-1)
    R_des_dot = np.stack([b1_dot, b2_dot, b3_dot], axis=-1)
    R_des_ddot = np.stack([b1_ddot, b2_ddot, b3_ddot], axis=-1)
    R_des_T = np.swapaxes(R_des, -1, -2)
    Omega_des = vee(_mm(R_des_T, R_des_dot))
    Wh = hat(Omega_des)
    Omega_des_dot = vee(_mm(R_des_T, R_des_ddot) - _mm(Wh, Wh))
    return R_des, Omega_des, Omega_des_dot


def bound_force_command(A, A_dot, A_ddot, lift_min, tan_tilt_max):
    """The commanded force A = -f_des (batched (k, 3), Lee's frame, [N]) and
    its two time derivatives, bounded to what the vehicle can fly
    (docs/theory.md (99a)): the upward component A_3 is at least
    ``lift_min`` [N] (a rotor can only push up), and the tilt of
    b3_des = A / |A| from e3 is at most atan(``tan_tilt_max``), by scaling
    the horizontal part (A_1, A_2) down to A_3 tan(tilt_max) with its
    direction kept. The derivatives are those of the bounded A (a clamped
    A_3 is constant, the horizontal part of a tilt-bounded A has the bound's
    length and the direction's derivatives), so the commanded feed-forward
    stays the exact derivative of the R_des actually commanded. Rows where
    no bound is active are returned unchanged, bit for bit.

    Args:
        A: the force command -f_des ``(k, 3)`` [N].
        A_dot: its time derivative ``(k, 3)`` [N/s].
        A_ddot: its second time derivative ``(k, 3)`` [N/s^2].
        lift_min: the smallest upward component A_3 [N].
        tan_tilt_max: tan of the largest tilt from e3.

    Returns:
        ``(A, A_dot, A_ddot)`` bounded (the inputs themselves when no row has
            an active bound, new arrays otherwise).
    """
    z, z_dot, z_ddot = A[:, 2], A_dot[:, 2], A_ddot[:, 2]
    low = z < lift_min
    zs = np.where(low, lift_min, z)
    zs_dot = np.where(low, 0.0, z_dot)
    zs_ddot = np.where(low, 0.0, z_ddot)
    h = A[:, :2]
    r_max = zs * tan_tilt_max
    wide = np.einsum("ij,ij->i", h, h) > r_max * r_max
    if not (low.any() or wide.any()):
        return A, A_dot, A_ddot
    u, u_dot, u_ddot = _unit_with_derivatives(h, A_dot[:, :2], A_ddot[:, :2])
    w = wide[:, None]
    r, r_dot, r_ddot = (
        r_max[:, None],
        (zs_dot * tan_tilt_max)[:, None],
        (zs_ddot * tan_tilt_max)[:, None],
    )
    out = []
    for x, xs, xs_h in (
        (A, zs, r * u),
        (A_dot, zs_dot, r_dot * u + r * u_dot),
        (A_ddot, zs_ddot, r_ddot * u + 2 * r_dot * u_dot + r * u_ddot),
    ):
        y = x.copy()
        y[:, 2] = xs
        y[:, :2] = np.where(w, xs_h, x[:, :2])
        out.append(y)
    return tuple(out)


def attitude_error_function(R, R_des) -> np.ndarray:
    """Psi = 1/2 tr(I - R_des^T R) (Lee 2010), batched; 0 at R = R_des, 2 at
    180 deg.

    Args:
        R: attitudes ``(..., 3, 3)``.
        R_des: desired attitudes ``(..., 3, 3)``.

    Returns:
        Psi ``(...)``, in [0, 2].
    """
    return 0.5 * (3.0 - np.einsum("...ij,...ij->...", R_des, R))


# --- policies ------------------------------------------------------------------


#: Lee 2010's vehicle, for which the gains are stated: mass [kg] and the
#: mean roll/pitch moment of inertia [kg m^2]
LEE_MASS, LEE_J_ROLL_PITCH = 4.34, 0.5 * (0.0820 + 0.0845)


def vehicle_gains(gains, vehicle: str):
    """The gains for the env's ``vehicle`` preset. They are stated for Lee
    2010's vehicle; Lee's own gains scale with the vehicle (k_x = 16 m,
    k_v = 5.6 m, and k_R, k_Omega with the inertia), so on another preset
    k_x, k_v are multiplied by m / 4.34 kg and k_R, k_Omega by J / J_Lee (the
    mean roll/pitch moments): the same closed-loop poles in position, roll
    and pitch (yaw, with its larger inertia ratio, a little slower). The
    default and lee2010 presets are Lee's vehicle: unchanged.

    Args:
        gains: the policy's gains (``LeeGains`` or a subclass; ``k_i``,
            ``k_I`` scaled too when present).
        vehicle: the env's vehicle preset name.

    Returns:
        ``gains`` itself for ``"default"`` and ``"lee2010"``, a scaled copy
            otherwise.

    Raises:
        ValueError: for a preset with no gain scaling (the message names it).
    """
    if vehicle in ("default", "lee2010"):
        return gains
    from ..envs.multirotor.model import CRAZYFLIE

    presets = {"crazyflie": CRAZYFLIE}
    if vehicle not in presets:
        raise ValueError(f"no gain scaling for the vehicle preset {vehicle!r}")
    v = presets[vehicle]
    s_m = v["mass"] / LEE_MASS
    s_J = 0.5 * (v["J"][0] + v["J"][1]) / LEE_J_ROLL_PITCH
    scaled = dict(k_x=gains.k_x * s_m, k_v=gains.k_v * s_m)
    scaled.update(k_R=gains.k_R * s_J, k_Omega=gains.k_Omega * s_J)
    if hasattr(gains, "k_i"):  # se3-integral: the integral gains scale alike
        scaled.update(k_i=gains.k_i * s_m, k_I=gains.k_I * s_J)
    return dataclasses.replace(gains, **scaled)


@dataclass(frozen=True)
class LeeGains:
    """Lee 2010's four gains for m = 4.34 kg (k_x = 16 m, k_v = 5.6 m), the
    first fields of ``se3``'s and ``fully-actuated-se3``'s gains."""

    k_x: float = gain(16.0 * 4.34, "N/m", "position gain (Lee: 16 m)", positive)
    k_v: float = gain(5.6 * 4.34, "N s/m", "velocity gain (Lee: 5.6 m)", positive)
    k_R: float = gain(8.81, "N m/rad", "attitude gain", positive)
    k_Omega: float = gain(2.54, "N m s/rad", "angular-rate gain", positive)

    def __post_init__(self):
        validate_gains(self)


@dataclass(frozen=True)
class SE3Gains(LeeGains):
    """Lee 2010's gains for m = 4.34 kg: k_x = 16 m, k_v = 5.6 m."""

    feedforward: str = gain(
        "commanded",
        "-",
        "Omega_des source: 'commanded' (derivatives of "
        "the commanded R_des), 'reference' (flatness map of the reference) "
        "or 'off'",
        _feedforward,
    )
    allocation: str = gain(
        "priority",
        "-",
        "'priority' (keep M1, M2, then f, never raised, then M3 inside the rotor limits; (109a) of "
        "docs/theory.md), 'yaw-last' (limit M3 only) or 'clip' (plain inverse (95), "
        "then the box)",
        _allocation,
    )
    tilt_max: float = gain(np.pi / 4, "rad", _TILT_DOC, _tilt)
    lift_min: float = gain(0.25, "-", _LIFT_DOC, _fraction)


@dataclass(frozen=True)
class SE3SimpleGains:
    """Gains of the simplified law (docs/theory.md (106)): a stiffer, better
    damped attitude loop than Lee's, since nothing cancels Omega x J Omega or
    feeds Omega_des_dot forward (measured in tests/test_quad_control.py)."""

    k_x: float = gain(16.0 * 4.34, "N/m", "position gain", positive)
    k_v: float = gain(5.6 * 4.34, "N s/m", "velocity gain", positive)
    k_R: float = gain(12.0, "N m/rad", "attitude gain", positive)
    k_Omega: float = gain(3.0, "N m s/rad", "angular-rate gain", positive)
    feedforward: str = gain(
        "commanded",
        "-",
        "Omega_des in e_Omega: 'commanded', 'reference' or 'off' (as for se3)",
        _feedforward,
    )
    allocation: str = gain(
        "priority", "-", "'priority', 'yaw-last' or 'clip' (as for se3)", _allocation
    )
    tilt_max: float = gain(np.pi / 4, "rad", _TILT_DOC, _tilt)
    lift_min: float = gain(0.25, "-", _LIFT_DOC, _fraction)

    def __post_init__(self):
        validate_gains(self)


class SE3(ModelBasedPolicy):
    """Lee's geometric tracking controller on SE(3) (Lee, Leok & McClamroch
    2010), docs/theory.md (98)-(103) and (107)-(109)."""

    name = "se3"
    Gains = SE3Gains
    full = True  # the gyroscopic and feed-forward terms of (103) in M

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, self.Gains() if gains is None else gains, perturb)
        if not isinstance(self.gains, self.Gains):
            raise ValueError(f"{self.name}: gains must be a {self.Gains.__name__}, got {gains!r}")
        self.gains = vehicle_gains(self.gains, getattr(env.unwrapped, "vehicle", "default"))
        p = vehicle_parameters(self.model)
        self.m, self.J, self.d, self.c = p["m"], p["J"], p["d"], p["c"]
        self.g = G
        A = p["allocation"]  # of the vehicle's rotor layout, docs/theory.md (94)
        if np.array_equal(A, thrust_allocation(self.d, self.c)):
            # the "+" layout of (94): its exact inverse in closed form
            self.alloc = thrust_allocation(self.d, self.c)
            self.alloc_inv = allocation_inverse(self.d, self.c)
        else:
            # the "X" of the Crazyflie: A^-1; more rotors than four
            # (ctrlgym/Hexarotor-v0): the thrusts of [f, M] with no lateral
            # body force (allocation_inverse_matrix)
            self.alloc, self.alloc_inv = A, allocation_inverse_matrix(self.model)
        check_symmetric_collective(self.alloc_inv, self.name)

    # the pieces, exposed for tests and plots
    def split(self, obs):
        """The observation's fields, batched.

        Args:
            obs: one observation ``(d,)`` or a batch ``(k, d)``.

        Returns:
            ``(e_x, e_v, R, Omega, a_des, j_des, s_des, yaw)``: R ``(k, 3, 3)``,
                the others ``(k, 3)`` [m, m/s, rad/s, m/s^2, m/s^3, m/s^4, and yaw
                (psi [rad], psi_dot [rad/s], psi_ddot [rad/s^2])].
        """
        s = self.obs_slices
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        return (
            obs[:, s["pos_error"]],
            obs[:, s["vel_error"]],
            obs[:, s["R"]].reshape(-1, 3, 3),
            obs[:, s["omega"]],
            obs[:, s["acc_des"]],
            obs[:, s["jerk_des"]],
            obs[:, s["snap_des"]],
            obs[:, s["yaw_des"]],
        )

    def commands(self, obs, integral=None):
        """(f (k,), M (k, 3), R_des, Omega_des, Omega_des_dot) for observations (k, d).

        ``integral``: None, or ``(k_i e_i, d/dt of it, d2/dt2 of it,
        attitude_term)`` of :class:`SE3Integral`, the derivatives as
        functions of the predicted e_v_dot (docs/theory.md
        (142)-(144)): the position term is added to A = -f_des with its
        derivatives in the feed-forward, and ``attitude_term(e_R, e_Omega)``
        returns the moment to add to M.

        Args:
            obs: observations ``(k, d)`` (or one ``(d,)``).
            integral: None, or the tuple above (:class:`SE3Integral`).

        Returns:
            ``(f, M, R_des, Omega_des, Omega_des_dot)``: f ``(k,)`` [N], M
                ``(k, 3)`` [N m], R_des ``(k, 3, 3)``, Omega_des ``(k, 3)`` [rad/s],
                Omega_des_dot ``(k, 3)`` [rad/s^2].
        """
        g, m = self.gains, self.m
        ex, ev, R, W, a_des, j_des, s_des, yaw = self.split(obs)
        A = g.k_x * ex + g.k_v * ev + m * self.g * E3 - m * a_des  # -f_des
        if integral is not None:
            A = A + integral[0]
        lift, tan_tilt = g.lift_min * m * self.g, np.tan(g.tilt_max)
        zero = np.zeros_like(A)
        A_cmd = bound_force_command(A, zero, zero, lift, tan_tilt)[0]
        b3 = R[:, :, 2]  # R e3
        f = np.sum(A_cmd * b3, axis=-1)  # f = -f_des . R e3
        if g.feedforward == "commanded":
            b3_dot = _mv(R, _cross(W, E3))  # R hat(Omega) e3
            ev_dot = self.g * E3 - f[:, None] * b3 / m - a_des
            if integral is not None:
                # the model with the integral's estimate of the constant force
                # error, Delta = k_i e_i (docs/theory.md (144))
                ev_dot = ev_dot + integral[0] / m
            A_dot = g.k_x * ev + g.k_v * ev_dot - m * j_des
            if integral is not None:
                A_dot = A_dot + integral[1](ev_dot)
            A_cmd_dot = bound_force_command(A, A_dot, zero, lift, tan_tilt)[1]
            f_dot = np.sum(A_cmd_dot * b3, -1) + np.sum(A_cmd * b3_dot, -1)
            ev_ddot = -(f_dot[:, None] * b3 + f[:, None] * b3_dot) / m - j_des
            A_ddot = g.k_x * ev_dot + g.k_v * ev_ddot - m * s_des
            if integral is not None:
                A_ddot = A_ddot + integral[2](ev_dot)
            A_cmd = bound_force_command(A, A_dot, A_ddot, lift, tan_tilt)
            R_des, W_des, W_des_dot = desired_frame(*A_cmd, yaw)
        else:
            A_cmd = bound_force_command(A, -m * j_des, -m * s_des, lift, tan_tilt)
            R_des, W_des, W_des_dot = desired_frame(*A_cmd, yaw)
            if g.feedforward == "reference":
                _, W_des, W_des_dot = desired_frame(
                    m * self.g * E3 - m * a_des, -m * j_des, -m * s_des, yaw
                )
            else:
                W_des, W_des_dot = np.zeros_like(W_des), np.zeros_like(W_des)
        RtR_des = _mm(np.swapaxes(R, -1, -2), R_des)
        eR = 0.5 * vee(_mm(np.swapaxes(R_des, -1, -2), R) - RtR_des)
        RtR_des_W_des = _mv(RtR_des, W_des)
        eW = W - RtR_des_W_des
        M = -g.k_R * eR - g.k_Omega * eW
        if integral is not None:
            M = M + integral[3](eR, eW)
        if self.full:
            JW = _mv(self.J, W)
            M = M + _cross(W, JW) - _mv(self.J, _cross(W, RtR_des_W_des) - _mv(RtR_des, W_des_dot))
        return f, M, R_des, W_des, W_des_dot

    def attitude_error(self, obs) -> np.ndarray:
        """Psi = 1/2 tr(I - R_des^T R) against this controller's R_des, per row.

        Args:
            obs: observations ``(k, d)`` (or one ``(d,)``).

        Returns:
            Psi ``(k,)``, in [0, 2].
        """
        R = self.split(obs)[2]
        return attitude_error_function(R, self.commands(obs)[2])

    def rotor_thrusts(self, f, M):
        """f_i = A^-1 [f, M] (docs/theory.md (95)) after the ``allocation``
        gain's desaturation (:func:`~ctrlgym.envs.multirotor.model.desaturate`,
        (109), (109a)), with the idle collective ``lift_min`` m g.

        Args:
            f: total thrusts ``(k,)`` [N].
            M: moments ``(k, 3)`` [N m].

        Returns:
            The rotor thrusts ``(k, n_rotors)`` [N] (not clipped: ``predict``
                clips them to the action box).
        """
        wrench = np.concatenate([np.asarray(f, float).reshape(-1, 1), M], axis=1)
        lo, hi = self.action_space.low, self.action_space.high
        idle = self.gains.lift_min * self.m * self.g
        wrench = desaturate(wrench, self.alloc_inv, lo, hi, self.gains.allocation, idle)
        return _mv(self.alloc_inv, wrench)

    def _act(self, obs, state):
        f, M, *_ = self.commands(obs)
        return self.rotor_thrusts(f, M), state


class SE3Simple(SE3):
    """The simplified attitude law (docs/theory.md (106)):
    M = -k_R e_R - k_Omega e_Omega, with the position loop and R_des of ``se3``."""

    name = "se3-simple"
    Gains = SE3SimpleGains
    full = False


@dataclass(frozen=True)
class IntegralGains:
    """The bounded integrals of Goodarzi, Lee & Lee (2013), docs/theory.md
    (142)-(143): the fields that ``se3-integral`` and
    ``fully-actuated-se3-integral`` add to their base policies' gains."""

    k_i: float = gain(8.0 * 4.34, "N/(m s)", "position integral gain (Goodarzi: k_i)", positive)
    c_1: float = gain(2.0, "1/s", "weight of e_x in the position integrand e_v + c_1 e_x", positive)
    sigma_x: float = gain(
        1.0, "m s", "bound on each entry of the position integral (anti-windup)", positive
    )
    k_I: float = gain(4.0, "N m/(rad s)", "attitude integral gain (Goodarzi: k_I)", positive)
    c_2: float = gain(
        2.0, "1/s", "weight of e_R in the attitude integrand e_Omega + c_2 e_R", positive
    )
    sigma_R: float = gain(
        1.0, "rad s", "bound on each entry of the attitude integral (anti-windup)", positive
    )


class IntegralStep:
    """One action's update of the integrals (docs/theory.md (142)) from the
    state [e_i (m s), e_I (rad s)] (rows: envs): ``e_i`` at once from the
    position errors, e_I through :meth:`attitude` once the controller has
    e_R and e_Omega; :meth:`state` is the new state."""

    def __init__(self, g: IntegralGains, dt: float, ex, ev, state):
        self.g, self.dt = g, dt
        self.ei = np.clip(state[:, :3] + dt * (ev + g.c_1 * ex), -g.sigma_x, g.sigma_x)
        self.free = np.abs(self.ei) < g.sigma_x  # where clamped, the integral is constant
        self._eI_prev, self.eI = state[:, 3:], None

    def attitude(self, eR, eW) -> np.ndarray:
        """-k_I e_I [N m], e_I updated with this action's attitude errors.

        Args:
            eR: the attitude errors e_R ``(k, 3)``.
            eW: the angular-velocity errors e_Omega ``(k, 3)`` [rad/s].

        Returns:
            -k_I e_I ``(k, 3)`` [N m].
        """
        g = self.g
        self.eI = np.clip(self._eI_prev + self.dt * (eW + g.c_2 * eR), -g.sigma_R, g.sigma_R)
        return -g.k_I * self.eI

    def state(self) -> np.ndarray:
        return np.concatenate([self.ei, self.eI], axis=1)


@dataclass(frozen=True)
class SE3IntegralGains(IntegralGains, SE3Gains):
    """Lee's gains plus the integral terms of Goodarzi, Lee & Lee (2013),
    docs/theory.md (142)-(144), for m = 4.34 kg: the position loop's
    characteristic polynomial per unit mass, s^3 + 5.6 s^2 + 24 s + 16
    (slowest pole 0.79 rad/s); the roll/pitch loop's, 0.082 s^3 + 2.54 s^2
    + 12.8 s + 8 (slowest pole 0.65 rad/s)."""


class SE3Integral(SE3):
    """Geometric PID on SE(3) (Goodarzi, Lee & Lee, "Geometric nonlinear PID
    control of a quadrotor UAV on SE(3)", ECC 2013): ``se3`` with bounded
    integrals of the position and attitude errors, reset per episode,
    docs/theory.md (142)-(144)::

        e_i <- clip(e_i + dt (e_v + c_1 e_x), -sigma_x, sigma_x)
        e_I <- clip(e_I + dt (e_Omega + c_2 e_R), -sigma_R, sigma_R)
        f_des = (Lee's) - k_i e_i,      M = (Lee's) - k_I e_I

    dt is the env's ``action_dt`` (one update per action). The state (``state``
    of ``predict``, shape (6,) per env) is [e_i (m s), e_I (rad s)]; a
    constant force or torque error (a mass error (127), a disturbance wrench
    (136)) is then held with zero steady-state error, as long as it needs
    |k_i e_i| <= k_i sigma_x and |k_I e_I| <= k_I sigma_R."""

    name = "se3-integral"
    Gains = SE3IntegralGains
    state_dim = 6

    def _act(self, obs, state):
        g = self.gains
        ex, ev = self.split(obs)[:2]
        step = IntegralStep(g, self.action_dt, ex, ev, state)
        integral = (
            g.k_i * step.ei,
            lambda ev_dot: g.k_i * step.free * (ev + g.c_1 * ex),
            lambda ev_dot: g.k_i * step.free * (ev_dot + g.c_1 * ev),
            step.attitude,
        )
        f, M, *_ = self.commands(obs, integral)
        return self.rotor_thrusts(f, M), step.state()

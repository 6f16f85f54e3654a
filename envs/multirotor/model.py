"""The multirotor plant's math: frames, allocation, vehicle parameters and
the MJCF edits of its presets (Lee, Leok & McClamroch 2010's vehicle and the
Crazyflie 2.x), used by the quadrotor and hexarotor envs, their controllers
and the RL action interfaces.

Frames (docs/theory.md (93)): MuJoCo's world is z-up, Lee's e3 points down;
they are related by P = diag(1, -1, -1), p = P p_mj, v = P v_mj,
R = P R_mj P, Omega = P omega_mj. The allocation [f, M1, M2, M3] = A u and
its inverse are read from the compiled model (docs/theory.md (94); the
6 x n wrench matrix W of a tilted-rotor vehicle, (128)).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ..columns import FLOATS, Elements

P = np.diag([1.0, -1.0, -1.0])  # MuJoCo (z up) <-> Lee's frame (e3 down), both ways
#: the signs that P puts on (p, v, R row by row, Omega) (lee_state)
P_SIGNS = (1.0, -1.0, -1.0)
LEE_STATE_SIGNS = P_SIGNS * 2 + tuple(a * b for a in P_SIGNS for b in P_SIGNS) + P_SIGNS
G = 9.81
#: ranges of the simulated vehicle's parameters (the ``plant``/``randomize``
#: keywords): mass [kg], principal moments of inertia [kg m^2], arm length
#: d [m], reaction torque per thrust c_tf [m], rotor time constant [s]
MASS_RANGE = (1e-3, 1e3)
INERTIA_RANGE = (1e-8, 1e3)
ARM_LENGTH_RANGE = (1e-3, 10.0)
C_TF_RANGE = (1e-5, 1.0)
MOTOR_TAU_MAX = 10.0
#: default per-rotor thrust limit as a multiple of the hover thrust m g / 4
THRUST_MAX_HOVER_MULTIPLE = 2.5
#: thrust limits [N] of the "lee2010" preset. The paper's simulations have no
#: rotor saturation: its case II needs rotor forces down to about -11 N (a
#: reversible rotor), and case I's yaw rate of pi rad/s needs rotor forces of
#: about +-195 N (measured), because c_tf = 8e-4 m makes yaw authority small
LEE2010_THRUST_LIMITS = (-200.0, 200.0)


def state_in_lee_frame(data) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(p, v, R, Omega) of the free joint in Lee's frame (module doc).

    Args:
        data: the vehicle's ``MjData`` (free joint first: qpos[:7], qvel[:6]).

    Returns:
        ``(p (3,) [m], v (3,) [m/s], R (3, 3), Omega (3,) [rad/s])``, new
            arrays.
    """
    R_mj = np.zeros(9)
    mujoco.mju_quat2Mat(R_mj, data.qpos[3:7])
    x = lee_state(data.qpos.tolist(), data.qvel.tolist(), R_mj.tolist())
    return np.array(x[0:3]), np.array(x[3:6]), np.array(x[6:15]).reshape(3, 3), np.array(x[15:])


def lee_state(qpos, qvel, R_mj, el: Elements = FLOATS) -> list:
    """p, v, R (row by row), Omega in Lee's frame, one list of 18 items. The
    same bits as numpy's ``P @ x`` and ``P @ R_mj @ P``: with P diagonal each
    entry is one signed term added to 0.0 (which turns -0.0 into +0.0, as the
    BLAS sums do; checked on random and signed-zero inputs).

    Args:
        qpos: the free joint's qpos (at least 3 entries: the position [m]),
            a list of floats, or of ``(N,)`` columns of the native batch's
            worlds (:mod:`ctrlgym.envs.columns`).
        qvel: its qvel (v [m/s], then omega [rad/s]), items as ``qpos``.
        R_mj: its rotation matrix in MuJoCo's frame, 9 items row by row.
        el: the items' kind.

    Returns:
        18 items: p [m], v [m/s], R row by row, Omega [rad/s].
    """
    return el.scaled(LEE_STATE_SIGNS, qpos[:3] + qvel[:3] + R_mj + qvel[3:6])


def set_state_from_lee_frame(data, p, v, R, omega) -> None:
    """Write a Lee-frame state (p, v, R, Omega) into the free joint.

    Args:
        data: the vehicle's ``MjData`` (free joint first); its qpos[:7] and
            qvel[:6] are written.
        p: the position ``(3,)`` [m] (Lee's frame).
        v: the velocity ``(3,)`` [m/s].
        R: the attitude ``(3, 3)`` (body -> world, Lee's frames).
        omega: the body rate Omega ``(3,)`` [rad/s] (Lee's body frame).
    """
    R_mj = P @ np.asarray(R, float) @ P
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R_mj.ravel())
    data.qpos[:3] = P @ np.asarray(p, float)
    data.qpos[3:7] = quat
    data.qvel[:3] = P @ np.asarray(v, float)
    data.qvel[3:6] = P @ np.asarray(omega, float)


def rotation(axis, angle) -> np.ndarray:
    """Rotation matrix about a unit ``axis`` by ``angle`` [rad] (Rodrigues).

    Args:
        axis: the axis ``(3,)`` (normalised here; not zero).
        angle: the angle [rad].

    Returns:
        R ``(3, 3)``.
    """
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def wrench_matrix(model) -> np.ndarray:
    """The 6 x n matrix W of [F; M] = W [f_1..f_n]: the body force F [N] and
    moment M [N m] about the centre of mass, in Lee's body frame (b3 down),
    per newton of each rotor thrust, from the compiled model
    (docs/theory.md (95a), (128)). Rotor i's actuator acts at its site s_i (position
    r_i, rotation R_i in MuJoCo's body frame) with gear (g_F, g_M) in the
    site's frame, so it pushes u_i = R_i g_F and turns R_i g_M + r_i x u_i;
    P maps both into Lee's frame. For an untilted rotor u_i = (0, 0, 1) up,
    i.e. -b3.

    Args:
        model: the compiled vehicle.

    Returns:
        W ``(6, n)`` [N/N for F, m for M].
    """
    n = model.nu
    W = np.zeros((6, n))
    R = np.zeros(9)
    for i in range(n):
        site = model.actuator_trnid[i, 0]
        mujoco.mju_quat2Mat(R, model.site_quat[site])
        Ri = R.reshape(3, 3)
        r = model.site_pos[site]
        gear = model.actuator_gear[i]
        u = Ri @ gear[:3]
        W[:3, i] = P @ u
        W[3:, i] = P @ (Ri @ gear[3:] + np.cross(r, u))
    return W


def wrench_rank(W) -> int:
    """The rank of a wrench matrix: its singular values above 1e-9 of the largest.

    Args:
        W: a wrench matrix ``(6, n)``.

    Returns:
        The numerical rank.
    """
    sv = np.linalg.svd(W, compute_uv=False)
    return int(np.sum(sv > 1e-9 * sv[0]))


def allocation_matrix(model) -> np.ndarray:
    """The 4 x n A of [f, M1, M2, M3] = A [f_1..f_n] (docs/theory.md (94)):
    the rows -F_3 (thrust along -b3), M of :func:`wrench_matrix`. For the
    "+" vehicle of the asset this is (94) exactly (up to signed zeros).

    Args:
        model: the compiled vehicle.

    Returns:
        A ``(4, n)``.
    """
    W = wrench_matrix(model)
    return np.vstack([-W[2], W[3:]]) + 0.0


def allocation_inverse_matrix(model) -> np.ndarray:
    """The n x 4 B with A B = I for the A of :func:`allocation_matrix`: the
    rotor thrusts [N] of a collective thrust f [N] and body moments M [N m],
    u = B [f; M]. Four rotors: A^-1 (theory (95)). More rotors
    (ctrlgym/Hexarotor-v0): the columns (-F3, M) of the pseudo-inverse of the
    6 x n wrench matrix (theory (128)), i.e. with no lateral body force; with
    untilted rotors (rank 4) the least-norm thrusts.

    Args:
        model: the compiled vehicle.

    Returns:
        B ``(n, 4)``.
    """
    if model.nu == 4:
        return np.linalg.inv(allocation_matrix(model))
    W_pinv = np.linalg.pinv(wrench_matrix(model))
    return np.column_stack([-W_pinv[:, 2], W_pinv[:, 3:]])


def vehicle_parameters(model) -> dict:
    """m [kg], J [kg m^2] (Lee's body frame), d [m] (rotor 1's distance from
    the centre), c [m] (|reaction torque| per newton) and the allocation
    matrix A (:func:`allocation_matrix`) from the model.

    Args:
        model: the compiled vehicle (body ``quad``, site ``rotor1``).

    Returns:
        ``{"m", "J" (3, 3), "d", "c", "allocation" (4, n)}``.
    """
    body = model.body("quad").id
    rotor1 = model.site("rotor1").id
    return {
        "m": float(model.body_mass[body]),
        "J": P @ np.diag(model.body_inertia[body]) @ P,
        "d": float(np.linalg.norm(model.site_pos[rotor1])),
        "c": float(abs(model.actuator_gear[0, 5])),
        "allocation": allocation_matrix(model),
    }


#: The Crazyflie 2.x of RotorPy's parameter set (rotorpy/vehicles/
#: crazyflie_params.py, RotorPy 3.0.0; Folk et al. 2023, its rotor
#: coefficients from Forster 2015), stated here once: mass [kg], principal
#: moments [kg m^2], arm length [m] (rotors on the diagonals: an "X"),
#: thrust and yaw-moment coefficients k_eta [N/(rad/s)^2], k_m [N m/(rad/s)^2],
#: rotor speed range [rad/s], motor time constant [s] (RotorPy's lag acts on
#: the rotor speed; to first order about hover it is the same lag of the
#: thrust, which is what ``motor_tau`` models) and the rotors' spin
#: directions (+1: reaction torque +k_m w^2 about the body's up axis).
#: RotorPy's I_zz = 2.89e-5 kg m^2 exceeds I_xx + I_yy = 2.86e-5, which no
#: rigid body has (MuJoCo refuses it); the preset takes the largest valid
#: value, 2.86e-5 (1 % less).
CRAZYFLIE = {
    "mass": 0.03,
    "J": (1.43e-5, 1.43e-5, 2.86e-5),
    "arm_length": 0.043,
    "k_eta": 2.3e-8,
    "k_m": 7.8e-10,
    "rotor_speed": (0.0, 2500.0),
    "tau_m": 0.072,
    "directions": (1.0, -1.0, 1.0, -1.0),
}
#: rotor i of the Crazyflie preset at arm_length * (cos, sin) of these angles
#: in MuJoCo's body frame (x forward, y left): RotorPy's r1..r4 at +-45 deg
CRAZYFLIE_ANGLES = (math.pi / 4, -math.pi / 4, -3 * math.pi / 4, 3 * math.pi / 4)


def crazyflie_thrust_limits() -> tuple[float, float]:
    """(f_min, f_max) [N] per rotor: k_eta w^2 at the rotor speed limits."""
    lo, hi = CRAZYFLIE["rotor_speed"]
    return CRAZYFLIE["k_eta"] * lo * lo, CRAZYFLIE["k_eta"] * hi * hi


def set_crazyflie(root) -> None:
    """Make the asset's vehicle the Crazyflie of :data:`CRAZYFLIE`: mass,
    inertia, rotors on the diagonals with RotorPy's numbering and spin
    directions (gear[5] = direction * k_m / k_eta [m]), the drawing scaled.

    Args:
        root: the parsed ``assets/quadrotor.xml``, edited in place.
    """
    cf = CRAZYFLIE
    body = root.find("worldbody").find("body[@name='quad']")
    inertial = body.find("inertial")
    inertial.set("mass", repr(cf["mass"]))
    inertial.set("diaginertia", " ".join(repr(j) for j in cf["J"]))
    d = cf["arm_length"]
    body.find("geom[@name='hull']").set("size", "0.015 0.015 0.005")
    pos = [(d * math.cos(a), d * math.sin(a)) for a in CRAZYFLIE_ANGLES]
    for i, (x, y) in enumerate(pos, start=1):
        body.find(f"site[@name='rotor{i}']").set("pos", f"{x!r} {y!r} 0")
        disc = body.find(f"geom[@name='rotor{i}']")
        disc.set("pos", f"{x!r} {y!r} 0.006")
        disc.set("size", "0.023 0.001")
    for name, (a, b) in (("arm13", (0, 2)), ("arm24", (1, 3))):
        arm = body.find(f"geom[@name='{name}']")
        (x0, y0), (x1, y1) = pos[a], pos[b]
        arm.set("fromto", f"{x0!r} {y0!r} 0 {x1!r} {y1!r} 0")
        arm.set("size", "0.003")
    c = cf["k_m"] / cf["k_eta"]
    for act, direction in zip(root.find("actuator"), cf["directions"]):
        act.set("gear", f"0 0 1 0 0 {direction * c!r}")
    body.find("camera[@name='onboard']").set("pos", "-0.08 0 0.035")


def set_motor_lag(root, motor_tau) -> None:
    """Give every rotor actuator of the parsed MJCF the first-order lag (96)
    with time constant ``motor_tau`` [s] (None: none).

    "filter" (not "filterexact"): under RK4 MuJoCo integrates the plain
    first-order filter to x^5/120 per step (x = h/tau), while its
    exact-filter factor compounds with RK4's averaging and makes the time
    constant too slow (2x at tau = sim_dt).

    Args:
        root: the parsed MJCF, edited in place.
        motor_tau: the rotor time constant [s], or None.
    """
    if motor_tau is None:
        return
    for act in root.find("actuator"):
        act.set("dyntype", "filter")
        act.set("dynprm", repr(float(motor_tau)))


def set_vehicle(root, values) -> None:
    """Write mass [kg], J (3 principal moments) [kg m^2], arm_length d [m] and
    c_tf [m] into the parsed vehicle of ``assets/quadrotor.xml``: every
    rotor site (and its drawing) is moved along its arm to the distance d,
    and every reaction-torque gear keeps its sign with magnitude c_tf (the
    layout, "+" or "X", stays).

    Args:
        root: the parsed ``assets/quadrotor.xml``, edited in place.
        values: ``{"mass" [kg], "J" (3 principal moments) [kg m^2],
            "arm_length" [m], "c_tf" [m]}``.
    """
    body = root.find("worldbody").find("body[@name='quad']")
    inertial = body.find("inertial")
    inertial.set("mass", repr(float(values["mass"])))
    inertial.set("diaginertia", " ".join(repr(float(j)) for j in values["J"]))
    d = float(values["arm_length"])

    def along(text, k=None):
        v = [float(x) for x in text.split()]
        xy = v[:2] if k is None else v[k : k + 2]
        r = math.hypot(*xy)
        scale = d / r if r > 0 else 1.0
        if k is None:
            return f"{v[0] * scale!r} {v[1] * scale!r} " + " ".join(repr(x) for x in v[2:])
        v[k], v[k + 1] = v[k] * scale, v[k + 1] * scale
        return " ".join(repr(x) for x in v)

    for i in range(1, 5):
        site = body.find(f"site[@name='rotor{i}']")
        site.set("pos", along(site.get("pos")))
        disc = body.find(f"geom[@name='rotor{i}']")
        disc.set("pos", along(disc.get("pos")))
    for name in ("arm13", "arm24"):
        arm = body.find(f"geom[@name='{name}']")
        arm.set("fromto", along(along(arm.get("fromto"), 0), 3))
    c = float(values["c_tf"])
    for act in root.find("actuator"):
        g = float(act.get("gear").split()[5])
        act.set("gear", f"0 0 1 0 0 {math.copysign(c, g)!r}")


# --- desaturation: a thrust-and-moment demand made to fit the rotor limits ------

#: the allocations of :func:`desaturate`
ALLOCATIONS = ("priority", "yaw-last", "clip")


def matvec(A, x):
    """Batched A x for A (..., n, m) (or one (n, m) matrix) and x (..., m),
    summed over the last axis of A * x (the controllers' and the
    desaturation's product: a batch gives what its rows give).

    Args:
        A: the matrices ``(..., n, m)``, or one ``(n, m)``.
        x: the vectors ``(..., m)``.

    Returns:
        A x ``(..., n)``.
    """
    return np.sum(A * x[..., None, :], axis=-1)


def check_symmetric_collective(alloc_inv, who: str) -> None:
    """Refuse, naming ``who``, a layout whose rotors do not share the
    collective thrust equally (the first column of A^-1 not constant): the
    desaturation of docs/theory.md (109a) needs a symmetric layout.

    Args:
        alloc_inv: the allocation inverse A^-1 ``(n, 4)``.
        who: what the error message names (e.g. the policy).

    Raises:
        ValueError: for a first column of A^-1 that is not constant.
    """
    if not np.allclose(alloc_inv[:, 0], alloc_inv[0, 0], rtol=1e-12, atol=0):
        raise ValueError(
            f"{who}: the vehicle's rotors do not share the collective thrust equally "
            f"(A^-1 first column {alloc_inv[:, 0].tolist()}); the desaturation of "
            "docs/theory.md (109a) needs a symmetric layout"
        )


def prioritised_roll_pitch_thrust(w, alloc_inv, lo, hi, f_idle: float = 0.0) -> np.ndarray:
    """[f, M1, M2] (batched (k, 3)) made feasible for rotor limits lo, hi
    (per rotor, [N]) in priority order, as a flight stack's mixer
    desaturates with its "air mode" off (docs/theory.md (109a)): the
    collective thrust is never raised above the command (or above the idle
    collective ``f_idle`` [N], whichever is larger: the thrust a stack keeps
    so that a vehicle commanded to zero thrust can still turn), only
    lowered; roll and pitch are kept where that suffices, else scaled down
    (direction kept); yaw, M3, comes last (:func:`desaturate`).

    With f_i = q f + b_i (b = the roll/pitch columns of ``alloc_inv`` times
    (M1, M2); q = 1/4 for every rotor of (95)) and c = q max(f, f_idle): (M1, M2) is
    scaled by the largest s <= 1 for which some collective c' <= c fits every
    rotor in the box, s = min(1, over rotor pairs (hi_j - lo_i) / (b_j -
    b_i), over rotors with b_i < 0 (c - lo_i) / -b_i) (0 if c is below a
    rotor's minimum), and c' = min(c, min_i(hi_i - s b_i)) (raised to
    max_i(lo_i - s b_i) only when c itself is below every rotor's range).
    Rows that already fit are returned unchanged, bit for bit.

    Raising the collective to keep a roll/pitch demand ("air mode") holds a
    vehicle up that the position loop commands down: a start above the
    target with the lift bound of (99a) active then chatters at a constant
    height instead of descending (hover seeds 103 and 456 of the default
    env with ``se3-simple``).

    Args:
        w: the demand rows (f [N], M1 [N m], M2 [N m]) ``(k, 3)``.
        alloc_inv: the allocation inverse A^-1 ``(n, 4)``, of a symmetric
            collective (:func:`check_symmetric_collective`).
        lo: the rotors' lower thrust limits ``(n,)`` [N].
        hi: their upper limits ``(n,)`` [N].
        f_idle: the idle collective thrust [N].

    Returns:
        The feasible rows ``(k, 3)`` (``w`` itself when every row fits).
    """
    q = alloc_inv[0, 0]
    b = matvec(alloc_inv[:, 1:3], w[:, 1:3])  # (k, 4): the rotors' roll/pitch thrusts
    c0 = q * w[:, 0]
    fit = np.all((c0[:, None] + b >= lo) & (c0[:, None] + b <= hi), axis=1)
    if fit.all():
        return w
    c = np.maximum(c0, q * f_idle)
    spread = b[:, None, :] - b[:, :, None]  # [row, i, j] = b_j - b_i
    room = hi[None, None, :] - lo[None, :, None]  # hi_j - lo_i
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(spread > 0, room / spread, np.inf)
        # rotors pushed below their minimum by the roll/pitch part at c
        floor = np.where(b < 0, np.maximum(c[:, None] - lo[None, :], 0.0) / -b, np.inf)
    s = np.minimum(1.0, np.minimum(ratio.min(axis=(1, 2)), floor.min(axis=1)))
    c_lo = np.max(lo - s[:, None] * b, axis=1)  # the collective per rotor, q f
    c_hi = np.min(hi - s[:, None] * b, axis=1)
    need = ~fit
    c_new = np.where(c_lo <= c_hi, np.clip(c, c_lo, c_hi), 0.5 * (c_lo + c_hi))
    out = w.copy()
    out[:, 0] = np.where(need, c_new / q, w[:, 0])
    out[:, 1:3] = np.where(need[:, None], s[:, None] * w[:, 1:3], w[:, 1:3])
    return out


def desaturate(wrench, alloc_inv, lo, hi, allocation: str = "priority", f_idle: float = 0.0):
    """The demand ``wrench`` = (f, M1, M2, M3) [N, N m] (rows (k, 4)) made to
    fit the rotor limits ``lo``, ``hi`` [N] of thrusts f_i = A^-1 [f, M]
    (``alloc_inv``, docs/theory.md (95)); a new array.

    ``"priority"``: (M1, M2) and f first (:func:`prioritised_roll_pitch_thrust`,
    (109a), with the idle collective ``f_idle`` [N]), then M3 limited to the
    interval that keeps every rotor inside the box given f, M1, M2 (the
    midpoint of the violation if none does; (109)). ``"yaw-last"``: that
    last step only. ``"clip"``: unchanged (the caller clips the thrusts).
    The yaw moment comes last because a multirotor's yaw authority is small
    (the drag ratio c_tf): a clipped yaw demand takes the thrust differences
    that roll and pitch need.

    Args:
        wrench: the demand rows (f [N], M1, M2, M3 [N m]) ``(k, 4)``.
        alloc_inv: the allocation inverse A^-1 ``(n, 4)``.
        lo: the rotors' lower thrust limits ``(n,)`` [N].
        hi: their upper limits ``(n,)`` [N].
        allocation: one of :data:`ALLOCATIONS`.
        f_idle: the idle collective thrust of ``"priority"`` [N].

    Returns:
        The feasible demand ``(k, 4)``, a new array.

    Raises:
        ValueError: for an unknown ``allocation``.
    """
    if allocation not in ALLOCATIONS:
        raise ValueError(f"allocation must be one of {ALLOCATIONS}, got {allocation!r}")
    w = np.array(wrench, dtype=float)
    if allocation == "priority":
        w[:, :3] = prioritised_roll_pitch_thrust(w[:, :3], alloc_inv, lo, hi, f_idle)
    if allocation in ("priority", "yaw-last"):
        base = matvec(alloc_inv[:, :3], w[:, :3])  # rotor thrusts for M3 = 0
        s = alloc_inv[:, 3]  # d f_i / d M3: (-1, 1, -1, 1) / (4 c) for (95)
        a, b = (lo - base) / s, (hi - base) / s  # bounds on M3 from each rotor
        m3_lo = np.max(np.minimum(a, b), axis=1)
        m3_hi = np.min(np.maximum(a, b), axis=1)
        ok = m3_lo <= m3_hi
        w[:, 3] = np.where(ok, np.clip(w[:, 3], m3_lo, m3_hi), 0.5 * (m3_lo + m3_hi))
    return w

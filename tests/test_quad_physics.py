"""The physics of ctrlgym/Quadrotor-v0 against docs/theory.md (91)-(95).

    p_dot = v,   m v_dot = m g e3 - f R e3,   R_dot = R Omega^,
    J Omega_dot + Omega x J Omega = M,
    [f, M1, M2, M3] = [[1,1,1,1],[0,-d,0,d],[d,0,-d,0],[-c,c,-c,c]] (f1..f4)

everything in Lee's frame (e3 DOWN, body b1 forward, b2 right, b3 down).
The vehicle's numbers are Lee 2010's, written here literally (not read from
the env), so a wrong MJCF fails. MuJoCo quantities are converted to the
Lee's frame by hand with P = diag(1, -1, -1) where a test is about the
model; the env's own conversion functions are tested separately and pinned
by physical signs (falling is +e3, f1 > f3 pitches the nose up, ...).
"""

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ctrlgym.envs.multirotor.model import (
    set_state_from_lee_frame,
    state_in_lee_frame,
    vehicle_parameters,
)
from ctrlgym.envs.multirotor.quadrotor import QuadrotorEnv

ID = "ctrlgym/Quadrotor-v0"

# Lee, Leok & McClamroch, CDC 2010, Sec. V
M = 4.34
J = np.diag([0.0820, 0.0845, 0.1377])
D = 0.315
C = 8.004e-4
G = 9.81
E3 = np.array([0.0, 0.0, 1.0])
ALLOC = np.array([[1.0, 1.0, 1.0, 1.0], [0.0, -D, 0.0, D], [D, 0.0, -D, 0.0], [-C, C, -C, C]])
PM = np.diag([1.0, -1.0, -1.0])  # written out again: the tests do not trust the env's P
REST = {"p": np.zeros(3), "v": np.zeros(3), "R": np.eye(3), "omega": np.zeros(3)}


def hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def expm_so3(w):
    """exp(w^) by Rodrigues (own implementation)."""
    th = math.sqrt(float(w @ w))
    K = hat(w)
    if th < 1e-12:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + math.sin(th) / th * K + (1 - math.cos(th)) / th**2 * K @ K


def random_rotation(rng):
    """Uniform on SO(3) from a uniform unit quaternion (own formula)."""
    w, x, y, z = (q := rng.normal(size=4)) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def notes_rhs(R, omega, thrusts, wind=np.zeros(3)):
    """(v_dot, Omega_dot) of (51)-(53), plus an external force ``wind`` [N]."""
    f, *moment = ALLOC @ thrusts
    v_dot = G * E3 - f / M * (R @ E3) + wind / M
    w_dot = np.linalg.solve(J, np.asarray(moment) - np.cross(omega, J @ omega))
    return v_dot, w_dot


def random_state(rng, w_max=5.0):
    return (
        rng.uniform(-1, 1, 3),
        rng.uniform(-2, 2, 3),
        random_rotation(rng),
        rng.uniform(-w_max, w_max, 3),
    )


def mj_notes_accel(data):
    """MuJoCo's qacc in Lee's frame: the free joint's linear dofs are
    world-frame, its angular dofs body-frame; both map by P."""
    return PM @ data.qacc[:3], PM @ data.qacc[3:6]


# --- the compiled model -------------------------------------------------------------


def test_model_holds_lee2010_vehicle_and_integrator():
    env = QuadrotorEnv()
    m = env.model
    body = m.body("quad").id
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == 0.001
    np.testing.assert_array_equal(m.opt.gravity, [0.0, 0.0, -G])
    assert m.body_mass[body] == M
    np.testing.assert_array_equal(m.body_inertia[body], np.diag(J))
    # principal axes = body axes, centre of mass = body origin (where the free
    # joint's angular dofs act): J is Lee's J with no extra transform
    np.testing.assert_array_equal(m.body_ipos[body], 0.0)
    np.testing.assert_array_equal(m.body_iquat[body], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(m.dof_damping, 0.0)
    np.testing.assert_array_equal(m.dof_armature, 0.0)
    p = vehicle_parameters(m)
    assert p["m"] == M and p["d"] == D and p["c"] == C
    np.testing.assert_array_equal(p["J"], J)
    assert env.hover_thrust == M * G / 4


def _wrench_matrix(R_notes):
    """The 4x4 map (f1..f4) -> (f, M1, M2, M3) read from MuJoCo: one unit
    thrust at a time, gravity off, at rest at attitude R_notes; MuJoCo's force
    (world frame) and torque (body frame, about the CoM) are converted to the
    Lee's body frame by hand. Also returns the in-plane force (must be 0) and
    the same matrix derived from MuJoCo's accelerations (m v_dot, J Omega_dot)."""
    env = QuadrotorEnv()
    m, d = env.model, env.data
    m.opt.gravity[:] = 0.0
    env.reset(seed=0, options=dict(REST, R=R_notes))
    from_frc, from_acc, side = np.zeros((4, 4)), np.zeros((4, 4)), []
    for i in range(4):
        d.ctrl[:] = 0.0
        d.ctrl[i] = 1.0
        mujoco.mj_forward(m, d)
        Rmj = d.xmat[env.body_id].reshape(3, 3)
        F_body = PM @ (Rmj.T @ d.qfrc_actuator[:3])  # Lee's body frame
        tau = PM @ d.qfrc_actuator[3:6]
        side.append(F_body[:2])
        from_frc[:, i] = [-F_body[2], *tau]  # thrust is along -b3
        vdot, wdot = mj_notes_accel(d)
        Fa = M * (PM @ Rmj.T @ PM) @ vdot  # R_notes^T m v_dot
        from_acc[:, i] = [-Fa[2], *(J @ wdot)]
    return from_frc, np.array(side), from_acc


@pytest.mark.parametrize("attitude", ["level", "random", "inverted"])
def test_allocation_53_derived_from_unit_thrusts(attitude):
    """(53) as written, to 1e-12 (entries O(1); the only error is the rotation
    of the world force into the body frame, ~1e-16). The body-frame wrench of
    a rotor does not depend on the attitude."""
    R = {
        "level": np.eye(3),
        "random": random_rotation(np.random.default_rng(5)),
        "inverted": np.diag([1.0, -1.0, -1.0]),
    }[attitude]
    A, side, A_acc = _wrench_matrix(R)
    np.testing.assert_allclose(A, ALLOC, rtol=0, atol=1e-12)
    np.testing.assert_allclose(side, 0.0, atol=1e-12)
    np.testing.assert_allclose(A_acc, ALLOC, rtol=0, atol=1e-12)
    # invertible, as the controllers need (|det| = 8 c d^2 != 0)
    assert abs(np.linalg.det(A)) == pytest.approx(8 * C * D**2, rel=1e-9)


def test_hover_thrust_is_an_equilibrium_when_level_only():
    """f_i = m g / 4: zero acceleration to round-off at any level attitude
    (any yaw); with b3 tilted from e3 by theta it accelerates by g (e3 - R e3),
    of size 2 g sin(theta / 2), and does not rotate (M = 0, Omega = 0)."""
    env = QuadrotorEnv()
    m, d = env.model, env.data
    hover = np.full(4, M * G / 4)
    rng = np.random.default_rng(0)
    for psi in (0.0, 0.7, -2.5, math.pi):
        Rz = expm_so3(psi * E3)
        env.reset(seed=0, options=dict(REST, p=rng.uniform(-1, 1, 3), R=Rz))
        d.ctrl[:] = hover
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qacc, 0.0, atol=1e-13)  # m g - 4 (m g / 4): ~1e-15 m/s^2
        # and one env step keeps it at rest
        obs, _, terminated, _, _ = env.step(hover)
        _, v, R, w = state_in_lee_frame(d)
        np.testing.assert_allclose(v, 0.0, atol=1e-13)
        np.testing.assert_allclose(w, 0.0, atol=1e-13)
        np.testing.assert_allclose(R, Rz, atol=1e-14)
        assert not terminated
    for axis, th in (
        ((1, 0, 0), 0.3),
        ((0, 1, 0), -1.0),
        ((1, 1, 0), 2.0),
        ((0.3, -1, 0.2), math.pi),
    ):
        R = expm_so3(th * np.asarray(axis, float) / np.linalg.norm(axis))
        env.reset(seed=0, options=dict(REST, R=R))
        d.ctrl[:] = hover
        mujoco.mj_forward(m, d)
        vdot, wdot = mj_notes_accel(d)
        np.testing.assert_allclose(vdot, G * (E3 - R @ E3), atol=1e-13)
        tilt = math.acos(R[2, 2])  # angle between b3 and e3
        assert tilt > 0.29
        assert np.linalg.norm(vdot) == pytest.approx(2 * G * math.sin(tilt / 2), rel=1e-12)
        np.testing.assert_allclose(wdot, 0.0, atol=1e-13)


def test_newton_euler_accelerations_match_51_52():
    """From random states (|Omega| <= 5 rad/s, any attitude) and thrusts (up to
    the 26.6 N limit, with a random external force): MuJoCo's accelerations
    equal (51)-(52) with (f, M) from (53), including the gyroscopic term.
    Accelerations are O(100); 1e-12 is ~1e-14 relative (round-off)."""
    env = QuadrotorEnv(thrust_limits=(-40.0, 80.0))
    m, d = env.model, env.data
    rng = np.random.default_rng(42)
    worst, gyro = 0.0, 0.0
    for k in range(25):
        p, v, R, w = random_state(rng)
        f = rng.uniform(-40.0, 80.0, 4)
        wind = rng.uniform(-20, 20, 3) if k % 2 else np.zeros(3)
        env.reset(seed=0, options=dict(p=p, v=v, R=R, omega=w))
        d.ctrl[:] = f
        d.xfrc_applied[env.body_id, :3] = PM @ wind
        mujoco.mj_forward(m, d)
        vdot, wdot = mj_notes_accel(d)
        vdot_n, wdot_n = notes_rhs(R, w, f, wind)
        np.testing.assert_allclose(vdot, vdot_n, rtol=0, atol=1e-12)
        np.testing.assert_allclose(wdot, wdot_n, rtol=0, atol=1e-12)
        worst = max(worst, np.abs(vdot - vdot_n).max(), np.abs(wdot - wdot_n).max())
        gyro = max(gyro, np.linalg.norm(np.linalg.solve(J, np.cross(w, J @ w))))
    assert worst < 1e-12
    assert gyro > 10.0  # the gyroscopic term is really exercised (rad/s^2)


# --- integration --------------------------------------------------------------------


def dexpinv(theta, k):
    """Inverse of the (right-trivialised) derivative of exp on so(3):
    theta_dot = dexpinv(theta, Omega) for R = R0 exp(theta^), R_dot = R Omega^."""
    t = math.sqrt(float(theta @ theta))
    c = 1.0 / 12.0 if t < 1e-6 else (1.0 - 0.5 * t / math.tan(0.5 * t)) / t**2
    return k + 0.5 * np.cross(theta, k) + c * np.cross(theta, np.cross(theta, k))


def rk4_so3(p, v, R, w, thrusts, h):
    """One classical RK4 step (tableau 1/2, 1/2, 1; weights 1/6 1/3 1/3 1/6) of
    (51)-(52) on R^3 x R^3 x SO(3) x R^3, the attitude in exponential
    coordinates about R (Munthe-Kaas): R_i = R exp(theta_i^). Own code."""
    a = ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0))
    b = (1 / 6, 1 / 3, 1 / 3, 1 / 6)
    K, V, Acc, Wd = [], [], [], []
    for i in range(4):
        comb = lambda L: sum((aj * x for aj, x in zip(a[i], L)), np.zeros(3))  # noqa: E731
        th, vi, wi = h * comb(K), v + h * comb(Acc), w + h * comb(Wd)
        vdot, wdot = notes_rhs(R @ expm_so3(th), wi, thrusts)
        K.append(dexpinv(th, wi))
        V.append(vi)
        Acc.append(vdot)
        Wd.append(wdot)
    total = lambda L: sum((bj * x for bj, x in zip(b, L)), np.zeros(3))  # noqa: E731
    return p + h * total(V), v + h * total(Acc), R @ expm_so3(h * total(K)), w + h * total(Wd)


def exact_flow(p, v, R, w, thrusts, T):
    """(51)-(52) integrated to T by DOP853 at rtol 1e-13 (R as 9 numbers)."""

    def rhs(_, y):
        Ry, wy = y[6:15].reshape(3, 3), y[15:]
        vdot, wdot = notes_rhs(Ry, wy, thrusts)
        return np.r_[y[3:6], vdot, (Ry @ hat(wy)).ravel(), wdot]

    sol = solve_ivp(
        rhs, (0.0, T), np.r_[p, v, R.ravel(), w], method="DOP853", rtol=1e-13, atol=1e-14
    )
    y = sol.y[:, -1]
    return y[:3], y[3:6], y[6:15].reshape(3, 3), y[15:]


def _env_step(x0, thrusts, sim_dt, action_dt):
    env = QuadrotorEnv(sim_dt=sim_dt, action_dt=action_dt, thrust_limits=(-40.0, 80.0))
    env.reset(seed=0, options=dict(zip(("p", "v", "R", "omega"), x0)))
    env.step(thrusts)
    return state_in_lee_frame(env.data)


def _err(x, y):
    return max(float(np.abs(a - b).max()) for a, b in zip(x, y))


def test_one_physics_step_is_rk4_on_so3():
    """A large step (sim_dt = 0.01 s, |Omega| up to 10 rad/s, so RK4's own
    local error h^5 |x^(5)| / 120 is ~1e-8 and any other scheme shows) equals
    the own RK4 on SO(3) to round-off (1e-13; measured < 1e-15)."""
    rng = np.random.default_rng(7)
    for _ in range(5):
        x0 = random_state(rng, w_max=10.0)
        f = rng.uniform(0.0, 40.0, 4)
        got = _env_step(x0, f, 0.01, 0.01)
        own = rk4_so3(*x0, f, 0.01)
        assert _err(got, own) < 1e-13
        assert _err(own, exact_flow(*x0, f, 0.01)) > 1e-11  # the step is really coarse


def test_action_step_converges_to_the_flow_at_fourth_order():
    """One action step (0.01 s) from random states against the exact flow of
    (51)-(52): at the default sim_dt = 1 ms the error is below 1e-10 (RK4's
    global error ~ 10 h^5 |x^(5)| / 120 with |x^(5)| ~ 1e5: 5e-12..2e-11 measured),
    and halving sim_dt divides it by 2^4 = 16 (ratio within [12, 20])."""
    rng = np.random.default_rng(3)
    for _ in range(3):
        x0 = random_state(rng, w_max=5.0)
        f = rng.uniform(0.0, 40.0, 4)
        ex = exact_flow(*x0, f, 0.01)
        e1 = _err(_env_step(x0, f, 0.001, 0.01), ex)
        e2 = _err(_env_step(x0, f, 0.002, 0.01), ex)
        assert e1 < 1e-10
        assert 12.0 < e2 / e1 < 20.0, (e1, e2)


# --- the frame conversion --------------------------------------------------------------


def test_frame_conversion_round_trips_and_is_P():
    env = QuadrotorEnv()
    d = env.data
    rng = np.random.default_rng(11)
    for _ in range(20):
        p, v, R, w = random_state(rng)
        set_state_from_lee_frame(d, p, v, R, w)
        # pinned: P = diag(1, -1, -1) on positions, velocities, body rates (exact)
        np.testing.assert_array_equal(d.qpos[:3], [p[0], -p[1], -p[2]])
        np.testing.assert_array_equal(d.qvel[:3], [v[0], -v[1], -v[2]])
        np.testing.assert_array_equal(d.qvel[3:6], [w[0], -w[1], -w[2]])
        mujoco.mj_forward(env.model, d)
        np.testing.assert_allclose(d.xmat[env.body_id].reshape(3, 3), PM @ R @ PM, atol=1e-15)
        p2, v2, R2, w2 = state_in_lee_frame(d)
        np.testing.assert_array_equal(p2, p)
        np.testing.assert_array_equal(v2, v)
        np.testing.assert_array_equal(w2, w)
        np.testing.assert_allclose(R2, R, atol=2e-15)  # via a quaternion
        np.testing.assert_allclose(R2.T @ R2, np.eye(3), atol=2e-15)
    # a MuJoCo yaw of +a (counter-clockwise seen from above, z up) is a yaw of
    # -a about Lee's e3 (down)
    a = 0.4
    d.qpos[3:7] = [math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)]
    _, _, R, _ = state_in_lee_frame(d)
    np.testing.assert_allclose(R, expm_so3(-a * E3), atol=1e-15)


def _step_from_rest(thrusts, n=1):
    env = QuadrotorEnv()
    env.reset(seed=0, options=REST)
    for _ in range(n):
        env.step(np.asarray(thrusts, float))
    return env


def test_free_fall_is_along_plus_e3_of_the_notes():
    """Zero thrust from rest: v = g t e3 (down), i.e. MuJoCo's -z. RK4 is
    exact for constant acceleration: 1e-13."""
    env = _step_from_rest(np.zeros(4), n=3)
    p, v, R, w = state_in_lee_frame(env.data)
    t = 0.03
    np.testing.assert_allclose(v, [0.0, 0.0, G * t], atol=1e-13)
    np.testing.assert_allclose(p, [0.0, 0.0, 0.5 * G * t * t], atol=1e-13)
    assert env.data.qvel[2] == pytest.approx(-G * t, rel=1e-12) and env.data.qpos[2] < 0
    # and a thrust above m g climbs: -e3 in Lee's frame, +z in MuJoCo
    env = _step_from_rest(np.full(4, 1.5 * M * G / 4))
    _, v, _, _ = state_in_lee_frame(env.data)
    assert v[2] == pytest.approx(-0.5 * G * 0.01, rel=1e-12) and env.data.qvel[2] > 0


def _site_z(env, name):
    return env.data.site_xpos[env.model.site(name).id][2]  # MuJoCo: z up


@pytest.mark.parametrize(
    "axis, delta, sign",
    [
        # (Omega component, thrust change, predicted sign) from (53):
        (1, (+1, 0, -1, 0), +1),  # f1 > f3: M2 = d (f1 - f3) > 0 -> nose up
        (0, (0, -1, 0, +1), +1),  # f4 > f2: M1 = d (f4 - f2) > 0 -> roll right
        (2, (-1, +1, -1, +1), +1),  # f2 + f4 > f1 + f3: M3 > 0 -> yaw right
    ],
    ids=["pitch", "roll", "yaw"],
)
def test_rotor_differences_turn_the_vehicle_as_53_predicts(axis, delta, sign):
    """From hover, raise some rotors and lower others by 1 N: Omega_dot = J^-1 M
    with M from (53) (one axis only: no gyroscopic term), so after one action
    step Omega = J^-1 M t (1e-12), and the attitude moves the documented way."""
    hover = M * G / 4
    dd = np.array(delta, float)
    env = _step_from_rest(hover + dd)
    _, _, R, w = state_in_lee_frame(env.data)
    M_pred = (ALLOC @ (hover + dd))[1:]
    t = 0.01
    assert np.sign(M_pred[axis]) == sign
    np.testing.assert_allclose(w, np.linalg.solve(J, M_pred) * t, rtol=1e-10, atol=1e-14)
    assert np.sign(w[axis]) == sign
    b1, b2 = R[:, 0], R[:, 1]
    if axis == 1:
        assert b1[2] < 0  # nose (b1) has a negative down-component: up
        assert _site_z(env, "rotor1") > _site_z(env, "rotor3")
    elif axis == 0:
        assert b2[2] > 0  # right side (b2) goes down
        assert _site_z(env, "rotor2") < _site_z(env, "rotor4")
    else:
        assert b1[1] > 0  # nose turns toward e2 (right)
        xmj = env.data.xmat[env.body_id].reshape(3, 3)[:, 0]
        assert xmj[1] < 0  # MuJoCo: x axis turns toward -y (clockwise from above)


# --- motor lag, wind, gust ------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.05, 0.02])
def test_motor_lag_step_response_is_first_order(tau):
    """From rest (act = 0) a step command u: every physics step multiplies the
    remaining error u - f by the same factor (a first-order system, to
    round-off), and info['thrust'] is what the body feels (qfrc)."""
    env = QuadrotorEnv(motor_tau=tau, action_dt=0.001)
    env.reset(seed=0, options=REST)
    u = np.array([5.0, 10.0, 15.0, 20.0])
    f = [np.zeros(4)]
    for _ in range(30):
        _, _, _, _, info = env.step(u)
        f.append(info["thrust"])
        np.testing.assert_array_equal(info["thrust"], env.data.act)
        np.testing.assert_array_equal(info["thrust_cmd"], u)
        # the total thrust acting on the body is the lagged one
        Fz = PM @ (env.data.xmat[env.body_id].reshape(3, 3).T @ env.data.qfrc_actuator[:3])
        assert -Fz[2] == pytest.approx(info["thrust"].sum(), rel=1e-13)
    err = u - np.array(f)
    ratio = err[1:] / err[:-1]
    np.testing.assert_allclose(ratio, ratio[0, 0], rtol=1e-9)
    assert 0 < ratio[0, 0] < 1


# (a bug found and fixed: dyntype="filterexact" under RK4 compounded MuJoCo's
# exact-filter factor with RK4's averaging: effective tau 0.0505 for 0.05)
@pytest.mark.parametrize("tau", [0.05, 0.02])
def test_motor_lag_time_constant_is_motor_tau(tau):
    """f(t) = u (1 - exp(-t / motor_tau)) at every action step. A plain filter
    under RK4 has per-step relative error (h/tau)^5 / 120 <= 3e-9, over
    <= 100 steps < 1e-6 u."""
    env = QuadrotorEnv(motor_tau=tau)
    env.reset(seed=0, options=REST)
    u = np.array([5.0, 10.0, 15.0, 20.0])
    for _ in range(40):
        _, _, _, _, info = env.step(u)
        np.testing.assert_allclose(
            info["thrust"], u * (1 - math.exp(-info["time"] / tau)), rtol=0, atol=1e-6 * u.max()
        )


def test_constant_wind_gives_the_predicted_acceleration():
    """Wind F [N] (Lee's frame) at level hover thrust: v_dot = F / m exactly
    (applied at the CoM: no torque), so after k steps v = F t / m and
    p = F t^2 / (2 m) (RK4 exact for constant acceleration: 1e-13)."""
    F = np.array([3.0, -2.0, 1.5])
    env = QuadrotorEnv(wind=tuple(F))
    env.reset(seed=0, options=REST)
    for _ in range(5):
        _, _, _, _, info = env.step(np.full(4, M * G / 4))
    t = info["time"]
    p, v, R, w = state_in_lee_frame(env.data)
    np.testing.assert_allclose(v, F / M * t, atol=1e-13)
    np.testing.assert_allclose(p, F / M * t * t / 2, atol=1e-13)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(w, 0.0, atol=1e-15)
    np.testing.assert_allclose(mj_notes_accel(env.data)[0], F / M, atol=1e-13)
    # an upward wind of m g (-e3 in Lee's frame) holds the vehicle with no thrust
    env = QuadrotorEnv(wind=(0.0, 0.0, -M * G))
    env.reset(seed=0, options=REST)
    env.step(np.zeros(4))
    np.testing.assert_allclose(state_in_lee_frame(env.data)[1], 0.0, atol=1e-13)


def _gust_series(seed, n, sigma=2.0, tau=0.1, wind=(1.0, 0.0, 0.0)):
    env = QuadrotorEnv(
        gust=sigma, gust_tau=tau, wind=wind, box=1e5, floor_depth=1e5, episode_seconds=1e3
    )
    env.reset(seed=seed, options=REST)
    out = []
    hover = np.full(4, M * G / 4)
    for k in range(n):
        env.step(hover)
        F = PM @ env.data.xfrc_applied[env.body_id, :3]
        if k % 100 == 0:  # the applied force is what accelerates the body (level, hover)
            np.testing.assert_allclose(mj_notes_accel(env.data)[0], F / M, atol=1e-12)
        out.append(F - np.asarray(wind))
    return np.array(out)


def test_gust_is_bounded_zero_mean_correlated_and_seeded():
    """An OU process of std sigma = 2 N and correlation time 0.1 s sampled at
    0.01 s: 3000 samples ~ 150 independent ones per axis, so the sample mean
    is within 4 sigma / sqrt(150) = 0.33 sigma, the std within 20 %, the lag-1
    autocorrelation ~ exp(-0.1) = 0.905 (+-0.05), and |gust| < 5 sigma."""
    sigma, n = 2.0, 3000
    g = _gust_series(0, n, sigma)
    s = g[100:]  # from near-zero start to stationarity
    assert np.abs(g).max() < 5 * sigma
    assert np.all(np.abs(s.mean(axis=0)) < 0.33 * sigma)
    np.testing.assert_allclose(s.std(axis=0), sigma, rtol=0.2)
    for k in range(3):
        x = s[:, k] - s[:, k].mean()
        rho = float(x[1:] @ x[:-1] / (x @ x))
        assert abs(rho - math.exp(-0.01 / 0.1)) < 0.05
    np.testing.assert_array_equal(_gust_series(0, 200, sigma), g[:200])  # same seed
    assert not np.array_equal(_gust_series(1, 200, sigma), g[:200])
    # gust = 0 (default): only the constant wind
    np.testing.assert_array_equal(_gust_series(0, 5, 0.0), 0.0)

"""Independent cross-checks of ctrlgym/FlexibleJointArm-v0's physics (docs/theory.md §3).

The closed forms below are written from scratch (uniform rods, COM at l/2,
I = m l^2/12 about the COM, joints about world z, gravity (0, -9.81, 0),
q = 0 along +x, q_2 relative to link 1); they share no code with the env.

1. MuJoCo's inertia in (theta, q) coordinates is blockdiag(B, M(q)) and its
   bias is (0, C(q, q_d) q_d + g(q)) (the reduced model (25)), to <= 1e-6; the
   only difference is the documented 1e-9 kg / 1e-9 kg m^2 "massless" rotor
   bodies, which a token-exact closed form reproduces to round-off.
2. The spring and motor enter as (25) says: qfrc_passive = K(theta - q) on
   the link side and -K(theta - q) on the motor side; the actuator acts on
   theta only; the reset pre-loads the springs with the closed-form g(q0).
3. A free response (tau_m = 0 and a constant tau_m) of the env matches a
   scipy integration of (25) (DOP853, rtol 1e-12) with the error of RK4:
   halving sim_dt divides it by ~16.
4. Energy: conserved without friction (RK4's O(h^5) drift), the work of a
   constant tau_m is tau_m . (theta - theta0), viscous friction dissipates
   exactly int b theta_d^2 dt, smoothed Coulomb friction opposes the motion
   with c tanh(theta_d / v_s).
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from scipy.integrate import cumulative_simpson, solve_ivp

import ctrlgym  # noqa: F401  (registers the envs)
from ctrlgym.envs.fjr.flexible_joint import FlexibleJointArmEnv
from ctrlgym.envs.fjr.model import ROTOR_TOKEN_MASS, build_fjr_xml

ID = "ctrlgym/FlexibleJointArm-v0"
G = 9.81
EPS = np.finfo(float).eps
MT = ROTOR_TOKEN_MASS  # 1e-9 kg and 1e-9 kg m^2 per rotor body

# A non-default, asymmetric 2-link arm (catches swapped indices) and a 1-link.
ARM2 = dict(
    n_links=2, link_lengths=(0.6, 0.4), link_masses=(1.5, 0.7), B=(0.2, 0.05), K=(800.0, 300.0)
)
ARM1 = dict(n_links=1, link_lengths=0.7, link_masses=1.2, B=0.08, K=500.0)


# --- closed forms -------------------------------------------------------------


def closed_form(q, qd, l, m, g=G):
    """Link-side M(q) [kg m^2], C(q, qd) qd [N m], g(q) [N m] of a planar arm of
    uniform rods in a vertical plane (1 or 2 links)."""
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    if len(q) == 1:
        J = m[0] * l[0] ** 2 / 3.0  # rod about its end: m l^2/12 + m (l/2)^2
        return np.array([[J]]), np.zeros(1), np.array([m[0] * g * l[0] / 2 * math.cos(q[0])])
    (l1, l2), (m1, m2) = l, m
    c1, c2 = l1 / 2, l2 / 2
    I1, I2 = m1 * l1**2 / 12, m2 * l2**2 / 12
    cos2, h = math.cos(q[1]), m2 * l1 * c2 * math.sin(q[1])
    m11 = I1 + m1 * c1**2 + I2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * cos2)
    m12 = I2 + m2 * (c2**2 + l1 * c2 * cos2)
    m22 = I2 + m2 * c2**2
    M = np.array([[m11, m12], [m12, m22]])
    Cqd = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
    c12 = math.cos(q[0] + q[1])
    gq = np.array([(m1 * c1 + m2 * l1) * g * math.cos(q[0]) + m2 * c2 * g * c12, m2 * c2 * g * c12])
    return M, Cqd, gq


def reduced_y(q, qd, p):
    """Inertia and bias of (25) in y = (theta_1..n, q_1..n): blockdiag(B, M), (0, Cqd + g)."""
    n = p["n_links"]
    l, m, B = (np.broadcast_to(p[k], (n,)) for k in ("link_lengths", "link_masses", "B"))
    M, Cqd, gq = closed_form(q, qd, l, m)
    My = np.zeros((2 * n, 2 * n))
    My[:n, :n] = np.diag(B)
    My[n:, n:] = M
    return My, np.r_[np.zeros(n), Cqd + gq]


def token_exact_y(q, qd, p):
    """(25) plus the rotor bodies' token mass MT [kg] and inertia MT [kg m^2]:
    rotor i sits at joint i, turning with the absolute angle q_1..i-1 + theta_i.
    Rotor 1 adds MT to B_1; rotor 2 (at distance l_1 on link 1) adds MT to B_2,
    MT (1 + l_1^2) to M_11, MT to the theta_2-q_1 coupling, MT g l_1 cos q_1 to g_1;
    it has no Coriolis term (constant inertia about joint 1)."""
    My, by = reduced_y(q, qd, p)
    n = p["n_links"]
    My[0, 0] += MT
    if n == 2:
        l1 = p["link_lengths"][0]
        My[1, 1] += MT
        My[n, n] += MT * (1 + l1**2)
        My[1, n] += MT
        My[n, 1] += MT
        by[n] += MT * G * l1 * math.cos(q[0])
    return My, by


def y_to_x(n):
    """T with x = T y: MuJoCo's (theta_1, phi_1, theta_2, phi_2) from (theta, q), phi = q - theta."""
    T = np.zeros((2 * n, 2 * n))
    for i in range(n):
        T[2 * i, i] = 1.0
        T[2 * i + 1, i] = -1.0
        T[2 * i + 1, n + i] = 1.0
    return T


def _model(p):
    env = FlexibleJointArmEnv(**p)
    return env.model, mujoco.MjData(env.model)


def _mujoco_y(model, data, y, yd):
    """MuJoCo's inertia and bias in y coordinates: T^T M_x T, T^T qfrc_bias."""
    n = model.nv // 2
    T = y_to_x(n)
    data.qpos[:] = T @ y
    data.qvel[:] = T @ yd
    mujoco.mj_fwdPosition(model, data)
    mujoco.mj_fwdVelocity(model, data)
    Mx = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, Mx)
    return T.T @ Mx @ T, T.T @ data.qfrc_bias, T


# Tolerances of 1.: the brief's 1e-6 for (25), against which the token bodies
# contribute at most MT (1 + l^2) = 1.4e-9 kg m^2 (M) and MT g l + MT l q_d^2
# = 6e-9 + 4e-8 N m (bias, |q_d| <= 6 rad/s): >= 25x below it, measured
# <= 1.4e-9 / 6e-9. Against the token-exact form only round-off remains: MuJoCo's
# recursions are ~100 flops per entry, so <= 100 EPS relative to the largest
# term (|M| <= 1, |bias| <= ~60 N m); 1e-12 absolute is >= 40x that.
TOL_25 = 1e-6
TOL_EXACT_M = 1e-12
TOL_EXACT_BIAS = 1e-12 * 60


@pytest.mark.parametrize("p", [ARM1, ARM2], ids=["1link", "2link"])
def test_mass_matrix_and_bias_in_theta_q_coordinates_equal_closed_forms(p):
    model, data = _model(p)
    n = p["n_links"]
    rng = np.random.default_rng(0)
    worst = dict(M25=0.0, b25=0.0, Mex=0.0, bex=0.0, Mwrong=np.inf)
    for _ in range(50):
        y = rng.uniform(-np.pi, np.pi, 2 * n)
        yd = rng.uniform(-6.0, 6.0, 2 * n)
        My, by, _ = _mujoco_y(model, data, y, yd)
        M25, b25 = reduced_y(y[n:], yd[n:], p)
        Mex, bex = token_exact_y(y[n:], yd[n:], p)
        worst["M25"] = max(worst["M25"], np.abs(My - M25).max())
        worst["b25"] = max(worst["b25"], np.abs(by - b25).max())
        worst["Mex"] = max(worst["Mex"], np.abs(My - Mex).max())
        worst["bex"] = max(worst["bex"], np.abs(by - bex).max())
        # a wrong model (COM at the link's end) is far outside the tolerance
        wrong = dict(p, link_lengths=tuple(2 * np.broadcast_to(p["link_lengths"], (n,))))
        Mw, _ = reduced_y(y[n:], yd[n:], wrong)
        worst["Mwrong"] = min(worst["Mwrong"], np.abs(My - Mw).max())
    print(worst)
    assert worst["M25"] <= TOL_25 and worst["b25"] <= TOL_25
    assert worst["Mex"] <= TOL_EXACT_M and worst["bex"] <= TOL_EXACT_BIAS
    assert worst["Mwrong"] > 1e3 * TOL_25


@pytest.mark.parametrize("p", [ARM1, ARM2], ids=["1link", "2link"])
def test_spring_and_motor_enter_as_in_the_reduced_model(p):
    """In y coordinates: spring force (-tau_j, +tau_j) with tau_j = K(theta - q),
    motor torque (tau_m, 0). T^T of MuJoCo's forces; the spring is -K phi
    computed by MuJoCo in one multiply, hence a few-EPS relative tolerance."""
    model, data = _model(p)
    n = p["n_links"]
    K = np.broadcast_to(p["K"], (n,))
    rng = np.random.default_rng(1)
    for _ in range(20):
        y = rng.uniform(-np.pi, np.pi, 2 * n)
        tau = rng.uniform(-10, 10, n)
        data.ctrl[:] = tau
        My, by, T = _mujoco_y(model, data, y, np.zeros(2 * n))
        mujoco.mj_fwdActuation(model, data)
        tau_j = K * (y[:n] - y[n:])
        np.testing.assert_allclose(
            T.T @ data.qfrc_passive,
            np.r_[-tau_j, tau_j],
            rtol=4 * EPS,
            atol=4 * EPS * np.abs(tau_j).max(),
        )
        np.testing.assert_allclose(
            T.T @ data.qfrc_actuator,
            np.r_[tau, np.zeros(n)],
            rtol=0,
            atol=4 * EPS * np.abs(tau).max(),
        )


@pytest.mark.parametrize("p", [ARM1, ARM2], ids=["1link", "2link"])
def test_reset_preloads_the_springs_with_the_closed_form_gravity(p):
    """Regulation starts at rest in static equilibrium: tau_j = g(q0) (closed
    form; the token rotor adds MT g l1 = 6e-9 N m, so 1e-7 is a 16x margin)."""
    env = gym.make(ID, **p).unwrapped
    n = p["n_links"]
    l, m = (np.broadcast_to(p[k], (n,)) for k in ("link_lengths", "link_masses"))
    s = env.obs_slices
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        _, _, gq = closed_form(obs[s["q"]], np.zeros(n), l, m)
        np.testing.assert_allclose(obs[s["tau_j"]], gq, rtol=0, atol=1e-7)
        np.testing.assert_array_equal(obs[s["q_dot"]], 0.0)
        np.testing.assert_array_equal(obs[s["theta_dot"]], 0.0)
        # held there by tau_m = g(q0): after 0.5 s the arm has not moved
        # beyond round-off (equilibrium up to the token mass: 6e-9 N m / K)
        for _ in range(50):
            obs2, *_ = env.step(gq)
        np.testing.assert_allclose(obs2[s["q"]], obs[s["q"]], rtol=0, atol=1e-8)


# --- free response vs scipy -------------------------------------------------------


def rhs25(t, s, B, K, tau, l, m):
    """(25): B th_dd + K(th - q) = tau, M q_dd + C q_d + g = K(th - q)."""
    n = len(B)
    th, q, thd, qd = s[:n], s[n : 2 * n], s[2 * n : 3 * n], s[3 * n :]
    M, Cqd, gq = closed_form(q, qd, l, m)
    tau_j = K * (th - q)
    return np.r_[thd, qd, (tau - tau_j) / B, np.linalg.solve(M, tau_j - Cqd - gq)]


INIT2 = dict(th=[0.3, -0.5], q=[0.35, -0.45], thd=[1.0, -2.0], qd=[0.5, 1.5])
INIT1 = dict(th=[0.3], q=[0.36], thd=[1.0], qd=[-0.5])


def set_state(env, th, q, thd, qd):
    d = env.data
    d.qpos[env.theta_dofs] = th
    d.qpos[env.phi_dofs] = np.subtract(q, th)
    d.qvel[env.theta_dofs] = thd
    d.qvel[env.phi_dofs] = np.subtract(qd, thd)
    mujoco.mj_forward(env.model, d)
    return env._observe()


def env_run(p, init, tau, sim_dt, t_end, action_dt=0.01):
    env = FlexibleJointArmEnv(sim_dt=sim_dt, action_dt=action_dt, **p)
    env.reset(seed=0)
    set_state(env, **init)
    s = env.obs_slices
    out = []
    for _ in range(int(round(t_end / action_dt))):
        o, *_ = env.step(tau)
        out.append(np.r_[o[s["theta"]], o[s["q"]], o[s["theta_dot"]], o[s["q_dot"]]])
    return np.array(out)


def scipy_run(p, init, tau, t_end, action_dt=0.01, K_scale=1.0):
    n = p["n_links"]
    B, K, l, m = (
        np.array(np.broadcast_to(p[k], (n,)), float)
        for k in ("B", "K", "link_lengths", "link_masses")
    )
    ts = action_dt * np.arange(1, int(round(t_end / action_dt)) + 1)
    sol = solve_ivp(
        rhs25,
        (0.0, ts[-1]),
        np.r_[init["th"], init["q"], init["thd"], init["qd"]],
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        t_eval=ts,
        args=(B, K * K_scale, np.asarray(tau, float), l, m),
    )
    assert sol.success
    return sol.y.T


def fastest_mode(p):
    """Largest frequency [rad/s] of the linearised elastic system M_x x_dd + K_x x
    = 0 over q2 (computed here, not the env's omega estimate)."""
    import scipy.linalg

    env = FlexibleJointArmEnv(**p)
    m, d = env.model, mujoco.MjData(env.model)
    Kx = np.zeros((m.nv, m.nv))
    Kx[env.phi_dofs, env.phi_dofs] = env.K
    Mx = np.zeros((m.nv, m.nv))
    w = 0.0
    for q2 in np.linspace(-np.pi, np.pi, 73 if env.n == 2 else 1):
        d.qpos[:] = 0.0
        d.qpos[-1] = q2 if env.n == 2 else 0.0
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fullM(m, d, Mx)
        w = max(w, math.sqrt(scipy.linalg.eigh(Kx, Mx, eigvals_only=True).max()))
    return w


FREE_CASES = [
    ("2link-free", ARM2, INIT2, [0.0, 0.0], 1.0),
    ("2link-torque", ARM2, INIT2, [2.0, -1.0], 1.0),
    ("1link-free", ARM1, INIT1, [0.0], 1.0),
    ("1link-torque", ARM1, INIT1, [3.0], 1.0),
]


@pytest.mark.parametrize("name, p, init, tau, t_end", FREE_CASES, ids=[c[0] for c in FREE_CASES])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_free_response_matches_scipy_to_rk4_order(name, p, init, tau, t_end):
    """The env's trajectory at sim_dt h and h/2 against (25) integrated by
    DOP853 at rtol 1e-12 (checked: its own error is ~2e-10, far below).

    A-priori size: RK4's relative phase error on a mode of frequency w is
    (w h)^5/120 per step, so after T/h steps the error is ~ T w^5 h^4/120
    times the state's amplitude X (w = the fastest linearised elastic mode;
    measured margin: 1.6-2.5x for 1 link, 6-16x for 2 links).
    Order: e(h)/e(h/2) = 16 for a 4th-order method; the band [13, 19.5]
    (p = 3.7 .. 4.3) excludes orders 3 (8) and 5 (32). The token rotor
    bodies perturb the model by ~1e-8 relative (measured: ~3e-6 after 1 s for
    the 2-link arm), 40x below e(h/2), so they do not bend the ratio.
    """
    tau = np.asarray(tau, float)
    ref = scipy_run(p, init, tau, t_end)
    h = 0.001
    e1 = np.abs(env_run(p, init, tau, h, t_end) - ref).max()
    e2 = np.abs(env_run(p, init, tau, h / 2, t_end) - ref).max()
    w = fastest_mode(p)
    X = np.abs(ref).max()
    bound = t_end * w**5 * h**4 / 120 * X
    # a 1% wrong stiffness is visible far above the RK4 error: the test can fail
    wrong = np.abs(scipy_run(p, init, tau, t_end, K_scale=1.01) - ref).max()
    print(
        f"{name}: e(1ms)={e1:.3e} e(0.5ms)={e2:.3e} ratio={e1 / e2:.2f} "
        f"bound={bound:.2e} wrongK={wrong:.2e}"
    )
    assert e1 <= bound
    assert 13.0 <= e1 / e2 <= 19.5
    assert wrong > 20 * e1


# --- energy and friction -------------------------------------------------------------


def energy_run(p, sim_dt, n_steps, tau=None, action_dt=None, init=INIT2):
    action_dt = sim_dt if action_dt is None else action_dt
    env = FlexibleJointArmEnv(sim_dt=sim_dt, action_dt=action_dt, **p)
    env.reset(seed=0)
    obs, info = set_state(env, **init)
    s = env.obs_slices
    tau = np.zeros(env.n) if tau is None else np.asarray(tau, float)
    E, th, thd = [info["energy"]], [obs[s["theta"]]], [obs[s["theta_dot"]]]
    for _ in range(n_steps):
        obs, _, _, _, info = env.step(tau)
        E.append(info["energy"])
        th.append(obs[s["theta"]])
        thd.append(obs[s["theta_dot"]])
    return np.array(E), np.array(th), np.array(thd)


DEFAULT2 = dict(n_links=2)  # the env's defaults: K = 1000, B = 0.1, 0.5 m, 1 kg


def test_energy_is_conserved_without_friction_to_rk4_accuracy():
    """RK4 on an oscillator: |R(i w h)|^2 = 1 - (w h)^6/72 + ..., so the energy
    error after T/h steps is ~ T w^6 h^5/72 relative to the mode's energy:
    O(h^5), halving h divides it by 32 (band [24, 43] = order 4.6 .. 5.4).
    Bound: that estimate with w = the fastest linearised mode (265 rad/s)
    times E_scale = 10 J (>= the kinetic + elastic energy of the motion): it
    assumes all energy in the fastest mode, so it is loose (~50x); the
    ratio is the sharp part."""
    T = 1.0
    drifts = []
    for h in (0.001, 0.0005):
        E, _, _ = energy_run(DEFAULT2, h, int(round(T / 0.005)), action_dt=0.005)
        drifts.append(np.abs(E - E[0]).max())
    w = fastest_mode(DEFAULT2)
    bound = T * w**6 * 0.001**5 / 72 * 10.0
    print(
        f"energy drift: {drifts[0]:.3e} J (1 ms), {drifts[1]:.3e} J (0.5 ms), "
        f"ratio {drifts[0] / drifts[1]:.1f}, bound {bound:.2e}"
    )
    assert drifts[0] <= bound
    assert 24.0 <= drifts[0] / drifts[1] <= 43.0


def test_constant_motor_torque_does_work_tau_dot_dtheta():
    """Without friction E(t) - E(0) = tau_m . (theta(t) - theta(0)) (the only
    external force is the motor's). Allowed: the frictionless drift bound of
    the test above at 0.5 ms (T w^6 h^5/72 * 10 J = 1.5e-3 J for T = 1 s);
    a work term with the wrong sign or on q instead of theta misses by ~1 J."""
    h = 0.0005
    tau = np.array([2.0, -1.0])
    E, th, _ = energy_run(DEFAULT2, h, 200, tau=tau, action_dt=0.005)  # 1 s
    resid = np.abs(E - E[0] - (th - th[0]) @ tau).max()
    w = fastest_mode(DEFAULT2)
    bound = 1.0 * w**6 * h**5 / 72 * 10.0
    print(f"work residual {resid:.3e} J, bound {bound:.2e}, work {((th[-1] - th[0]) @ tau):.3f} J")
    assert resid <= bound
    assert np.abs((th - th[0]) @ tau).max() > 1e3 * bound  # the work is not negligible


def test_viscous_friction_dissipates_b_theta_dot_squared():
    """dE/dt = -b |theta_d|^2: E decreases at every action step, and
    E(0) - E(t) = int b theta_d^2 dt. The integral is Simpson on 0.5 ms samples
    (error ~ (w h)^4/180 relative = 1e-6 of 4 J); the remaining gap is RK4's
    frictionless drift (bound as above, 1.5e-3 J in 1 s)."""
    b = 0.05
    p = dict(DEFAULT2, viscous_friction=b)
    h = 0.0005
    E, _, thd = energy_run(p, h, 2000)
    assert np.all(np.diff(E) < 0.0)
    dissipated = cumulative_simpson(b * (thd**2).sum(axis=1), dx=h, initial=0.0)
    gap = np.abs(E[0] - E - dissipated).max()
    w = fastest_mode(DEFAULT2)
    bound = 1.0 * w**6 * h**5 / 72 * 10.0 + 1e-6 * dissipated[-1]
    print(f"dissipated {dissipated[-1]:.4f} J, balance gap {gap:.3e} J, bound {bound:.2e}")
    assert dissipated[-1] > 1.0
    assert gap <= bound


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_coulomb_friction_opposes_the_motion(direction):
    """1 link, no gravity, tau_m = 0: the inertia is constant and the bias zero,
    so the momentum p_theta = (M_x x_d)[theta] changes only by the friction
    torque, and RK4 keeps linear invariants exactly: with the friction held
    over a substep (the env sets qfrc_applied per substep),
    p(t + h) = p(t) - c tanh(theta_d(t)/v_s) h to round-off (atol 1e-14 N m s
    on |p| ~ 0.5: ~100 EPS). Fast motion: p falls by exactly c t;
    at theta_d = v_s the torque is c tanh(1)."""
    c, vs, h = 0.5, 0.01, 0.001
    p = dict(
        n_links=1,
        link_lengths=0.5,
        link_masses=1.0,
        B=0.1,
        K=1000.0,
        gravity=False,
        coulomb_friction=c,
        coulomb_smoothing=vs,
    )
    env = FlexibleJointArmEnv(sim_dt=h, action_dt=h, **p)
    env.reset(seed=0)
    Mx = np.zeros((2, 2))

    def momentum():
        mujoco.mj_fullM(env.model, env.data, Mx)
        return float((Mx @ env.data.qvel)[0])

    v0 = 3.0 * direction
    _, info0 = set_state(env, [0.0], [0.0], [v0], [v0])
    p0, E0 = momentum(), info0["energy"]
    errs, energies = [], [E0]
    for k in range(1, 301):
        pred = momentum() - c * math.tanh(env.data.qvel[0] / vs) * h
        _, _, _, _, info = env.step(np.zeros(1))
        errs.append(momentum() - pred)
        energies.append(info["energy"])
    assert np.abs(errs).max() <= 1e-14
    # 0.3 s at |theta_d| >> v_s: p lost c * 0.3 towards zero (tanh = 1 - 1e-100)
    assert momentum() - p0 == pytest.approx(-direction * c * 0.3, abs=1e-12)
    assert np.all(np.diff(energies) < 0)
    # smoothing: at theta_d = q_d = v_s one step removes c tanh(1) h of momentum
    set_state(env, [0.0], [0.0], [vs * direction], [vs * direction])
    before = momentum()
    env.step(np.zeros(1))
    assert momentum() - before == pytest.approx(-direction * c * math.tanh(1.0) * h, rel=1e-9)


# --- the stiffness bound -----------------------------------------------------------


def test_omega_is_the_closed_form_stiffness_frequency():
    """1 link: omega^2 = K (1/B + 1/J), J = m l^2/3: the exact elastic mode
    without gravity (checked against the eigenvalues of M_x^-1 K_x).
    rtol 1e-7: the token rotor (1e-9 kg m^2) shifts M by <= 1e-8 relative."""
    env = FlexibleJointArmEnv(**ARM1)
    J = 1.2 * 0.7**2 / 3
    w1 = math.sqrt(500.0 * (1 / 0.08 + 1 / J))
    assert env.omega == pytest.approx(w1, rel=1e-7)
    # the exact linear mode of the rigid-free (gravity-off) 1-link system
    Mx = np.array([[0.08 + J, J], [J, J]])
    Kx = np.diag([0.0, 500.0])
    w_eig = math.sqrt(max(np.linalg.eigvals(np.linalg.solve(Mx, Kx)).real))
    assert w_eig == pytest.approx(w1, rel=1e-12)
    # (2 links: the env's estimate vs the true coupled mode is tested in
    # test_fjr_env.py::test_omega_bounds_the_true_fastest_elastic_mode)


@pytest.mark.parametrize("wh, stable", [(1.9, True), (3.0, False)])
def test_the_refused_steps_really_blow_up(wh, stable):
    """The bound protects: built directly (bypassing the env's check), a 1-link
    arm stepped at sim_dt * omega = 3 (> RK4's 2.83 stability limit on the
    imaginary axis) grows without bound; at 1.9 its energy stays within
    RK4's dissipation (|R|^2 = 1 - (wh)^6/72 per step: energy can only fall)."""
    p = dict(l=0.5, m=1.0, B=0.1, K=1000.0)
    J = p["m"] * p["l"] ** 2 / 3
    w = math.sqrt(p["K"] * (1 / p["B"] + 1 / J))
    xml = build_fjr_xml((p["l"],), (p["m"],), (p["B"],), (p["K"],), wh / w, (0.0,), 0.0)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[1] = 0.01  # a 0.01 rad deflection excites the elastic mode
    grown = 0.0
    for _ in range(200):
        mujoco.mj_step(model, data)
        grown = max(grown, abs(data.qpos[1]) if np.isfinite(data.qpos[1]) else np.inf)
    if stable:
        assert grown <= 0.01 * 1.01
    else:
        assert grown > 1.0 or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0

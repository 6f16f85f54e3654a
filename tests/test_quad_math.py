"""Quadrotor math without MuJoCo: minimum-snap trajectories (envs/multirotor/minsnap.py)
and differential flatness / rotor allocation (controllers/flatness.py).

Frame: Lee 2010's, world e3 down, gravity +g e3, thrust along -b3.

Tolerances:
- minimum snap: the KKT solve is a ~50x50 equilibrated linear system in
  double precision; constraint residuals measured ~1e-14 relative, so 1e-9
  relative to each derivative's scale leaves 5 orders of margin. Derivatives
  5 and 6 are not imposed continuous; they are continuous at the optimum by
  its Euler-Lagrange (natural) conditions, measured ~1e-12 relative; checked
  to 1e-7.
- finite differences: central differences with step h = 1e-5 s have
  truncation error h^2/6 |x'''| ~ 1e-10 |x'''| and rounding ~1e-16/h = 1e-11;
  measured max 6.1e-9 (Omega) and 5.4e-8 (Omega_dot) on the helix, 1.3e-9
  and 7.5e-9 on the min-snap reference; tolerance 1e-7 (Omega) and 1e-6
  (Omega_dot, one derivative more).
- open-loop round trip: RK4 with the exact feed-forward only has the
  integrator's global error C dt^4 (plus rounding ~1e-13). Measured on Lee's
  helix over 2 s: max position error 1.98e-7 m (dt = 0.01) and 1.22e-8 m
  (dt = 0.005), ratio 16.2 = 2^4. A wrong feed-forward would leave an error
  that does not shrink with dt, so we require the ratio in [12, 20] and the
  dt = 0.005 error below 5e-8 m (4x the measured value). Same on a min-snap
  reference over 3 s crossing two knots (5.7e-6 / 3.6e-7 m, ratio 16.0).
"""

import numpy as np
import pytest

from ctrlgym.controllers.flatness import (
    E3,
    allocation_inverse,
    flat_to_state,
    hat,
    rotor_thrusts,
    thrust_allocation,
    vee,
    wrench_from_thrusts,
)
from ctrlgym.envs.multirotor.minsnap import (
    MinSnapTrajectory,
    PiecewisePolynomial,
    allocate_times,
    naive_spline,
    solve_min_derivative,
)

G = 9.81
MASS = 4.34  # Lee 2010
INERTIA = np.diag([0.0820, 0.0845, 0.1377])
ARM, CTF = 0.315, 8.004e-4
PI = np.pi

RANDOM_SETS = [(seed, k) for seed, k in zip(range(5), (3, 4, 5, 6, 8))]


def _random_waypoints(seed, k):
    return np.random.default_rng(seed).uniform(-3.0, 3.0, size=(k, 3))


def _deriv_scale(traj, n=6, samples=400):
    """max |d^q p/dt^q| over the trajectory for q = 0..n (per order)."""
    ts = np.linspace(0.0, traj.T, samples)
    return np.max([np.abs(traj.derivatives(t, n)).max(axis=1) for t in ts], axis=0)


def _quadrature_snap_cost(traj):
    """int ||snap||^2 dt by 8-point Gauss-Legendre per segment (exact: the
    integrand is a degree-6 polynomial), independent of the cost matrix."""
    x, wq = np.polynomial.legendre.leggauss(8)
    tau, wq = 0.5 * (x + 1.0), 0.5 * wq
    total = 0.0
    for i in range(traj.n_segments):
        snaps = np.array([traj.eval_segment(i, tk, 4)[4] for tk in tau])
        total += traj.durations[i] * np.sum(wq[:, None] * snaps**2)
    return total


def _constraint_violation(traj, waypoints, n_cont=4):
    """(waypoint error, per-order max jump of derivatives 1..n_cont at knots)."""
    k = waypoints.shape[0]
    werr = max(np.abs(traj.eval_segment(i, 0.0, 0)[0] - waypoints[i]).max() for i in range(k - 1))
    werr = max(werr, np.abs(traj.eval_segment(k - 2, 1.0, 0)[0] - waypoints[-1]).max())
    jumps = np.zeros(n_cont + 1)
    for i in range(1, k - 1):
        left = traj.eval_segment(i - 1, 1.0, n_cont)
        right = traj.eval_segment(i, 0.0, n_cont)
        jumps = np.maximum(jumps, np.abs(left - right).max(axis=1))
    return werr, jumps


# --------------------------------------------------------------------------- #
# Minimum snap
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("seed,k", RANDOM_SETS)
def test_minsnap_hits_waypoints_and_is_continuous(seed, k):
    w = _random_waypoints(seed, k)
    traj = MinSnapTrajectory(w)
    scale = _deriv_scale(traj)
    werr, jumps = _constraint_violation(traj, w, n_cont=6)
    assert werr <= 1e-9 * scale[0]
    # the waypoints are reached at the breakpoints through the public __call__
    for i, t in enumerate(traj.times):
        assert np.allclose(traj(t)[0], w[i], rtol=0, atol=1e-9 * scale[0])
    assert np.all(jumps[1:5] <= 1e-9 * scale[1:5]), jumps / scale
    # imposed up to snap; 5th and 6th derivatives continuous by optimality
    assert np.all(jumps[5:7] <= 1e-7 * scale[5:7]), jumps / scale


def test_minsnap_derivatives_are_time_derivatives():
    """vel, acc, jerk, snap of __call__ are central differences of the order below
    (checks the 1/T_i^k scaling of the normalised time)."""
    w = _random_waypoints(7, 5)
    traj = MinSnapTrajectory(w, durations=[0.7, 2.1, 1.3, 3.0])
    scale = _deriv_scale(traj, 5)
    h = 1e-5
    for t in np.linspace(0.05, traj.T - 0.05, 23):
        dp, dm = traj.derivatives(t + h, 5), traj.derivatives(t - h, 5)
        d0 = np.array(traj(t))
        fd = (dp[:4] - dm[:4]) / (2 * h)
        # truncation h^2/6 |p^(q+2)|, rounding 1e-16 |p^(q)| / h
        tol = 1e-10 * scale[2:6] + 1e-10 * scale[0:4] + 1e-12
        assert np.all(np.abs(fd - d0[1:5]).max(axis=1) <= 10 * tol)


def test_minsnap_boundary_conditions_and_clamping():
    w = _random_waypoints(11, 4)
    start = np.array([[0.5, 0.0, -0.2], [0.1, 0.3, 0.0], [0.0, 0.0, 1.0]])
    end = np.array([[-0.3, 0.2, 0.1], [0.0, -0.4, 0.2], [0.5, 0.0, 0.0]])
    traj = MinSnapTrajectory(w, start=start, end=end)
    scale = _deriv_scale(traj)
    d0 = traj.derivatives(0.0, 3)
    dT = traj.derivatives(traj.T, 3)
    assert np.allclose(d0[1:], start, rtol=0, atol=1e-9 * scale[1:4, None])
    assert np.allclose(dT[1:], end, rtol=0, atol=1e-9 * scale[1:4, None])

    # default: rest to rest, and clamped at rest outside [0, T]
    rest = MinSnapTrajectory(w)
    sc = _deriv_scale(rest)
    for t in (0.0, rest.T):
        assert np.abs(rest.derivatives(t, 3)[1:]).max() <= 1e-9 * sc[1:4].max()
    before, after = rest(-1.0), rest(rest.T + 1.0)
    assert np.array_equal(before[0], w[0]) and np.allclose(after[0], w[-1], atol=1e-12)
    assert all(np.all(x == 0) for x in before[1:] + after[1:])

    # a free (NaN) end jerk: the natural boundary condition of the snap cost is
    # snap = 0 there (boundary term p'''' delta p''' of the first variation)
    free = start.copy()
    free[2] = np.nan
    tf = MinSnapTrajectory(w, start=free)
    assert np.allclose(tf.derivatives(0.0, 2)[1:], start[:2], atol=1e-9 * sc[1])
    assert np.abs(tf.derivatives(0.0, 4)[4]).max() <= 1e-8 * _deriv_scale(tf)[4]


@pytest.mark.parametrize("seed,k", RANDOM_SETS)
def test_minsnap_cost_below_naive_spline(seed, k):
    w = _random_waypoints(seed, k)
    traj = MinSnapTrajectory(w)
    naive = naive_spline(w, traj.durations)
    # same waypoints, same durations, same rest-to-rest boundary conditions
    _, naive_jumps = _constraint_violation(naive, w, n_cont=3)
    assert np.abs(naive(0.0)[1]).max() == 0 and np.abs(naive(naive.T)[1]).max() < 1e-12
    assert np.all(naive_jumps <= 1e-9 * _deriv_scale(naive, 3)[:4])
    c_ms, c_nv = traj.snap_cost(), naive.snap_cost()
    # the analytic costs agree with an independent quadrature
    assert c_ms == pytest.approx(_quadrature_snap_cost(traj), rel=1e-10)
    assert c_nv == pytest.approx(_quadrature_snap_cost(naive), rel=1e-10)
    assert c_ms < 0.9 * c_nv, (c_ms, c_nv)


@pytest.mark.parametrize("seed,k", RANDOM_SETS[:3])
def test_minsnap_kkt_solution_is_optimal(seed, k):
    """Perturbations in the null space of the constraints never lower the cost."""
    w = _random_waypoints(seed, k)
    T = allocate_times(w)
    coeffs, systems = solve_min_derivative(w, T, return_system=True)
    traj = PiecewisePolynomial(coeffs, T)
    n = k - 1
    rng = np.random.default_rng(100 + seed)
    base_cost = traj.snap_cost()
    sc = _deriv_scale(traj)
    for axis, (H, A, b) in enumerate(systems):
        c = coeffs[:, :, axis].ravel()
        assert np.allclose(A @ c, b, atol=1e-10 * np.abs(b).max())
        _, sv, Vt = np.linalg.svd(A)
        rank = int(np.sum(sv > 1e-10 * sv[0]))
        N = Vt[rank:].T
        # 8n unknowns, 2n + 4(n-1) + 6 independent equalities
        assert rank == A.shape[0] == 6 * n + 2 and N.shape[1] == 2 * n - 2
        # first-order optimality: the projected gradient vanishes
        grad = N.T @ (H @ c)
        assert np.linalg.norm(grad) <= 1e-9 * np.linalg.norm(H, 2) * np.linalg.norm(c)
        for _ in range(6):
            z = N @ rng.normal(size=N.shape[1])
            for eps in (1e-3, 1e-1, 1.0):
                pert = coeffs.copy()
                pert[:, :, axis] += eps * z.reshape(n, -1)
                ptraj = PiecewisePolynomial(pert, T)
                # the perturbation stays feasible (checked by evaluation) ...
                werr, jumps = _constraint_violation(ptraj, w, n_cont=4)
                assert werr <= 1e-9 * sc[0] * max(1.0, eps * np.abs(z).max())
                # ... and costs more, by the predicted quadratic amount (the
                # difference of two costs carries ~1e-12 relative rounding)
                dc = ptraj.snap_cost() - base_cost
                expected = 0.5 * eps**2 * z @ H @ z
                assert dc > 0
                assert dc == pytest.approx(expected, rel=1e-6, abs=1e-10 * base_cost)


def test_minsnap_yaw_and_time_allocation():
    w = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 0.1], [0.0, 0.0, -1.0]])
    # T_i = max(dist / v_avg, min_duration)
    T = allocate_times(w, avg_speed=2.0, min_duration=0.5)
    assert np.allclose(T, [2.5, 0.5, np.sqrt(26.21) / 2.0])
    psi = np.array([0.0, 1.0, -0.5, 2.0])
    traj = MinSnapTrajectory(w, avg_speed=2.0, yaw=psi)
    assert np.allclose(traj.durations, T) and traj.T == pytest.approx(T.sum())
    for i, t in enumerate(traj.times):
        assert traj.yaw(t)[0] == pytest.approx(psi[i], abs=1e-9)
    assert np.allclose(traj.yaw(0.0)[1:], 0, atol=1e-9) and np.allclose(
        traj.yaw(traj.T)[1:], 0, atol=1e-9
    )
    h = 1e-5
    for t in np.linspace(0.1, traj.T - 0.1, 17):
        p, pd, pdd = traj.yaw(t)
        assert (traj.yaw(t + h)[0] - traj.yaw(t - h)[0]) / (2 * h) == pytest.approx(pd, abs=1e-6)
        assert (traj.yaw(t + h)[1] - traj.yaw(t - h)[1]) / (2 * h) == pytest.approx(pdd, abs=1e-5)
    # without yaw: psi = 0
    assert MinSnapTrajectory(w).yaw(0.3) == (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- #
# Flatness
# --------------------------------------------------------------------------- #
def _helix(t):
    """Lee 2010: x_d = (0.4t, 0.4 sin pi t, 0.6 cos pi t), psi = pi t."""
    p = np.array([0.4 * t, 0.4 * np.sin(PI * t), 0.6 * np.cos(PI * t)])
    v = np.array([0.4, 0.4 * PI * np.cos(PI * t), -0.6 * PI * np.sin(PI * t)])
    a = np.array([0.0, -0.4 * PI**2 * np.sin(PI * t), -0.6 * PI**2 * np.cos(PI * t)])
    j = np.array([0.0, -0.4 * PI**3 * np.cos(PI * t), 0.6 * PI**3 * np.sin(PI * t)])
    s = np.array([0.0, 0.4 * PI**4 * np.sin(PI * t), 0.6 * PI**4 * np.cos(PI * t)])
    return p, v, a, j, s, PI * t, PI, 0.0


_MS = MinSnapTrajectory(
    np.array([[0.0, 0.0, 0.0], [1.5, -1.0, -0.8], [2.5, 1.0, -1.2], [1.0, 2.0, 0.0]]),
    yaw=[0.0, 1.2, -0.4, 0.5],
    avg_speed=1.5,
)


def _minsnap_ref(t):
    p, v, a, j, s = _MS(t)
    return (p, v, a, j, s) + _MS.yaw(t)


def _state(ref, t):
    _, _, a, j, s, psi, psid, psidd = ref(t)
    return flat_to_state(a, j, s, psi, psid, psidd, MASS, INERTIA, G)


@pytest.mark.parametrize("ref,T", [(_helix, 2.0), (_minsnap_ref, _MS.T)], ids=["helix", "minsnap"])
def test_flatness_rates_match_finite_differences(ref, T):
    h = 1e-5
    for t in np.linspace(0.05, T - 0.05, 25):
        st = _state(ref, t)
        sp, sm = _state(ref, t + h), _state(ref, t - h)
        W_fd = st.R.T @ (sp.R - sm.R) / (2 * h)  # = hat(Omega) to O(h^2)
        assert np.abs(W_fd - hat(st.Omega)).max() <= 1e-7
        assert np.abs((sp.Omega - sm.Omega) / (2 * h) - st.Omega_dot).max() <= 1e-6
        assert np.allclose(
            st.M,
            INERTIA @ st.Omega_dot + np.cross(st.Omega, INERTIA @ st.Omega),
            rtol=0,
            atol=1e-12,
        )


@pytest.mark.parametrize("ref,T", [(_helix, 2.0), (_minsnap_ref, _MS.T)], ids=["helix", "minsnap"])
def test_flatness_attitude_and_thrust(ref, T):
    for t in np.linspace(0.0, T, 31):
        _, _, a, j, s, psi, psid, psidd = ref(t)
        f, R, Om, Omd, M = flat_to_state(a, j, s, psi, psid, psidd, MASS, INERTIA, G)
        assert np.abs(R.T @ R - np.eye(3)).max() <= 1e-13
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-13)
        # (51) with v_dot = a: f R e3 = m (g e3 - a), to rounding
        assert np.allclose(f * R @ E3, MASS * (G * E3 - a), rtol=0, atol=1e-12 * MASS * G)
        # Lee's R_d: b1 is b1d projected onto the plane normal to b3
        b1d = np.array([np.cos(psi), np.sin(psi), 0.0])
        proj = b1d - (b1d @ R[:, 2]) * R[:, 2]
        assert np.allclose(R[:, 0], proj / np.linalg.norm(proj), atol=1e-13)
        # diagonal inertia given as a vector: same moments
        M2 = flat_to_state(a, j, s, psi, psid, psidd, MASS, np.diag(INERTIA), G).M
        assert np.allclose(M, M2, rtol=0, atol=1e-14)


def test_flatness_closed_form_cases():
    # hover with a yaw spin: R = Rz(psi), Omega = psi_d e3, Omega_dot = psi_dd e3
    psi, psid, psidd = 0.3, 2.0, -1.5
    f, R, Om, Omd, M = flat_to_state(
        np.zeros(3), np.zeros(3), np.zeros(3), psi, psid, psidd, MASS, INERTIA, G
    )
    c, s = np.cos(psi), np.sin(psi)
    assert f == pytest.approx(MASS * G, rel=1e-15)
    assert np.allclose(R, [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-15)
    assert np.allclose(Om, [0, 0, psid], atol=1e-14) and np.allclose(Omd, [0, 0, psidd], atol=1e-14)
    assert np.allclose(M, [0, 0, INERTIA[2, 2] * psidd], atol=1e-14)
    # constant horizontal acceleration a = (a, 0, 0), psi = 0: pitch by atan(a/g)
    ax = 3.0
    f, R, Om, Omd, M = flat_to_state(
        [ax, 0, 0], np.zeros(3), np.zeros(3), 0.0, 0.0, 0.0, MASS, INERTIA, G
    )
    assert f == pytest.approx(MASS * np.hypot(ax, G))
    assert np.allclose(R[:, 2], np.array([-ax, 0, G]) / np.hypot(ax, G))
    assert np.allclose(Om, 0) and np.allclose(M, 0)
    with pytest.raises(ValueError):
        flat_to_state([0, 0, G], np.zeros(3), np.zeros(3), 0.0, 0.0, 0.0, MASS, INERTIA, G)
    v = np.array([0.3, -1.2, 2.0])
    assert np.allclose(vee(hat(v)), v) and np.allclose(
        hat(v) @ [1.0, 2.0, 3.0], np.cross(v, [1.0, 2.0, 3.0])
    )


def _rk4_open_loop(ref, T, dt):
    """Integrate (51)-(52) with the feed-forward of flat_to_state; return the max
    position error to the reference and the final attitude error."""
    Jinv = np.linalg.inv(INERTIA)

    def rhs(t, x):
        v, R, W = x[3:6], x[6:15].reshape(3, 3), x[15:]
        st = _state(ref, t)
        return np.concatenate(
            [
                v,
                G * E3 - st.f * R @ E3 / MASS,
                (R @ hat(W)).ravel(),
                Jinv @ (st.M - np.cross(W, INERTIA @ W)),
            ]
        )

    p, v = ref(0.0)[:2]
    st = _state(ref, 0.0)
    x = np.concatenate([p, v, st.R.ravel(), st.Omega])
    nsteps = int(round(T / dt))
    err = 0.0
    for i in range(nsteps):
        t = i * dt
        k1 = rhs(t, x)
        k2 = rhs(t + dt / 2, x + dt / 2 * k1)
        k3 = rhs(t + dt / 2, x + dt / 2 * k2)
        k4 = rhs(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        err = max(err, np.abs(x[:3] - ref((i + 1) * dt)[0]).max())
    R_err = np.abs(x[6:15].reshape(3, 3) - _state(ref, nsteps * dt).R).max()
    return err, R_err


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_open_loop_round_trip_helix():
    e1, r1 = _rk4_open_loop(_helix, 2.0, 0.01)
    e2, r2 = _rk4_open_loop(_helix, 2.0, 0.005)
    # measured: 1.98e-7 m and 1.22e-8 m; attitude 1.5e-7 and 9.3e-9
    assert 12.0 <= e1 / e2 <= 20.0, (e1, e2)
    assert e2 <= 5e-8 and r2 <= 5e-8, (e2, r2)


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_open_loop_round_trip_minsnap():
    T = 3.0  # through the two interior knots (t = 1.31 s, 2.83 s) of the reference
    assert _MS.times[2] < T
    e1, _ = _rk4_open_loop(_minsnap_ref, T, 0.02)
    e2, r2 = _rk4_open_loop(_minsnap_ref, T, 0.01)
    # 4th order here too (the feed-forward M(t) is C^2 at the knots: the
    # optimum is C^6 and M involves the snap). Measured over 3 s: 5.71e-6 m
    # (dt = 0.02) and 3.58e-7 m (dt = 0.01), ratio 16.0; attitude 3.0e-8.
    assert 12.0 <= e1 / e2 <= 20.0, (e1, e2)
    assert e2 <= 1.5e-6 and r2 <= 1.5e-7, (e2, r2)


# --------------------------------------------------------------------------- #
# Rotor allocation (53)
# --------------------------------------------------------------------------- #
def test_allocation_matrix_from_geometry_and_inverse():
    d, c = ARM, CTF
    A = thrust_allocation(d, c)
    # derive (53): rotor i at r_i pushes F_i = -f_i b3, moment r_i x F_i plus the
    # reaction torque (-1)^i c f_i about b3
    r = [np.array([d, 0, 0]), np.array([0, d, 0]), np.array([-d, 0, 0]), np.array([0, -d, 0])]
    for i in range(4):
        col = np.concatenate([[1.0], np.cross(r[i], -E3) + (-1) ** (i + 1) * c * E3])
        assert np.allclose(A[:, i], col, rtol=0, atol=1e-15)
    Ainv = allocation_inverse(d, c)
    assert np.allclose(A @ Ainv, np.eye(4), atol=1e-12) and np.allclose(
        Ainv @ A, np.eye(4), atol=1e-12
    )
    assert np.allclose(Ainv, np.linalg.inv(A), rtol=1e-12, atol=1e-12 * np.abs(Ainv).max())
    rng = np.random.default_rng(3)
    for _ in range(20):
        f, M = rng.uniform(0, 80), rng.normal(size=3)
        fi = rotor_thrusts(f, M, d, c)
        f2, M2 = wrench_from_thrusts(fi, d, c)
        assert f2 == pytest.approx(f, rel=1e-13) and np.allclose(M2, M, rtol=0, atol=1e-12)
    assert np.allclose(rotor_thrusts(MASS * G, np.zeros(3), d, c), MASS * G / 4)


# --- the round trip through MuJoCo ------------------------------------------------


@pytest.mark.parametrize("task", ["helix", "figure8"])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_flatness_feedforward_flies_the_mujoco_vehicle_open_loop(task):
    """Flat outputs -> (R_d, Omega_d, f, M) -> rotor thrusts (inverse of (53))
    applied open loop to the MuJoCo vehicle, started on the trajectory's
    state: it follows the reference over 0.5 s. The only error is the
    zero-order hold of the input over each step (first order in the step),
    growing open loop: so the drift must halve when the step halves (ratio in
    [1.7, 2.3]) and stay small against the path (< 2 mm at 1 kHz while the
    vehicle moves ~0.5 m). A feed-forward with the moment's sign flipped
    drifts by orders of magnitude more."""
    import gymnasium as gym

    from ctrlgym.envs.multirotor.model import vehicle_parameters

    def fly(sign, dt):
        env = gym.make(
            "ctrlgym/Quadrotor-v0",
            task=task,
            vehicle="lee2010",
            sim_dt=dt,
            action_dt=dt,
            episode_seconds=0.5,
        ).unwrapped
        par = vehicle_parameters(env.model)
        env.reset(seed=0)
        ref = env.reference
        p, v, a, j, s = ref(0.0)
        fs = flat_to_state(a, j, s, *ref.yaw(0.0), par["m"], par["J"])
        env.reset(seed=0, options={"p": p, "v": v, "R": fs.R, "omega": fs.Omega})
        worst = 0.0
        for k in range(int(round(0.5 / dt))):
            t = k * dt
            fs = flat_to_state(*ref(t)[2:], *ref.yaw(t), par["m"], par["J"])
            u = rotor_thrusts(fs.f, sign * fs.M, par["d"], par["c"])
            _, _, term, _, info = env.step(u)
            assert not term
            worst = max(worst, info["pos_error"])
        return worst

    coarse, fine = fly(+1.0, 0.001), fly(+1.0, 0.0005)
    assert coarse < 2e-3
    assert 1.7 < coarse / fine < 2.3
    assert fly(-1.0, 0.001) > 20 * coarse

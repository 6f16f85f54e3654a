"""Numerical proofs of the redundant arm's rigid-body theory (docs/theory.md §2).

1. MuJoCo's M(q), C(q, qd) qd, g(q), end-effector x, J and J_dot of the planar
   2-link arm equal independent closed forms (tests/closed_form_arm.py).
2. The null-space identities of ``ctrlgym.envs.arm.dynamics`` (docs/theory.md (7)-(25)).
3. The built-in task-space controller gives x_dd = u exactly; the in-loop
   controller equals the dense reference, also where the singularity damping
   is active, and the regularised Lambda stays bounded.
4. ``task_space.physics_step`` is bit-identical to qfrc_applied + mj_step.
5. Through the env: tau_null moves the task only by the zero-order-hold error
   of the torque held over one RK4 step, and a controller without the
   projector N^T fails the same check by far.

Tolerances. EPS is the float64 unit round-off (2.2e-16). A backward-stable
evaluation of a short expression has error <= k * EPS * (sum of |terms|)
with k of the order of its number of operations; a computation that solves
with M or inverts J M^-1 J^T (etc.) has relative error <= c(n) * EPS * kappa
with kappa built from the condition numbers involved (multiplied along a
chain solve -> invert, added across independent steps) and c(n) a modest
polynomial of the dimension. We take c = 64 for n <= 5 (measured values are
below 1 EPS * kappa; see each test's printout). Each test also checks a
deliberately wrong variant (wrong model, projector bypassed, kinematic
instead of dynamically consistent inverse, no damping) against the same
tolerance, to show that it can fail; test 4 compares with ==.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import closed_form_arm as cf
import gymnasium as gym
import mujoco
import numpy as np
import pytest

import ctrlgym  # noqa: F401  (registers the envs)
from ctrlgym.envs.arm import dynamics
from ctrlgym.envs.arm.model import build_arm_xml
from ctrlgym.envs.arm.task_space import (
    TaskGains,
    TaskSpaceController,
    physics_step,
    singular_damping,
    task_space_torque,
)

EPS = np.finfo(float).eps
C_STABLE = 64.0  # c(n) of the module docstring
STAGE_VEL = mujoco.mjtStage.mjSTAGE_VEL
N_STATES = 50

# Closed forms vs MuJoCo: both evaluate O(10)-term expressions (MuJoCo through
# its 2-body recursions, ~100 flops per entry), so the round-off relative to
# the magnitude of the terms is <= ~100 EPS = 2.2e-14. 1e-12 (~4500 EPS) is a
# 45x headroom on that a-priori bound (measured: <= 4 EPS) and 1000x tighter
# than the 1e-9 the brief allows; any modelling difference (COM at l instead
# of l/2, a missing parallel-axis term, a sign) is an O(1) relative error.
CF_RTOL = 1e-12


def _build(lengths, masses, gravity=False, target=(1.0, 0.0), m=1):
    xml = build_arm_xml(tuple(lengths), tuple(masses), gravity, 0.001, tuple(target), m == 2)
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model), model.site("ee").id, xml


def _read(model, data, sid, m):
    """M, h, J (m rows), J_dot (m rows), x (m) at the current state."""
    M = dynamics.mass_matrix(model, data)
    J = dynamics.site_jacobian(model, data, sid)[:m].copy()
    Jd = dynamics.site_jacobian_dot(model, data, sid)[:m].copy()
    return M, data.qfrc_bias.copy(), J, Jd, data.site_xpos[sid, :m].copy()


def _random_arm(rng, n):
    return tuple(rng.uniform(0.5, 1.5, n)), tuple(rng.uniform(0.5, 3.0, n))


def _n2(a):
    return float(np.linalg.norm(np.atleast_2d(a), 2))


# --- 1. closed-form 2-link arm ---------------------------------------------

ARMS_2 = [((1.5, 1.5), (1.0, 1.0)), ((0.7, 1.3), (1.0, 2.5))]


@pytest.mark.parametrize("gravity", [False, True], ids=["horizontal", "vertical"])
@pytest.mark.parametrize("lengths,masses", ARMS_2, ids=["l1.5-1.5", "l0.7-1.3_m1-2.5"])
def test_two_link_matches_closed_form(lengths, masses, gravity):
    model, data, sid, _ = _build(lengths, masses, gravity)
    rng = np.random.default_rng(1)
    reach = sum(lengths)
    worst = dict.fromkeys(("M", "bias", "g", "x", "J", "Jdot", "Jdot_qd"), 0.0)
    for _ in range(N_STATES):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-5.0, 5.0, 2)
        dynamics.set_state(model, data, q, qd)
        M = dynamics.mass_matrix(model, data)
        M_cf, M_mag = cf.mass_matrix(q, lengths, masses)
        worst["M"] = max(worst["M"], np.max(np.abs(M - M_cf) / M_mag))

        # h = C qd + g. MuJoCo's RNE forms body accelerations ~ l qd^2 and
        # forces ~ m l^2 qd^2 that cancel down to m2 l1 l2/2 sin(q2) qd^2, so
        # the round-off scale is max|M| |qd|^2 (plus the gravity terms).
        c, _ = cf.coriolis(q, qd, lengths, masses)
        g, g_mag = cf.gravity(q, lengths, masses) if gravity else (np.zeros(2), np.zeros(2))
        scale = M_mag.max() * float(qd @ qd) + g_mag.max()
        worst["bias"] = max(worst["bias"], np.max(np.abs(data.qfrc_bias - (c + g))) / scale)

        J = dynamics.site_jacobian(model, data, sid)
        Jd = dynamics.site_jacobian_dot(model, data, sid)
        x = data.site_xpos[sid]
        vel_scale = reach * float(np.abs(qd).sum())
        worst["x"] = max(
            worst["x"],
            np.max(np.abs(x[:2] - cf.ee_position(q, lengths))) / reach,
            abs(x[2]) / reach,
        )
        worst["J"] = max(
            worst["J"],
            np.max(np.abs(J[:2] - cf.ee_jacobian(q, lengths))) / reach,
            np.max(np.abs(J[2])) / reach,
        )
        worst["Jdot"] = max(
            worst["Jdot"],
            np.max(np.abs(Jd[:2] - cf.ee_jacobian_dot(q, qd, lengths))) / vel_scale,
            np.max(np.abs(Jd[2])) / vel_scale,
        )
        a_cf, a_mag = cf.ee_jacobian_dot_qd(q, qd, lengths)
        worst["Jdot_qd"] = max(worst["Jdot_qd"], np.max(np.abs(Jd[:2] @ qd - a_cf) / a_mag))

        if gravity:  # g(q) alone: the bias at rest
            dynamics.set_state(model, data, q, np.zeros(2))
            worst["g"] = max(worst["g"], np.max(np.abs(data.qfrc_bias - g)) / g_mag.max())
    # control: the same arm with the links as point masses at their centres
    # (rod inertia I_i forgotten) is off by O(1e-1), far above CF_RTOL
    i1, i2 = (mi * li**2 / 12 for mi, li in zip(masses, lengths))
    M_point = M_cf - np.array([[i1 + i2, i2], [i2, i2]])
    wrong = np.max(np.abs(M - M_point) / M_mag)
    print(
        f"closed form {lengths} {masses} gravity={gravity}: max rel err",
        {k: f"{v:.2e}" for k, v in worst.items()},
        f"point-mass model {wrong:.2e}",
    )
    for key, err in worst.items():
        assert err <= CF_RTOL, (key, err)
    assert wrong > 1e6 * CF_RTOL


def _with_link_inertia(xml, fn):
    """The MJCF with each link's diaginertia (Ixx, Iyy, Izz) replaced by fn(...)."""
    root = ET.fromstring(xml)
    for inertial in root.iter("inertial"):
        d = [float(v) for v in inertial.get("diaginertia").split()]
        inertial.set("diaginertia", " ".join(repr(v) for v in fn(*d)))
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def test_link_axial_inertia_never_contributes():
    """The token I_xx = 1e-6 I_zz of the MJCF plays no role for z-axis joints:
    with I_xx -> 0 or I_xx = 2 I_zz (the extremes the triangle inequality
    allows for I_yy = I_zz) M and h are unchanged to round-off, while a
    1e-6 relative change of I_zz is seen at once (the check can fail)."""
    lengths, masses = (0.7, 1.3), (1.0, 2.5)
    model, data, sid, xml = _build(lengths, masses, gravity=True)
    i_zz = np.array(masses) * np.array(lengths) ** 2 / 12
    np.testing.assert_array_equal(model.body_inertia[2:, 2], i_zz)
    np.testing.assert_allclose(model.body_inertia[2:, 0], 1e-6 * i_zz, rtol=1e-15)
    variants = {
        # MuJoCo refuses I_xx = 0 (< mjMINVAL): 1e-12 I_zz is the practical zero
        "Ixx=1e-12Izz": _with_link_inertia(xml, lambda ix, iy, iz: (1e-12 * iz, iy, iz)),
        "Ixx=2Izz": _with_link_inertia(xml, lambda ix, iy, iz: (2 * iz, iy, iz)),
        "Izz*(1+1e-6)": _with_link_inertia(
            xml, lambda ix, iy, iz: (ix, iy * (1 + 1e-6), iz * (1 + 1e-6))
        ),
    }
    rng = np.random.default_rng(2)
    worst = dict.fromkeys(variants, 0.0)
    for _ in range(N_STATES):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2)
        dynamics.set_state(model, data, q, qd)
        M0, h0 = dynamics.mass_matrix(model, data), data.qfrc_bias.copy()
        for name, mv in variants.items():
            dv = mujoco.MjData(mv)
            dynamics.set_state(mv, dv, q, qd)
            err = max(
                np.abs(dynamics.mass_matrix(mv, dv) - M0).max() / np.abs(M0).max(),
                np.abs(dv.qfrc_bias - h0).max() / (np.abs(M0).max() * (1 + qd @ qd) + 50),
            )
            worst[name] = max(worst[name], err)
    print("axial inertia: max rel change", worst)
    # round-off of the same ~100-flop recursions: <= 100 EPS
    assert worst["Ixx=1e-12Izz"] <= 100 * EPS and worst["Ixx=2Izz"] <= 100 * EPS
    # I_zz does enter M (an I_zz change of 1e-6 gives ~1e-7 relative in M)
    assert worst["Izz*(1+1e-6)"] > 1e-8


# --- 2. null-space identities ----------------------------------------------


# (3, 2) in addition: the only case of the cofactor branch of nullspace_basis
# with m > 1 (n - m = 1, minors of J)
@pytest.mark.parametrize("n,m", [(2, 1), (3, 1), (3, 2), (4, 2), (5, 2)])
def test_nullspace_identities(n, m):
    rng = np.random.default_rng(10 * n + m)
    lengths, masses = _random_arm(rng, n)
    model, data, sid, _ = _build(lengths, masses, gravity=False, m=m)
    k = n - m
    worst: dict[str, float] = {}
    wrong, kap_max = [], 0.0
    done = 0
    while done < N_STATES:
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n)
        dynamics.set_state(model, data, q, qd)
        M, _, J, _, _ = _read(model, data, sid, m)
        if dynamics.manipulability(J) < 1e-2:  # the identities are about regular points
            continue
        done += 1
        Lam = dynamics.task_inertia(J, M)
        Jbar = dynamics.dynamically_consistent_inverse(J, M)
        NT = dynamics.nullspace_projector_T(J, M)
        Z, Zbar, Lam_n = dynamics.null_coordinates(J, M)
        assert Z.shape == (k, n) and np.linalg.matrix_rank(Z) == k
        Minv = np.linalg.inv(M)
        # kappa: Lambda = (J M^-1 J^T)^-1 carries the error of the solve with M
        # amplified by its inversion, cond(M) cond(Lambda); Z_bar adds the
        # solve with Lambda_n = Z M Z^T (formed directly): errors add
        kap = np.linalg.cond(M) * np.linalg.cond(Lam)
        kap_n = kap + np.linalg.cond(Lam_n)
        kap_max = max(kap_max, kap_n)
        P = np.hstack([Jbar, Z.T])  # q_d = P [x_d; n_d]
        Q = np.vstack([J, Zbar])  # [x_d; n_d] = Q q_d
        blk = np.zeros((n, n))
        blk[:m, :m], blk[m:, m:] = Lam, Lam_n

        def rel(err, scale, kappa):
            return float(np.abs(err).max()) / scale / kappa

        e = {
            "J Z^T = 0": rel(J @ Z.T, _n2(J) * _n2(Z), 1.0),
            "J M^-1 N^T = 0": rel(J @ Minv @ NT, _n2(J) * _n2(Minv) * _n2(NT), kap),
            "N^T Zbar^T = Zbar^T": rel(NT @ Zbar.T - Zbar.T, _n2(NT) * _n2(Zbar), kap_n),
            "Jbar^T M Z^T = 0": rel(Jbar.T @ M @ Z.T, _n2(Jbar) * _n2(M) * _n2(Z), kap),
            "P^T M P = blockdiag": rel(P.T @ M @ P - blk, _n2(P) ** 2 * _n2(M), kap_n),
            "[J;Zbar][Jbar Z^T] = I": rel(Q @ P - np.eye(n), _n2(Q) * _n2(P), kap_n),
        }
        # null-space kinetic energy with Z' = T Z (own computation of Zbar', Lambda_n')
        T = rng.normal(size=(k, k))
        while np.linalg.cond(T) > 10:
            T = rng.normal(size=(k, k))
        Z2 = T @ Z
        Lam_n2 = Z2 @ M @ Z2.T
        Zbar2 = np.linalg.solve(Lam_n2, Z2 @ M)
        nd, nd2 = Zbar @ qd, Zbar2 @ qd
        E, E2 = 0.5 * nd @ Lam_n @ nd, 0.5 * nd2 @ Lam_n2 @ nd2
        KE, xd = 0.5 * qd @ M @ qd, J @ qd
        e["null energy invariant under Z -> T Z"] = (
            abs(E - E2) / KE / (kap_n * np.linalg.cond(T) ** 2)
        )
        e["KE = task + null energy"] = abs(E + 0.5 * xd @ Lam @ xd - KE) / KE / kap_n
        for key, v in e.items():
            worst[key] = max(worst.get(key, 0.0), v / EPS)
        # control: the kinematic (W = I) inverse J^+ instead of J_bar
        NT_kin = np.eye(n) - J.T @ np.linalg.pinv(J).T
        wrong.append(rel(J @ Minv @ NT_kin, _n2(J) * _n2(Minv) * _n2(NT_kin), kap) / EPS)
    print(
        f"identities n={n} m={m}: max err / (EPS kappa)",
        {key: round(v, 3) for key, v in worst.items()},
        f"wrong projector min {min(wrong):.3g}, median {np.median(wrong):.3g}, "
        f"max kappa {kap_max:.3g}",
    )
    for key, v in worst.items():
        assert v <= C_STABLE, (key, v)
    assert min(wrong) > C_STABLE and np.median(wrong) > 1e6 * C_STABLE


# --- 3. closed loop --------------------------------------------------------

LOOP_CASES = [(2, 1, False), (2, 1, True), (3, 1, True), (3, 2, False), (4, 2, False), (5, 2, True)]
W0, DAMP = 0.05, 0.1  # env defaults: singularity_threshold [m^m], damping_max [1/kg]
GAINS = TaskGains(kp=73.0, kd=11.0)  # non-default, so that using the gains is tested


def _loop_setup(n, m, gravity, seed):
    rng = np.random.default_rng(seed)
    lengths, masses = _random_arm(rng, n)
    target = np.array([0.4, 0.2]) * sum(lengths)
    model, data, sid, _ = _build(lengths, masses, gravity, target, m)
    ctrl = TaskSpaceController(model, data, sid, m, GAINS, target, W0, DAMP)
    return rng, model, data, sid, ctrl, target[:m]


def _task_law(x, J, qd, target):
    return GAINS.kp * (target - x) - GAINS.kd * (J @ qd)


def _xdd(model, data, J, Jd, qd):
    mujoco.mj_forwardSkip(model, data, STAGE_VEL, 0)
    return J @ data.qacc + Jd @ qd


@pytest.mark.parametrize("n,m,gravity", LOOP_CASES)
def test_closed_loop_task_acceleration_is_u(n, m, gravity):
    rng, model, data, sid, ctrl, target = _loop_setup(n, m, gravity, 100 * n + m)
    worst, wrong, done = 0.0, [], 0
    while done < N_STATES:
        q, qd, tn = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n), rng.uniform(-10, 10, n)
        dynamics.set_state(model, data, q, qd)
        M, h, J, Jd, x = _read(model, data, sid, m)
        if dynamics.manipulability(J) < W0:  # no damping: x_dd = u exactly
            continue
        done += 1
        ctrl.apply(tn)
        tau = data.qfrc_applied.copy()
        u = _task_law(x, J, qd, target)
        xdd = _xdd(model, data, J, Jd, qd)
        # x_dd = J M^-1 (tau - h) + J_dot qd: the round-off scale is that of the
        # terms, relative error ~ EPS cond(M) (the solve with M)
        scale = (
            _n2(J) * _n2(np.linalg.inv(M)) * (np.linalg.norm(tau) + np.linalg.norm(h))
            + np.linalg.norm(Jd @ qd)
            + np.linalg.norm(u)
        )
        kap = np.linalg.cond(M)
        worst = max(worst, np.abs(xdd - u).max() / scale / kap / EPS)
        # control: tau_null added without the projector N^T
        ctrl.apply(np.zeros(n))
        data.qfrc_applied[:] += tn
        xdd_wrong = _xdd(model, data, J, Jd, qd)
        wrong.append(np.abs(xdd_wrong - u).max() / scale / kap / EPS)
    print(
        f"closed loop n={n} m={m} gravity={gravity}: max |xdd-u| / (EPS cond(M) scale) "
        f"{worst:.3g}; without N^T min {min(wrong):.3g}, median {np.median(wrong):.3g}"
    )
    assert worst <= C_STABLE
    # the wrong controller fails at every state (a random tau_null may happen to
    # lie almost in the null space at one state, hence min and median)
    assert min(wrong) > C_STABLE and np.median(wrong) > 1e6 * C_STABLE


SINGULAR_Q = {  # configurations where J (the m task rows) loses rank
    (2, 1): (0.0, 0.0),  # stretched along x: J_x = 0
    (3, 1): (0.0, np.pi, 0.0),  # folded on the x axis: J_x = 0
    (3, 2): (0.3, 0.0, 0.0),  # stretched: rank J = 1
    (4, 2): (0.3, 0.0, 0.0, 0.0),  # stretched: rank J = 1
    (5, 2): (0.3, 0.0, 0.0, np.pi, 0.0),  # stretched and folded: rank 1
}


def _compare_with_reference(model, data, sid, ctrl, target, m, q, qd, tn):
    """Relative error (/EPS kappa) of ctrl.apply vs task_space_torque, and lambda^2."""
    dynamics.set_state(model, data, q, qd)
    M, h, J, Jd, x = _read(model, data, sid, m)
    w = dynamics.manipulability(J)
    lam2 = singular_damping(w, W0, DAMP)
    ctrl.apply(tn)
    tau = data.qfrc_applied.copy()
    assert math.isclose(ctrl.manipulability, w, rel_tol=1e-12, abs_tol=1e-15)
    u = _task_law(x, J, qd, target)
    ref = task_space_torque(M, h, J, Jd @ qd, u, tn, lam2)
    G = J @ np.linalg.solve(M, J.T) + lam2 * np.eye(m)
    kap = np.linalg.cond(M) * np.linalg.cond(G)
    scale = np.linalg.norm(tn) + np.linalg.norm(ref - tn)
    return np.abs(tau - ref).max() / scale / kap / EPS, lam2


@pytest.mark.parametrize("n,m", [(2, 1), (3, 1), (3, 2), (4, 2), (5, 2)])
def test_inloop_controller_matches_dense_reference(n, m):
    rng, model, data, sid, ctrl, target = _loop_setup(n, m, True, 200 * n + m)
    worst_reg, worst_sing, lam2_seen = 0.0, 0.0, []
    for _ in range(N_STATES):  # random states (damping active where w < W0)
        q, qd, tn = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 2, n), rng.uniform(-10, 10, n)
        err, _ = _compare_with_reference(model, data, sid, ctrl, target, m, q, qd, tn)
        worst_reg = max(worst_reg, err)
    q_s = np.array(SINGULAR_Q[(n, m)])
    while len(lam2_seen) < 20:  # near-singular states: the damping is active
        q = q_s + rng.normal(0, 3e-3, n)
        qd, tn = rng.normal(0, 2, n), rng.uniform(-10, 10, n)
        err, lam2 = _compare_with_reference(model, data, sid, ctrl, target, m, q, qd, tn)
        if lam2 > 0:
            lam2_seen.append(lam2)
            worst_sing = max(worst_sing, err)
    print(
        f"in-loop vs dense n={n} m={m}: max err / (EPS kappa) regular {worst_reg:.3g}, "
        f"near-singular {worst_sing:.3g} (lambda^2 in [{min(lam2_seen):.3g}, {max(lam2_seen):.3g}])"
    )
    assert worst_reg <= C_STABLE and worst_sing <= C_STABLE
    # control: the reference without the damping differs near the singularity
    dynamics.set_state(model, data, q, qd)
    M, h, J, Jd, x = _read(model, data, sid, m)
    ctrl.apply(tn)
    undamped = task_space_torque(M, h, J, Jd @ qd, _task_law(x, J, qd, target), tn, 0.0)
    assert np.abs(data.qfrc_applied - undamped).max() > 1e-3 * np.abs(undamped).max()


@pytest.mark.parametrize("n,m", [(2, 1), (3, 1), (3, 2), (4, 2), (5, 2)])
def test_regularised_task_inertia_near_singularity(n, m):
    """Approaching a singularity, Lambda_d = (J M^-1 J^T + lambda^2 I)^-1 stays
    below B = max(1/damping_max, s_max(J)^(2(m-1)) l_max(M) / w0^2): from
    l_min(J M^-1 J^T) >= w^2 / (s_max(J)^(2(m-1)) l_max(M)) and lambda^2 =
    damping_max (1 - w^2/w0^2), 1/||Lambda_d|| is affine in w^2 between
    damping_max (w = 0) and >= w0^2 / (...) (w = w0). The undamped Lambda
    exceeds B by orders of magnitude there (the check can fail). The damped
    law gives the exact identity x_dd = u - lambda^2 F with F = Lambda_d (u -
    J_dot q_d + J M^-1 (h - tau_null)) the task force."""
    rng, model, data, sid, ctrl, target = _loop_setup(n, m, True, 300 * n + m)
    q_s = np.array(SINGULAR_Q[(n, m)])
    direction = rng.normal(size=n)
    worst_ratio, worst_id, undamped_max = 0.0, 0.0, 0.0
    for eps_q in [*np.logspace(-1, -12, 23), 0.0]:
        q = q_s + eps_q * direction
        qd, tn = rng.normal(0, 1, n), rng.uniform(-10, 10, n)
        dynamics.set_state(model, data, q, qd)
        M, h, J, Jd, x = _read(model, data, sid, m)
        w = dynamics.manipulability(J)
        lam2 = singular_damping(w, W0, DAMP)
        Lam_d = dynamics.task_inertia(J, M, lam2)
        s_max, l_max = _n2(J), float(np.linalg.eigvalsh(M)[-1])
        bound = max(1.0 / DAMP, s_max ** (2 * (m - 1)) * l_max / W0**2)
        assert np.all(np.isfinite(Lam_d))
        worst_ratio = max(worst_ratio, _n2(Lam_d) / bound)
        ctrl.apply(tn)
        tau = data.qfrc_applied.copy()
        assert np.all(np.isfinite(tau))
        u = _task_law(x, J, qd, target)
        F = Lam_d @ (u - Jd @ qd + J @ np.linalg.solve(M, h - tn))
        xdd = _xdd(model, data, J, Jd, qd)
        G = J @ np.linalg.solve(M, J.T) + lam2 * np.eye(m)
        kap = np.linalg.cond(M) * np.linalg.cond(G)
        scale = (
            _n2(J) * _n2(np.linalg.inv(M)) * (np.linalg.norm(tau) + np.linalg.norm(h))
            + np.linalg.norm(Jd @ qd)
            + np.linalg.norm(u)
            + lam2 * np.linalg.norm(F)
        )
        worst_id = max(worst_id, np.abs(xdd - (u - lam2 * F)).max() / scale / kap / EPS)
        if 1e-6 < w < 1e-3:  # near the singularity, but not at round-off distance
            G0 = J @ np.linalg.solve(M, J.T)
            undamped_max = max(undamped_max, 1.0 / np.linalg.eigvalsh(G0)[0] / bound)
    print(
        f"singularity n={n} m={m}: max ||Lambda_d||/B {worst_ratio:.3g}, damped identity "
        f"err / (EPS kappa) {worst_id:.3g}, undamped ||Lambda||/B max {undamped_max:.3g}"
    )
    assert worst_ratio <= 1.0 + 1e-9  # B is a strict bound; 1e-9: round-off of the norms
    assert worst_id <= C_STABLE
    # control: undamped, ||Lambda|| ~ 1/w^2 breaks the bound B by orders of
    # magnitude at w in (1e-6, 1e-3) (measured >= 6e5 B over 5 seeds)
    assert undamped_max > 1e3


# --- 4. physics_step == qfrc_applied + mj_step ------------------------------


@pytest.mark.parametrize("n,m,gravity", [(2, 1, False), (4, 2, True)])
def test_physics_step_bit_identical_to_mj_step(n, m, gravity):
    rng, model, dA, sid, ctrlA, target = _loop_setup(n, m, gravity, 400 * n + m)
    dB, dC = mujoco.MjData(model), mujoco.MjData(model)
    ctrlC = TaskSpaceController(model, dC, sid, m, GAINS, target, W0, DAMP)
    q0, qd0 = rng.uniform(-np.pi, np.pi, n), rng.normal(0, 1, n)
    for d in (dA, dB):
        dynamics.set_state(model, d, q0, qd0)
    for step in range(1000):
        tn = rng.uniform(-2, 2, n) - 1.0 * dA.qvel  # bounded, damped null torque
        # the torque, computed by a controller on a copy of B's state
        dynamics.set_state(model, dC, dB.qpos, dB.qvel)
        ctrlC.apply(tn)
        tau = dC.qfrc_applied.copy()
        dB.qfrc_applied[:] = tau
        mujoco.mj_step(model, dB)
        physics_step(model, dA, ctrlA, tn)
        assert np.array_equal(dA.qfrc_applied, tau), step
        assert np.array_equal(dA.qpos, dB.qpos) and np.array_equal(dA.qvel, dB.qvel), step
        assert np.array_equal(dA.qacc, dB.qacc) and dA.time == dB.time, step
    assert np.all(np.isfinite(dA.qpos)) and np.all(np.isfinite(dA.qvel))
    assert abs(dA.time - 1.0) < 1e-12
    print(
        f"physics_step n={n} m={m}: 1000 steps bit-identical, final |qd| = {np.linalg.norm(dA.qvel):.3g}"
    )


# --- 5. through the env -----------------------------------------------------

ENV_CASES = {
    "n2_x_seed": dict(episode_seconds=2.0),
    "n4_xy": dict(
        episode_seconds=2.0,
        n_links=4,
        task="xy",
        link_lengths=(0.7, 1.3, 0.9, 0.6),
        link_masses=(1.0, 2.5, 0.8, 1.2),
        x_target=1.2,
        y_target=0.8,
        tau_max=5.0,
    ),
}


def _episode(kw, seed, policy, project=True):
    """One episode with the env's own model, data and controller, stepped like
    ``env.step`` (``physics_step`` n_substeps times per action). Returns the
    task x after every physics step, the defect d = x_dd - u at the end of
    every physics step (state after the step, torque held from its start),
    the state at every action boundary and the minimum manipulability.

    project=False: the wrong controller, tau_null added without N^T."""
    env = gym.make("ctrlgym/RedundantArm-v0", **kw)
    env.reset(seed=seed)
    U = env.unwrapped
    model, data, ctrl, sid, m, n = U.model, U.data, U._ctrl, U.site_id, U.m, U.n
    scratch = mujoco.MjData(model)
    J, Jd = np.zeros((3, n)), np.zeros((3, n))
    rng = np.random.default_rng(seed + 1)
    xs, ds, states, wmin = [data.site_xpos[sid, :m].copy()], [np.zeros(m)], [], np.inf
    for _ in range(U.max_steps):
        a = policy(rng, U)
        for _ in range(U.n_substeps):
            if project:
                physics_step(model, data, ctrl, a)
            else:
                mujoco.mj_fwdPosition(model, data)
                mujoco.mj_fwdVelocity(model, data)
                ctrl.apply(np.zeros(n))
                data.qfrc_applied[:] += a
                mujoco.mj_forwardSkip(model, data, STAGE_VEL, 0)
                mujoco.mj_RungeKutta(model, data, 4)
            wmin = min(wmin, ctrl.manipulability)
            scratch.qpos[:], scratch.qvel[:] = data.qpos, data.qvel
            scratch.qfrc_applied[:] = data.qfrc_applied
            mujoco.mj_forward(model, scratch)
            mujoco.mj_jacSite(model, scratch, J, None, sid)
            mujoco.mj_jacDot(
                model, scratch, Jd, None, scratch.site_xpos[sid], int(model.site_bodyid[sid])
            )
            x = scratch.site_xpos[sid, :m]
            u = U.gains.kp * (U.target[:m] - x) - U.gains.kd * (J[:m] @ scratch.qvel)
            ds.append(J[:m] @ scratch.qacc + Jd[:m] @ scratch.qvel - u)
            xs.append(x.copy())
        states.append((data.qpos.copy(), data.qvel.copy()))
    env.close()
    return np.array(xs), np.array(ds), states, wmin, U


def _random_policy(rng, U):
    return rng.uniform(-U.tau_max, U.tau_max, U.n)


def _zero_policy(rng, U):
    return np.zeros(U.n)


def _predicted_deviation(d1, d0, dt, kp):
    """x1 - x0 predicted from the defects: e'' + kd e' + kp e = d (exact for the
    PD task law), zero initial difference, so x1 - x0 = h * (d1 - d0) with
    h(t) = t exp(-w t) (critical damping, w = sqrt(kp)). Within a step the
    defect grows from 0 (x_dd = u holds at the step's start) about linearly:
    an impulse d_end dt / 2 at the ramp's centroid, dt / 3 before its end."""
    w = math.sqrt(kp)
    t = np.arange(len(d1)) * dt
    out = np.zeros_like(d1)
    for k in range(1, len(d1)):
        s = t[k:] - (t[k] - dt / 3)
        out[k:] += ((d1[k] - d0[k]) * dt / 2) * (s * np.exp(-w * s))[:, None]
    return out


@pytest.mark.parametrize("case", list(ENV_CASES))
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_env_null_torque_moves_task_only_by_hold_error(case):
    kw = ENV_CASES[case]
    seed = 3
    # the replica is the env's numpy path: same states as env.step at every
    # action boundary (the C loop agrees to rounding: tests/test_compiled.py)
    env = gym.make("ctrlgym/RedundantArm-v0", backend="numpy", **kw)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed + 1)
    x1, d1, states, wmin1, U = _episode(kw, seed, _random_policy)
    for qpos, qvel in states:
        env.step(_random_policy(rng, env.unwrapped))
        assert np.array_equal(env.unwrapped.data.qpos, qpos)
        assert np.array_equal(env.unwrapped.data.qvel, qvel)
    env.close()
    x0, d0, _, wmin0, _ = _episode(kw, seed, _zero_policy)
    kp, kd = U.gains.kp, U.gains.kd
    assert kd**2 == 4 * kp  # the env's default task law is critically damped
    # away from singularities (no damping), so x_dd = u exactly at each step start
    assert min(wmin0, wmin1) > U.singularity_threshold
    dev = np.abs(x1 - x0).max()
    # Derived bound: h >= 0 with integral 1/kp, so |x1 - x0| <= max|d1 - d0| / kp
    # (d's maximum over a step is its end value to first order in dt).
    bound = np.abs(d1 - d0).max() / kp
    pred = _predicted_deviation(d1, d0, U.sim_dt, kp)
    pred_err = np.abs(x1 - x0 - pred).max() / dev
    # First order in dt (zero-order hold): halving sim_dt halves the deviation.
    kw_half = dict(kw, sim_dt=U.sim_dt / 2)
    xh1, _, _, _, _ = _episode(kw_half, seed, _random_policy)
    xh0, _, _, _, _ = _episode(kw_half, seed, _zero_policy)
    ratio = dev / np.abs(xh1 - xh0).max()
    # control: the same actions added without the projector N^T
    xw, _, _, _, _ = _episode(kw, seed, _random_policy, project=False)
    dev_wrong = np.abs(xw - x0).max()
    print(
        f"env {case}: max|x_tau - x_0| = {dev:.3g} m, bound {bound:.3g} m, prediction rel err "
        f"{pred_err:.3g}, dt-halving ratio {ratio:.4f}, without N^T {dev_wrong:.3g} m"
    )
    assert dev <= bound
    # The ramp model's error is O(dt |d_dot| / |d|): it halves with dt; measured
    # 0.3-3.2 % over 7 seeds and both cases.
    assert pred_err <= 0.05
    # 2 up to the O(dt^2) remainder of the hold error: measured 1.98-2.01 over 7 seeds
    assert 1.9 <= ratio <= 2.1
    # The wrong controller fails the criterion dev <= bound (the bound assumes
    # x_dd = u at each step's start, which test_closed_loop_task_acceleration_is_u
    # shows fails without N^T) and moves the task by far more than the right one
    # (measured over 7 seeds: >= 9x the bound, >= 230x dev).
    assert dev_wrong > 3 * bound and dev_wrong > 100 * dev

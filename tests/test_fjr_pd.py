"""link-pd, motor-pd, inertia-shaping on ctrlgym/FlexibleJointArm-v0 (docs/theory.md
§3.6). Scenarios live in ctrlgym.baselines.experiments.fjr_pd."""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ctrlgym.baselines.experiments import fjr_pd as X
from ctrlgym.controllers import make
from ctrlgym.controllers.fjr_pd import lambda_min_KE

ENV = "ctrlgym/FlexibleJointArm-v0"
NAMES = ("link-pd", "motor-pd", "inertia-shaping")


# --------------------------------------------------------------------------
# link-pd: Routh boundary 0 < k_p < K
# --------------------------------------------------------------------------


def test_link_pd_routh_boundary():
    B, K, m, l, kd = 0.1, 1000.0, 1.0, 0.5, 5.0
    res = X.link_pd_boundary(
        kp_ratios=(0.9, 1.1), kd=kd, B=B, K=K, link_mass=m, link_length=l, dt=0.001
    )
    M = m * l**2 / 3.0  # uniform rod about its end [kg m^2]
    # the nominal model's link inertia is that rod
    env = gym.make(ENV, n_links=1, gravity=False, sim_dt=0.001, action_dt=0.001)
    assert make("link-pd", env).link_terms(np.zeros(1), np.zeros(1))[0][0, 0] == pytest.approx(
        M, rel=1e-6
    )
    for ratio, stable in ((0.9, True), (1.1, False)):
        r, kp = res[ratio], ratio * K
        # prediction computed here from B, K, M: roots and Routh column
        roots = np.roots([B * M / K, kd * M / K, B + M, kd, kp])
        col = [B * M / K, kd * M / K, M, kd * (1 - kp / K), kp]
        assert (roots.real.max() < 0) == stable
        assert (min(col) > 0) == stable
        np.testing.assert_allclose(r["routh"], col, rtol=1e-12)
        assert not r["diverged"]
        # tau_max = 1e6 N m: the largest command stayed far below it (no clipping)
        assert np.abs(r["tau_m"]).max() < 1e4
        # the sampled (1 kHz ZOH) loop agrees on the side of the boundary
        assert (r["rate_zoh"] < 0) == stable
        # measured envelope rate of theta - q vs the exact sampled loop's ln(rho)/dt:
        # 10 % allows for the window-max envelope (2 periods per window) and the
        # slower mode still present in the fit (measured: <1 %)
        assert r["rate"] == pytest.approx(r["rate_zoh"], rel=0.10)
        defl = np.abs(r["theta"] - r["q"])[:, 0]
        n = len(defl) // 10
        growth = defl[-n:].max() / defl[:n].max()
        if stable:
            assert r["rate"] < -5.0 and growth < 1e-3
        else:
            # growing oscillation: >1000x over 1 s, at the frequency of the unstable
            # root (~108 rad/s); 10 % covers the +-1 count and the ZOH's frequency shift
            assert r["rate"] > 5.0 and growth > 1e3
            signs = np.count_nonzero(np.diff(np.sign((r["theta"] - r["q"])[:, 0])))
            w = abs(roots[np.argmax(roots.real)].imag)
            assert signs == pytest.approx(2 * w * r["t"][-1] / (2 * math.pi), rel=0.10)


# --------------------------------------------------------------------------
# motor-pd: the sampling limit of a stiffer joint, docs/theory.md (71a)-(71c)
# --------------------------------------------------------------------------


def test_the_linearisation_at_rest_is_mujocos_own():
    """(71a) against MuJoCo's accelerations: central differences of qacc
    about the rest point (theta*, q*) with the motor torque that holds it."""
    from ctrlgym.envs.fjr import model as fm

    env = gym.make(ENV, K=1500.0).unwrapped
    m, d = env.model, mujoco.MjData(env.model)
    q_star = np.array([0.4, -0.7])
    theta_star = q_star + env.link_gravity(q_star) / env.K
    tau_star = env.K * (theta_star - q_star)
    M, _ = fm.link_terms(m, mujoco.MjData(m), q_star, np.zeros(2))
    G = fm.gravity_jacobian(m, mujoco.MjData(m), q_star)
    A, B_u = fm.linearised_at_rest(env.B, env.K, M, G)
    th, ph = env.theta_dofs, env.phi_dofs

    def accel(theta, q, tau):  # (theta_ddot, q_ddot) at rest; q = theta + phi
        d.qpos[th], d.qpos[ph], d.qvel[:] = theta, q - theta, 0.0
        d.ctrl[:] = tau
        mujoco.mj_forward(m, d)
        return np.concatenate([d.qacc[th], d.qacc[th] + d.qacc[ph]])

    assert np.abs(accel(theta_star, q_star, tau_star)).max() < 1e-9  # it is a rest point
    h = 1e-6
    for j in range(4):  # dtheta_1, dtheta_2, dq_1, dq_2
        dx = np.zeros(4)
        dx[j] = h
        col = (
            accel(theta_star + dx[:2], q_star + dx[2:], tau_star)
            - accel(theta_star - dx[:2], q_star - dx[2:], tau_star)
        ) / (2 * h)
        # K/B = 1.5e4 1/s^2: central differences leave ~1e-6 of it
        np.testing.assert_allclose(col, A[4:, j], rtol=1e-6, atol=1e-3)
    for j in range(2):
        du = np.zeros(2)
        du[j] = h
        col = accel(theta_star, q_star, tau_star + du) - accel(theta_star, q_star, tau_star - du)
        np.testing.assert_allclose(col / (2 * h), B_u[4:, j], rtol=1e-6, atol=1e-6)


def test_motor_pd_at_100_hz_loses_a_stiffer_joint_to_sampling_and_200_hz_keeps_it():
    """(71b): the exact sampled loop's radius predicts the measured growth of
    the deflection on both sides of |rho| = 1; (71c): at 100 Hz the worst
    target crosses it between K x1.25 and x1.3, and at 200 Hz no target
    does up to x1.5."""
    runs = X.motor_pd_sampling(cases=((1.0, 0.01), (1.5, 0.01), (1.5, 0.005)))
    for case, stable in (((1.0, 0.01), True), ((1.5, 0.01), False), ((1.5, 0.005), True)):
        r = runs[case]
        assert (r["radius"] < 1.0) == stable, (case, r["radius"])
        assert not r["diverged"]
        # the envelope of theta_2 - q_2 vs ln(rho) / T: 10 % allows for the slower
        # modes in the fit of a decaying run (measured 2-6 %; 0.1 % when unstable)
        assert r["rate"] == pytest.approx(r["rate_zoh"], rel=0.10), case
        if not stable:  # from 1e-6 rad: e^(8.3 / s * 1 s) ~ 4e3, still linear (< 1e-2 rad)
            assert r["rate"] > 5.0
    worst = X.sampling_boundary((1.25, 1.3), T=0.01, points=7)
    assert worst[1.25]["radius"] < 1.0 < worst[1.3]["radius"]
    worst = X.sampling_boundary((0.5, 1.5), T=0.005, points=7)
    assert max(w["radius"] for w in worst.values()) < 1.0


# --------------------------------------------------------------------------
# motor-pd: docs/theory.md (68)-(69) (Tomei 1991)
# --------------------------------------------------------------------------


def test_motor_pd_offset_converges_when_condition_holds():
    out = X.gravity_offset(seeds=(0, 1, 2, 3, 4), offset_comp=True, seconds=6.0)
    c = out["condition"]
    # (69) for K = 1000, K_P = 100: lambda_min = ~48.75 N m/rad
    assert c["lambda_min"] == pytest.approx(lambda_min_KE(out["K"], out["K_P"]), rel=1e-12)
    lam = (2 * 1000 + 100 - math.sqrt((2 * 1000 + 100) ** 2 - 4 * 1000 * 100)) / 2
    assert c["lambda_min"] == pytest.approx(lam, rel=1e-9)
    # alpha of the default arm: 9.81 (m1 lc1 + m2 l1 + m2 lc2) at the most, ~10.5 with
    # the outer link's coupling; bounded by the row-sum bound 9.81 * (1 + 0.25) * sqrt(2)
    assert 9.81 < c["alpha"] < 9.81 * 1.25 * math.sqrt(2)
    assert c["holds"] and c["lambda_min"] > c["alpha"]
    for run in out["runs"]:
        assert not run["diverged"]
        assert np.abs(run["q"][0] - run["q_des"][0]).max() > 0.1  # a real move
        assert np.abs(run["final_error"]).max() < 1e-6


def test_motor_pd_without_offset_leaves_static_error():
    out = X.gravity_offset(seeds=(0, 1, 2, 3, 4), offset_comp=False, seconds=6.0)
    K, KP, alpha = out["K"][0], out["K_P"], out["condition"]["alpha"]
    # exact rest: D = q - q_d solves D = -g(q)/K + (g(q_d) - g(q))/K_P; the first-order
    # D1 = -g(q_d)/K differs by (g(q) - g(q_d))(1/K + 1/K_P), so
    # |D - D1| <= eps |D| and |D - D1| <= eps/(1 - eps) |D1|, eps = alpha (1/K + 1/K_P)
    eps = alpha * (1 / K + 1 / KP)
    for run in out["runs"]:
        e = run["final_error"]
        assert np.linalg.norm(e) > 1e-3
        # settled: the sampled loop's spectral radius <= 0.97 per 10 ms, 600 steps leave
        # < 1e-7 of the initial ~2 rad; 1e-6 rad is the tolerance
        np.testing.assert_allclose(e, run["predicted"], atol=1e-6)
        d1 = run["first_order"]
        assert np.linalg.norm(run["predicted"] - d1) <= eps / (1 - eps) * np.linalg.norm(d1)


def test_soft_joint_spurious_equilibrium():
    out = X.soft_joint(
        K=2.0, K_P=5.0, K_D=1.0, q_des=math.pi / 2, q0=math.pi / 2 - 0.01, seconds=20.0
    )
    mgl = out["mgl"]
    assert out["K"] < mgl  # 2 < 1 * 9.81 * 0.25 = 2.45 N m/rad
    # alpha of one link is m g l_c; the grid (multiple of 4 points) holds q = +-pi/2
    assert out["alpha"] == pytest.approx(mgl, rel=1e-6)
    # (69) fails for every K_P: lambda_min(K_E) < K < alpha
    for kp, lam in out["lambda_min"].items():
        assert lam < out["K"] < out["alpha"]
    # the static equations admit the upright q_d and spurious solutions
    roots = out["roots"]
    assert np.min(np.abs(roots - math.pi / 2)) < 1e-9
    spurious = roots[np.abs(roots - math.pi / 2) > 0.1]
    assert len(spurious) >= 1
    # rest with e = pi/2 - q: e = (m g l_c)(1/K_P + 1/K) sin e, a nonzero root exists
    # because (m g l_c)(1/K_P + 1/K) = 1.72 > 1
    gain_ = mgl * (1 / 5.0 + 1 / 2.0)
    for q in spurious:
        e = math.pi / 2 - q
        assert e == pytest.approx(gain_ * math.sin(e), abs=1e-9)
    # the arm leaves q_d and settles on the nearest spurious root; 1e-3 rad allows
    # the residual lightly damped swing (measured spread over the last second ~6e-5)
    assert not out["diverged"]
    q_final = out["q_final"]
    assert abs(q_final - math.pi / 2) > 1.0
    assert np.min(np.abs(spurious - q_final)) < 1e-3
    assert out["spread"] < 1e-3


# --------------------------------------------------------------------------
# inertia shaping: docs/theory.md (72)-(73) (Ott et al. 2008)
# --------------------------------------------------------------------------


@pytest.mark.slow  # a sweep of multi-second closed-loop runs at 1 kHz
def test_inertia_shaping_scales_friction_error():
    c, KP, KD, vs = 1.0, 10.0, 5.0, 2e-3
    out = X.friction_shaping(ratios=(1.0, 0.5, 0.25), coulomb=c, smoothing=vs, K_P=KP, K_D=KD)
    e1 = out[1.0]["error"]
    assert e1 > 0.05  # plain motor-pd sticks far from q_d (band c/K_P = 0.1 rad)
    for r, run in out.items():
        assert not run["diverged"]
        v = abs(run["theta_dot"][-1, 0])
        # quasi-static creep: K_P e = (B_theta/B) c tanh(v/v_s) + K_D v (inertia
        # terms ~ B_theta * dv/dt ~ 1e-4 N m against ~1 N m): 2 %
        assert KP * run["error"] == pytest.approx(r * c * math.tanh(v / vs) + KD * v, rel=0.02)
        assert run["error"] <= run["band"]  # friction never exceeds (B_theta/B) c
    for r in (0.5, 0.25):
        # ratio of errors ~ B_theta/B; the tanh(v/v_s) factor (0.90-0.94 at the end)
        # and K_D v differ between runs by < 10 %: 15 % tolerance
        assert out[r]["error"] / e1 == pytest.approx(r, rel=0.15)
    assert out[0.25]["error"] < out[0.5]["error"] < e1


def test_inertia_shaping_matches_motor_of_inertia_B_theta():
    a = X.inertia_equivalence(B_theta=0.05, dt=0.001)
    b = X.inertia_equivalence(B_theta=0.05, dt=0.0005)
    # in continuous time the shaped motor B is exactly a motor B_theta under the same
    # u; sampled, tau_m holds tau_j(t_k) while tau_j(t) moves, an acceleration error
    # (1/B_theta - 1/B)(tau_j(t) - tau_j(t_k)) = O(dt): the deviation is C dt + O(dt^2).
    # So it must halve with dt (ratio 2 within 10 %: the O(dt^2) part is ~ omega dt/2
    # ~ 0.1 of it) and be small against the effect of the inertia itself (B vs B_theta).
    assert a["clipped"] < 1e4  # tau_max = 1e4 N m: nothing clipped
    assert a["dev_target"] / b["dev_target"] == pytest.approx(2.0, rel=0.10)
    assert a["dev_q_target"] / b["dev_q_target"] == pytest.approx(2.0, rel=0.10)
    assert a["dev_target"] < 0.1 * a["dev_plain"]
    assert a["dev_plain"] > 5e-3  # the inertia visibly matters in this move


# --------------------------------------------------------------------------
# conformance
# --------------------------------------------------------------------------


def _obs_batch(env, k=5):
    rows = []
    for s in range(k):
        obs, _ = env.reset(seed=s)
        for _ in range(3):
            obs, *_ = env.step(env.action_space.sample() * 0.1)
        rows.append(obs)
    return np.array(rows)


@pytest.mark.parametrize("name", NAMES)
def test_single_vs_batch_and_clipping(name):
    env = gym.make(ENV)
    env.action_space.seed(0)
    pol = make(name, env)
    batch = _obs_batch(env)
    acts, st = pol.predict(batch)
    assert st is None and acts.shape == (len(batch), 2)
    for i, row in enumerate(batch):
        a, _ = pol.predict(row)
        assert np.array_equal(a, acts[i])
    # a huge error saturates: the action is clipped to +-tau_max
    big = batch.copy()
    big[:, env.unwrapped.obs_slices["q_des"]] += 100.0
    a, _ = pol.predict(big)
    tmax = env.unwrapped.tau_max
    assert np.all(np.abs(a) <= tmax) and np.any(np.abs(a) == tmax)


@pytest.mark.parametrize("name", NAMES)
def test_never_reads_env_mjdata(name):
    env = gym.make(ENV)
    env.action_space.seed(0)
    pol = make(name, env)
    base = env.unwrapped
    assert pol.data is not base.data and pol.model is not base.model
    batch = _obs_batch(env)
    before, _ = pol.predict(batch)
    base.data.qpos[:] = 3.0
    base.data.qvel[:] = -7.0
    mujoco.mj_forward(base.model, base.data)
    after, _ = pol.predict(batch)
    assert np.array_equal(before, after)


@pytest.mark.parametrize(
    "name, bad",
    [
        ("link-pd", {"kp": -1.0}),
        ("link-pd", {"kd": float("nan")}),
        ("link-pd", {"gravity_comp": "yes"}),
        ("motor-pd", {"K_P": 0.0}),
        ("motor-pd", {"offset_comp": 1}),
        ("inertia-shaping", {"B_theta": 0.0}),
        ("inertia-shaping", {"K_D": float("inf")}),
        ("motor-pd", {"Kp": 1.0}),
        ("inertia-shaping", {"B": 0.05}),
    ],
)
def test_bad_gains_raise(name, bad):
    env = gym.make(ENV)
    with pytest.raises(ValueError, match=next(iter(bad))):
        make(name, env, **bad)


def test_default_gains_documented():
    env = gym.make(ENV)
    for name in NAMES:
        pol = make(name, env)
        assert pol.name == name
        for f in pol.gains.__dataclass_fields__.values():
            assert f.metadata["unit"] and f.metadata["doc"]


# --------------------------------------------------------------------------
# online-gravity-pd: docs/theory.md (145)-(146) (De Luca, Siciliano & Zollo 2005)
# --------------------------------------------------------------------------


@pytest.mark.slow  # two 30 s closed-loop runs at 1 kHz
def test_online_gravity_has_no_spurious_equilibrium_where_motor_pd_does():
    """One link held upright on a joint stiffer than gravity (K = 3 > alpha
    = m g l_c = 2.45 N m/rad) with K_P = 1: Tomei's condition (69) fails
    (lambda_min(K_E) = 0.46 < alpha) and motor-pd rests at a spurious root;
    with g(q_bar(theta)) the only equilibrium is q_des, whatever K_P."""
    from ctrlgym.envs.fjr.flexible_joint import FlexibleJointArmEnv

    q_des, final = math.pi / 2, {}
    for name in ("motor-pd", "online-gravity-pd"):
        env = FlexibleJointArmEnv(n_links=1, K=3.0, episode_seconds=30.0)
        pol = make(name, env, K_P=1.0, K_D=1.0)
        res = X.run(env, pol, 30.0, options={"q": [q_des - 0.01], "q_des": [q_des]})
        final[name] = res["q"][-1000:, 0]  # the last second
    assert lambda_min_KE(np.array([3.0]), 1.0) < 1.0 * 9.81 * 0.25 < 3.0
    assert np.abs(final["motor-pd"] - q_des).min() > 1.0
    # 1e-3 rad: the lightly damped swing left at 30 s (measured spread 4.4e-4)
    assert np.abs(final["online-gravity-pd"] - q_des).max() < 1e-3


def test_online_gravity_fixed_point_is_the_static_link_balance():
    env = gym.make("ctrlgym/FlexibleJointArm-v0")
    pol = make("online-gravity-pd", env)
    rng = np.random.default_rng(0)
    for _ in range(5):
        theta = rng.uniform(-np.pi, np.pi, pol.n)
        q = pol.q_bar(theta)
        # K (theta - q_bar) = g(q_bar), to the iteration tolerance times K
        np.testing.assert_allclose(pol.K * (theta - q), pol.gravity(q), atol=1e-9)
    assert float(np.min(pol.K)) > pol.alpha  # the contraction's condition


def test_online_gravity_refuses_joints_softer_than_gravity():
    from ctrlgym.envs.fjr.flexible_joint import FlexibleJointArmEnv

    with pytest.raises(ValueError, match="stiffer than gravity"):
        make("online-gravity-pd", FlexibleJointArmEnv(n_links=1, K=2.0))

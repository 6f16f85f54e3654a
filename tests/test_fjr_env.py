"""ctrlgym/FlexibleJointArm-v0 as an env: what its
observation, reference, reset, reward and image mean, the stiffness refusal,
friction, timing, MuJoCo's instability flags, and its keyword messages. The
contract every env keeps (checkers, clipping, invalid actions, divergence,
determinism, pickling, vector envs, rendering modes, keywords) is
tests/test_env_contract.py."""

import importlib
import math
import re

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ctrlgym.envs.fjr.flexible_joint import FlexibleJointArmEnv

ID = "ctrlgym/FlexibleJointArm-v0"


@pytest.mark.parametrize("task", ["regulation", "tracking"])
def test_obs_slices_match_the_state(task):
    env = gym.make(ID, task=task, K=(900.0, 400.0)).unwrapped
    env.reset(seed=1)
    for _ in range(7):
        obs, _, _, _, info = env.step(env.action_space.sample())
    s, d, n = env.obs_slices, env.data, env.n
    assert obs.shape == env.observation_space.shape == (10 * n,) and obs.dtype == np.float64
    # the slices tile the observation without gaps or overlaps
    covered = np.concatenate([np.arange(len(obs))[sl] for sl in s.values()])
    np.testing.assert_array_equal(np.sort(covered), np.arange(len(obs)))
    th, phi = d.qpos[[0, 2]], d.qpos[[1, 3]]  # MJCF order theta1 phi1 theta2 phi2
    thd, phid = d.qvel[[0, 2]], d.qvel[[1, 3]]
    assert [env.model.joint(j).name for j in range(4)] == ["theta1", "phi1", "theta2", "phi2"]
    np.testing.assert_array_equal(obs[s["theta"]], th)
    np.testing.assert_array_equal(obs[s["theta_dot"]], thd)
    np.testing.assert_array_equal(obs[s["q"]], th + phi)
    np.testing.assert_array_equal(obs[s["q_dot"]], thd + phid)
    K = np.array([900.0, 400.0])
    # tau_j = K (theta - q): one multiply and one subtraction of O(1) numbers
    np.testing.assert_allclose(
        obs[s["tau_j"]], K * (obs[s["theta"]] - obs[s["q"]]), rtol=1e-12, atol=1e-12
    )
    np.testing.assert_array_equal(info["tau_j"], obs[s["tau_j"]])
    np.testing.assert_allclose(info["deflection"], obs[s["theta"]] - obs[s["q"]], atol=1e-15)
    np.testing.assert_allclose(info["deflection"] * K, info["tau_j"], rtol=1e-12, atol=1e-12)
    ref = env.reference(d.time)
    for i, key in enumerate(("q_des", "q_dot_des", "q_ddot_des", "q_dddot_des", "q_ddddot_des")):
        np.testing.assert_array_equal(obs[s[key]], ref[i])
    assert info["time"] == pytest.approx(0.07)


def test_tracking_reference_derivatives_are_consistent():
    """Each reference entry is the time derivative of the previous one: central
    differences with step 1e-4 s have error (dt^2/6)|x'''| <~ 1e-8 |x| for
    these frequencies (<= 0.5 Hz), round-off 1e-16/1e-4; rtol 1e-6."""
    env = gym.make(ID, task="tracking").unwrapped
    env.reset(seed=3)
    dt = 1e-4
    for t in (0.0, 0.37, 2.9):
        r_p, r_m, r = env.reference(t + dt), env.reference(t - dt), env.reference(t)
        for k in range(4):
            np.testing.assert_allclose(
                (r_p[k] - r_m[k]) / (2 * dt),
                r[k + 1],
                rtol=1e-6,
                atol=1e-6 * np.abs(r[k + 1]).max(),
            )
    # and it is a sinusoid inside the documented ranges
    q_c, A, w, _ = env.reference_params
    assert np.all((A >= 0.2) & (A <= 0.5)) and np.all(
        (w >= 2 * np.pi * 0.2) & (w <= 2 * np.pi * 0.5)
    )
    assert np.all((q_c >= -1.2) & (q_c <= 1.2))


def test_regulation_reset_is_at_rest_and_tracking_starts_on_the_reference():
    env = gym.make(ID).unwrapped
    s = env.obs_slices
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        assert np.all(np.abs(obs[s["q"]]) <= 1.2) and np.all(np.abs(obs[s["q_des"]]) <= 1.2)
        np.testing.assert_array_equal(obs[s["q_dot"]], 0.0)
        np.testing.assert_array_equal(obs[s["theta_dot"]], 0.0)
        np.testing.assert_array_equal(obs[s["q_dot_des"]], 0.0)
        # springs pre-loaded against gravity: tau_j equals MuJoCo's g(q) (an
        # independent closed form is checked in test_fjr_dynamics.py)
        np.testing.assert_allclose(obs[s["tau_j"]], env.link_gravity(obs[s["q"]]), atol=1e-12)
        assert np.abs(obs[s["tau_j"]]).max() > 0.1  # gravity really loads them
        assert info["tracking_error"] == pytest.approx(
            np.linalg.norm(obs[s["q"]] - obs[s["q_des"]])
        )
    env = gym.make(ID, task="tracking").unwrapped
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[s["q"]], obs[s["q_des"]])
        np.testing.assert_array_equal(obs[s["q_dot"]], obs[s["q_dot_des"]])
        np.testing.assert_array_equal(obs[s["theta_dot"]], obs[s["q_dot_des"]])
        assert info["tracking_error"] == 0.0


def test_reset_options_set_the_state():
    env = gym.make(ID).unwrapped
    s = env.obs_slices
    obs, _ = env.reset(seed=0, options={"q": [0.4, -1.1], "q_des": [0.1, 0.2]})
    np.testing.assert_allclose(obs[s["q"]], [0.4, -1.1], atol=1e-15)
    np.testing.assert_array_equal(obs[s["q_des"]], [0.1, 0.2])
    with pytest.raises(ValueError, match="reset option q"):
        env.reset(options={"q": [0.4]})
    with pytest.raises(ValueError, match="reset option q"):
        env.reset(options={"q": [0.4, np.nan]})
    with pytest.raises(ValueError, match="regulation"):
        gym.make(ID, task="tracking").unwrapped.reset(options={"q_des": [0.0, 0.0]})


def _blow_up_by_torque():
    # 1e6 N m on 0.1 kg m^2 (tau_max=1e6 is a legal keyword, max_qvel default)
    env = gym.make(ID, tau_max=1e6).unwrapped
    env.reset(seed=0)
    return env, np.array([1e6, -1e6])


def _blow_up_without_speed_limit():
    # max_qvel=1e300 is a legal "no speed limit"; the stiffness raised 1e4-fold
    # behind the env's back: sim_dt * omega = 14.8 >> RK4's 2.83 limit
    env = gym.make(ID, max_qvel=1e300).unwrapped
    env.reset(seed=0)
    env.model.jnt_stiffness[[1, 3]] *= 1e4
    return env, np.zeros(2)


@pytest.mark.parametrize(
    "make", [_blow_up_by_torque, _blow_up_without_speed_limit], ids=["torque", "no_speed_limit"]
)
def test_mujoco_instability_warning_ends_the_episode(make):
    """The env contract: 'A simulation that diverges (MuJoCo warnings, non-finite state)
    ends the episode'. In both cases MuJoCo itself flags the blow-up."""
    env, action = make()
    obs0 = env._observe()[0]
    obs, _, terminated, _, info = env.step(action)
    assert env.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0  # MuJoCo saw it
    assert terminated and info["diverged"]
    np.testing.assert_array_equal(obs, obs0)  # undone, not teleported to qpos0


def test_timing_substeps_and_held_action():
    env = gym.make(ID, sim_dt=0.0005, action_dt=0.004).unwrapped
    assert env.n_substeps == 8 and env.model.opt.timestep == 0.0005
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, 2.0]))
    assert info["time"] == pytest.approx(0.004, abs=1e-15)
    np.testing.assert_array_equal(env.data.ctrl, [1.0, 2.0])  # held
    assert env.metadata["render_fps"] == 250


def _masks(img):
    r, g, b = (img[..., i].astype(int) for i in range(3))
    rotor = (r > 200) & (g > 140) & (g < 230) & (b < 130)  # orange discs (0.95 0.55 0.10)
    link = (b > 120) & (r < 100)  # blue rods (0.20 0.45 0.80)
    return rotor, link


def _dilate(mask, k=2):
    out = mask.copy()
    for dy in range(-k, k + 1):
        for dx in range(-k, k + 1):
            out |= np.roll(np.roll(mask, dy, 0), dx, 1)
    return out


def test_rgb_array_frame_shows_rotors_and_links_distinctly():
    env = gym.make(ID, render_mode="rgb_array", width=320, height=320).unwrapped
    env.reset(seed=0, options={"q": [0.3, 0.8]})
    img = env.render()
    assert img.shape == (320, 320, 3) and img.dtype == np.uint8
    rotor, link = _masks(img)
    # two discs of radius 0.06 m at ~139 px/m: ~2 x 200 px; rods ~700 px
    assert rotor.sum() > 200, "rotors not visible"
    assert link.sum() > 300, "links not visible"
    assert not np.any(rotor & link)
    # turning the motors by 1 rad at fixed link angles (a deflection) changes
    # the rotor discs (their marks) and leaves the links where they are
    d = env.data
    d.qpos[[0, 2]] += 1.0
    d.qpos[[1, 3]] -= 1.0
    mujoco.mj_forward(env.model, d)
    img2 = env.render()
    changed = np.abs(img.astype(int) - img2.astype(int)).sum(axis=-1) > 30
    assert changed.sum() > 20, "the rotor angle is not visible"
    rotor_zone = _dilate(rotor | _masks(img2)[0], 2)
    assert np.all(rotor_zone[changed]), "something other than the rotors moved"
    _, link2 = _masks(img2)
    assert abs(int(link2.sum()) - int(link.sum())) <= 0.02 * link.sum()
    # a changed link angle moves the link pixels
    d.qpos[[1]] += 0.5
    mujoco.mj_forward(env.model, d)
    _, link3 = _masks(env.render())
    assert (link3 ^ link2).sum() > 100
    env.close()
    env.close()  # closing twice is allowed


# --- the stiffness refusal --------------------------------------------------------

# The suggested sim_dt must be an exact divisor of action_dt (printed with
# repr): a rounded 0.01/7 = 0.00143 would be refused as "not an integer
# multiple" (a bug found and fixed).
STIFF = [
    ({"K": 1e5, "sim_dt": 0.002}, 2),
    ({"K": 3e4, "sim_dt": 0.005}, 2),
    ({"K": 7e4, "sim_dt": 0.01}, 2),
    ({"n_links": 1, "K": 2e5, "sim_dt": 0.001}, 1),
    ({"K": (1e3, 5e5), "sim_dt": 0.001, "action_dt": 0.02}, 2),
]


@pytest.mark.parametrize("kwargs, n", STIFF, ids=lambda v: str(v) if isinstance(v, dict) else "")
def test_unresolved_stiffness_is_refused_with_the_numbers_and_a_working_sim_dt(kwargs, n):
    ok = FlexibleJointArmEnv(**{k: v for k, v in kwargs.items() if k != "sim_dt"})
    omega = ok.omega  # the same parameters, with sim_dt chosen by the env
    assert kwargs["sim_dt"] * omega >= 2.0  # the case is really unresolved
    with pytest.raises(ValueError) as err:
        FlexibleJointArmEnv(**kwargs)
    msg = str(err.value)
    assert "FlexibleJointArm-v0" in msg and "stiffness" in msg
    assert f"{omega:.1f} rad/s" in msg
    assert f"{kwargs['sim_dt'] * omega:.2f} >= 2" in msg
    for k in np.broadcast_to(np.asarray(kwargs["K"], float), (n,)):
        assert repr(float(k)) in msg
    suggested = float(re.search(r"sim_dt=([0-9.eE+-]+) would work", msg).group(1))
    assert suggested * omega < 2.0
    env = FlexibleJointArmEnv(**dict(kwargs, sim_dt=suggested))  # the env accepts it
    assert env.sim_dt == suggested


def _true_fastest_mode(env):
    """max over q2 of the largest frequency of the linearised elastic system
    M_x x_dd + K_x x = 0 in MuJoCo's coordinates (K_x = K on the phi dofs):
    the mode RK4 has to resolve (1 link: equals sqrt(K (1/B + 1/J)))."""
    import scipy.linalg

    m, d = env.model, mujoco.MjData(env.model)
    Kx = np.zeros((m.nv, m.nv))
    Kx[env.phi_dofs, env.phi_dofs] = env.K
    Mx = np.zeros((m.nv, m.nv))
    w = 0.0
    for q2 in np.linspace(-np.pi, np.pi, 73 if env.n == 2 else 1):
        d.qpos[:] = 0.0
        if env.n == 2:
            d.qpos[3] = q2
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fullM(m, d, Mx)
        w = max(w, math.sqrt(scipy.linalg.eigh(Kx, Mx, eigvals_only=True).max()))
    return w


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_links": 1},
        {"n_links": 1, "link_lengths": 0.7, "link_masses": 1.2, "B": 0.08, "K": 500.0},
        {},
        {
            "link_lengths": (0.6, 0.4),
            "link_masses": (1.5, 0.7),
            "B": (0.2, 0.05),
            "K": (800.0, 300.0),
        },
    ],
    ids=["1link", "1link-custom", "2link-default", "2link-custom"],
)
def test_omega_bounds_the_true_fastest_elastic_mode(kwargs):
    """The refusal is only as good as omega: it must not undershoot the real
    fastest mode (the diagonal formula gave 148.3 rad/s for the default
    2-link arm against the true 265.2: a bug found and fixed).
    rtol 1e-6: the grid over q2 and the token rotor masses (1e-8 relative)."""
    env = FlexibleJointArmEnv(**kwargs)
    assert env.omega >= _true_fastest_mode(env) * (1 - 1e-6)


def test_a_sim_dt_that_rk4_cannot_integrate_is_refused():
    """K = 1e5: sim_dt = 0.00125 puts the true fastest mode at omega h = 3.3 >
    RK4's 2.83 (the arm blew up within one action step when it was accepted)."""
    with pytest.raises(ValueError, match="does not resolve the joint stiffness"):
        FlexibleJointArmEnv(K=1e5, sim_dt=0.01 / 8)


@pytest.mark.parametrize("sim_dt", [0.01 / 16])  # true omega h = 1.66: resolved
def test_an_accepted_sim_dt_is_stable(sim_dt):
    """K = 1e5 N m/rad, arm stretched out (q = 0, where the coupled elastic
    mode is fastest), both springs deflected by 1e-3 rad, tau_m = 0: the
    energy (gravity + 2 x 1/2 K phi^2 = 0.1 J elastic) must stay bounded.
    A stable RK4 step only loses energy; an unstable one multiplies the fast
    mode by |R(i w h)| = 2.7 per step and ends the episode within 0.01 s."""
    env = FlexibleJointArmEnv(K=1e5, sim_dt=sim_dt)
    env.reset(seed=0, options={"q": [0.0, 0.0]})
    env.data.qpos[[1, 3]] += 1e-3
    mujoco.mj_forward(env.model, env.data)
    E0 = env._observe()[1]["energy"]
    for _ in range(100):
        _, _, terminated, _, info = env.step(np.zeros(2))
        assert not terminated
        assert info["energy"] <= E0 + 1e-6  # RK4 drift at this step: < 1e-9 J
    assert env.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0


def test_default_sim_dt_is_the_largest_resolving_divisor():
    for K in (1e3, 1e5, 1e6, 3e6):
        env = FlexibleJointArmEnv(K=K)
        k = env.n_substeps
        assert env.sim_dt * k == pytest.approx(env.action_dt, rel=1e-12)
        assert env.sim_dt <= 0.001 + 1e-15 and env.sim_dt * env.omega < 2.0
        # one substep fewer would be too long or unresolved
        coarser = env.action_dt / (k - 1) if k > 1 else np.inf
        assert coarser > 0.001 + 1e-15 or coarser * env.omega >= 2.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"action_dt": 0.0015, "sim_dt": 0.001}, "integer multiple"),
        ({"sim_dt": -1.0}, "sim_dt"),
        ({"task": "z"}, "task must be one of"),
        ({"n_links": 3}, "n_links"),
        ({"n_links": 2.0}, "n_links"),
        ({"gravity": 1}, "gravity"),
        ({"B": -0.1}, "B must be positive"),
        ({"K": (1.0, 2.0, 3.0)}, "one per joint"),
        ({"K": 0.0}, "K must be positive"),
        ({"link_masses": math.nan}, "link_masses"),
        ({"viscous_friction": -0.1}, "viscous_friction"),
        ({"coulomb_friction": (0.1,)}, "coulomb_friction"),
        ({"coulomb_smoothing": 0.0}, "coulomb_smoothing"),
        ({"q_range": (1.0, -1.0)}, "q_range"),
        ({"tracking_amplitude": (-0.1, 0.2)}, "tracking_amplitude"),
        ({"tau_max": 0.0}, "tau_max"),
        ({"w_torque": -1.0}, "w_torque"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"max_qvel": 0.0}, "max_qvel"),
    ],
)
def test_bad_keywords_raise_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        FlexibleJointArmEnv(**kwargs)
    assert "FlexibleJointArm-v0" in str(err.value)


def test_friction_options_reach_the_model():
    """Viscous friction is the theta hinges' damping; Coulomb friction is
    -c tanh(theta_d / v_s) on the motors only, set from the state at the start
    of each substep (one substep here, so it is exactly the initial state's).
    Both are off by default. Their dynamics: test_fjr_dynamics.py."""
    c, vs = np.array([0.3, 0.2]), 0.02
    env = FlexibleJointArmEnv(
        viscous_friction=(0.05, 0.02),
        coulomb_friction=tuple(c),
        coulomb_smoothing=vs,
        sim_dt=0.001,
        action_dt=0.001,
    )
    np.testing.assert_array_equal(env.model.dof_damping, [0.05, 0.0, 0.02, 0.0])  # theta only
    env.reset(seed=0, options={"q": [0.0, 0.0]})
    thd0 = np.array([0.02, -0.04])
    env.data.qvel[:] = [thd0[0], 0.0, thd0[1], 0.0]
    env.step(np.zeros(2))
    np.testing.assert_array_equal(env.data.qfrc_applied[[1, 3]], 0.0)
    np.testing.assert_allclose(env.data.qfrc_applied[[0, 2]], -c * np.tanh(thd0 / vs), rtol=1e-15)
    assert np.all(np.sign(env.data.qfrc_applied[[0, 2]]) == -np.sign(thd0))  # opposes motion
    off = FlexibleJointArmEnv()
    np.testing.assert_array_equal(off.model.dof_damping, 0.0)
    off.reset(seed=0)
    off.data.qvel[:] = 1.0
    off.step(np.ones(2))
    np.testing.assert_array_equal(off.data.qfrc_applied, 0.0)  # off by default


def test_reward_terms_add_up_and_are_documented():
    env = gym.make(ID, w_torque=0.1, w_error=2.0).unwrapped
    obs0, _ = env.reset(seed=0)
    obs, r, _, _, info = env.step(np.array([1.0, 2.0]))
    s = env.obs_slices
    # the terms (their sum is the reward: tests/test_env_contract.py)
    assert [k for k in info if k.startswith("reward_")] == ["reward_error", "reward_torque"]
    assert info["reward_torque"] == pytest.approx(-0.1 * 5.0, rel=1e-15)
    e = obs[s["q"]] - obs[s["q_des"]]
    assert info["reward_error"] == pytest.approx(-2.0 * float(e @ e), rel=1e-14)
    assert info["tracking_error"] == pytest.approx(math.sqrt(float(e @ e)), rel=1e-14)
    text = importlib.import_module(FlexibleJointArmEnv.__module__).__doc__
    for key in (
        "tracking_error",
        "tau_j",
        "deflection",
        "tau_m",
        "energy",
        "clipped_fraction",
        "diverged",
        "time",
        "reward_error",
        "reward_torque",
    ):
        assert key in info and f"``{key}``" in text
    for key in ("q", "q_dot", "theta", "theta_dot", "tau_j", "q_des", "q_dot_des", "q_ddot_des"):
        assert f"``{key}``" in text and key in env.obs_slices


def test_error_cap_bounds_each_joint_term_of_the_reward():
    """(64): a joint's squared error counts at most error_cap^2; the info's
    tracking_error stays the plain norm; error_cap=None is the plain sum."""
    start = {"q": np.array([0.3, -0.2]), "q_des": np.array([0.3 - 10.0, 0.1])}
    for cap in (math.pi, None, 0.05):
        env = gym.make(ID, error_cap=cap).unwrapped
        env.reset(seed=0, options=start)
        obs, _, _, _, info = env.step(np.zeros(2))
        s = env.obs_slices
        e = obs[s["q"]] - obs[s["q_des"]]
        assert abs(e[0]) > 9.9 and abs(e[1]) < math.pi  # one joint beyond pi, one not
        c2 = math.inf if cap is None else cap * cap
        expect = -sum(min(x * x, c2) for x in e)
        assert info["reward_error"] == pytest.approx(expect, rel=1e-14)
        assert info["tracking_error"] == pytest.approx(math.sqrt(float(e @ e)), rel=1e-14)
        if cap == math.pi:  # the 10 rad joint counts pi^2, not ~100
            assert info["reward_error"] == pytest.approx(-(math.pi**2) - e[1] ** 2, rel=1e-14)
    with pytest.raises(ValueError, match="error_cap"):
        gym.make(ID, error_cap=0.0)


def test_the_precision_term_is_a_gaussian_of_the_error_and_absent_by_default():
    """reward_precision = w exp(-||e||^2 / s^2) (module docstring), added to
    the reward; the default (w_precision 0) has no such term and the same
    reward as before the option existed (error + torque)."""
    start = {"q": np.array([0.3, -0.2]), "q_des": np.array([0.32, -0.17])}
    a = np.array([1.5, -2.0])
    base = gym.make(ID).unwrapped
    base.reset(seed=0, options=start)
    _, r0, _, _, info0 = base.step(a)
    assert "reward_precision" not in info0
    assert r0 == info0["reward_error"] + info0["reward_torque"]
    env = gym.make(ID, w_precision=0.3, precision_scale=0.04).unwrapped
    env.reset(seed=0, options=start)
    obs, r, _, _, info = env.step(a)
    e = info["tracking_error"]
    assert 0.02 < e < 0.08  # the term is neither ~0.3 nor ~0 here
    assert info["reward_precision"] == pytest.approx(0.3 * math.exp(-((e / 0.04) ** 2)), rel=1e-14)
    assert r == info["reward_error"] + info["reward_torque"] + info["reward_precision"]
    np32 = gym.make(ID, w_precision=np.float32(0.3), precision_scale=np.float64(0.04)).unwrapped
    assert np32.precision == (pytest.approx(0.3), 0.04)  # numpy scalars are numbers
    assert (info["reward_error"], info["reward_torque"]) == (
        info0["reward_error"],
        info0["reward_torque"],
    )
    # extreme values of both keywords: test_bad_input_envs.py


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
@pytest.mark.parametrize("task", ["regulation", "tracking"])
def test_the_error_cap_leaves_the_flexible_joint_laws_returns_unchanged(task):
    """The laws of the theory stay far below pi rad of error, so the cap
    (a default chosen for RL) does not change a single reward of theirs:
    returns with and without it are equal bit for bit."""
    from ctrlgym import controllers

    for name in controllers.names(ID):
        if name in ("zero", "rigid-computed-torque"):
            continue
        out = []
        for cap in (math.pi, None):
            env = gym.make(ID, task=task, error_cap=cap)
            policy = controllers.make(name, env)
            returns = []
            for seed in (1000, 1001):
                obs, _ = env.reset(seed=seed)
                total, done = 0.0, False
                while not done:
                    obs, r, term, trunc, _ = env.step(policy.predict(obs)[0])
                    total += r
                    done = term or trunc
                returns.append(total)
            out.append(returns)
        assert out[0] == out[1], name


def test_the_default_rewards_static_optimum_is_off_the_target_by_the_hold_torque():
    """At rest the motor holds the link at q with tau_m = g(q) (the gravity
    torque on the motor joints), so the reward's static optimum minimises
    e^2 + (w_torque / w_error) ||g(q)||^2, not e^2: on the starts of episodes
    1000-1019 it lies 1.0-5.3 mrad from q_des (median 3.3), inside the
    10 mrad of success but half its margin (docs/results.md). With the
    torque term x0.1 it moves ten times closer (the offset is linear in the
    weight while it is small)."""
    from scipy.optimize import minimize

    env = gym.make(ID).unwrapped
    m, d = env.model, mujoco.MjData(env.model)

    def g(q):
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[env.theta_dofs] = q  # no deflection: the link at q
        mujoco.mj_forward(m, d)
        return d.qfrc_bias[env.theta_dofs].copy()

    def offset(q_des, w):
        r = minimize(
            lambda q: np.sum((q - q_des) ** 2) + w * np.sum(g(q) ** 2),
            q_des,
            method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-16, "maxiter": 4000},
        )
        return np.linalg.norm(r.x - q_des)

    w = env.w_torque / env.w_error
    q_des = []
    for seed in range(1000, 1020):
        env.reset(seed=seed)
        q_des.append(np.asarray(env.reference(0.0)[0], float))
    full = np.array([offset(q, w) for q in q_des])
    assert np.median(full) == pytest.approx(3.3e-3, abs=0.1e-3)
    assert 0.9e-3 < full.min() and full.max() < 5.4e-3 < 0.01
    tenth = np.array([offset(q, 0.1 * w) for q in q_des[:3]])
    np.testing.assert_allclose(tenth, 0.1 * full[:3], rtol=0.05)

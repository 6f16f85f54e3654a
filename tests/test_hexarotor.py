"""``ctrlgym/Hexarotor-v0`` and ``fully-actuated-se3`` meet their theory
(docs/theory.md §4.9): the wrench matrix is MuJoCo's and the closed form
(128), full rank for tilt > 0 and rank 4 at tilt = 0; the attitude
references' rates are the derivatives of R_des (129); a tilted hover holds
position to < 1 mm where a quadrotor cannot; position tracking does not
depend on the attitude reference (130); the priority allocation keeps the
moment (132); at tilt = 0 the hexarotor under se3 flies as the quadrotor."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ctrlgym import controllers
from ctrlgym.controllers.flatness import vee
from ctrlgym.controllers.fully_actuated import FullyActuatedSE3
from ctrlgym.envs.multirotor import attitude_reference as att
from ctrlgym.envs.multirotor import hexarotor
from ctrlgym.envs.multirotor.model import (
    P,
    set_state_from_lee_frame,
    state_in_lee_frame,
    vehicle_parameters,
    wrench_matrix,
)
from ctrlgym.envs.registration import HEXA_ID, QUAD_ID

ROLL = PITCH = math.radians(10.0)


def _untilted(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return gym.make(HEXA_ID, tilt=0.0, **kw)


def _fly(env, policy, seed=0, steps=None, options=None):
    """Per step: position error vector (Lee's frame) [m], attitude error [rad], info."""
    obs, _ = env.reset(seed=seed, options=options)
    s = env.unwrapped.obs_slices
    e, a, infos = [], [], []
    for _ in range(steps or 10**9):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        e.append(obs[s["pos_error"]].copy())
        a.append(info.get("att_error", np.nan))
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(e), np.array(a), infos


# --- the wrench matrix (128) -------------------------------------------------


def _mujoco_wrench(model, R_lee=np.eye(3)) -> np.ndarray:
    """Column i: [F; M] in Lee's body frame of f_i = 1 N alone, from MuJoCo's
    qfrc_actuator (free joint: force in the world frame, torque in the body
    frame) at the attitude R_lee."""
    data = mujoco.MjData(model)
    out = np.zeros((6, model.nu))
    for i in range(model.nu):
        mujoco.mj_resetData(model, data)
        set_state_from_lee_frame(data, np.zeros(3), np.zeros(3), R_lee, np.zeros(3))
        data.ctrl[i] = 1.0
        mujoco.mj_forward(model, data)
        F_world, M_body = data.qfrc_actuator[:3], data.qfrc_actuator[3:6]
        out[:3, i] = R_lee.T @ (P @ F_world)  # the world force in Lee's body frame
        out[3:, i] = P @ M_body
    return out


def _closed_form_wrench(tilt, d=0.315, c=8.004e-4) -> np.ndarray:
    """(128) in Lee's body frame: rotor i at d (cos g_i, -sin g_i, 0), g_i =
    (i - 1) 60 deg, spin s_i = +1, -1, ...; thrust direction u_i = -cos(a)
    b3 + s_i sin(a) t_i with t_i = (-sin g_i, -cos g_i, 0) (MuJoCo's
    counter-clockwise tangent, y flipped); moment r_i x u_i + s_i c u_i (the
    reaction torque s_i c about the thrust axis, up for an untilted rotor)."""
    W = np.zeros((6, 6))
    for i in range(6):
        g, s = i * math.pi / 3, 1.0 if i % 2 == 0 else -1.0
        r = d * np.array([math.cos(g), -math.sin(g), 0.0])
        t = np.array([-math.sin(g), -math.cos(g), 0.0])
        u = -math.cos(tilt) * np.array([0.0, 0.0, 1.0]) + s * math.sin(tilt) * t
        W[:3, i] = u
        W[3:, i] = np.cross(r, u) + s * c * u
    return W


@pytest.mark.parametrize("tilt", [0.0, math.radians(10), math.radians(30), math.radians(55)])
def test_the_wrench_matrix_is_mujocos_and_the_closed_form(tilt):
    env = _untilted() if tilt == 0 else gym.make(HEXA_ID, tilt=tilt)
    model = env.unwrapped.model
    W = wrench_matrix(model)
    np.testing.assert_allclose(W, _closed_form_wrench(tilt), rtol=0, atol=1e-15)
    np.testing.assert_allclose(W, _mujoco_wrench(model), rtol=0, atol=1e-14)
    # at a tilted attitude the body-frame wrench is the same
    R = att.euler_zyx((0.4, -0.3, 1.1), (0, 0, 0), (0, 0, 0))[0]
    np.testing.assert_allclose(W, _mujoco_wrench(model, R), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(env.unwrapped.wrench, W)


def test_full_rank_for_any_tilt_and_rank_4_untilted_where_the_env_says_so():
    for tilt in (math.radians(5), math.radians(30), math.radians(60)):
        u = gym.make(HEXA_ID, tilt=tilt).unwrapped
        assert u.allocation_rank == 6 and u.fully_actuated
        # the force rows are orthogonal: two lateral ones of norm sqrt(3)
        # sin(tilt) (three rotors lean each way) and the vertical sqrt(6) cos(tilt)
        sv = np.linalg.svd(u.wrench[:3], compute_uv=False)
        expected = sorted([math.sqrt(3) * math.sin(tilt)] * 2 + [math.sqrt(6) * math.cos(tilt)])
        np.testing.assert_allclose(np.sort(sv), expected, rtol=1e-12)
    with pytest.warns(UserWarning, match=r"tilt=0.0 rad gives a wrench matrix of rank 4"):
        env = gym.make(HEXA_ID, tilt=0.0)
    u = env.unwrapped
    assert u.allocation_rank == 4 and not u.fully_actuated
    np.testing.assert_array_equal(u.wrench[:2], 0.0)  # no lateral body force
    with pytest.raises(ValueError, match=r"not fully actuated .*rank 4, tilt=0.0 rad"):
        controllers.make("fully-actuated-se3", env)
    with pytest.raises(ValueError, match="has no attitude reference"):
        FullyActuatedSE3(gym.make(QUAD_ID))


def test_hover_thrust_and_limits_follow_the_tilt():
    u = gym.make(HEXA_ID).unwrapped
    m, g = 4.34, 9.81
    assert u.hover_thrust == pytest.approx(m * g / (6 * math.cos(math.radians(30))), rel=1e-12)
    np.testing.assert_allclose(
        np.linalg.solve(u.wrench, [0, 0, -m * g, 0, 0, 0]), u.hover_thrust, rtol=1e-12
    )
    assert u.thrust_limits == (0.0, pytest.approx(2.5 * m * g / 6))
    assert u.action_space.shape == (6,)


# --- the attitude references (129) --------------------------------------------


@pytest.mark.parametrize(
    "ref",
    [att.Level(), att.Tilted(0.3, -0.5), att.Sway(0.25, 1.5)],
    ids=["level", "tilted", "sway"],
)
def test_attitude_reference_rates_are_the_derivatives_of_R_des(ref):
    def yaw(t):  # a yaw of the position reference that accelerates
        return (0.3 * t * t + 0.2, 0.6 * t, 0.6)

    h = 1e-5
    for t in (0.0, 0.37, 1.9):
        R, W, W_dot = att.attitude_des(ref, t, yaw(t))
        Rp, Wp, _ = att.attitude_des(ref, t + h, yaw(t + h))
        Rm, Wm, _ = att.attitude_des(ref, t - h, yaw(t - h))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
        # central differences: error ~ h^2 |R'''| ~ 1e-10 here
        np.testing.assert_allclose(W, vee(R.T @ (Rp - Rm) / (2 * h)), atol=1e-8)
        np.testing.assert_allclose(W_dot, (Wp - Wm) / (2 * h), atol=1e-8)


def test_euler_zyx_rates_with_all_three_angles_moving():
    """(129) with roll, pitch and yaw all moving (the references above move
    at most two at a time): central differences of R and Omega."""

    def angles(t):
        a = (0.3 + 0.8 * t - 0.5 * t * t, -0.2 + 0.6 * t + 0.4 * t * t, 1.0 - 0.7 * t + 0.3 * t * t)
        da = (0.8 - t, 0.6 + 0.8 * t, -0.7 + 0.6 * t)
        dda = (-1.0, 0.8, 0.6)
        return a, da, dda

    h = 1e-5
    for t in (0.0, 0.4, 1.3):
        R, W, W_dot = att.euler_zyx(*angles(t))
        Rp, Wp, _ = att.euler_zyx(*angles(t + h))
        Rm, Wm, _ = att.euler_zyx(*angles(t - h))
        np.testing.assert_allclose(W, vee(R.T @ (Rp - Rm) / (2 * h)), atol=1e-8)
        np.testing.assert_allclose(W_dot, (Wp - Wm) / (2 * h), atol=1e-8)


def test_on_the_reference_the_moment_is_eulers_equation():
    """At R = R_des, Omega = Omega_des (e_R = e_Omega = 0), (131) is the
    rigid body's inverse dynamics M = J Omega_des_dot + Omega x J Omega."""
    env = gym.make(HEXA_ID)
    policy = controllers.make("fully-actuated-se3", env)
    s = env.unwrapped.obs_slices
    R, W, W_dot = att.euler_zyx((0.4, -0.3, 1.2), (1.5, -2.0, 3.0), (4.0, 1.0, -2.0))
    obs = np.zeros(env.observation_space.shape)
    obs[s["R"]] = obs[s["R_des"]] = R.ravel()
    obs[s["omega"]] = obs[s["omega_des"]] = W
    obs[s["omega_dot_des"]] = W_dot
    _, M, eR, eW = policy.commands(obs)
    J = policy.J
    np.testing.assert_allclose(eR, 0.0, atol=1e-15)
    np.testing.assert_allclose(eW, 0.0, atol=1e-15)
    np.testing.assert_allclose(M[0], J @ W_dot + np.cross(W, J @ W), rtol=1e-12, atol=1e-14)


def test_euler_zyx_is_yaw_then_pitch_then_roll_in_lees_frame():
    R = att.euler_zyx((0.0, 0.0, 0.7), (0, 0, 0), (0, 0, 0))[0]
    np.testing.assert_allclose(R[:, 0], (math.cos(0.7), math.sin(0.7), 0.0), atol=1e-15)  # b1c
    R = att.euler_zyx((ROLL, 0.0, 0.0), (0, 0, 0), (0, 0, 0))[0]
    # a positive roll turns b2 (right) down: b2 . e3 = sin(roll)
    assert R[2, 1] == pytest.approx(math.sin(ROLL), rel=1e-15)


# --- tilted hover --------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_tilted_hover_holds_position_within_1mm(seed):
    env = gym.make(HEXA_ID, attitude="tilted", attitude_roll=ROLL, attitude_pitch=PITCH)
    policy = controllers.make("fully-actuated-se3", env)
    e, a, infos = _fly(env, policy, seed)
    settled = slice(800, None)  # the last 2 s of 10 (the start saturates the rotors)
    assert np.linalg.norm(e[settled], axis=1).max() < 1e-3
    assert a[settled].max() < 1e-3  # rad
    assert infos[-1]["is_success"]
    # and the attitude is the reference's: b3 tilted by acos(cos(roll) cos(pitch))
    R = env.unwrapped.attitude_des()[0]
    assert math.acos(R[2, 2]) == pytest.approx(math.acos(math.cos(ROLL) * math.cos(PITCH)))


def test_a_quadrotor_cannot_hover_tilted():
    """The quadrotor's force is -f b3: in a hover (v_dot = 0) f R e3 = m g e3
    forces b3 = e3. Its se3 settles level, 14.1 deg from the tilted attitude;
    held at the tilted attitude by equal thrusts that carry its weight, it
    drifts sideways at g tan(tilt) (the closed form, to 1e-6)."""
    env = gym.make(QUAD_ID)
    _, _, infos = _fly(env, controllers.make("se3", env), seed=0)
    R_des = att.euler_zyx((ROLL, PITCH, 0.0), (0, 0, 0), (0, 0, 0))[0]
    u = env.unwrapped
    R_lee = state_in_lee_frame(u.data)[2]
    angle = math.acos((np.trace(R_des.T @ R_lee) - 1) / 2)
    expected = math.acos((np.trace(R_des) - 1) / 2)  # level against R_des
    assert angle == pytest.approx(expected, abs=1e-6) and angle > math.radians(14)
    # held tilted: thrusts f/4 each with f cos(tilt) = m g (no moment)
    b3 = R_des[:, 2]
    m, g = u.params["m"], 9.81
    f = m * g / b3[2]
    env.reset(seed=0, options={"p": (0, 0, 0), "v": (0, 0, 0), "omega": (0, 0, 0), "R": R_des})
    T = 0.5
    for _ in range(round(T / u.action_dt)):
        env.step(np.full(4, f / 4))
    p = state_in_lee_frame(u.data)[0]
    a_h = -(f / m) * b3[:2]  # the horizontal acceleration g tan(tilt) along -b3's lean
    np.testing.assert_allclose(p[:2], 0.5 * a_h * T * T, rtol=1e-6)
    assert np.linalg.norm(p[:2]) > 0.2  # m in half a second
    assert abs(p[2]) < 1e-6  # the weight is carried


# --- decoupled tracking (130) ------------------------------------------------


def test_position_tracking_does_not_depend_on_the_attitude_reference():
    """On the circle, e_x with a swaying roll and yaw equals e_x with a level
    attitude, up to the attitude error delta: a force |f_des| off by the
    angle delta moves the position by at most |f_des| delta / k_x (the
    position loop (130) is critically damped: no resonant gain above its
    static 1/k_x)."""
    runs = {}
    for attitude in ("level", "sway"):
        env = gym.make(HEXA_ID, task="circle", attitude=attitude)
        policy = controllers.make("fully-actuated-se3", env)
        runs[attitude] = _fly(env, policy, seed=0)
    (e0, a0, _), (e1, a1, _) = runs["level"], runs["sway"]
    settled = slice(300, None)  # after 3 s
    m, g, r, w = 4.34, 9.81, 1.0, 2 * math.pi * 0.2
    f_des = m * math.hypot(g, r * w * w)
    bound = f_des * max(a0[settled].max(), a1[settled].max()) / policy.gains.k_x
    diff = np.linalg.norm(e1 - e0, axis=1)[settled].max()
    assert diff <= bound, (diff, bound)
    assert np.linalg.norm(e1[settled], axis=1).max() < 5e-5  # m
    assert a1[settled].max() < 1e-3  # rad: the attitude follows its own reference
    # ... which really moves: the roll reaches the sway amplitude
    u = env.unwrapped
    rolls = [
        math.asin(att.euler_zyx(*u.attitude_reference.angles(t, (0, 0, 0)))[0][2, 1])
        for t in np.linspace(0, 4, 41)
    ]
    assert max(rolls) == pytest.approx(math.radians(8), rel=1e-3)


def test_the_hold_compensation_is_what_makes_tracking_precise():
    """Without (130a) the force held over the 10 ms action lags the turning
    body and the accelerating reference: the circle's error is ~1 mm, not
    ~10 um."""
    err = {}
    for hold in (True, False):
        env = gym.make(HEXA_ID, task="circle", attitude="sway")
        policy = controllers.make("fully-actuated-se3", env, hold_compensation=hold)
        e, _, _ = _fly(env, policy, seed=0)
        err[hold] = np.linalg.norm(e[300:], axis=1).max()
    assert err[True] < 5e-5 and err[False] > 5e-4
    assert err[False] > 20 * err[True]


# --- priority allocation (132) -----------------------------------------------


def test_the_priority_allocation_keeps_the_moment_and_fits_the_box():
    env = gym.make(HEXA_ID)
    pol = controllers.make("fully-actuated-se3", env)
    clip = controllers.make("fully-actuated-se3", env, allocation="clip")
    lo, hi = env.action_space.low, env.action_space.high
    m, g = 4.34, 9.81
    # a lateral force beyond the rotors' reach, with a moderate moment
    F = np.array([[0.8 * m * g, 0.0, -m * g]])
    M = np.array([[1.0, -0.5, 0.3]])
    f = pol.rotor_thrusts(F, M)
    assert np.all(f >= lo) and np.all(f <= hi)
    wrench = pol.W @ f[0]
    np.testing.assert_allclose(wrench[3:], M[0], atol=1e-9)  # the moment is kept
    # the force lies on the segment from the centre force F_c toward F
    F_c = pol.W[:3] @ pol.f_c
    alpha = np.linalg.lstsq((F[0] - F_c)[:, None], wrench[:3] - F_c, rcond=None)[0][0]
    np.testing.assert_allclose(wrench[:3], F_c + alpha * (F[0] - F_c), atol=1e-9)
    assert 0 < alpha < 1
    # clipping instead breaks the moment
    wc = pol.W @ clip.rotor_thrusts(F, M)[0]
    assert np.linalg.norm(wc[3:] - M[0]) > 0.1
    # a command that fits is W^-1 [F; M] as is
    F2, M2 = np.array([[1.0, -2.0, -m * g]]), np.array([[0.2, 0.1, -0.3]])
    np.testing.assert_array_equal(
        pol.rotor_thrusts(F2, M2), np.concatenate([F2, M2], 1) @ pol.W_inv.T
    )


# --- tilt = 0: the quadrotor again ------------------------------------------------


MILD_START = {
    "p": (0.3, -0.2, 0.1),
    "v": (0.0, 0.2, 0.0),
    "omega": (0.0, 0.0, 0.0),
    "R": att.euler_zyx((0.1, -0.05, 0.0), (0, 0, 0), (0, 0, 0))[0],
}


@pytest.mark.parametrize("task", ["circle", "figure8", "hover"])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_untilted_hexarotor_under_se3_flies_as_the_quadrotor(task):
    """Same airframe, same (f, M) from se3: the rigid body moves the same, to
    rounding (the six rotors' sum differs from the four's by ~1e-15 N). The
    rotor limits are wide for both and the starts gentle (the limits bind
    differently otherwise: six rotors of 17.7 N share a roll moment otherwise
    than four of 26.6 N, and with c = 8e-4 m a hover start's yaw rate asks
    for more than 200 N per rotor)."""
    kw = {"task": task, "thrust_limits": (-200.0, 200.0)}
    options = MILD_START if task == "hover" else None
    hexa, quad = _untilted(**kw), gym.make(QUAD_ID, **kw)
    traj = {}
    for name, env in (("hexa", hexa), ("quad", quad)):
        policy = controllers.make("se3", env)
        obs, _ = env.reset(seed=3, options=options)
        xs = []
        for _ in range(500):
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            xs.append(np.r_[info["position"], obs[env.unwrapped.obs_slices["R"]]])
            assert not terminated
        traj[name] = np.array(xs)
    np.testing.assert_allclose(traj["hexa"], traj["quad"], rtol=0, atol=1e-9)
    assert np.abs(traj["quad"][:, :3]).max() > 0.1  # it did fly somewhere


def test_reward_attitude_term_is_psi_against_R_des():
    env = gym.make(HEXA_ID, attitude="tilted", w_att=2.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.unwrapped.neutral_action())
    u = env.unwrapped
    R_des = u.attitude_des()[0]
    R = state_in_lee_frame(u.data)[2]
    psi = 0.5 * np.trace(np.eye(3) - R_des.T @ R)
    assert info["reward_att"] == pytest.approx(-2.0 * psi, rel=1e-12)
    assert info["att_error"] == pytest.approx(math.acos(1 - psi), rel=1e-9)
    assert isinstance(info["reward_att"], float)


# --- the package's tools run it unchanged ----------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("residual", [None, "fully-actuated-se3"])
def test_train_py_trains_ppo_on_the_hexarotor_and_sb3_loads_it(tmp_path, residual):
    """``train.py train --env ctrlgym/Hexarotor-v0`` (pure and residual on
    the reference policy) with no hexarotor-specific code outside envs/ and
    controllers/ (but its hyperparameter rows); SB3's own PPO.load reads the
    model and acts in the six-rotor action box through the learner's map."""
    from stable_baselines3 import PPO

    from ctrlgym import load_agent
    from ctrlgym.baselines import cli

    run = tmp_path / "run"
    argv = ["train", "--env", HEXA_ID, "--timesteps", "1024", "--run-dir", str(run)]
    argv += ["--no-progress", "--set", "eval_episodes=2", "--set", "env_kwargs.episode_seconds=1.0"]
    argv += ["--set", "eval_env_kwargs.episode_seconds=1.0"]  # the evaluation is read for its rows
    if residual:
        argv += ["--residual", residual]
    assert cli.main(argv) == 0
    model = PPO.load(run / "model.zip", device="cpu")
    assert model.action_space.shape == (6,) and model.observation_space.shape == (45,)
    env = gym.make(HEXA_ID)
    agent = load_agent(run, env)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action, _ = agent.predict(obs)
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)
    result = (run / "eval/eval.json").read_text()
    assert "fully-actuated-se3" in result  # the default analytic policy beside the agent


def test_a_mass_error_leaves_the_static_offset_of_theory_127():
    """The plant keyword builds the hexarotor too: with m = 1.15 m_hat (and
    a randomised inertia and arm length, which leave no static error) the
    hover settles at e_z = (m - m_hat) g / k_x, e_x = e_y = 0."""
    env = gym.make(
        HEXA_ID, plant={"mass": 1.15}, randomize={"J": (0.8, 1.2), "arm_length": (0.9, 1.1)}
    )
    policy = controllers.make("fully-actuated-se3", env)
    e, _, _ = _fly(env, policy, seed=0)
    expected = 0.15 * 4.34 * 9.81 / policy.gains.k_x
    np.testing.assert_allclose(e[-1], (0.0, 0.0, expected), rtol=1e-6, atol=1e-9)


def test_numpy_scalars_are_numbers_for_the_env_and_the_policy():
    """What sweep tools hand out: numpy scalars as keywords and as gains
    (stored as Python numbers), numpy booleans as flags."""
    env = gym.make(HEXA_ID, tilt=np.float32(0.4), sway_period=np.int64(3), attitude="sway")
    assert env.unwrapped.tilt == pytest.approx(0.4) and env.unwrapped.allocation_rank == 6
    policy = controllers.make(
        "fully-actuated-se3", env, k_x=np.float32(60.0), k_R=np.int64(9), hold_compensation=np.True_
    )
    g = policy.gains
    assert (g.k_x, g.k_R, g.hold_compensation) == (60.0, 9, True)
    assert type(g.k_x) is float and type(g.k_R) is int and type(g.hold_compensation) is bool
    with pytest.raises(ValueError, match="k_x must be a finite number > 0"):
        controllers.make("fully-actuated-se3", env, k_x=np.float64("nan"))
    with pytest.raises(ValueError, match="k_x must be a finite number > 0"):
        controllers.make("fully-actuated-se3", env, k_x=np.True_)


def test_the_tilted_tasks_reward_optimum_is_outside_the_attitude_success_test():
    """Held at rest at the target with attitude R, the hexarotor needs the
    body force R^T (-m g e3) from its rotors, u = W^+ [F; 0] (W the wrench
    matrix (128)); the reward then pays w_att Psi(R, R_des) + w_thrust
    sum(((u - f_0)/f_0)^2) per step (the other terms are 0). On the tilted
    task (R_des 14.1 deg from level) its minimum over R lies 5.87 deg from
    R_des, beyond the 5 deg of success: a policy that maximises the default
    reward fails the task (docs/results.md). The training curriculum of
    results/reports/hexa-rates6 (w_att x100, w_thrust x10) moves it to
    0.92 deg."""
    from scipy.optimize import minimize
    from scipy.spatial.transform import Rotation

    env = gym.make(HEXA_ID, attitude="tilted").unwrapped
    obs, _ = env.reset(seed=1000)
    R_des = obs[env.obs_slices["R_des"]].reshape(3, 3)
    model = mujoco.MjModel.from_xml_string(env.mjcf)
    W_pinv = np.linalg.pinv(wrench_matrix(model))
    mg = vehicle_parameters(model)["m"] * 9.81
    f0 = env.neutral_action()
    w_att, w_thrust = env.weights["w_att"], env.weights["w_thrust"]

    def cost(rotvec, c_att, c_thrust):
        R = Rotation.from_rotvec(rotvec).as_matrix() @ R_des
        u = W_pinv @ np.r_[R.T @ (-mg * np.array([0.0, 0.0, 1.0])), 0.0, 0.0, 0.0]
        psi = 0.5 * np.trace(np.eye(3) - R_des.T @ R)
        return c_att * w_att * psi + c_thrust * w_thrust * np.sum(((u - f0) / f0) ** 2)

    def optimum_deg(c_att, c_thrust):
        r = minimize(
            cost,
            np.zeros(3),
            args=(c_att, c_thrust),
            method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-16, "maxiter": 20000},
        )
        return math.degrees(np.linalg.norm(r.x))

    assert math.degrees(math.acos(R_des[2, 2])) == pytest.approx(14.1, abs=0.05)
    level = Rotation.from_matrix(R_des.T).as_rotvec()  # R = I: the hover thrusts, no cost
    assert cost(level, 0.0, 1.0) == pytest.approx(0.0, abs=1e-20)
    default = optimum_deg(1.0, 1.0)
    assert default == pytest.approx(5.87, abs=0.01)
    assert default > math.degrees(hexarotor.ATT_SUCCESS) == 5.0
    assert optimum_deg(100.0, 10.0) == pytest.approx(0.92, abs=0.01)

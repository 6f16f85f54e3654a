"""ctrlgym/Quadrotor-v0 as an env: what its
observation, references, resets, terminations, reward and image mean, and its
keyword messages.

The physics (allocation, Newton-Euler, RK4 on SO(3), frames, motor lag,
wind, gust) is in test_quad_physics.py; the contract every env keeps
(checkers, clipping, invalid actions, divergence, determinism, pickling,
vector envs, rendering modes, keywords) is tests/test_env_contract.py.
"""

import importlib
import importlib.util
import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ctrlgym.envs.multirotor.quadrotor import TASKS, QuadrotorEnv

ID = "ctrlgym/Quadrotor-v0"
G = 9.81
MASS = 4.34
HOVER = MASS * G / 4
PM = np.diag([1.0, -1.0, -1.0])
REST = {"p": np.zeros(3), "v": np.zeros(3), "R": np.eye(3), "omega": np.zeros(3)}

# "minsnap" needs ctrlgym/envs/multirotor/minsnap.py (written separately)
HAVE_MINSNAP = importlib.util.find_spec("ctrlgym.envs.multirotor.minsnap") is not None
needs_minsnap = pytest.mark.skipif(
    not HAVE_MINSNAP, reason="ctrlgym.envs.multirotor.minsnap not available yet"
)


def _task(t):
    return pytest.param(t, marks=needs_minsnap) if t == "minsnap" else t


ALL_TASKS = [
    _task(t) for t in ("hover", "setpoint", "helix", "circle", "figure8", "minsnap", "recovery")
]


def test_task_list_is_the_documented_one():
    assert set(TASKS) == {"hover", "setpoint", "helix", "circle", "figure8", "minsnap", "recovery"}


def _notes_state_from_mujoco(env):
    """Independent of the env's conversion: MuJoCo's own kinematics (xpos,
    xmat, world-frame qvel, body-frame angular qvel) mapped by P."""
    d, b = env.data, env.body_id
    return (PM @ d.xpos[b], PM @ d.qvel[:3], PM @ d.xmat[b].reshape(3, 3) @ PM, PM @ d.qvel[3:6])


@pytest.mark.parametrize("task", ALL_TASKS)
def test_obs_slices_match_the_state(task):
    env = gym.make(ID, task=task).unwrapped
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(7):
        obs, _, _, _, info = env.step(HOVER + rng.uniform(-1, 1, 4))
    s = env.obs_slices
    assert obs.shape == env.observation_space.shape == (30,) and obs.dtype == np.float64
    assert env.observation_space.contains(obs)
    covered = np.concatenate([np.arange(len(obs))[sl] for sl in s.values()])
    np.testing.assert_array_equal(np.sort(covered), np.arange(len(obs)))  # a tiling
    assert list(s) == [
        "pos_error",
        "vel_error",
        "R",
        "omega",
        "acc_des",
        "jerk_des",
        "snap_des",
        "yaw_des",
    ]
    p, v, R, w = _notes_state_from_mujoco(env)
    t = env.data.time
    assert t == pytest.approx(0.07, abs=1e-12) and info["time"] == t
    p_d, v_d, a_d, j_d, s_d = env.reference(t)
    np.testing.assert_allclose(obs[s["pos_error"]], p - p_d, rtol=0, atol=1e-14)
    np.testing.assert_allclose(obs[s["vel_error"]], v - v_d, rtol=0, atol=1e-14)
    Ro = obs[s["R"]].reshape(3, 3)  # row by row
    np.testing.assert_allclose(Ro, R, atol=1e-15)
    np.testing.assert_allclose(Ro.T @ Ro, np.eye(3), atol=1e-14)
    assert np.linalg.det(Ro) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_array_equal(obs[s["omega"]], w)
    np.testing.assert_array_equal(obs[s["acc_des"]], a_d)
    np.testing.assert_array_equal(obs[s["jerk_des"]], j_d)
    np.testing.assert_array_equal(obs[s["snap_des"]], s_d)
    np.testing.assert_array_equal(obs[s["yaw_des"]], env.reference.yaw(t))
    np.testing.assert_allclose(info["position"], p, atol=1e-15)
    assert info["pos_error"] == pytest.approx(np.linalg.norm(p - p_d), rel=1e-12, abs=1e-15)
    assert info["vel_error"] == pytest.approx(np.linalg.norm(v - v_d), rel=1e-12, abs=1e-15)
    assert info["tilt"] == pytest.approx(math.acos(np.clip(R[2, 2], -1, 1)), abs=1e-7)
    assert info["omega_norm"] == pytest.approx(np.linalg.norm(w), rel=1e-12)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_reference_derivatives_are_consistent(task):
    """v, a, j, s (and psi_d, psi_dd) are the time derivatives of p (psi):
    central differences with h = 1e-4 s err by h^2/6 |x'''| <~ 1e-6 for the
    fastest reference (helix, |p^(6)| = 0.6 pi^6 = 577), round-off 1e-16/h."""
    env = gym.make(ID, task=task).unwrapped
    env.reset(seed=3)
    ref, h = env.reference, 1e-4
    T = getattr(ref, "T", 10.0)
    for t in np.linspace(0.05, min(T, 10.0) - 0.05, 23):
        r_p, r_m, r = ref(t + h), ref(t - h), ref(t)
        for k in range(4):
            np.testing.assert_allclose(
                (r_p[k] - r_m[k]) / (2 * h),
                r[k + 1],
                rtol=0,
                atol=2e-6 * max(1.0, np.abs(r[k + 1]).max()),
            )
        y_p, y_m, y = ref.yaw(t + h), ref.yaw(t - h), ref.yaw(t)
        for k in range(2):
            assert (y_p[k] - y_m[k]) / (2 * h) == pytest.approx(
                y[k + 1], abs=2e-6 * max(1, abs(y[k + 1]))
            )
        assert all(x.shape == (3,) and np.all(np.isfinite(x)) for x in r)


def test_task_references_are_the_documented_curves():
    env = gym.make(ID, task="helix").unwrapped
    env.reset(seed=0)
    for t in (0.0, 0.3, 1.7):
        np.testing.assert_allclose(
            env.reference(t)[0],
            [0.4 * t, 0.4 * math.sin(math.pi * t), 0.6 * math.cos(math.pi * t)],
            atol=1e-15,
        )
        assert env.reference.yaw(t)[0] == pytest.approx(
            math.pi * t
        )  # b1d = (cos pi t, sin pi t, 0)
    env = gym.make(ID, task="circle").unwrapped
    env.reset(seed=0)
    ts = np.linspace(0, 5, 41)
    P = np.array([env.reference(t)[0] for t in ts])
    np.testing.assert_allclose(P[0], 0.0, atol=1e-15)  # starts at the origin
    np.testing.assert_allclose(P[-1], P[0], atol=1e-12)  # 0.2 Hz: period 5 s
    centre = P[:-1].mean(axis=0)  # 40 equally spaced points over one period
    np.testing.assert_allclose(np.linalg.norm(P - centre, axis=1), 1.0, atol=1e-12)  # radius 1 m
    np.testing.assert_allclose(P[:, 2], 0.0, atol=1e-15)  # horizontal
    env = gym.make(ID, task="figure8").unwrapped
    env.reset(seed=0)
    P = np.array([env.reference(t)[0] for t in np.linspace(0, 10, 81)])
    np.testing.assert_allclose(P[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(P[-1], 0.0, atol=1e-12)  # 0.1 Hz
    np.testing.assert_allclose(P[:, 2], 0.0, atol=1e-15)
    env = gym.make(ID, task="setpoint").unwrapped
    targets = []
    for seed in range(5):
        env.reset(seed=seed)
        p_d = env.reference(3.0)[0]
        assert np.all(np.abs(p_d) <= 2.0) and np.all(env.reference(3.0)[1] == 0.0)
        assert -math.pi <= env.reference.yaw(0.0)[0] <= math.pi
        targets.append(p_d)
    assert len({tuple(x) for x in targets}) == 5  # random per episode
    for task in ("hover", "recovery"):
        env = gym.make(ID, task=task).unwrapped
        env.reset(seed=0)
        assert all(np.all(x == 0.0) for x in env.reference(1.3))


@needs_minsnap
def test_minsnap_reference_passes_its_waypoints_from_rest():
    env = gym.make(ID, task="minsnap").unwrapped
    env.reset(seed=4)
    ref = env.reference
    w = np.asarray(ref.waypoints)
    assert w.shape == (4, 3) and np.all(w[0] == 0.0) and np.all(np.abs(w) <= 2.0)
    for k, t in enumerate(np.r_[0.0, np.cumsum(ref.durations)]):
        np.testing.assert_allclose(ref(t)[0], w[k], atol=1e-9)
    for x in ref(0.0)[1:4]:  # at rest at the start: v = a = j = 0
        np.testing.assert_allclose(x, 0.0, atol=1e-9)
    env.reset(seed=5)
    assert not np.array_equal(np.asarray(env.reference.waypoints), w)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_reset_per_task(task):
    env = gym.make(ID, task=task).unwrapped
    s = env.obs_slices
    tilts = []
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        assert not any(info[k] for k in ("diverged", "ground_contact", "out_of_box"))
        assert info["clipped_fraction"] == 0.0 and info["time"] == 0.0
        p, v, R, w = _notes_state_from_mujoco(env)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        p_d, v_d = env.reference(0.0)[:2]
        if task == "hover":
            r = env.hover_radius
            assert np.all(np.abs(p) <= r) and np.all(np.abs(v) <= r) and np.all(np.abs(w) <= r)
            assert info["tilt"] <= math.radians(30.0) + 1e-9
        elif task == "recovery":
            np.testing.assert_array_equal(p, 0.0)
            np.testing.assert_array_equal(v, 0.0)
            np.testing.assert_array_equal(w, 0.0)
            assert 0.5 * env.recovery_angle - 1e-9 <= info["tilt"] <= env.recovery_angle + 1e-9
            # tilted about a horizontal axis: no yaw component
            axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
            assert abs(axis[2]) <= 1e-12 * max(1.0, np.linalg.norm(axis))
        elif task in ("helix", "setpoint"):
            # Lee's case I starts at rest at the origin, level (not on the helix)
            np.testing.assert_array_equal(p, 0.0)
            np.testing.assert_array_equal(v, 0.0)
            np.testing.assert_allclose(R, np.eye(3), atol=1e-15)
            np.testing.assert_array_equal(w, 0.0)
            np.testing.assert_allclose(obs[s["pos_error"]], -p_d, atol=1e-15)
        else:  # circle, figure8, minsnap: on the reference, level, not rotating
            np.testing.assert_allclose(p, p_d, atol=1e-15)
            np.testing.assert_allclose(v, v_d, atol=1e-15)
            np.testing.assert_allclose(R, np.eye(3), atol=1e-15)
            np.testing.assert_array_equal(w, 0.0)
            assert info["pos_error"] <= 1e-15 and info["vel_error"] <= 1e-15
        tilts.append(info["tilt"])
    if task == "recovery":
        assert max(tilts) > 0.9 * env.recovery_angle and min(tilts) < 0.65 * env.recovery_angle
        assert max(tilts) > math.radians(160)  # Lee's case II: up to 178 deg
    if task == "hover":
        assert len(set(tilts)) == 12  # random


def test_recovery_angle_keyword_sets_the_range():
    env = gym.make(ID, task="recovery", recovery_angle=math.pi).unwrapped
    tilts = [env.reset(seed=s)[1]["tilt"] for s in range(20)]
    assert all(0.5 * math.pi - 1e-9 <= t <= math.pi + 1e-9 for t in tilts)
    env = gym.make(ID, task="hover", hover_radius=0.0).unwrapped
    env.reset(seed=0)
    p, v, _, w = _notes_state_from_mujoco(env)
    assert np.all(p == 0.0) and np.all(v == 0.0) and np.all(w == 0.0)


def test_reset_options_set_the_state():
    env = gym.make(ID).unwrapped
    s = env.obs_slices
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # yaw 90 deg
    obs, info = env.reset(
        seed=0,
        options={"p": [0.4, -1.1, 0.3], "v": [1.0, 2.0, -3.0], "R": R, "omega": [0.1, -0.2, 0.3]},
    )
    np.testing.assert_array_equal(obs[s["pos_error"]], [0.4, -1.1, 0.3])  # hover: p_d = 0
    np.testing.assert_array_equal(obs[s["vel_error"]], [1.0, 2.0, -3.0])
    np.testing.assert_allclose(obs[s["R"]].reshape(3, 3), R, atol=1e-15)
    np.testing.assert_array_equal(obs[s["omega"]], [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(info["position"], [0.4, -1.1, 0.3])
    # options leave the other, random parts of the reset as they were
    a, _ = env.reset(seed=5, options={"p": [0.0, 0.0, 0.0]})
    b, _ = gym.make(ID).unwrapped.reset(seed=5)
    np.testing.assert_array_equal(a[3:], b[3:])
    for bad, match in [
        ({"p": [0.4]}, "reset option p"),
        ({"v": [0.0, np.nan, 0.0]}, "reset option v"),
        ({"omega": np.zeros((3, 1))}, "reset option omega"),
        ({"R": np.eye(2)}, "reset option R"),
        ({"R": 2 * np.eye(3)}, "reset option R"),
        ({"R": np.diag([1.0, 1.0, -1.0])}, "reset option R"),
    ]:  # a reflection
        with pytest.raises(ValueError, match=match) as err:
            env.reset(seed=0, options=bad)
        assert "Quadrotor-v0" in str(err.value)


def test_thrust_limits_are_the_action_box_and_the_documented_defaults():
    """thrust_limits set the action box; without motor lag the thrust is the
    clipped command (clipping itself: tests/test_env_contract.py)."""
    env = gym.make(ID, thrust_limits=(2.0, 20.0)).unwrapped
    np.testing.assert_array_equal(env.action_space.low, 2.0)
    np.testing.assert_array_equal(env.action_space.high, 20.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([25.0, 10.0, 0.0, 12.0]))
    assert info["clipped_fraction"] == 0.5
    np.testing.assert_array_equal(info["thrust_cmd"], [20.0, 10.0, 2.0, 12.0])
    np.testing.assert_array_equal(info["thrust"], [20.0, 10.0, 2.0, 12.0])  # no lag: thrust = cmd
    # the documented defaults: [0, 2.5 m g / 4] and lee2010's (-200, 200)
    env = gym.make(ID).unwrapped
    np.testing.assert_allclose(env.action_space.high, 2.5 * HOVER, rtol=1e-15)
    np.testing.assert_array_equal(env.action_space.low, 0.0)
    env = gym.make(ID, vehicle="lee2010").unwrapped
    np.testing.assert_array_equal(env.action_space.low, -200.0)
    np.testing.assert_array_equal(env.action_space.high, 200.0)
    assert env.hover_thrust == HOVER  # same airframe


@pytest.mark.parametrize("floor_depth", [2.0, 0.5])
def test_zero_thrust_falls_onto_the_floor_and_terminates(floor_depth):
    """From rest at the origin with no thrust the hull (half-height 0.035 m)
    meets the floor after falling floor_depth - 0.035 m, at
    t_c = sqrt(2 (floor_depth - 0.035) / g): the episode ends at the first
    action step after t_c, and not before."""
    env = gym.make(ID, floor_depth=floor_depth).unwrapped
    env.reset(seed=0, options=REST)
    t_c = math.sqrt(2 * (floor_depth - 0.035) / G)
    for _ in range(200):
        obs, r, terminated, truncated, info = env.step(np.zeros(4))
        if terminated:
            break
        assert not info["ground_contact"]
    assert terminated and not truncated and info["ground_contact"]
    assert not info["out_of_box"] and not info["diverged"]
    assert t_c <= info["time"] < t_c + env.action_dt + 1e-12
    # it is on the floor, at floor_depth below the origin of Lee's frame (z down)
    assert abs(info["position"][2] - (floor_depth - 0.035)) < 0.1
    assert np.all(np.isfinite(obs)) and np.isfinite(r)


@pytest.mark.parametrize(
    "v0, axis", [((5.0, 0.0, 0.0), 0), ((0.0, -5.0, 0.0), 1), ((0.0, 0.0, -5.0), 2)]
)
def test_leaving_the_box_terminates(v0, axis):
    """Hover thrust, level, constant velocity 5 m/s, box = 1 m: |p_i| > 1 for
    the first time at the step ending t = 0.21 s (at 0.20 it is exactly 1.0,
    to round-off)."""
    env = gym.make(ID, box=1.0).unwrapped
    env.reset(seed=0, options=dict(REST, v=v0))
    for k in range(1, 100):
        obs, r, terminated, truncated, info = env.step(np.full(4, HOVER))
        if terminated:
            break
        assert not info["out_of_box"]
    assert k in (20, 21) and abs(info["position"][axis]) > 1.0
    assert info["out_of_box"] and not info["ground_contact"] and not info["diverged"]
    assert np.all(np.isfinite(obs))


def test_huge_thrust_ends_the_episode_by_its_documented_cause():
    """(a) absurd thrust_limits (0, 1e12) with 1e12 N per rotor: MuJoCo flags
    the huge control (mjWARN_BADCTRL) and resets itself; the env undoes the
    step, reports diverged, and returns the last good (finite) observation.
    (What every divergence guarantees, with a healthy reset after it, for
    every variant: tests/test_env_contract.py.)"""
    env = gym.make(ID, thrust_limits=(0.0, 1e12)).unwrapped
    obs0, _ = env.reset(seed=0, options=REST)
    obs, r, terminated, truncated, info = env.step(np.full(4, 1e12))
    warn = env.data.warning
    assert (
        warn[mujoco.mjtWarning.mjWARN_BADCTRL].number
        + warn[mujoco.mjtWarning.mjWARN_BADQACC].number
        > 0
    )
    assert terminated and info["diverged"] and not truncated
    np.testing.assert_array_equal(obs, obs0)  # undone, not teleported to qpos0
    assert np.isfinite(r) and env.observation_space.contains(obs)
    assert all(np.all(np.isfinite(v)) for v in info.values() if isinstance(v, (float, np.ndarray)))
    # (b) fast but legal: 1e9 N without a speed limit leaves the box in one
    # step (a ~ 9e8 m/s^2): a documented out-of-box end, finite too
    env = gym.make(ID, thrust_limits=(0.0, 1e12), max_qvel=1e300).unwrapped
    env.reset(seed=0, options=REST)
    obs, r, terminated, _, info = env.step(np.full(4, 1e9))
    assert terminated and info["out_of_box"] and not info["diverged"]
    assert np.all(np.isfinite(obs)) and np.isfinite(r)
    # (c) faster than max_qvel (1e3 m/s default): 1e5 N per rotor reaches
    # 4e5 / 4.34 * 0.01 = 922 m/s in one step and more in the next
    env = gym.make(ID, thrust_limits=(0.0, 1e5), box=1e6).unwrapped
    env.reset(seed=0, options=REST)
    for k in range(5):
        prev = env._observe()[0]
        obs, r, terminated, _, info = env.step(np.full(4, 1e5))
        if terminated:
            break
    assert k == 1 and info["diverged"] and not info["out_of_box"]
    np.testing.assert_array_equal(obs, prev)
    assert np.all(np.isfinite(obs))


def test_timing_substeps_and_held_action():
    env = gym.make(ID, sim_dt=0.0005, action_dt=0.004).unwrapped
    assert env.n_substeps == 8 and env.model.opt.timestep == 0.0005
    env.reset(seed=0, options=REST)
    a = np.array([10.0, 11.0, 12.0, 13.0])
    _, _, _, _, info = env.step(a)
    assert info["time"] == pytest.approx(0.004, abs=1e-15)
    np.testing.assert_array_equal(env.data.ctrl, a)  # held
    assert env.metadata["render_fps"] == 250
    with pytest.raises(ValueError, match="integer multiple"):
        QuadrotorEnv(sim_dt=0.001, action_dt=0.0015)


def test_gust_alone_is_seeded():
    """Same start (reset options), different seeds: only the gust differs."""

    def run(seed):
        env = gym.make(ID, gust=1.0).unwrapped
        env.reset(seed=seed, options=REST)
        return np.array([env.step(np.full(4, HOVER))[0] for _ in range(10)])

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def _masks(img):
    r, g, b = (img[..., i].astype(int) for i in range(3))
    front = (r > 150) & (g < 100) & (b < 100)  # front rotor (0.9 0.2 0.15)
    rotors = (b > 120) & (r < 100) & (b - r > 60)  # other rotors (0.2 0.45 0.8)
    return front, rotors


def test_rgb_array_frame_shows_the_vehicle_and_its_heading():
    env = gym.make(ID, render_mode="rgb_array", width=320, height=320).unwrapped
    env.reset(seed=0, options=REST)
    img = env.render()
    assert img.shape == (320, 320, 3) and img.dtype == np.uint8
    assert img.std() > 10  # not blank
    front, rotors = _masks(img)
    assert front.sum() > 20, "front rotor not visible"
    assert rotors.sum() > 80, "rotors not visible"
    # yawing by 180 deg puts the red front rotor on the other side of the rest
    dx = np.nonzero(front)[1].mean() - np.nonzero(rotors)[1].mean()
    Rz = np.diag([-1.0, -1.0, 1.0])
    env.reset(seed=0, options=dict(REST, R=Rz))
    front2, rotors2 = _masks(env.render())
    dx2 = np.nonzero(front2)[1].mean() - np.nonzero(rotors2)[1].mean()
    assert abs(dx) > 5 and abs(dx2) > 5 and np.sign(dx) != np.sign(dx2)
    # the chase camera follows the vehicle: moved by 1.7 m (toward the camera,
    # MuJoCo (-1, -1, 1)) it is still in the frame, and looks bigger
    env.reset(seed=0, options=dict(REST, p=[-1.0, 1.0, -1.0]))
    front3, rotors3 = _masks(env.render())
    assert front3.sum() > front.sum() and rotors3.sum() > rotors.sum()
    env.close()
    env.close()  # closing twice is allowed


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task": "loop"}, "task must be one of"),
        ({"vehicle": "bebop"}, "vehicle"),
        ({"thrust_limits": (10.0, 5.0)}, "thrust_limits"),
        ({"thrust_limits": (0.0, math.inf)}, "thrust_limits"),
        ({"thrust_limits": (0.0, math.nan)}, "thrust_limits"),
        ({"thrust_limits": 5.0}, "thrust_limits"),
        ({"thrust_limits": (0.0, 1.0, 2.0)}, "thrust_limits"),
        ({"thrust_limits": ("a", "b")}, "thrust_limits"),
        ({"motor_tau": 0.0}, "motor_tau"),
        ({"motor_tau": -0.01}, "motor_tau"),
        ({"motor_tau": math.nan}, "motor_tau"),
        ({"wind": (1.0, 2.0)}, "wind"),
        ({"wind": ((1.0, 2.0, 3.0),)}, "wind"),
        ({"wind": (0.0, math.inf, 0.0)}, "wind"),
        ({"gust": -1.0}, "gust"),
        ({"gust_tau": 0.0}, "gust_tau"),
        ({"recovery_angle": math.pi + 0.01}, "recovery_angle"),
        ({"recovery_angle": -0.1}, "recovery_angle"),
        ({"hover_radius": -0.1}, "hover_radius"),
        ({"episode_seconds": 0.0}, "episode_seconds"),
        ({"box": -1.0}, "box"),
        ({"floor_depth": 0.0}, "floor_depth"),
        ({"w_pos": -1.0}, "w_pos"),
        ({"sim_dt": -1.0}, "sim_dt"),
        ({"action_dt": 0.0015}, "integer multiple"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"max_qvel": 0.0}, "max_qvel"),
        ({"width": 8}, "width"),
    ],
    ids=lambda v: str(v) if isinstance(v, dict) else "",
)
def test_bad_keywords_raise_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        QuadrotorEnv(**kwargs)
    assert "Quadrotor-v0" in str(err.value)


def test_non_numeric_wind_names_the_env():
    # (a bug found and fixed: numpy's bare conversion error used to escape)
    with pytest.raises(ValueError, match="Quadrotor-v0: wind"):
        QuadrotorEnv(wind="abc")


def test_reward_terms_add_up_and_are_documented():
    kw = dict(w_pos=2.0, w_vel=0.3, w_att=1.5, w_rate=0.05, w_thrust=0.2)
    env = gym.make(ID, **kw).unwrapped
    env.reset(seed=0)
    a = np.array([HOVER + 2.0, HOVER, HOVER - 1.0, HOVER])
    obs, r, _, _, info = env.step(a)
    s = env.obs_slices
    terms = ("reward_pos", "reward_vel", "reward_att", "reward_rate", "reward_thrust")
    # the terms (their sum is the reward: tests/test_env_contract.py)
    assert [k for k in info if k.startswith("reward_")] == [*terms, "reward_crash"]
    e_x, e_v, w = obs[s["pos_error"]], obs[s["vel_error"]], obs[s["omega"]]
    R = obs[s["R"]].reshape(3, 3)
    assert info["reward_pos"] == pytest.approx(-2.0 * math.sqrt(float(e_x @ e_x)), rel=1e-14)
    assert info["reward_vel"] == pytest.approx(-0.3 * float(e_v @ e_v), rel=1e-14)
    assert info["reward_att"] == pytest.approx(
        -1.5 * (1.0 - float(R[:, 2] @ [0, 0, 1])), rel=1e-12, abs=1e-16
    )
    assert info["reward_rate"] == pytest.approx(-0.05 * float(w @ w), rel=1e-14)
    df = (a - HOVER) / HOVER
    assert info["reward_thrust"] == pytest.approx(-0.2 * float(df @ df), rel=1e-12)
    # at hover, level, at the target: zero reward (its maximum)
    env.reset(seed=0, options=REST)
    _, r, _, _, info = env.step(np.full(4, HOVER))
    assert abs(r) < 1e-20
    text = importlib.import_module(QuadrotorEnv.__module__).__doc__
    for key in (
        "pos_error",
        "vel_error",
        "R",
        "omega",
        "acc_des",
        "jerk_des",
        "snap_des",
        "yaw_des",
    ):
        assert f"``{key}``" in text and key in env.obs_slices
    for key in ("ground_contact", "out_of_box"):
        assert key in info and f'info["{key}"]' in text
    for key in ("tilt", "thrust", "thrust_cmd", "clipped_fraction", "diverged", "time", "position"):
        assert key in info


@pytest.mark.parametrize("env_id", [ID, "ctrlgym/Hexarotor-v0"])
def test_without_floor_ends_episode_the_vehicle_rests_on_the_floor_and_takes_off_again(env_id):
    """floor_ends_episode=False: zero thrust from rest falls as with the
    default, bit for bit, up to the contact step; then the hull rests at
    floor_depth - 0.035 m (half its height) with no crash term, the episode
    is truncated, not terminated, and 1.5 x hover thrust lifts it off the
    floor again."""
    kw = {"floor_depth": 0.5, "episode_seconds": 2.0, "crash_penalty": 7.0}
    ends, rests = gym.make(env_id, **kw), gym.make(env_id, floor_ends_episode=False, **kw)
    n_rotors = ends.action_space.shape[0]
    for e in (ends, rests):
        e.reset(seed=0, options=REST)
    zero = np.zeros(n_rotors)
    while True:
        _, r_end, term_end, _, info_end = ends.step(zero)
        _, r, term, trunc, info = rests.step(zero)
        if term_end:
            break
        assert (r, term, trunc) == (r_end, False, False)
    assert info_end["ground_contact"] and info_end["reward_crash"] < -7.0
    assert info["ground_contact"] and not (term or trunc)
    assert info["reward_crash"] == 0.0
    assert r == pytest.approx(r_end - info_end["reward_crash"], rel=1e-13)
    for _ in range(50):  # 0.5 s on the floor
        _, r, term, trunc, info = rests.step(zero)
        assert info["ground_contact"] and info["reward_crash"] == 0.0 and not term
    assert abs(info["position"][2] - (0.5 - 0.035)) < 1e-3 and info["vel_error"] < 1e-3
    lift = np.full(n_rotors, 1.5 * rests.unwrapped.hover_thrust)
    while not (term or trunc):
        _, r, term, trunc, info = rests.step(lift)
    assert trunc and not term and not info["ground_contact"]
    assert rests.unwrapped.steps == rests.unwrapped.max_steps
    assert info["position"][2] < 0.5 - 0.035 - 0.1  # climbed (z is down)


def test_crash_penalty_is_paid_once_on_the_crashing_step():
    """With zero thrust the vehicle falls onto the floor; the penalty changes
    only the reward of the terminating step, by exactly -crash_penalty."""
    rewards = {}
    for penalty in (0.0, 50.0):
        env = gym.make(ID, crash_penalty=penalty, crash_cost_to_go=False)
        env.reset(seed=3)
        rs, done = [], False
        while not done:
            _, r, term, trunc, info = env.step(np.zeros(4))
            rs.append(r)
            done = term or trunc
        assert term and info["ground_contact"]
        assert info["reward_crash"] == -penalty
        rewards[penalty] = np.array(rs)
    assert len(rewards[0.0]) == len(rewards[50.0]) < 1000
    assert np.array_equal(rewards[0.0][:-1], rewards[50.0][:-1])
    assert rewards[50.0][-1] - rewards[0.0][-1] == pytest.approx(-50.0, abs=1e-9)
    with pytest.raises(ValueError, match="crash_penalty"):
        gym.make(ID, crash_penalty=-1.0)


@pytest.mark.parametrize("how", ["floor", "box"])
def test_a_crash_costs_the_crash_states_reward_to_the_end(how):
    """crash_cost_to_go (default): the crashing step pays its own reward once
    more per step left, so the episode's return is what staying at the crash
    state until truncation would give; a crash can never be cheaper than
    flying on at that cost. Floor contact (zero thrust) and leaving the box
    (full thrust from a start near the box's top)."""
    env = gym.make(ID, box=3.0)
    start = {"p": np.zeros(3)} if how == "floor" else {"p": np.array([0.0, 0.0, -2.5])}
    thrust = 0.0 if how == "floor" else env.unwrapped.thrust_limits[1]
    env.reset(seed=3, options={**start, "v": np.zeros(3), "omega": np.zeros(3), "R": np.eye(3)})
    rs, done = [], False
    while not done:
        _, r, term, trunc, info = env.step(np.full(4, thrust))
        rs.append(r)
        done = term or trunc
    assert term and info["ground_contact" if how == "floor" else "out_of_box"]
    steps, max_steps = len(rs), env.unwrapped.max_steps
    # the crashing step's reward without the crash term, summed as the env does
    own = sum(info[f"reward_{k}"] for k in ("pos", "vel", "att", "rate", "thrust"))
    assert own < 0 and steps < max_steps
    assert info["reward_crash"] == pytest.approx((max_steps - steps) * own, rel=1e-14)
    assert sum(rs) == pytest.approx(sum(rs[:-1]) + (max_steps - steps + 1) * own, rel=1e-12)
    # off: the crash term is -crash_penalty alone
    env = gym.make(ID, box=3.0, crash_cost_to_go=False)
    env.reset(seed=3, options={**start, "v": np.zeros(3), "omega": np.zeros(3), "R": np.eye(3)})
    done = False
    while not done:
        _, r, term, trunc, info = env.step(np.full(4, thrust))
        done = term or trunc
    assert info["reward_crash"] == 0.0
    with pytest.raises(ValueError, match="crash_cost_to_go"):
        gym.make(ID, crash_cost_to_go=1)


@pytest.mark.parametrize("env_id", [ID, "ctrlgym/Hexarotor-v0"])
def test_the_precision_term_is_a_gaussian_of_the_position_error_and_absent_by_default(env_id):
    """reward_precision = w exp(-||e_x||^2 / s^2) (module docstring), added to
    the reward and to a crash's cost-to-go; the default (w_precision 0) has
    no such term and the same terms as before the option existed."""
    start = {"p": np.array([0.02, -0.03, 0.01]), "v": np.zeros(3), "omega": np.zeros(3)}
    start["R"] = np.eye(3)
    base = gym.make(env_id).unwrapped
    base.reset(seed=0, options=start)
    a = base.neutral_action()
    _, r0, _, _, info0 = base.step(a)
    assert "reward_precision" not in info0
    env = gym.make(env_id, w_precision=0.3, precision_scale=0.04).unwrapped
    env.reset(seed=0, options=start)
    _, r, _, _, info = env.step(a)
    e = info["pos_error"]
    assert 0.02 < e < 0.08  # the term is neither ~0.3 nor ~0 here
    # 1e-14: pos_error is the square root of the squared error the term uses
    assert info["reward_precision"] == pytest.approx(0.3 * math.exp(-((e / 0.04) ** 2)), rel=1e-14)
    assert r == pytest.approx(r0 + info["reward_precision"], rel=1e-15, abs=1e-15)
    for k in ("pos", "vel", "att", "rate", "thrust", "crash"):
        assert info[f"reward_{k}"] == info0[f"reward_{k}"]
    np32 = gym.make(env_id, w_precision=np.float32(0.3), precision_scale=np.float64(0.04))
    assert np32.unwrapped.precision == (pytest.approx(0.3), 0.04)  # numpy scalars are numbers
    # extreme values of both keywords: test_bad_input_envs.py
    # a crash (zero thrust to the floor) pays the term too, once per step left
    env = gym.make(env_id, w_precision=0.3, precision_scale=3.0)  # wide: not ~0 at the floor
    env.reset(seed=3, options={**start, "p": np.zeros(3)})
    done, steps = False, 0
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        done, steps = term or trunc, steps + 1
    assert term and info["ground_contact"] and info["reward_precision"] > 0.1
    own = sum(info[f"reward_{k}"] for k in ("pos", "vel", "att", "rate", "thrust", "precision"))
    left = env.unwrapped.max_steps - steps
    assert info["reward_crash"] == pytest.approx(left * own, rel=1e-14)

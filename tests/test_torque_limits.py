"""Bounded effort in the arm's built-in controllers: ``joint_torque_limit``
with priority-preserving saturation, and ``u_max`` on the commanded task
accelerations (docs/theory.md §2.8).

What must hold, each a number that can fail: torques never exceed the limit;
a limit that never binds changes nothing, bit for bit; under saturation the
levels are scaled from the lowest up, so task 1 does as well as it does with
the lower tasks removed (to the hold error) while a plain clip of the summed
torque does visibly worse; tau_null is the first to go, and ``info`` says so;
the numpy, compiled and batched paths agree.
"""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ctrlgym.baselines.experiments import hierarchy as H
from ctrlgym.envs.arm import dynamics, hierarchy, saturation
from ctrlgym.envs.registration import ARM_ID

# the scenario of the issue: 4 links of 1 m at 1 kHz, tip xy to (2, 1), the
# end of link 2 to a height y2 (3 m is out of its 2 m reach), then posture
STACK_KW = dict(n_links=4, link_lengths=1.0, action_dt=0.001)


def _stack(y2, u_max=None, lower=True):
    return H.effort_stack(y2, u_max, lower)


def _run_stack(y2, seconds, limit=None, u_max=None, lower=True, sim_dt=0.001):
    env = gym.make(
        ARM_ID,
        task_stack=_stack(y2, u_max, lower),
        joint_torque_limit=limit,
        episode_seconds=seconds,
        sim_dt=sim_dt,
        **STACK_KW,
    ).unwrapped
    env.reset(seed=4)
    rows = {"x1": [], "torque": [], "speed": [], "scales": [], "clipped": [], "errors": []}
    for _ in range(int(round(seconds / 0.001))):
        _, _, term, trunc, info = env.step(np.zeros(4))
        rows["x1"].append(hierarchy.task_point(env.model, env.data, env.task_stack[0])[:2].copy())
        rows["torque"].append(np.abs(info["joint_torque"]).max())
        rows["speed"].append(np.abs(env.data.qvel).max())
        rows["errors"].append(info["task_errors"])
        if limit is not None:
            rows["scales"].append(info["torque_scales"])
            rows["clipped"].append(info["torque_clipped"])
        assert not term
    return {k: np.array(v) for k, v in rows.items()}


def test_the_unbounded_controller_of_the_scenario_is_violent():
    """Today's behaviour, the reason for the limit: 8.5 kN m and 81 rad/s."""
    r = _run_stack(3.0, 1.0)
    assert r["torque"].max() > 5000.0
    assert r["speed"].max() > 50.0


@pytest.mark.slow  # four 3 s runs of the stack, one at 2 kHz: the scenario's table row
def test_a_limit_and_u_max_bound_the_scenario_and_keep_task_1():
    """Limit 100 N m, u_max 1 m/s^2 (and 1 rad/s^2 on the posture): the
    limit binds (the lower levels are scaled), the torque never exceeds it,
    the joints stay below 10 rad/s (8.1 measured), task 1's hold torque is
    never clipped, and task 1 follows the path it has with the lower tasks
    removed to 1e-3 m (5.3e-4 m measured: the hold error of a torque held over
    a 1 ms step at these speeds; it halves with sim_dt)."""
    r = _run_stack(3.0, 3.0, limit=100.0, u_max=1.0)
    alone = _run_stack(3.0, 3.0, limit=100.0, lower=False)
    assert r["torque"].max() <= 100.0 * (1 + 1e-12)
    assert r["scales"].min() < 0.5  # it binds, and scales the lower levels
    assert not r["clipped"].any()
    assert r["speed"].max() < 10.0
    deviation = np.abs(r["x1"] - alone["x1"]).max()
    assert deviation < 1e-3
    fine = _run_stack(3.0, 3.0, limit=100.0, u_max=1.0, sim_dt=0.0005)
    fine_alone = _run_stack(3.0, 3.0, limit=100.0, lower=False, sim_dt=0.0005)
    assert np.abs(fine["x1"] - fine_alone["x1"]).max() < 0.7 * deviation


def test_a_limit_that_never_binds_is_bit_identical_to_none():
    free = _run_stack(0.5, 0.5)
    assert free["torque"].max() < 40.0
    limited = _run_stack(0.5, 0.5, limit=1000.0)
    for k in ("x1", "torque", "speed", "errors"):
        np.testing.assert_array_equal(free[k], limited[k])
    np.testing.assert_array_equal(limited["scales"], 1.0)
    for backend in ("numpy", "compiled"):
        for kw in ({}, dict(n_links=3, task="xy", link_lengths=1.0, x_target=1.5, y_target=0.5)):
            envs = [
                gym.make(ARM_ID, backend=backend, joint_torque_limit=lim, **kw)
                for lim in (None, 1e6)
            ]
            obs = [e.reset(seed=2)[0] for e in envs]
            a = np.full(envs[0].action_space.shape, 2.0)
            for _ in range(100):
                obs = [e.step(a)[0] for e in envs]
            np.testing.assert_array_equal(obs[0], obs[1])


def _naive_clip(levels, limit):
    return np.clip(np.sum(levels, axis=0), -limit, limit), [1.0] * (len(levels) - 1), False


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_under_saturation_the_lower_tasks_give_way_first(monkeypatch):
    """A limit of 20 N m cannot serve the reachable scenario (34 N m
    unlimited). Task 1 keeps its unlimited path to the hold error (5.9e-6 m
    measured) and does no worse than with the lower tasks removed; task 2
    pays (its mean error rises 7 %); a plain clip of the summed torque moves
    task 1 by 5.2e-4 m and raises its RMS error by 4 %."""
    limit = 20.0
    free = _run_stack(0.5, 2.0)
    assert free["torque"].max() > 1.5 * limit
    r = _run_stack(0.5, 2.0, limit=limit)
    alone = _run_stack(0.5, 2.0, limit=limit, lower=False)
    assert r["torque"].max() <= limit * (1 + 1e-12) and not r["clipped"].any()
    assert r["scales"].min() == 0.0  # some lower level dropped entirely
    assert r["scales"][:, 0].min() == 1.0  # task 1's acceleration never touched

    def rms(run):
        return np.sqrt(np.mean(np.sum((run["x1"] - (2.0, 1.0)) ** 2, axis=1)))

    moved = np.abs(r["x1"] - free["x1"]).max()
    assert moved < 2e-5
    assert rms(r) <= rms(alone) + 2e-5
    assert r["errors"][:, 1].mean() > 1.05 * free["errors"][:, 1].mean()
    monkeypatch.setattr(saturation, "saturate", _naive_clip)
    clipped = _run_stack(0.5, 2.0, limit=limit)
    assert np.abs(clipped["x1"] - free["x1"]).max() > 20 * moved
    assert rms(clipped) > 1.03 * rms(r)


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
@pytest.mark.parametrize("task", ["x", "xy"])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_tau_null_is_scaled_away_before_the_task(backend, task):
    """200 seeded starts, a random tau_null of up to 40 N m against a limit
    of 8 N m, one 1 ms physics step: the torque fits the limit; tau_null's
    level is scaled before the task's acceleration (a_null <= a_acc, and
    ``info`` says which); where only tau_null was scaled, the task moves as
    without it, to the hold error of the step -- no more than the unlimited
    tau_null itself leaks -- while a plain clip of the sum moves it visibly."""
    kw = dict(n_links=3, link_lengths=1.0, x_target=1.5, y_target=0.5, task=task, tau_max=50.0)
    kw.update(action_dt=0.001, backend=backend)
    env = gym.make(ARM_ID, joint_torque_limit=8.0, **kw).unwrapped
    ref = gym.make(ARM_ID, **kw).unwrapped
    s = env.obs_slices["task_dot"]
    rng = np.random.default_rng(0)
    null_only, worst_clip = 0, 0.0
    for seed in range(200):
        tau = rng.uniform(-40.0, 40.0, 3)
        env.reset(seed=seed)
        obs, _, _, _, info = env.step(tau)
        ref.reset(seed=seed)
        obs_ref = ref.step(np.zeros(3))[0]
        ref.reset(seed=seed)
        obs_free = ref.step(tau)[0]
        assert np.abs(info["joint_torque"]).max() <= 8.0 * (1 + 1e-12)
        a_acc, a_null = info["torque_scales"]
        assert a_null <= a_acc
        if a_acc == 1.0 and a_null < 1.0 and not info["torque_clipped"]:
            null_only += 1
            moved = np.abs(obs[s] - obs_ref[s]).max()
            assert moved <= np.abs(obs_free[s] - obs_ref[s]).max() + 1e-12
            assert moved < 2e-4
            # the plain clip of the summed torque, from the same start
            clip_tau = np.clip(_free_torque(ref, seed, tau), -8.0, 8.0)
            worst_clip = max(worst_clip, _task_velocity_under(ref, seed, clip_tau, s, obs_ref))
    assert null_only > 100
    assert worst_clip > 100 * 2e-4


def _free_torque(env, seed, tau):
    """The unlimited controller's total torque [N m] of the first physics
    step from the start of ``seed`` under ``tau``."""
    env.reset(seed=seed)
    return env.step(tau)[4]["joint_torque"]


def _task_velocity_under(env, seed, joint_torque, s, obs_ref):
    """|x_dot - x_dot_ref| after one physics step from the start of ``seed``
    with ``joint_torque`` applied as it is (the naive clip's torque)."""
    env.reset(seed=seed)
    m, d = env.model, env.data
    mujoco.mj_fwdPosition(m, d)
    mujoco.mj_fwdVelocity(m, d)
    d.qfrc_applied[:] = joint_torque
    mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_VEL, 0)
    mujoco.mj_RungeKutta(m, d, 4)
    mujoco.mj_forward(m, d)
    J = dynamics.site_jacobian(m, d, env.site_id)[: env.m]
    return float(np.abs(J @ d.qvel - obs_ref[s]).max())


def test_u_max_bounds_the_single_tasks_commanded_acceleration():
    """From 1.13 m off the target, u = kp e = 113 m/s^2; with u_max 5 m/s^2
    the end effector's acceleration stays within 5 m/s^2 (plus the hold
    error of the step)."""
    for u_max, bound in ((None, None), (5.0, 5.0)):
        env = gym.make(ARM_ID, u_max=u_max, action_dt=0.001).unwrapped
        env.reset(seed=0, options={"q": [0.5, -1.0], "q_dot": [0.0, 0.0]})
        x_dot = [0.0]
        for _ in range(300):
            obs, *_ = env.step(np.zeros(2))
            x_dot.append(obs[env.obs_slices["task_dot"]][0])
        acc = np.abs(np.diff(x_dot)) / 0.001
        if bound is None:
            assert acc.max() > 100.0
        else:
            assert acc.max() < bound * 1.01
            assert acc.max() > 0.9 * bound  # and it is the bound that acts


@pytest.mark.parametrize("task", ["x", "xy"])
def test_the_compiled_and_batched_paths_saturate_as_the_numpy_path(task):
    kw = dict(
        n_links=3,
        link_lengths=1.0,
        x_target=1.5,
        y_target=0.5,
        task=task,
        tau_max=50.0,
        joint_torque_limit=(6.0, 5.0, 4.0),
        u_max=3.0,
    )
    a = np.array([30.0, -20.0, 25.0])
    num = gym.make(ARM_ID, backend="numpy", **kw)
    com = gym.make(ARM_ID, backend="compiled", **kw)
    vec = gym.make_vec(ARM_ID, num_envs=2, vectorization_mode="vector_entry_point", **kw)
    num.reset(seed=6)
    com.reset(seed=6)
    vec.reset(seed=5)
    for _ in range(150):
        o_n, _, _, _, i_n = num.step(a)
        o_c, _, _, _, i_c = com.step(a)
        o_v, _, _, _, i_v = vec.step(np.stack([a, a]))
        np.testing.assert_array_equal(o_v[1], o_c)
        np.testing.assert_array_equal(i_v["torque_scales"][1], i_c["torque_scales"])
        np.testing.assert_allclose(o_n, o_c, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(i_n["torque_scales"], i_c["torque_scales"], atol=1e-6)
    assert i_c["torque_scales"].min() < 1.0


def test_saturate_scales_from_the_lowest_level_up():
    lim = np.array([1.0, 1.0])
    hold, acc, null = np.array([0.5, 0.0]), np.array([0.3, 0.2]), np.array([0.4, -2.0])
    tau, scales, clipped = saturation.saturate([hold, acc, null], lim)
    # hold + acc = (0.8, 0.2) fits; null gets a = min((1-0.8)/0.4, (-1-0.2)/-2) = 0.5
    assert scales == [1.0, pytest.approx(0.5, rel=1e-12)] and not clipped
    np.testing.assert_allclose(tau, [1.0, -0.8])
    tau, scales, clipped = saturation.saturate([hold, np.array([1.0, 0.0]), null], lim)
    assert scales == [0.5, 0.0] and not clipped  # null dropped, then acc halved
    tau, scales, clipped = saturation.saturate([np.array([2.0, 0.0]), acc, null], lim)
    assert clipped and scales == [0.0, 0.0]
    np.testing.assert_array_equal(tau, [1.0, 0.0])


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"joint_torque_limit": (1.0, 2.0, 3.0)}, "joint_torque_limit needs 2 values"),
        ({"joint_torque_limit": 0.0}, "joint_torque_limit must be positive"),
        ({"u_max": -1.0}, "u_max"),
        ({"u_max": 1.0, "task_stack": _stack(0.5), "n_links": 4}, "give u_max in each task"),
    ],
)
def test_bad_bounds_are_named(kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ARM_ID, **kw)


def test_numpy_scalars_set_the_bounds():
    env = gym.make(ARM_ID, joint_torque_limit=np.float32(3.0), u_max=np.int64(2)).unwrapped
    np.testing.assert_array_equal(env.joint_torque_limit, [3.0, 3.0])
    assert env.u_max == 2.0
    with pytest.raises(ValueError, match="u_max"):
        hierarchy.parse_stack([{"kind": "posture", "u_max": -2.0}], (1.0, 1.0))

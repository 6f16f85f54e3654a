"""Joint position and speed limits kept by SNS (docs/theory.md (51d)-(51h)).

The bounded-effort scenario of ``train.py reproduce hierarchy``: 4 links of
1 m, tip to (2, 1) m, elbow to y = 3 m (out of reach), posture third, 1 kHz,
the start of seed 4. Task 1's deviation is measured against the same stack
with a reachable elbow (y = 0.5 m), under the same limits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ctrlgym.baselines.experiments.hierarchy import (
    LIMIT_ROWS,
    LIMIT_SPEED,
    deviation,
    limit_run,
    limit_stack,
    position_limit_case,
)
from ctrlgym.envs.arm import joint_limits as JL
from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv

DT = 0.001


#: the two rows of the table that miss 1 mm, and why
MISSES = {
    (200.0, None, None): "1.3e-2 m: the configuration the lower tasks reach needs a task-1 hold "
    "torque beyond 200 N m (gravity and Coriolis at 10 rad/s), which is clipped",
    (1000.0, 20.0, 20.0): "1.3e-3 m: the hold error of the torque held over 1 ms, 1e-3 m already "
    "at 0.2 s before any limit binds (it halves at 2 kHz)",
}
ROWS = [
    pytest.param(*row, marks=pytest.mark.xfail(strict=True, reason=MISSES[row]))
    if row in MISSES
    else row
    for row in LIMIT_ROWS
]


@pytest.mark.slow
@pytest.mark.parametrize("limit,u2,u3", ROWS)
def test_speed_limit_keeps_task1_on_its_path(limit, u2, u3):
    kw = dict(joint_torque_limit=limit, joint_speed_limit=LIMIT_SPEED)
    ref = limit_run(limit_stack(0.5, u2, u3), **kw)
    run = limit_run(limit_stack(3.0, u2, u3), **kw)
    # the torque limit holds, and the speed limit up to the one-step hold error
    assert np.abs(run["tau"]).max() <= limit * (1 + 1e-12)
    assert np.abs(run["qd"]).max() - LIMIT_SPEED <= run["hold"].max()
    assert deviation(ref, run) <= 1e-3


@pytest.mark.slow
def test_position_limits_stop_the_joints_and_keep_task1():
    tasks, limits = position_limit_case()
    alone = limit_run(tasks[:1], seconds=2.0)
    sns = limit_run(tasks, seconds=2.0, joint_position_limits=limits)
    clip = limit_run(tasks, seconds=2.0, joint_position_limits=limits, mode="clip")
    lo, hi = np.array(limits).T
    # the joints stop at the limits: past them at most by one step of the hold error
    over = np.maximum(sns["q"] - hi, lo - sns["q"]).max()
    assert over <= DT * sns["hold"].max()
    # the posture target lies outside: joints 2 and 3 do reach their limits
    assert sns["q"][:, 1].min() - lo[1] < 1e-3 and hi[2] - sns["q"][:, 2].max() < 1e-3
    dev_sns, dev_clip = deviation(alone, sns), deviation(alone, clip)
    assert dev_sns <= 1e-3
    # priority against a plain clip of the joint accelerations to the same box
    assert 10.0 * dev_sns <= dev_clip


def test_limits_that_never_bind_change_nothing():
    """A reachable stack under wide limits: bit-identical to no limits."""
    tasks = limit_stack(0.5, 1.0, 1.0)
    free = limit_run(tasks, seconds=0.3)
    wide = [(-50.0, 50.0)] * 4
    lim = limit_run(tasks, seconds=0.3, joint_speed_limit=50.0, joint_position_limits=wide)
    for k in ("e1", "q", "qd", "tau"):
        np.testing.assert_array_equal(free[k], lim[k])


def test_single_task_limits_that_never_bind_change_nothing():
    kw = dict(n_links=3, action_dt=0.01, episode_seconds=0.5)
    a = RedundantArmEnv(**kw)
    b = RedundantArmEnv(**kw, joint_speed_limit=100.0, joint_position_limits=(-50.0, 50.0))
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    n = a.observation_space.shape[0]
    np.testing.assert_array_equal(oa, ob[:n])
    for _ in range(20):
        u = np.full(3, 2.0)
        oa, *_ = a.step(u)
        ob, _, _, _, info = b.step(u)
        np.testing.assert_array_equal(oa, ob[:n])
    assert not info["saturated_joints"].any() and info["limit_level"] == -1


def _single_task_run(sim_dt, limits):
    env = RedundantArmEnv(
        n_links=3, action_dt=0.01, episode_seconds=1.0, sim_dt=sim_dt, joint_position_limits=limits
    )
    env.reset(seed=2, options={"q_dot": np.zeros(3)})
    q0 = env.data.qpos.copy()
    errs, qs, sat = [], [], False
    for _ in range(100):
        obs, *_, info = env.step(np.array([0.0, 5.0, -5.0]))
        errs.append(obs[env.obs_slices["task_error"]])
        qs.append(env.data.qpos.copy())
        sat = sat or bool(info.get("saturated_joints", np.zeros(3)).any())
    return np.array(errs), np.array(qs), q0, sat


def test_single_task_position_limit_keeps_the_task():
    """A constant tau_null drives the self-motion of the single task (x)
    3 rad through joint 2; a limit 0.3 rad ahead stops the joint there, and
    the task follows its path without the limit to the hold error of the
    torque held over a physics step: first order in sim_dt, so halving
    sim_dt halves the deviation (tau_null never moves the task, and SNS
    keeps that; the stop itself takes one step, with no torque limit)."""
    devs = []
    for sim_dt in (0.001, 0.0005):
        e0, q_free, q0, _ = _single_task_run(sim_dt, None)
        assert q_free[-1, 1] - q0[1] > 2.0
        lim = [(-10.0, 10.0), (q0[1] - 10.0, q0[1] + 0.3), (-10.0, 10.0)]
        e1, q, _, sat = _single_task_run(sim_dt, lim)
        assert sat
        assert q[:, 1].max() <= q0[1] + 0.3 + 1e-6 and q[-1, 1] > q0[1] + 0.3 - 1e-6
        devs.append(float(np.abs(e1 - e0).max()))
    assert devs[0] <= 2e-3
    assert devs[1] <= 0.6 * devs[0]


def test_acceleration_box_by_hand():
    lim = JL.JointLimits(np.array([-1.0]), np.array([1.0]), np.array([2.0]))
    # at rest at q = 0: the speed bound 2 rad/s in one step of 0.01 s -> +-200 rad/s^2
    lo, hi = JL.acceleration_box([0.0], [0.0], 0.01, lim)
    assert lo[0] == pytest.approx(-200.0) and hi[0] == pytest.approx(200.0)
    # 0.5 rad from the upper limit with 1 rad/s^2 of braking: v_hi = sqrt(2 * 1 * 0.5) = 1
    lo, hi = JL.acceleration_box([0.5], [0.0], 0.01, lim, a_brake=1.0)
    assert hi[0] == pytest.approx(100.0)
    # moving at 1.5 rad/s past that bound: it must brake by 0.5 rad/s in the step
    lo, hi = JL.acceleration_box([0.5], [1.5], 0.01, lim, a_brake=1.0)
    assert hi[0] == pytest.approx(-50.0)
    # 1 mm from the limit at 1 rad/s, no braking bound: the one-step position bound
    lo, hi = JL.acceleration_box([0.999], [1.0], 0.01, JL.JointLimits(lim.low, lim.high))
    assert hi[0] == pytest.approx(2.0 * (0.001 - 0.01) / 1e-4)


def test_braking_acceleration_is_reachable_within_the_torque_limit():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((4, 4))
    M = A @ A.T + 4 * np.eye(4)
    h = rng.uniform(-5, 5, 4)
    lim = np.full(4, 20.0)
    a = JL.braking_acceleration(M, h, lim)
    assert a > 0
    # every corner of the box |q_ddot_i| <= a needs a torque within the limit
    for signs in np.array(np.meshgrid(*[[-1, 1]] * 4)).T.reshape(-1, 4):
        assert np.all(np.abs(M @ (a * signs) + h) <= lim + 1e-9)
    assert JL.braking_acceleration(M, h, None) == math.inf


def test_observation_and_info_report_the_limits():
    env = RedundantArmEnv(
        n_links=3, joint_position_limits=[(-3.0, 3.0)] * 3, joint_speed_limit=(5.0, 6.0, 7.0)
    )
    obs, _ = env.reset(seed=0)
    s = env.obs_slices
    d = env.data
    np.testing.assert_allclose(obs[s["q_limit"]], d.qpos / 3.0)
    np.testing.assert_allclose(obs[s["q_dot_limit"]], d.qvel / [5.0, 6.0, 7.0])
    assert env.observation_space.contains(obs)
    obs, _, _, _, info = env.step(np.zeros(3))
    assert {"limit_scales", "limit_level", "saturated_joints", "limit_violated"} <= set(info)
    np.testing.assert_allclose(env.model.jnt_range, [(-3.0, 3.0)] * 3)
    assert not env.model.jnt_limited.any()  # recorded, no hard stop


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(joint_position_limits=(1.0, 1.0)), "low < high"),
        (dict(joint_position_limits=(2.0, -2.0)), "low < high"),
        (dict(joint_position_limits=(float("nan"), 1.0)), "pair"),
        (dict(joint_position_limits=[(-1.0, 1.0)] * 2), "3 pairs"),
        (dict(joint_position_limits=(-1e9, 1.0)), "lie in"),
        (dict(joint_position_limits=(-1e-300, 1e-300)), "every start must lie inside"),
        (dict(joint_position_limits="(-1, 1)"), "pair"),
        (dict(joint_speed_limit=-1.0), "positive"),
        (dict(joint_speed_limit=0.0), "positive"),
        (dict(joint_speed_limit=float("nan")), "positive"),
        (dict(joint_speed_limit=(1.0, 2.0)), "3 values"),
    ],
)
def test_bad_limits_are_refused_with_the_value_named(kw, match):
    with pytest.raises(ValueError, match=match):
        RedundantArmEnv(n_links=3, **kw)


def test_start_lies_inside_the_limits():
    lim = [(-0.5, 2.0), (-2.0, 0.5), (-3.0, 3.0)]
    env = RedundantArmEnv(n_links=3, joint_position_limits=lim, joint_speed_limit=0.2)
    lo, hi = np.array(lim).T
    for seed in range(5):
        env.reset(seed=seed)
        assert np.all(env.data.qpos >= lo) and np.all(env.data.qpos <= hi)
        assert np.abs(env.data.qvel).max() <= 0.2 + 1e-12


LIMIT_CASES = [
    dict(n_links=3, joint_speed_limit=0.5),
    dict(n_links=3, joint_speed_limit=0.5, joint_torque_limit=30.0),
    dict(n_links=3, joint_speed_limit=0.5, joint_torque_limit=4.0),
    dict(n_links=4, task="xy", joint_speed_limit=0.4),
    dict(
        n_links=4,
        task="xy",
        joint_speed_limit=0.4,
        joint_position_limits=(-2.5, 2.5),
        joint_torque_limit=50.0,
    ),
]


def _limited_run(env, steps=60):
    obs, _ = env.reset(seed=2, options={"q_dot": np.zeros(env.n)})
    out, infos = [obs], []
    for _ in range(steps):
        obs, *_, info = env.step(np.r_[0.0, 5.0, -5.0, np.zeros(env.n - 3)])
        out.append(obs)
        infos.append(info)
    return np.array(out), infos


@pytest.mark.parametrize("kw", LIMIT_CASES)
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_compiled_loop_agrees_with_numpy(kw):
    """The C loop's SNS (csrc/arm_loop.c) against joint_limits.py: the same
    joints saturated and levels scaled, the states to 1e-9."""
    a, ia = _limited_run(RedundantArmEnv(backend="numpy", **kw))
    b, ib = _limited_run(RedundantArmEnv(backend="compiled", **kw))
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
    assert sum(i["saturated_joints"].any() for i in ia) > 10  # the limits do bind
    for x, y in zip(ia, ib):
        np.testing.assert_array_equal(x["saturated_joints"], y["saturated_joints"])
        assert x["limit_level"] == y["limit_level"]
        np.testing.assert_allclose(x["limit_scales"], y["limit_scales"], atol=1e-9)


@pytest.mark.parametrize("kw", LIMIT_CASES[1::2])
def test_native_batch_equals_the_compiled_loop_bit_for_bit(kw):
    from ctrlgym.envs.arm.redundant_arm_batch import RedundantArmVectorEnv

    vec = RedundantArmVectorEnv(num_envs=2, **kw)
    assert vec.native
    single = RedundantArmEnv(backend="compiled", **kw)
    q_dot = np.zeros(single.n)
    obs_v, _ = vec.reset(seed=[3, 2], options={"q_dot": q_dot})
    obs_s, _ = single.reset(seed=2, options={"q_dot": q_dot})
    np.testing.assert_array_equal(obs_v[1], obs_s)
    u = np.r_[0.0, 5.0, -5.0, np.zeros(single.n - 3)]
    for _ in range(30):
        obs_v, _, _, _, info_v = vec.step(np.stack([u, u]))
        obs_s, _, _, _, info_s = single.step(u)
        np.testing.assert_array_equal(obs_v[1], obs_s)
        np.testing.assert_array_equal(info_v["saturated_joints"][1], info_s["saturated_joints"])
        assert info_v["limit_level"][1] == info_s["limit_level"]

"""Bad input at the env API, second pass (issue #30): the inputs a new user
tried that the first pass let through, each refused by a ``ValueError`` (or
Gymnasium's ``ResetNeeded``) that names it, before any work; and the one
bound derived from the math, the sampled task loop's stability (docs/theory.md
(14a)), checked on both sides of the boundary.
"""

import math

import gymnasium as gym
import numpy as np
import pytest

import ctrlgym.envs.arm.redundant_arm as redundant_arm
from ctrlgym.envs.fjr.flexible_joint import FlexibleJointArmEnv
from ctrlgym.envs.registration import ARM_ID, ENV_IDS, FJR_ID, HEXA_ID, QUAD_ID


@pytest.mark.parametrize(
    "env_id, kw, match",
    [
        # accepted before, then diverged within 10 steps
        (ARM_ID, {"task_kd": 3000.0}, r"task_kp, task_kd: .* kd \* sim_dt < 2 \(it is 3\)"),
        (ARM_ID, {"task_kp": 1e6}, r"task_kp, task_kd: the gains kp=1000000.0 1/s\^2 and kd=20.0"),
        (
            ARM_ID,
            {"task_stack": [{"kind": "posture", "kp": 25.0, "kd": 2500.0}]},
            r"task_stack\[0\]: the gains kp=25.0 1/s\^2 and kd=2500.0 1/s are unstable",
        ),
        (
            QUAD_ID,
            {"wind": (1e6, 0.0, 0.0)},
            r"wind must be 3 finite forces \[N\] with \|x\| <= 1000",
        ),
        (HEXA_ID, {"gust": 1e6}, r"gust must be a number >= 0 and <= 1000"),
        (QUAD_ID, {"disturbance": (1000.0, 1000.0)}, r"disturbance must be .*<= \(1000, 100\)"),
        (FJR_ID, {"max_qvel": 1e-300}, r"max_qvel must be a number >= 1"),
        (QUAD_ID, {"max_qvel": 0.01}, r"max_qvel must be a number >= 1"),
        (
            HEXA_ID,
            {"attitude": "sway", "sway_period": 1e-300},
            r"sway_period must be a number >= 0.001",
        ),
        # strings and booleans taken as numbers
        (QUAD_ID, {"thrust_limits": ("0", "10")}, r"thrust_limits must be a \(low, high\) pair"),
        (FJR_ID, {"q_range": ("-1", "1")}, r"q_range must be a \(low, high\) pair"),
        (QUAD_ID, {"wind": (True, 0.0, 0.0)}, r"wind must be 3 finite forces"),
        (ARM_ID, {"posture": [True, 0.5]}, r"posture must be 2 finite"),
        # memory: the episode's noise table, and an episode of 1e300 s
        (QUAD_ID, {"obs_noise": {"omega": 0.1}, "episode_seconds": 2e4}, r"obs_noise draws"),
        (ARM_ID, {"episode_seconds": 1e300}, r"episode_seconds=1e\+300 s .* at most 1e\+07"),
    ],
)
def test_inputs_that_escaped_the_first_pass_are_refused_by_name(env_id, kw, match):
    with pytest.raises(ValueError, match=match) as err:
        gym.make(env_id, **kw)
    assert env_id in str(err.value)


#: extreme values of the precision term's keywords (the FJR's and the multirotors')
PRECISION_BAD = [("w_precision", v) for v in (-1.0, 1e300, math.nan, math.inf)]
PRECISION_BAD += [("precision_scale", v) for v in (0.0, 1e-300, 1e300, math.nan)]


@pytest.mark.parametrize("env_id", [FJR_ID, QUAD_ID, HEXA_ID])
@pytest.mark.parametrize("key, value", PRECISION_BAD)
def test_the_precision_terms_keywords_refuse_extreme_values_by_name(env_id, key, value):
    with pytest.raises(ValueError, match=key) as err:
        gym.make(env_id, **{key: value})
    assert env_id in str(err.value)


@pytest.mark.parametrize(
    "env_id, options, match",
    [
        (ARM_ID, {"q_dot": [2e3, 0.0]}, r"reset option q_dot must be .* <= 1000"),
        (QUAD_ID, {"omega": [1e6, 0.0, 0.0]}, r"reset option omega must be .* <= 1000"),
        (QUAD_ID, {"p": [1e300, 0.0, 0.0]}, r"reset option p must be .* <= 10,"),
        (QUAD_ID, "q", r"reset options must be a dict"),
    ],
)
def test_reset_options_that_would_end_the_episode_at_once_are_refused(env_id, options, match):
    env = gym.make(env_id)
    with pytest.raises((ValueError, TypeError), match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_seeds_numpy_integers_are_seeds_and_others_are_refused_by_name(env_id):
    env = gym.make(env_id)
    a = env.reset(seed=np.int64(3))[0]
    np.testing.assert_array_equal(a, env.reset(seed=3)[0])
    env.reset(seed=2**64 - 1)
    for bad in (-1, 2**64, 1.5, "a", True):
        with pytest.raises(ValueError, match=r"seed must be None or an integer in \[0, 2\*\*64\)"):
            env.reset(seed=bad)
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="seed must be an int or 2 ints"):
        venv.reset(seed=1.5)


def test_the_unwrapped_env_refuses_step_before_reset():
    env = FlexibleJointArmEnv()  # no OrderEnforcing wrapper
    with pytest.raises(gym.error.ResetNeeded, match="step\\(\\) before reset\\(\\)"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    env.step(np.zeros(2))


def test_a_batch_of_a_billion_worlds_is_refused_before_allocating():
    with pytest.raises(ValueError, match=r"num_envs must be an integer in \[1, 65536\]"):
        gym.make_vec(QUAD_ID, num_envs=10**9, vectorization_mode="vector_entry_point")


def _final_task_error(monkeypatch, **gains):
    """The arm's task error after 200 steps (2 s) with the stability check
    bypassed: what the simulation does on either side of (14a)."""
    monkeypatch.setattr(redundant_arm, "check_sampled_pd", lambda *a: None)
    env = gym.make(ARM_ID, **gains).unwrapped
    env.reset(seed=0)
    first = None
    for _ in range(200):
        _, _, terminated, _, info = env.step(np.zeros(env.action_space.shape))
        first = info["task_error"] if first is None else first
        if terminated:
            return first, np.inf
    return first, info["task_error"]


@pytest.mark.parametrize(
    "gains, stable",
    [
        ({"task_kd": 1900.0}, True),  # K_D h = 1.9 < 2
        ({"task_kd": 2100.0}, False),  # K_D h = 2.1
        ({"task_kp": 3.8e4}, True),  # K_P h = 38 < 2 K_D = 40
        ({"task_kp": 4.2e4}, False),  # K_P h = 42
    ],
)
def test_the_sampled_task_loop_is_stable_exactly_inside_jurys_bound(monkeypatch, gains, stable):
    """5 % inside (14a) the task error shrinks over 2 s; 5 % outside it grows
    (or the arm diverges), and the env refuses those gains."""
    first, last = _final_task_error(monkeypatch, **gains)
    assert (last < first) == stable, (first, last)
    monkeypatch.undo()
    if not stable:
        with pytest.raises(ValueError, match="unstable at sim_dt=0.001 s"):
            gym.make(ARM_ID, **gains)
    else:
        gym.make(ARM_ID, **gains)

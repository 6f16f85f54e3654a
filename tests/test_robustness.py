"""Robustness of every env and reference policy under bad and extreme input
(issue #7; the env contract): property-based keyword and action tests, provoked
divergence, controllers at the edge of their validity, and cross-process
determinism of ``reset(seed=s)``.

Hypothesis runs derandomised (a fixed seed: the same examples every run, so
CI cannot flake) with small example counts and no example database.
"""

import json
import math
import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import finite_info
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ctrlgym import controllers
from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv
from ctrlgym.envs.fjr.flexible_joint import FlexibleJointArmEnv
from ctrlgym.envs.multirotor.quadrotor import QuadrotorEnv

ARM, FJR, QUAD = "ctrlgym/RedundantArm-v0", "ctrlgym/FlexibleJointArm-v0", "ctrlgym/Quadrotor-v0"
SETTINGS = dict(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
STACK = [
    {"kind": "position", "body": "link4", "axes": "xy", "target": (2.5, 1.0)},
    {"kind": "position", "body": "link2", "axes": "y", "target": (1.2,)},
    {"kind": "posture"},
]


def _assert_healthy(env, obs, reward=0.0, info=None):
    space = env.observation_space
    assert obs.dtype == np.float64 and obs.shape == space.shape
    assert np.isfinite(obs).all(), obs
    assert space.contains(obs), obs
    assert isinstance(reward, float) and math.isfinite(reward), reward
    assert info is None or finite_info(info), info


# --- keyword combinations ----------------------------------------------------------


def _floats(lo, hi, log=False):
    """Floats in [lo, hi], as Python floats or numpy scalars of the same
    value (sweep tools hand out np.float64): both must behave alike."""
    if log:
        base = st.floats(math.log10(lo), math.log10(hi)).map(lambda e: float(10.0**e))
    else:
        base = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    return base | base.map(np.float64)


#: values that no numeric keyword accepts (and a few that only some do)
BAD = st.sampled_from(
    [
        0.0,
        -1.0,
        math.nan,
        math.inf,
        -math.inf,
        True,
        "1.0",
        None,
        (1.0, 2.0),
        [],
        1e300,
        -1e300,
        1e-300,
        2**70,
        1 + 1j,
    ]
)

ARM_KW = {
    "n_links": st.integers(1, 12) | st.sampled_from([0, 13, 2.5, True, "3", np.int64(2)]),
    "link_lengths": _floats(0.01, 100.0, log=True)
    | st.lists(_floats(0.01, 100, True), min_size=1, max_size=4).map(tuple),
    "link_masses": _floats(0.001, 1000.0, log=True),
    "task": st.sampled_from(["x", "xy"]) | st.sampled_from(["z", ["x"], None, 1]),
    "x_target": _floats(-3.0, 3.0),
    "y_target": _floats(-3.0, 3.0),
    "task_kp": _floats(1e-2, 1e6, log=True),
    "task_kd": _floats(1e-2, 1e4, log=True),
    "singularity_threshold": _floats(1e-4, 2.0, log=True),
    "singularity_damping": _floats(1e-4, 10.0, log=True),
    "sim_dt": st.sampled_from([0.0005, 0.001, 0.002]),
    "action_dt": st.sampled_from([0.001, 0.002, 0.005, 0.01, 0.02, 0.0015, 1e3]),
    "episode_seconds": _floats(0.01, 100.0, log=True),
    "tau_max": _floats(1e-3, 1e12, log=True),
    "gravity": st.booleans() | st.sampled_from([1, "yes"]),
    "objective": st.sampled_from(["null_energy", "posture", "manipulability", "fun"]),
    "w_objective": _floats(0.0, 1e6),
    "w_torque": _floats(0.0, 1e6),
    "posture": st.none() | st.lists(_floats(-10, 10), min_size=1, max_size=4),
    "init_task_error": _floats(0.0, 2.0),
    "init_null_speed": st.tuples(_floats(0, 5), _floats(0, 20)),
    "max_qvel": _floats(1.0, 1e300, log=True),
    "backend": st.sampled_from(["numpy", "compiled", "cuda"]),
    "task_stack": st.sampled_from([None, STACK, [{"kind": "fun"}], []]),
    "push": st.sampled_from(
        [None, {"force": (30.0, -20.0), "duration": 0.05}, {"force": (1e300, 0.0)}, {"force": "x"}]
    ),
}
FJR_KW = {
    "n_links": st.sampled_from([1, 2, 3, 0, 1.0, np.int64(3), np.int32(2)]),
    "link_lengths": _floats(0.01, 100.0, log=True),
    "link_masses": _floats(0.001, 1000.0, log=True),
    "B": _floats(1e-6, 1e3, log=True),
    "K": _floats(1e-3, 1e12, log=True),
    "gravity": st.booleans() | st.sampled_from([0, "no"]),
    "viscous_friction": _floats(0.0, 10.0),
    "coulomb_friction": _floats(0.0, 1e3),
    "coulomb_smoothing": _floats(1e-4, 1.0, log=True),
    "task": st.sampled_from(["regulation", "tracking", "dance"]),
    "q_range": st.tuples(_floats(-7, 0), _floats(0, 7)),
    "tracking_amplitude": st.tuples(_floats(0, 1), _floats(1, 4)),
    "tracking_frequency": st.tuples(_floats(0, 1), _floats(1, 200)),
    "sim_dt": st.none() | st.sampled_from([1e-4, 5e-4, 0.001, 0.005, 1e-9]),
    "action_dt": st.sampled_from([0.001, 0.002, 0.01, 0.02, 1e3]),
    "episode_seconds": _floats(0.01, 100.0, log=True),
    "tau_max": _floats(1e-3, 1e12, log=True),
    "w_error": _floats(0.0, 1e6),
    "w_torque": _floats(0.0, 1e6),
    "max_qvel": _floats(1.0, 1e300, log=True),
}
QUAD_KW = {
    "task": st.sampled_from(
        ["hover", "setpoint", "helix", "circle", "figure8", "minsnap", "recovery", "loop"]
    ),
    "vehicle": st.sampled_from(["default", "lee2010", "jet"]),
    "thrust_limits": st.none() | st.tuples(_floats(-1e12, 10.0), _floats(10.0, 1e12)),
    "motor_tau": st.none() | _floats(1e-5, 1.0, log=True),
    "wind": st.none() | st.tuples(_floats(-50, 50), _floats(-50, 50), _floats(-50, 50)),
    "gust": _floats(0.0, 20.0),
    "gust_tau": _floats(1e-3, 10.0, log=True),
    "sim_dt": st.sampled_from([0.0005, 0.001, 0.002]),
    "action_dt": st.sampled_from([0.002, 0.01, 0.02, 1e3]),
    "episode_seconds": _floats(0.01, 100.0, log=True),
    "box": _floats(0.1, 1e6, log=True),
    "floor_depth": _floats(0.01, 1e5, log=True),
    "hover_radius": _floats(0.0, 5.0),
    "recovery_angle": _floats(0.0, 3.2),
    "w_pos": _floats(0.0, 1e6),
    "w_vel": _floats(0.0, 1e6),
    "w_att": _floats(0.0, 1e6),
    "w_rate": _floats(0.0, 1e6),
    "w_thrust": _floats(0.0, 1e6),
    "crash_penalty": _floats(0.0, 1e6),
    "max_qvel": _floats(1.0, 1e300, log=True),
}


@st.composite
def _keywords(draw, table):
    keys = draw(st.lists(st.sampled_from(sorted(table)), min_size=1, max_size=4, unique=True))
    # one key in five gets a value no keyword accepts (4, not hypothesis'
    # preferred 0, so that shrinking leans towards valid values)
    return {k: draw(BAD) if draw(st.integers(0, 4)) == 4 else draw(table[k]) for k in keys}


def _construct_or_refuse(cls, kw):
    """The property: construction succeeds and a few steps are healthy, or it
    is refused by a ValueError that names the env and one of the keywords."""
    try:
        env = cls(**kw)
    except ValueError as exc:
        msg = str(exc)
        assert cls.env_id.split("/")[1] in msg, msg
        assert any(k in msg for k in kw), (kw, msg)
        return False
    obs, info = env.reset(seed=0)
    _assert_healthy(env, obs, info=info)
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    for a in (rng.uniform(low, high), high * 2 + 1.0, low):
        obs, reward, terminated, truncated, info = env.step(a)
        _assert_healthy(env, obs, reward, info)
        if terminated or truncated:
            obs, info = env.reset(seed=1)
            _assert_healthy(env, obs, info=info)
    env.close()
    return True


@pytest.mark.parametrize(
    "cls, table, n",
    [(RedundantArmEnv, ARM_KW, 80), (FlexibleJointArmEnv, FJR_KW, 80), (QuadrotorEnv, QUAD_KW, 80)],
    ids=["arm", "fjr", "quad"],
)
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_keyword_combinations_construct_or_refuse_with_a_clear_error(cls, table, n):
    outcomes = []

    @settings(max_examples=n, **SETTINGS)
    @given(_keywords(table))
    def prop(kw):
        outcomes.append(_construct_or_refuse(cls, kw))

    prop()
    # both branches were exercised, so the property is not vacuous
    print(f"{cls.__name__}: {sum(outcomes)} of {len(outcomes)} keyword sets constructed")
    assert 0.2 * len(outcomes) <= sum(outcomes) <= 0.95 * len(outcomes), sum(outcomes)


def _as_numpy(v):
    """The same value as a numpy scalar (ints -> np.int64, floats -> np.float64),
    recursing into tuples and lists; booleans and everything else unchanged."""
    if isinstance(v, bool) or isinstance(v, np.bool_):
        return v
    if isinstance(v, int):
        return np.int64(v) if abs(v) < 2**62 else v
    if isinstance(v, float):
        return np.float64(v)
    if isinstance(v, (tuple, list)):
        return type(v)(_as_numpy(x) for x in v)
    return v


def _outcome(cls, kw):
    try:
        return ("ok", cls(**kw).config)
    except ValueError as exc:
        return ("refused", str(exc).split(", got")[0])


@pytest.mark.parametrize(
    "cls, table",
    [(RedundantArmEnv, ARM_KW), (FlexibleJointArmEnv, FJR_KW), (QuadrotorEnv, QUAD_KW)],
    ids=["arm", "fjr", "quad"],
)
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_numpy_scalars_behave_exactly_like_python_numbers(cls, table):
    """Any keyword set gives the same env (the same resolved config) or the
    same refusal whether its numbers are Python or numpy scalars."""
    accepted = []

    @settings(max_examples=40, **SETTINGS)
    @given(_keywords(table))
    def prop(kw):
        a, b = _outcome(cls, kw), _outcome(cls, {k: _as_numpy(v) for k, v in kw.items()})
        assert a[0] == b[0], (kw, a, b)
        if a[0] == "ok":
            accepted.append(1)
            assert set(a[1]) == set(b[1])
            for k in a[1]:
                va, vb = a[1][k], b[1][k]
                if isinstance(va, np.ndarray):
                    np.testing.assert_array_equal(va, vb)
                else:
                    assert va == vb and type(va) is type(vb), (k, va, vb)
        else:  # the same refusal (the message up to the repr of the value)
            assert a[1] == b[1], (kw, a[1], b[1])

    prop()
    assert len(accepted) >= 5  # the comparison ran on constructed envs


@pytest.mark.parametrize(
    "cls, kw, match",
    [
        # each of these escaped as another exception type, or hung, before the fix
        (RedundantArmEnv, {"action_dt": 1e3}, "physics steps per action"),  # hung (1e6 substeps)
        (RedundantArmEnv, {"sim_dt": None}, "sim_dt"),  # TypeError
        (RedundantArmEnv, {"task": ["x"]}, "task"),  # TypeError (unhashable)
        (RedundantArmEnv, {"link_masses": 1e-300}, "link_masses"),  # MuJoCo compiler error
        (RedundantArmEnv, {"link_lengths": 1e300}, "link_lengths"),  # OverflowError
        (
            RedundantArmEnv,
            {"singularity_threshold": 3.0},
            "singularity_threshold",
        ),  # RuntimeError at reset
        (RedundantArmEnv, {"init_task_error": 1e6}, "init_task_error"),  # RuntimeError at reset
        (RedundantArmEnv, {"tau_max": 1e300}, "tau_max"),  # NaN reward at the bound
        (RedundantArmEnv, {"w_torque": 1e300}, "w_torque"),  # inf reward
        (
            RedundantArmEnv,
            {"init_null_speed": (0.0, 1e300)},
            "init_null_speed",
        ),  # inf energy at reset
        (RedundantArmEnv, {"posture": [1.0, "a"]}, "posture"),  # numpy's unnamed error
        (FlexibleJointArmEnv, {"K": 1e300}, "K"),  # hung (sim_dt search)
        (
            FlexibleJointArmEnv,
            {"coulomb_friction": 1e6},
            "coulomb_friction",
        ),  # hung (sim_dt search)
        (FlexibleJointArmEnv, {"action_dt": 1e3}, "action_dt"),  # hung
        (FlexibleJointArmEnv, {"link_lengths": 1e-6}, "link_lengths"),  # MuJoCo compiler error
        (FlexibleJointArmEnv, {"link_masses": 1e300}, "link_masses"),  # LinAlgError
        (
            FlexibleJointArmEnv,
            {"tracking_frequency": (0.2, 1e300)},
            "tracking",
        ),  # inf snap in the obs
        (FlexibleJointArmEnv, {"K": 1e-300}, "K"),  # inf energy at reset
        (QuadrotorEnv, {"action_dt": 1e3}, "physics steps per action"),  # hung
        (QuadrotorEnv, {"thrust_limits": (0.0, 1e300)}, "thrust_limits"),  # inf reward
        (QuadrotorEnv, {"w_pos": 1e300}, "w_pos"),  # inf reward (large errors)
        (QuadrotorEnv, {"hover_radius": 1e300}, "hover_radius"),  # overflow at reset
        (
            QuadrotorEnv,
            {"task": "minsnap", "floor_depth": 0.4},
            "floor_depth",
        ),  # RuntimeError at reset
    ],
)
def test_keywords_that_escaped_validation_are_refused_by_name(cls, kw, match):
    with pytest.raises(ValueError, match=match) as err:
        env = cls(**kw)
        env.reset(seed=0)
    assert cls.env_id.split("/")[1] in str(err.value)


# --- action sequences ---------------------------------------------------------------

ACTION_CONFIGS = [
    (ARM, {}),
    (ARM, {"backend": "compiled"}),
    (ARM, {"push": {"force": (20.0, 5.0)}}),
    (FJR, {}),
    (FJR, {"n_links": 1, "coulomb_friction": 0.3}),
    (QUAD, {}),
    (QUAD, {"task": "minsnap", "motor_tau": 0.02, "gust": 1.0}),
]
_PAIRS = {}


def _pair(env_id, kw):
    key = (env_id, repr(kw))
    if key not in _PAIRS:
        _PAIRS[key] = (gym.make(env_id, **kw).unwrapped, gym.make(env_id, **kw).unwrapped)
    return _PAIRS[key]


def _action(kind, x, low, high):
    """An action of ``kind`` from the unit draws x (one per entry)."""
    a = low + x * (high - low)
    if kind == "valid":
        return a
    if kind == "bounds":
        return np.where(x < 0.5, low, high)
    if kind == "beyond":
        return np.where(
            x < 0.5, low - (high - low) * 10 ** (6 * x - 3), high + (high - low) * 10 ** (6 * x - 3)
        )
    if kind == "huge":
        return np.where(x < 0.5, -1e300, np.finfo(float).max)
    if kind == "float32":
        return a.astype(np.float32)
    if kind == "list":
        return a.tolist()
    if kind in ("nan", "inf", "-inf"):
        a[int(x[0] * a.size) % a.size] = float(kind)
        return a
    if kind == "shape":
        return np.append(a, 0.0) if x[0] < 0.5 else a.reshape(1, -1)
    if kind == "string":
        return [str(v) for v in a]
    if kind == "complex":
        return a.astype(complex)
    if kind == "bool":
        return x < 0.5
    if kind == "bigint":
        return [10**400] + a[1:].tolist()
    return None  # "none"


REFUSED = ("nan", "inf", "-inf", "shape", "string", "complex", "bool", "bigint", "none")
KINDS = ("valid", "bounds", "beyond", "huge", "float32", "list") + REFUSED


@pytest.mark.parametrize(
    "env_id, kw",
    ACTION_CONFIGS,
    ids=[f"{e.split('/')[1]}-{','.join(k) or 'default'}" for e, k in ACTION_CONFIGS],
)
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_random_action_sequences_clip_or_refuse_and_refusals_leave_no_trace(env_id, kw):
    env, twin = _pair(env_id, kw)
    short = env_id.split("/")[1]
    low, high = env.action_space.low, env.action_space.high
    counts = {"accepted": 0, "refused": 0}

    @settings(max_examples=15, **SETTINGS)
    @given(
        st.integers(0, 2**31 - 1),
        st.lists(
            st.tuples(
                st.sampled_from(KINDS),
                st.lists(st.floats(0, 1), min_size=low.size, max_size=low.size),
            ),
            min_size=3,
            max_size=12,
        ),
    )
    def prop(seed, actions):
        obs, _ = env.reset(seed=seed)
        obs_t, _ = twin.reset(seed=seed)
        assert np.array_equal(obs, obs_t)
        for kind, x in actions:
            a = _action(kind, np.array(x), low, high)
            if kind in REFUSED:
                with pytest.raises(ValueError) as err:
                    env.step(a)
                msg = str(err.value)
                assert short in msg, msg
                if kind in ("nan", "inf", "-inf"):
                    assert kind.lstrip("-") in msg, msg
                counts["refused"] += 1
                continue  # the twin never sees it
            expected = np.asarray(a, dtype=float)
            expected = np.count_nonzero(np.clip(expected, low, high) != expected) / low.size
            out = env.step(a)
            out_t = twin.step(a)
            counts["accepted"] += 1
            obs, reward, terminated, truncated, info = out
            assert info["clipped_fraction"] == expected
            _assert_healthy(env, obs, reward, info)
            # bit-identical to the env that never saw the refused actions
            assert np.array_equal(obs, out_t[0]) and reward == out_t[1] and out[2:4] == out_t[2:4]
            if terminated or truncated:
                break

    prop()
    assert counts["accepted"] > 10 and counts["refused"] > 10, counts


@pytest.mark.parametrize(
    "bad, text",
    [
        ([10**400, 0.0], "not an array of real numbers"),  # OverflowError before the fix
        (np.array([1.0 + 1j, 0.0]), "complex"),  # silently dropped the imaginary part
        (["1.0", "2.0"], "<U3"),  # strings were parsed as numbers
        ([True, False], "bool"),  # True was taken as 1 N m
        (np.array([1.0, None], dtype=object), "object"),
    ],
)
def test_non_real_actions_are_refused_naming_env_and_value(bad, text):
    env = gym.make(ARM).unwrapped
    env.reset(seed=0)
    before = (env.data.qpos.copy(), env.data.qvel.copy(), env.data.time)
    with pytest.raises(ValueError, match="RedundantArm-v0") as err:
        env.step(bad)
    assert text in str(err.value) and repr(bad)[:8] in str(err.value)
    assert np.array_equal(env.data.qpos, before[0]) and np.array_equal(env.data.qvel, before[1])
    assert env.data.time == before[2]
    # exact Python ints and int arrays are fine: they are numbers in N m
    _, _, _, _, info = env.step(np.array([1, -20]))
    assert info["clipped_fraction"] == 0.5


# --- reset determinism across processes ------------------------------------------

DETERMINISM_CASES = [
    (ARM, {}),
    (ARM, {"n_links": 3, "task": "xy", "x_target": 1.2, "y_target": 1.0}),
    (ARM, {"n_links": 4, "link_lengths": 1.0, "task_stack": STACK}),
    (FJR, {}),
    (FJR, {"task": "tracking", "n_links": 1}),
    *[
        (QUAD, {"task": t})
        for t in ("hover", "setpoint", "helix", "circle", "figure8", "minsnap", "recovery")
    ],
    (QUAD, {"gust": 2.0}),
]
SEEDS = (0, 1, 2**31 - 1)

_HASHER = textwrap.dedent("""
    import hashlib, json, sys
    import numpy as np, gymnasium as gym
    import ctrlgym
    def digest(cases, seeds):
        out = []
        for env_id, kw in cases:
            env = gym.make(env_id, **kw)
            for s in seeds:
                obs, _ = env.reset(seed=s)
                h = hashlib.sha256(obs.tobytes())
                low, high = env.action_space.low, env.action_space.high
                for k in range(5):  # and a few steps with a fixed action
                    obs, r, *_ = env.step(low + (0.3 + 0.1 * k) * (high - low))
                    h.update(obs.tobytes())
                    h.update(np.float64(r).tobytes())
                out.append(h.hexdigest())
        return out
""")


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_reset_seed_is_deterministic_across_processes():
    ns = {}
    exec(_HASHER, ns)  # noqa: S102 - our own constant source, shared with the subprocess
    here = ns["digest"](DETERMINISM_CASES, SEEDS)
    code = _HASHER + f"\nprint(json.dumps(digest({DETERMINISM_CASES!r}, {SEEDS!r})))\n"
    envvars = dict(os.environ, PYTHONHASHSEED="12345", OMP_NUM_THREADS="1")
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=envvars, timeout=300
    )
    assert r.returncode == 0, r.stderr
    there = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(here) == len(DETERMINISM_CASES) * len(SEEDS) == len(there)
    assert here == there
    # the seed matters wherever the start is random (helix, circle and
    # figure-8 start on their reference, at rest or on it, whatever the seed)
    k = len(SEEDS)
    for i, (env_id, kw) in enumerate(DETERMINISM_CASES):
        per_seed = here[i * k : (i + 1) * k]
        fixed_start = kw.get("task") in ("helix", "circle", "figure8")
        assert len(set(per_seed)) == (1 if fixed_start else k), (env_id, kw)


# --- provoked divergence ---------------------------------------------------------


def _diverge(env, action, max_steps=50):
    prev = env._observe()[0]
    for k in range(max_steps):
        obs, reward, terminated, truncated, info = env.step(action)
        _assert_healthy(env, obs, reward, info)
        if terminated:
            return k, prev, obs, info
        prev = obs
    raise AssertionError("did not terminate")


def _arm_huge_torque():
    env = RedundantArmEnv(**_arm_huge_torque.kwargs)  # as good as no torque limit
    env.reset(seed=0)
    return env, np.array([1e12, -1e12])


def _fjr_unresolved_step():
    env = FlexibleJointArmEnv(**_fjr_unresolved_step.kwargs)
    env.reset(seed=0)
    env.model.opt.timestep *= 30.0  # sim_dt * omega ~ 4.5 > RK4 limit 2.8, behind validation
    return env, np.zeros(2)


def _fjr_huge_torque():
    env = FlexibleJointArmEnv(**_fjr_huge_torque.kwargs)
    env.reset(seed=0)
    return env, np.array([1e6, -1e6])


def _quad_huge_thrust():
    env = QuadrotorEnv(**_quad_huge_thrust.kwargs)
    env.reset(seed=0)
    return env, np.array([1e12, -1e12, 1e12, -1e12])


_arm_huge_torque.kwargs = {"tau_max": 1e12}
_fjr_unresolved_step.kwargs = {}
_fjr_huge_torque.kwargs = {"tau_max": 1e6}
_quad_huge_thrust.kwargs = {"thrust_limits": (-1e12, 1e12)}


@pytest.mark.parametrize(
    "make", [_arm_huge_torque, _fjr_unresolved_step, _fjr_huge_torque, _quad_huge_thrust]
)
def test_provoked_divergence_is_undone_every_time_and_the_next_reset_is_healthy(make):
    env, action = make()
    k, prev, obs, info = _diverge(env, action)
    assert info["diverged"] and np.array_equal(obs, prev)  # undone: the last good observation
    # stepping on without a reset keeps diverging, and every time it is seen
    # and undone. Before the fix MuJoCo's own reset cleared its warning
    # counter, so the second blow-up went unseen and the state silently
    # jumped to qpos0 (FJR: time 0.002 s after a 0.01 s step from t = 0).
    t = env.data.time
    for _ in range(3):
        obs2, reward, terminated, _, info = env.step(action)
        assert terminated and info["diverged"] and np.array_equal(obs2, obs)
        assert env.data.time == t and math.isfinite(reward)
        assert finite_info(info)  # joint_torque was NaN after an undone arm step
    env.model.opt.timestep = env.sim_dt  # (undo the sabotage of _fjr_unresolved_step)
    obs, info = env.reset(seed=3)
    _assert_healthy(env, obs, info=info)
    assert np.array_equal(obs, type(env)(**make.kwargs).reset(seed=3)[0])  # as a fresh env's
    obs, reward, terminated, _, info = env.step(
        np.zeros(env.action_space.shape) if env.env_id != QUAD else np.full(4, 10.0)
    )
    assert not info["diverged"]
    _assert_healthy(env, obs, reward, info)


@pytest.mark.parametrize("speed", [50.0, 999.0])
def test_quadrotor_driven_into_the_floor_at_speed_ends_with_a_documented_termination(speed):
    env = QuadrotorEnv()
    obs, _ = env.reset(
        seed=0, options={"p": [0.0, 0.0, env.floor_depth - 0.5], "v": [0.0, 0.0, speed]}
    )  # e3 down: towards the floor
    for k in range(10):
        obs, reward, terminated, truncated, info = env.step(np.zeros(4))
        _assert_healthy(env, obs, reward, info)
        if terminated:
            break
    assert terminated and k == 0  # 0.5 m at >= 50 m/s: within the first 10 ms step
    assert info["ground_contact"] or info["diverged"]
    # the contact is found however deep (the floor is a half-space, it cannot
    # be tunnelled); at 50 m/s the soft contact stops the hull at the floor
    # (measured 6 mm in), at 999 m/s the 10 ms step ends 5.6 m inside it: an
    # ended episode, finite, reported as ground contact
    depth = info["position"][2] - env.floor_depth
    assert depth <= (0.05 if speed == 50.0 else 10.0), depth
    obs, info = env.reset(seed=1)
    fresh, _ = QuadrotorEnv().reset(seed=1)
    assert np.array_equal(obs, fresh)


# --- controllers at the edge of their validity --------------------------------------

ARM_EDGE = [
    ({}, [0.0, 0.0]),
    ({}, [1e-9, 0.0]),
    ({}, [0.0, np.pi]),
    ({"n_links": 3, "task": "xy", "x_target": 1.2, "y_target": 1.0}, [0.0, 0.0, 0.0]),
    (
        {"n_links": 4, "task": "xy", "link_lengths": 1.0, "x_target": 1.0, "y_target": 0.5},
        [0.0, 0.0, 0.0, 0.0],
    ),
    ({"n_links": 4, "link_lengths": 1.0, "task_stack": STACK}, [0.0, 0.0, 0.0, 0.0]),
]


@pytest.mark.parametrize(
    "kw, q0",
    ARM_EDGE,
    ids=["stretched", "near-stretched", "folded", "3link-xy", "4link-xy", "stack"],
)
def test_arm_policies_at_a_kinematic_singularity_return_finite_clipped_actions(kw, q0):
    env = gym.make(ARM, **kw).unwrapped
    n = env.n
    qd0 = np.linspace(0.5, -0.3, n)
    obs0, info = env.reset(options={"q": q0, "q_dot": qd0})
    _assert_healthy(env, obs0, info=info)
    if q0 == [0.0, 0.0]:
        # J = 0: the null coordinate's Lambda_n = 0 was divided by (NaN before
        # the fix); the pseudo-inverse convention gives n_d = 0
        assert info["manipulability"] == 0.0
        assert np.all(obs0[env.obs_slices["null_dot"]] == 0.0)
    names = controllers.names(ARM)
    ran = 0
    for name in names:
        try:
            policy = controllers.make(name, env)
        except ValueError as exc:
            assert "task_stack" in kw and "single built-in task" in str(exc)
            continue
        obs, _ = env.reset(options={"q": q0, "q_dot": qd0})
        state = None
        for _ in range(30):  # the closed loop out of the singular start
            action, state = policy.predict(obs, state)
            assert np.isfinite(action).all() and env.action_space.contains(action), (name, action)
            obs, reward, terminated, _, info = env.step(action)
            _assert_healthy(env, obs, reward, info)
            if terminated:
                break
        ran += 1
    assert ran >= 3


def test_fjr_policies_at_large_deflection_return_finite_clipped_actions():
    for kw in ({}, {"n_links": 1}, {"task": "tracking"}):
        env = gym.make(FJR, **kw).unwrapped
        obs, _ = env.reset(seed=0)
        s = env.obs_slices
        for name in controllers.names(FJR):
            policy = controllers.make(name, env)
            for deflection in (0.5, 1.0, np.pi, 2 * np.pi):  # theta - q [rad]
                o = obs.copy()
                o[s["theta"]] = o[s["q"]] + deflection
                o[s["tau_j"]] = env.K * deflection  # 3 kN m at 1 rad, default K
                o[s["theta_dot"]], o[s["q_dot"]] = 100.0, -50.0
                a, _ = policy.predict(o)
                assert np.isfinite(a).all() and env.action_space.contains(a), (name, deflection, a)
        # and the closed loop from a large, real deflection (motor turned 1 rad
        # against the link behind the env's back)
        for name in controllers.names(FJR):
            policy = controllers.make(name, env)
            env.reset(seed=1)
            env.data.qpos[env.theta_dofs] += 1.0
            env.data.qpos[env.phi_dofs] -= 1.0
            mujoco.mj_forward(env.model, env.data)
            obs = env._observe()[0]
            assert np.max(np.abs(obs[s["tau_j"]])) >= 999.0
            for _ in range(20):
                a, _ = policy.predict(obs)
                assert np.isfinite(a).all() and env.action_space.contains(a)
                obs, reward, terminated, _, info = env.step(a)
                _assert_healthy(env, obs, reward, info)
                if terminated:
                    break


def _quad_obs(env, **fields):
    obs, _ = env.reset(seed=0, options={"p": np.zeros(3), "v": np.zeros(3)})
    o = obs.copy()
    for k, v in fields.items():
        o[env.obs_slices[k]] = np.ravel(v)
    return o


UPSIDE_DOWN = np.diag([1.0, -1.0, -1.0])


@pytest.mark.parametrize(
    "case",
    [
        "upside-down",
        "upside-down-spinning",
        "beyond-thrust",
        "free-fall-reference",
        "free-fall-upside-down",
        "huge-feedforward",
        "far-and-fast",
    ],
)
def test_quadrotor_policies_at_the_edge_return_finite_clipped_actions(case):
    env = gym.make(QUAD).unwrapped
    fields = {
        "upside-down": {"R": UPSIDE_DOWN},
        "upside-down-spinning": {"R": np.diag([-1.0, 1.0, -1.0]), "omega": [30.0, -30.0, 50.0]},
        "beyond-thrust": {"acc_des": [0.0, 0.0, -200.0]},  # 20 g upwards (e3 down)
        "free-fall-reference": {"acc_des": [0.0, 0.0, 9.81]},  # f_des = 0: b3d undefined
        "free-fall-upside-down": {"acc_des": [0.0, 0.0, 9.81], "R": UPSIDE_DOWN},
        "huge-feedforward": {
            "acc_des": [9.81e3, 0, 0],
            "jerk_des": [1e4] * 3,
            "snap_des": [1e6] * 3,
        },
        "far-and-fast": {"pos_error": [20.0] * 3, "vel_error": [-1e3, 1e3, 1e3]},
    }[case]
    o = _quad_obs(env, **fields)
    f_max = env.action_space.high[0]
    for name in controllers.names(QUAD):
        a, _ = controllers.make(name, env).predict(o)
        assert np.isfinite(a).all() and env.action_space.contains(a), (name, a)
        if case == "beyond-thrust" and name != "zero":
            # the collective is the largest that fits beside the roll/pitch
            # moments ('priority', docs/theory.md (109a)): a rotor at the
            # limit, none wrapped around; limiting the yaw alone saturates all
            assert a.max() == pytest.approx(f_max, abs=1e-9), (name, a)
            yaw_last = controllers.make(name, env, allocation="yaw-last")
            assert np.all(yaw_last.predict(o)[0] == f_max), name
    # batched like a vector env, with the healthy observation alongside
    healthy = _quad_obs(env)
    a, _ = controllers.make("se3", env).predict(np.stack([healthy, o]))
    assert np.isfinite(a).all() and a.shape == (2, 4)


@pytest.mark.parametrize(
    "vehicle, angle, rate, recovers",
    [
        ("lee2010", np.pi, 0.0, False),  # exactly upside down, at rest: e_R = 0 (see below)
        ("lee2010", np.pi, 0.01, True),  # the slightest rate leaves it
        ("lee2010", np.radians(179.0), 0.0, True),
        ("default", np.radians(90.0), 0.0, True),
    ],
)
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_se3_from_upside_down_in_closed_loop(vehicle, angle, rate, recovers):
    """Lee's attitude error e_R = 1/2 (R_d^T R - R^T R_d)^v vanishes at the
    180-degree rotations, so exactly upside down at rest is an (unstable)
    equilibrium: with reversible rotors the vehicle holds its position upside
    down (Lee's stability is almost global, this is the excluded set). Any
    rate leaves it. Actions stay finite and clipped throughout."""
    from ctrlgym.envs.multirotor.model import rotation

    env = gym.make(QUAD, task="recovery", vehicle=vehicle).unwrapped
    obs, _ = env.reset(
        seed=0, options={"R": rotation((1.0, 0.0, 0.0), angle), "omega": [rate, 0.0, 0.0]}
    )
    policy = controllers.make("se3", env)
    for _ in range(500):
        action, _ = policy.predict(obs)
        assert np.isfinite(action).all() and env.action_space.contains(action)
        obs, reward, terminated, _, info = env.step(action)
        _assert_healthy(env, obs, reward, info)
        assert not terminated
    assert info["pos_error"] < 0.05
    assert (info["tilt"] < 0.01) if recovers else (info["tilt"] > np.pi - 1e-6)

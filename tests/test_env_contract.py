"""The Gymnasium contract every ctrlgym env keeps.

One suite, in the style of Gymnasium's own ``tests/envs/test_envs.py``,
parametrised over every registered env id (``ctrlgym.ENV_IDS``) and each of
its ``VARIANTS`` (ids like ``RedundantArm-v0[xy]``). What it checks is what
:class:`ctrlgym.envs.base.MujocoControlEnv` promises for every env: the
Gymnasium and SB3 checkers, clipping, refusal of invalid actions without a
trace, divergence, ``info["is_success"]``, determinism (also across
processes), pickling, vector envs, rendering, the documented keyword
defaults, numpy-scalar and boolean keywords, unknown keywords and reset
options, the observation space, and the reward as the sum of its terms.

The physics and theory of each env (what the observation means, its reset
distribution, reward terms with numbers, keyword messages of one env) stay in
``test_<env>_env.py``. An env added to the registry is picked up here; the
few tables below (a benign action, the quantity reported for the action, how
to make it diverge) are keyed by env id and must get an entry for it.

Episodes are short (``episode_seconds`` = 0.1 s, 10 actions) and images
small: the file runs in ~12 s on 2 cores (a third of it creating renderers).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import numbers
import os
import pickle
import subprocess
import sys
import warnings
from collections.abc import Callable
from unittest import mock

import gymnasium as gym
import numpy as np
import pytest
from conftest import finite_info
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ctrlgym
from ctrlgym.envs import options, registration
from ctrlgym.envs.arm import redundant_arm
from ctrlgym.envs.registration import ARM_ID, FJR_ID, HEXA_ID, QUAD_ID, env_class

ENV_IDS = list(ctrlgym.ENV_IDS)
#: short episodes: 10 actions at the default action_dt = 0.01 s
SHORT = {"episode_seconds": 0.1}


def _name(env_id: str) -> str:
    return env_id.split("/")[-1]


def _variants(env_id: str) -> dict[str, dict]:
    return env_class(env_id).VARIANTS


def _tier(variant: str) -> tuple:
    """The fast tier checks each env's default variant, the full suite every
    variant (docs/contributing.md, "Test tiers")."""
    return () if variant == "default" else (pytest.mark.slow,)


CASES = [
    pytest.param(env_id, variant, id=f"{_name(env_id)}[{variant}]", marks=_tier(variant))
    for env_id in ENV_IDS
    for variant in _variants(env_id)
]
ENV_PARAMS = [pytest.param(env_id, id=_name(env_id)) for env_id in ENV_IDS]


def _scene_variants(env_id: str) -> list[str]:
    """The default variant and every variant whose compiled model differs
    from it: what a renderer draws depends on the model (and the state)."""
    cls = registration.env_class(env_id)
    default = cls(**_variants(env_id)["default"]).mjcf
    return ["default"] + [
        v for v, kw in _variants(env_id).items() if v != "default" and cls(**kw).mjcf != default
    ]


RENDER_CASES = [
    pytest.param(env_id, variant, id=f"{_name(env_id)}[{variant}]")
    for env_id in ENV_IDS
    for variant in _scene_variants(env_id)
]


def _kwargs(env_id: str, variant: str, **extra) -> dict:
    return {**_variants(env_id)[variant], **SHORT, **extra}


def _make(env_id: str, variant: str, **extra):
    return gym.make(env_id, **_kwargs(env_id, variant, **extra))


# --- per-env tables ------------------------------------------------------------


def _zeros(env):
    return np.zeros(env.action_space.shape)


def _hover(env):
    return np.full(env.action_space.shape, env.unwrapped.hover_thrust)


#: an action that keeps a short episode healthy (no termination)
BENIGN: dict[str, Callable] = {ARM_ID: _zeros, FJR_ID: _zeros, QUAD_ID: _hover, HEXA_ID: _hover}
#: the ``info`` key reporting the (clipped) action that acted
ACTION_INFO = {ARM_ID: "tau_null", FJR_ID: "tau_m", QUAD_ID: "thrust_cmd", HEXA_ID: "thrust_cmd"}
#: variants whose reset does not depend on the seed: Lee's helix starts at
#: rest at the origin, the circle on its reference, whatever the seed
SEED_INDEPENDENT_START = {
    (QUAD_ID, "lee2010-helix"),
    (QUAD_ID, "circle"),
    (HEXA_ID, "circle-sway"),
}


def _table(table: dict, env_id: str):
    if env_id not in table:
        pytest.fail(f"{env_id} has no entry in this table of tests/test_env_contract.py")
    return table[env_id]


def _benign(env):
    return _table(BENIGN, env.unwrapped.env_id)(env)


@dataclasses.dataclass(frozen=True)
class Provocation:
    """A way to make an env diverge: keywords on top of the variant's, an
    action held from the reset, optionally a change of the model behind the
    env's back (returns its undo), and the step (0-based, ``lo``..``hi``) on
    which the episode must end."""

    name: str
    kwargs: Callable[[dict], dict]
    action: Callable
    steps: tuple[int, int]
    sabotage: Callable | None = None
    #: whether the provoking keywords alone keep a step healthy
    benign_kwargs: bool = True
    #: (module, name) of a keyword check that refuses the provoking keywords,
    #: replaced by a no-op while the env is built (the provocation is exactly
    #: what the check exists to refuse)
    bypass: tuple | None = None

    def make(self, env_id, **kw):
        if self.bypass is None:
            return gym.make(env_id, **kw)
        with mock.patch.object(*self.bypass, lambda *a, **k: None):
            return gym.make(env_id, **kw)


def _alternating(value):
    return lambda env: np.resize([value, -value], env.action_space.shape)


def _unstable_gains(kw):
    # gains far beyond what a 1 ms step can integrate: the discrete loop is
    # unstable (outside docs/theory.md (14a), which the env refuses: the
    # provocation bypasses that check); a task stack has its gains per task
    if kw.get("task_stack"):
        return {"task_stack": [dict(t, kp=1e9, kd=1e5) for t in kw["task_stack"]]}
    return {"task_kp": 1e9, "task_kd": 1e5, "init_task_error": 0.05}


def _stiffen(env):
    # stiffness raised 1e4-fold behind the env's back: sim_dt * omega = 14.8,
    # far beyond RK4's 2.83 limit
    saved = env.model.jnt_stiffness.copy()
    env.model.jnt_stiffness[env.phi_dofs] *= 1e4

    def undo():
        env.model.jnt_stiffness[:] = saved

    return undo


DIVERGE: dict[str, list[Provocation]] = {
    ARM_ID: [
        # as good as no torque limit
        Provocation("huge-torque", lambda kw: {"tau_max": 1e12}, _alternating(1e12), (0, 0)),
        Provocation(
            "unstable-gains",
            _unstable_gains,
            _zeros,
            (0, 199),
            benign_kwargs=False,
            bypass=(redundant_arm, "check_sampled_pd"),
        ),
    ],
    FJR_ID: [
        Provocation("unresolved-stiffness", lambda kw: {}, _alternating(1.0), (0, 0), _stiffen),
        Provocation(
            "unresolved-stiffness-no-speed-limit",
            lambda kw: {"max_qvel": 1e300},
            _alternating(1.0),
            (0, 0),
            _stiffen,
        ),
        # 50 N m on B = 0.1 kg m^2: |theta_d| ~ 500 t rad/s > 5 rad/s in 2-3 actions
        Provocation("speed-limit", lambda kw: {"max_qvel": 5.0}, _alternating(50.0), (1, 3)),
        # 1e6 N m on 0.1 kg m^2 (tau_max = 1e6 is a legal keyword)
        Provocation("huge-torque", lambda kw: {"tau_max": 1e6}, _alternating(1e6), (0, 0)),
    ],
    QUAD_ID: [
        # 1e12 N per rotor: MuJoCo flags the control and resets itself
        Provocation(
            "huge-thrust",
            lambda kw: {"thrust_limits": (0.0, 1e12)},
            lambda env: np.full(env.n_rotors, 1e12),
            (0, 0),
        ),
        # faster than max_qvel = 1e3 m/s: 1e5 N per rotor reaches 922 m/s in
        # one step and more in the next (later with motor lag: 20 ms, a step;
        # the Crazyflie's 72 ms, three); the box
        # and the floor far enough not to end the episode first
        Provocation(
            "speed-limit",
            lambda kw: {"thrust_limits": (0.0, 1e5), "box": 1e6, "floor_depth": 1e5},
            # 1e5 N per rotor of Lee's 4.34 kg quadrotor, as much per kg upward
            # on another vehicle (six rotors tilted by `tilt`: 4e5 N in all)
            lambda env: np.full(
                env.n_rotors,
                1e5 * env.params["m"] / 4.34 * 4 / env.n_rotors / math.cos(getattr(env, "tilt", 0)),
            ),
            (1, 4),
        ),
    ],
}
DIVERGE[HEXA_ID] = DIVERGE[QUAD_ID]  # the same provocations, per rotor
DIVERGE_CASES = [
    pytest.param(
        env_id, variant, p, id=f"{_name(env_id)}[{variant}]-{p.name}", marks=_tier(variant)
    )
    for env_id in ENV_IDS
    for variant in _variants(env_id)
    for p in DIVERGE.get(env_id, [None])
]

# keyword sets beyond the variants that the checkers also see (the option sets
# the per-env checker tests had)
CHECKER_EXTRA = {
    ARM_ID: [
        {"n_links": 4, "link_lengths": (1.0, 0.8, 0.6, 0.4), "x_target": 1.0},
        {"gravity": True},
        {"objective": "posture", "posture": (0.3, -0.4)},
        {"objective": "manipulability"},
        {"action_dt": 0.001, "episode_seconds": 0.05},
    ],
    FJR_ID: [
        {"task": "tracking", "n_links": 1, "tracking_frequency": (1.0, 2.0)},
        {"gravity": False, "K": (500.0, 2000.0), "B": (0.05, 0.2)},
        {"viscous_friction": 0.05, "coulomb_friction": (0.2, 0.1)},
        {"sim_dt": 0.0005},
        {"K": 1e6},  # sim_dt=None picks a divisor of action_dt that resolves K
        {"action_dt": 0.001, "episode_seconds": 0.05},
        {"link_lengths": (0.7, 0.3), "link_masses": (2.0, 0.5), "tau_max": 20.0},
    ],
    QUAD_ID: [
        *({"task": t} for t in ("setpoint", "helix", "figure8", "recovery")),
        {"motor_tau": 0.03},
        {"wind": (1.0, -2.0, 0.5)},
        {"gust": 1.0, "gust_tau": 0.5},
        {"thrust_limits": (2.0, 30.0)},
        {"sim_dt": 0.0005, "action_dt": 0.02, "episode_seconds": 0.2},
        {"task": "recovery", "recovery_angle": math.pi, "motor_tau": 0.02, "gust": 0.5},
        {"disturbance": (1.0, 0.1), "gust": 0.5},
    ],
    HEXA_ID: [
        *({"task": t} for t in ("setpoint", "helix", "figure8")),
        {"attitude": "tilted", "attitude_roll": -0.5, "attitude_pitch": 0.3, "tilt": 0.3},
        {"attitude": "sway", "task": "setpoint", "motor_tau": 0.03, "gust": 1.0},
        {"thrust_limits": (2.0, 30.0), "sim_dt": 0.0005, "action_dt": 0.02},
        {"disturbance": (1.0, 0.1), "attitude": "tilted"},
    ],
}
CHECKER_CASES = [
    pytest.param(env_id, kw, id=f"{_name(env_id)}[{name}]", marks=_tier(name))
    for env_id in ENV_IDS
    for name, kw in _variants(env_id).items()
] + [
    pytest.param(
        env_id,
        kw,
        id=f"{_name(env_id)}[{','.join(f'{k}={v}' for k, v in kw.items())}]",
        marks=(pytest.mark.slow,),
    )
    for env_id in ENV_IDS
    for kw in CHECKER_EXTRA.get(env_id, [])
]


# --- helpers -------------------------------------------------------------------


def _random_actions(env, n: int, seed: int = 0) -> list[np.ndarray]:
    """``n`` actions uniform in the action box (a fixed stream, not the env's)."""
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(seed)
    return [low + rng.random(low.shape) * (high - low) for _ in range(n)]


def _same(a, b) -> bool:
    """Bit-identical values: arrays (dtype and shape too), nested containers."""
    if isinstance(a, dict) or isinstance(b, dict):
        return (
            isinstance(a, dict)
            and isinstance(b, dict)
            and list(a) == list(b)
            and all(_same(a[k], b[k]) for k in a)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and (a == b or (a != a and b != b))


def _same_step(s1, s2) -> bool:
    """Two ``step`` results are bit-identical (obs, reward, flags, info)."""
    return all(_same(x, y) for x, y in zip(s1, s2))


_STATE_FIELDS = ("time", "qpos", "qvel", "act", "ctrl", "qfrc_applied", "xfrc_applied")


def _state(env) -> dict:
    d = env.unwrapped.data
    out = {k: np.copy(getattr(d, k)) for k in _STATE_FIELDS}
    out["rng"] = env.unwrapped.np_random.bit_generator.state
    return out


# --- the checkers ----------------------------------------------------------------


@pytest.mark.parametrize("env_id, kw", CHECKER_CASES)
def test_gymnasium_and_sb3_checkers_pass(env_id, kw):
    kw = {**SHORT, **kw}
    with warnings.catch_warnings():
        # the checkers recommend [-1, 1] actions and finite obs bounds; the
        # action is a physical torque or thrust by design, velocities unbounded
        warnings.simplefilter("ignore", UserWarning)
        # human rendering needs a display (tested below); rgb_array is checked
        # by test_rgb_array_render_and_pickling_with_a_live_renderer
        gym_check_env(gym.make(env_id, **kw).unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(env_id, **kw), warn=False)


# --- observations and rewards --------------------------------------------------


@pytest.mark.parametrize("env_id, variant", CASES)
def test_obs_is_finite_inside_the_space_and_named_by_the_slices(env_id, variant):
    env = _make(env_id, variant)
    space = env.observation_space
    base = env.unwrapped
    obs, info = env.reset(seed=0)
    assert finite_info(info)
    n = len(obs)
    named = np.zeros(n, bool)
    for key, sl in base.obs_slices.items():
        idx = np.arange(n)[sl]
        assert idx.size > 0, key
        named[idx] = True
    assert named.all(), f"observation entries {np.nonzero(~named)[0]} have no name"
    steps = 0
    for a in _random_actions(env, 100):
        assert obs.dtype == space.dtype and obs.shape == space.shape
        assert np.isfinite(obs).all() and space.contains(obs), obs
        obs, reward, terminated, truncated, info = env.step(a)
        steps += 1
        assert type(reward) is float and math.isfinite(reward)
        assert finite_info(info), info
        if terminated or truncated:
            break
    assert np.isfinite(obs).all() and space.contains(obs), obs
    assert steps >= 5


@pytest.mark.parametrize("env_id, variant", CASES)
def test_reward_is_the_sum_of_its_reward_terms_in_order(env_id, variant):
    env = _make(env_id, variant)
    env.reset(seed=1)
    for a in _random_actions(env, 10, seed=1):
        _, reward, terminated, truncated, info = env.step(a)
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert terms, "no reward_* terms in info"
        total = 0.0
        for v in terms:
            total += v
        assert reward == total, (reward, {k: v for k, v in info.items() if k.startswith("reward_")})
        if terminated or truncated:
            break


# --- actions -------------------------------------------------------------------


@pytest.mark.parametrize("env_id, variant", CASES)
def test_out_of_range_actions_are_clipped_and_reported(env_id, variant):
    env, twin = _make(env_id, variant).unwrapped, _make(env_id, variant).unwrapped
    env.reset(seed=0)
    twin.reset(seed=0)
    low, high = env.action_space.low, env.action_space.high
    k, span = low.size, high - low
    key = _table(ACTION_INFO, env_id)
    mid = 0.5 * (low + high)
    above = mid.copy()
    above[0] = high[0] + span[0]
    below = mid.copy()
    below[-1] = low[-1] - 10.0 * span[-1]
    both = above.copy()
    both[-1] = below[-1]
    beyond = np.where(np.arange(k) % 2 == 0, high + 1e9, low - 1e-6)
    for a, fraction in [
        (above, 1 / k),
        (below, 1 / k),
        (both, min(2, k) / k),
        (beyond, 1.0),
        (low.copy(), 0.0),  # at the bounds is inside
        (high.copy(), 0.0),
        (mid, 0.0),
    ]:
        clipped = np.clip(a, low, high)
        s1 = env.step(a)
        s2 = twin.step(clipped)
        info = s1[4]
        assert info["clipped_fraction"] == fraction, (a, info["clipped_fraction"])
        assert s2[4]["clipped_fraction"] == 0.0
        np.testing.assert_array_equal(info[key], clipped)  # what acted is reported
        # the clipped action is what acted and what the reward charged for
        s2[4]["clipped_fraction"] = info["clipped_fraction"]
        assert _same_step(s1, s2)
        assert not (s1[2] or s1[3])


def _bad_actions(k: int, low, high) -> dict:
    mid = 0.5 * (low + high)

    def with_(i, v):
        a = mid.copy()
        a[i] = v
        return a

    return {
        "nan": with_(0, np.nan),
        "inf": with_(-1, np.inf),
        "-inf": with_(0, -np.inf),
        "short": np.zeros(k - 1),
        "long": np.zeros(k + 1),
        "column": np.zeros((k, 1)),
        "scalar": np.float64(0.0) if k > 1 else np.zeros((1, 1)),
        "str": "torque",
        "str-list": [str(v) for v in mid],
        "bool": np.ones(k, bool),
        "None": None,
    }


BAD_KINDS = list(_bad_actions(2, np.zeros(2), np.ones(2)))


_PAIRS: dict = {}


def _pair(env_id, variant):
    """Two envs of a case, kept for the module (each test resets them)."""
    if (env_id, variant) not in _PAIRS:
        _PAIRS[env_id, variant] = (
            _make(env_id, variant).unwrapped,
            _make(env_id, variant).unwrapped,
        )
    return _PAIRS[env_id, variant]


@pytest.mark.parametrize("kind", BAD_KINDS)
@pytest.mark.parametrize("env_id, variant", CASES)
def test_invalid_actions_are_refused_naming_the_env_and_leave_no_trace(env_id, variant, kind):
    env, twin = _pair(env_id, variant)
    for e in (env, twin):
        e.reset(seed=4)
        e.step(_random_actions(e, 1, seed=4)[0])  # a state away from the reset
    space = env.action_space
    bad = _bad_actions(space.shape[0], space.low, space.high)[kind]
    before = _state(env)
    with pytest.raises(ValueError) as err:
        env.step(bad)
    msg = str(err.value)
    assert env_id in msg, msg
    if kind in ("nan", "inf", "-inf"):
        assert kind.lstrip("-") in msg, msg
    if kind in ("short", "long", "column", "scalar"):
        assert f"shape {space.shape}" in msg and f"shape {np.shape(bad)}" in msg, msg
    # nothing was touched: as before, and as the twin that never saw it
    for key, value in _state(env).items():
        assert _same(value, before[key]), key
        assert _same(value, _state(twin)[key]), key
    for a in _random_actions(env, 5, seed=5):  # and it continues bit-identically
        assert _same_step(env.step(a), twin.step(a))


# --- divergence and episode ends -----------------------------------------------


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("env_id, variant, provocation", DIVERGE_CASES)
def test_divergence_ends_the_episode_with_a_finite_obs_and_a_healthy_reset(
    env_id, variant, provocation
):
    if provocation is None:
        pytest.fail(f"{env_id} has no entry in DIVERGE of tests/test_env_contract.py")
    variant_kw = _variants(env_id)[variant]
    kw = _kwargs(env_id, variant, **provocation.kwargs(variant_kw))
    env = provocation.make(env_id, **kw).unwrapped
    obs, _ = env.reset(seed=0)
    undo = provocation.sabotage(env) if provocation.sabotage else None
    action = provocation.action(env)
    for k in range(provocation.steps[1] + 1):
        prev = obs
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.isfinite(obs).all() and math.isfinite(reward) and finite_info(info)
        if terminated:
            break
    lo, hi = provocation.steps
    assert terminated and not truncated and info["diverged"], (k, info)
    assert lo <= k <= hi, k
    assert info["is_success"] is False
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs, prev)  # the diverging step was undone
    # the next reset is healthy: identical to a fresh env's
    if undo:
        undo()
    obs, info = env.reset(seed=1)
    fresh, _ = provocation.make(env_id, **kw).reset(seed=1)
    np.testing.assert_array_equal(obs, fresh)
    assert not info["diverged"]
    if provocation.benign_kwargs:
        obs, reward, terminated, _, info = env.step(_benign(env))
        assert np.isfinite(obs).all() and not terminated and not info["diverged"]


@pytest.mark.parametrize("env_id, variant", CASES)
def test_is_success_is_a_bool_exactly_on_the_last_step_of_an_episode(env_id, variant):
    env = _make(env_id, variant, episode_seconds=0.05)  # 5 actions of 0.01 s
    n = round(0.05 / env.unwrapped.action_dt)
    assert n == 5
    for seed in (0, 1):  # and again after a reset
        _, info = env.reset(seed=seed)
        assert "is_success" not in info
        flags = []
        for _ in range(n):
            _, _, terminated, truncated, info = env.step(_benign(env))
            flags.append((terminated, truncated))
            if terminated or truncated:
                break
            assert "is_success" not in info, "is_success before the last step"
        assert flags == [(False, False)] * (n - 1) + [(False, True)]
        assert type(info["is_success"]) is bool
        assert info["is_success"] == env.unwrapped._is_success(info)


# --- determinism ---------------------------------------------------------------


def _trajectory(env, seed, n=10):
    out = [env.reset(seed=seed)]
    for a in _random_actions(env, n, seed=2):
        out.append(env.step(a))
        if out[-1][2] or out[-1][3]:
            break
    return out


@pytest.mark.parametrize("env_id, variant", CASES)
def test_same_seed_gives_bit_identical_trajectories(env_id, variant):
    a = _trajectory(_make(env_id, variant), 7)
    b = _trajectory(_make(env_id, variant), 7)
    assert len(a) == len(b) and all(_same_step(x, y) for x, y in zip(a, b))
    c = _trajectory(_make(env_id, variant), 8)
    if (env_id, variant) in SEED_INDEPENDENT_START:
        np.testing.assert_array_equal(a[0][0], c[0][0])
    else:
        assert not np.array_equal(a[0][0], c[0][0]), "the seed does not change the reset"


#: a seeded rollout's digest; the same source runs here and in a fresh process
_DIGEST = """
import hashlib

import gymnasium as gym
import numpy as np

import ctrlgym  # noqa: F401


def digest(env_id, kwargs, seed=3, n=10):
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    h = hashlib.sha256(obs.tobytes())
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(0)
    for _ in range(n):
        obs, r, terminated, truncated, _ = env.step(low + rng.random(low.shape) * (high - low))
        h.update(obs.tobytes())
        h.update(np.float64(r).tobytes())
        h.update(bytes([terminated, truncated]))
        if terminated or truncated:
            break
    return h.hexdigest()
"""


def _digest_cases():
    return [(p.values[0], _kwargs(*p.values)) for p in CASES]


@pytest.fixture(scope="module")
def digests_from_another_process():
    """Digests of every case, computed in one fresh interpreter (another hash seed)."""
    code = (
        _DIGEST
        + "\nimport ast, json, sys\n"
        + "cases = ast.literal_eval(sys.stdin.read())\n"
        + "print(json.dumps([digest(e, kw) for e, kw in cases]))\n"
    )
    env = dict(os.environ, PYTHONHASHSEED="12345", OMP_NUM_THREADS="1")
    r = subprocess.run(
        [sys.executable, "-c", code],
        input=repr(_digest_cases()),
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    import json

    out = json.loads(r.stdout.strip().splitlines()[-1])
    return {(e, repr(kw)): h for (e, kw), h in zip(_digest_cases(), out)}


@pytest.mark.xdist_group("digests")  # one other process for all (conftest.py)
@pytest.mark.parametrize("env_id, variant", CASES)
def test_seeded_rollout_is_bit_identical_in_another_process(
    env_id, variant, digests_from_another_process
):
    ns: dict = {}
    exec(_DIGEST, ns)  # noqa: S102 - our own constant source, shared with the subprocess
    kw = _kwargs(env_id, variant)
    assert ast.literal_eval(repr(kw)) == kw  # the case reaches the subprocess as it is
    here = ns["digest"](env_id, kw)
    assert here == digests_from_another_process[(env_id, repr(kw))]


@pytest.mark.parametrize("env_id, variant", CASES)
def test_pickled_env_continues_bit_identically(env_id, variant):
    env = _make(env_id, variant).unwrapped
    env.reset(seed=3)
    for a in _random_actions(env, 4, seed=3):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    assert clone is not env and clone.data is not env.data
    for a in _random_actions(env, 6, seed=4):
        assert _same_step(env.step(a), clone.step(a))
    # and a pickled fresh env resets like the original
    fresh = pickle.loads(pickle.dumps(_make(env_id, variant).unwrapped))
    np.testing.assert_array_equal(fresh.reset(seed=5)[0], env.reset(seed=5)[0])


# --- vector envs -----------------------------------------------------------------


@pytest.mark.parametrize("env_id, variant", CASES)
def test_vector_envs_match_single_envs(env_id, variant):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    kw = _kwargs(env_id, variant)
    seeds = [11, 12]
    probe = gym.make(env_id, **kw)
    n = 6  # inside the 10-action episode: no autoreset
    actions = np.stack(
        [np.stack(_random_actions(probe, n, seed=s)) for s in seeds], axis=1
    )  # (n, 2, k)
    singles = []
    for i, s in enumerate(seeds):
        env = gym.make(env_id, **kw)
        traj = [env.reset(seed=s)[0]]
        for a in actions[:, i]:
            obs, _, terminated, truncated, _ = env.step(a)
            assert not (terminated or truncated)
            traj.append(obs)
        singles.append(np.array(traj))
    # the process-based modes add pickling and a worker, the same for every
    # variant (each variant's pickling is its own test): default variants only
    procs = variant == "default"
    for mode in ("sync", "async") if procs else ("sync",):
        vec = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, **kw)
        traj = [vec.reset(seed=seeds)[0]]
        for a in actions:
            traj.append(vec.step(a)[0])
        vec.close()
        traj = np.array(traj)
        for i in range(2):
            np.testing.assert_array_equal(traj[:, i], singles[i], err_msg=mode)
    # SubprocVecEnv's workers fork (0.1 s); fresh workers (SB3's default
    # forkserver: 1.5 s, they import everything) are
    # test_sb3_subproc_vec_env_with_fresh_workers
    start = "fork"
    make = [lambda: gym.make("ctrlgym:" + env_id, **kw)] * 2
    venvs = [DummyVecEnv(make)] + ([SubprocVecEnv(make, start_method=start)] if procs else [])
    for venv in venvs:
        venv.seed(seeds[0])  # SB3 seeds env i with seed + i
        obs = venv.reset()
        for i in range(2):
            np.testing.assert_array_equal(obs[i], singles[i][0])
        for a in actions[:3]:
            obs, *_ = venv.step(a)
        venv.close()
        for i in range(2):
            np.testing.assert_array_equal(obs[i], singles[i][3], err_msg=type(venv).__name__)


@pytest.mark.slow  # two fresh interpreters import gymnasium, MuJoCo and ctrlgym
def test_sb3_subproc_vec_env_with_fresh_workers():
    """Fresh workers do not inherit the registry: a "ctrlgym:" prefix makes
    gym.make import ctrlgym (README). Once, for the first env: what a worker
    imports does not depend on the env (each env's entry point is imported in
    a fresh interpreter by test_seeded_rollout_is_bit_identical_in_another_process)."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    env_id = ENV_IDS[0]
    kw = _kwargs(env_id, "default")
    singles = [gym.make(env_id, **kw) for _ in range(2)]
    venv = SubprocVecEnv([lambda: gym.make("ctrlgym:" + env_id, **kw)] * 2)
    venv.seed(11)
    obs = venv.reset()
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=11 + i)[0])
    actions = np.stack([_random_actions(singles[0], 3, seed=s) for s in (1, 2)], axis=1)
    for a in actions:
        obs, *_ = venv.step(a)
        expect = [env.step(a[i])[0] for i, env in enumerate(singles)]
    venv.close()
    np.testing.assert_array_equal(obs, np.array(expect))


# --- rendering -----------------------------------------------------------------


@pytest.mark.parametrize("env_id, variant", RENDER_CASES)
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_rgb_array_render_and_pickling_with_a_live_renderer(env_id, variant):
    env = _make(env_id, variant, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    assert img.std() > 1.0, "a blank image"
    env_render_passive_checker(env.unwrapped)
    env.step(_benign(env))
    # a live renderer does not break pickling: the clone drops it, continues
    # bit-identically and (checked once per env: a renderer costs ~0.2 s
    # here) renders the same frame with a renderer of its own
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    assert clone._renderer is None and env.unwrapped._renderer is not None
    a = _random_actions(env, 1)[0]
    assert _same_step(clone.step(a), env.step(a))
    if variant == "default":
        np.testing.assert_array_equal(clone.render(), env.render())
    clone.close()
    env.close()
    env.close()  # closing twice is allowed


@pytest.mark.parametrize("env_id, variant", CASES)
def test_human_mode_without_a_display_fails_clearly(env_id, variant, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = _make(env_id, variant, render_mode="human")
    with pytest.raises(ValueError, match="render_mode='human' needs a display") as err:
        env.reset(seed=0)
    assert env_id in str(err.value) and "rgb_array" in str(err.value)
    env.close()


# --- keywords ------------------------------------------------------------------


def _canonical(env_id, declared, values: dict) -> dict:
    """Each option's value in canonical form, from ``values`` or the default."""
    out: dict = {}
    for o in declared:
        v = values.get(o.name, o.default)
        out[o.name] = None if v is None and o.default is None else o.parse(env_id, v, out)
    return out


@pytest.mark.parametrize("env_id", ENV_PARAMS)
def test_documented_defaults_are_the_signature_and_the_config(env_id):
    cls = env_class(env_id)
    declared = cls.options()
    defaults = {o.name: o.default for o in declared}
    params = inspect.signature(cls).parameters
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in params.values())
    assert {k: p.default for k, p in params.items()} == defaults
    assert list(params) == list(defaults)
    env = gym.make(env_id).unwrapped
    assert list(env.config) == list(defaults)
    assert _same(env.config, _canonical(env_id, declared, {}))
    # the documented defaults are what the env uses: passing them explicitly
    # changes nothing
    explicit = gym.make(env_id, **defaults).unwrapped
    assert _same(explicit.config, env.config)
    assert _same_step(explicit.reset(seed=0), env.reset(seed=0))
    for a in _random_actions(env, 3):
        assert _same_step(explicit.step(a), env.step(a))


@pytest.mark.parametrize("env_id, variant", CASES)
def test_config_records_the_variant_keywords(env_id, variant):
    kw = _kwargs(env_id, variant)
    env = gym.make(env_id, **kw).unwrapped
    assert _same(env.config, _canonical(env_id, env_class(env_id).options(), kw))


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _numpy_scalar(v):
    """``v`` as a numpy scalar of the same value (float32 where that is exact)."""
    if isinstance(v, int):
        return np.int64(v)
    return np.float32(v) if float(np.float32(v)) == v else np.float64(v)


def _to_numpy(v):
    if _is_number(v):
        return _numpy_scalar(v)
    if isinstance(v, tuple) and v and all(_is_number(x) for x in v):
        return tuple(_numpy_scalar(x) for x in v)
    return v


NUMERIC_OPTIONS = [
    pytest.param(env_id, o.name, id=f"{_name(env_id)}-{o.name}")
    for env_id in ENV_IDS
    for o in env_class(env_id).options()
    if _is_number(o.default)
    or (isinstance(o.default, tuple) and all(_is_number(x) for x in o.default))
]


@pytest.mark.parametrize("env_id, name", NUMERIC_OPTIONS)
def test_numeric_keywords_take_numpy_scalars_and_refuse_booleans(env_id, name):
    cls = env_class(env_id)
    opt = next(o for o in cls.options() if o.name == name)
    value = _to_numpy(opt.default)
    assert all(isinstance(x, np.generic) for x in (value if isinstance(value, tuple) else [value]))
    env = gym.make(env_id, **{name: value}).unwrapped
    expect = gym.make(env_id).unwrapped.config[name]
    assert _same(env.config[name], expect), (env.config[name], expect)  # canonical form
    # a boolean is never a number (True is not 1 N m)
    flag = True if _is_number(opt.default) else (True, *opt.default[1:])
    for b in (flag, np.bool_(True)) if _is_number(opt.default) else (flag,):
        with pytest.raises(ValueError) as err:
            gym.make(env_id, **{name: b})
        assert str(err.value).startswith(f"{env_id}: {name} "), str(err.value)


@pytest.mark.parametrize("env_id, variant", CASES)
def test_variant_keywords_as_numpy_scalars_give_the_same_env(env_id, variant):
    kw = _kwargs(env_id, variant, episode_seconds=0.25)  # exact in float32
    as_numpy = {k: _to_numpy(v) for k, v in kw.items()}
    a, b = gym.make(env_id, **kw).unwrapped, gym.make(env_id, **as_numpy).unwrapped
    assert _same(a.config, b.config)
    assert _same_step(a.reset(seed=0), b.reset(seed=0))
    for act in _random_actions(a, 3):
        assert _same_step(a.step(act), b.step(act))


@pytest.mark.parametrize("env_id, variant", CASES)
def test_unknown_keyword_is_refused_naming_it(env_id, variant):
    for make in (lambda **k: gym.make(env_id, **k), env_class(env_id)):
        with pytest.raises(options.UnknownOption) as err:
            make(**_kwargs(env_id, variant), colour=3)
        assert isinstance(err.value, ValueError) and isinstance(err.value, TypeError)
        assert "colour" in str(err.value) and env_id in str(err.value)


@pytest.mark.parametrize("env_id, variant", CASES)
def test_unknown_reset_option_is_refused_naming_it(env_id, variant):
    env = _make(env_id, variant).unwrapped
    for bad in ({"colour": 1}, {"colour": 1, **dict.fromkeys(env.RESET_OPTIONS[:1])}):
        with pytest.raises(ValueError, match="unknown reset options") as err:
            env.reset(seed=0, options=bad)
        msg = str(err.value)
        assert "colour" in msg and env_id in msg
        for known in env.RESET_OPTIONS:  # and it says what is known
            assert known in msg.split("known:")[1], msg
    obs, info = env.reset(seed=0, options={})  # an empty dict is no option
    np.testing.assert_array_equal(obs, env.reset(seed=0)[0])

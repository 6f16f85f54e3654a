"""``se3-integral``: geometric PID on SE(3) (Goodarzi, Lee & Lee 2013;
docs/theory.md (142)-(144)) against ``se3`` under constant model errors.

Tolerances: the default gains put the slowest closed-loop poles at 0.79
rad/s (position) and 0.65 rad/s (roll/pitch). From a start within 0.5 m, an
error that the integral cancels has decayed to 0.5 m e^(-0.65 * 15 s) =
2.9e-5 m at 20 s (5 s left for the nonlinear transient).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ctrlgym  # noqa: F401  (registers the envs)
from ctrlgym.controllers import make
from ctrlgym.controllers.geometric import SE3IntegralGains
from ctrlgym.envs.multirotor.model import G

QUAD_ID = "ctrlgym/Quadrotor-v0"
TOL = 0.5 * np.exp(-0.65 * 15.0)


def _episode(name, env_id=QUAD_ID, seconds=20.0, seed=0, gains=None, **kw):
    """One closed-loop episode: (position errors per step, last observation,
    last policy state, whether it ended by termination)."""
    env = gym.make(env_id, episode_seconds=seconds, **kw)
    pol = make(name, env, **(gains or {}))
    obs, _ = env.reset(seed=seed)
    state, start, errs = None, True, []
    while True:
        a, state = pol.predict(obs, state, episode_start=np.array([start]))
        start = False
        obs, _, term, trunc, info = env.step(a)
        errs.append(info["pos_error"])
        if term or trunc:
            return np.array(errs), obs, state, term


def _final(name, seconds=20.0, seed=0, gains=None, env_id=QUAD_ID, **kw):
    errs, obs, state, term = _episode(name, env_id, seconds, seed, gains, **kw)
    assert not term
    return errs[-1], obs[:3], state


@pytest.mark.slow
@pytest.mark.parametrize("mass", [0.7, 1.3])
def test_mass_error_is_held_with_zero_steady_state_error(mass):
    err, _, state = _final("se3-integral", plant={"mass": mass})
    assert err <= TOL
    # se3 settles at the offset (127), (m - m_hat) g / k_x = 0.3 g / 16 per unit mass
    err_se3, _, _ = _final("se3", plant={"mass": mass})
    assert err_se3 == pytest.approx(abs(mass - 1.0) * G / 16.0, rel=1e-6)
    # the integral holds the force error: k_i e_i,z = (m - m_hat) g (the
    # thrust A = -f_des points along +e3, down, in Lee's frame)
    g = SE3IntegralGains()
    assert state[2] * g.k_i == pytest.approx((mass - 1.0) * 4.34 * G, rel=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_constant_disturbance_wrench_is_held(seed):
    """A per-episode constant force (5 N) and torque (0.5 N m) (136)."""
    err, _, _ = _final("se3-integral", seed=seed, disturbance=(5.0, 0.5))
    err_se3, _, _ = _final("se3", seed=seed, disturbance=(5.0, 0.5))
    assert err <= TOL
    assert err_se3 > 100 * TOL


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_windup_bound_leaves_the_offset_the_clamp_predicts():
    """With sigma_x below the integral the mass error needs, e_i,z stops at
    sigma_x and the vehicle settles where k_x e_z + k_i sigma_x = (m - m_hat)
    g: e_z = (0.3 m_hat g - k_i sigma_x) / k_x (the clamping anti-windup's
    known failure mode: a bound too small for the error)."""
    g = SE3IntegralGains()
    sigma = 0.2
    err, e, state = _final("se3-integral", plant={"mass": 1.3}, gains={"sigma_x": sigma})
    m_hat = 4.34
    predicted = (0.3 * m_hat * G - g.k_i * sigma) / g.k_x
    assert state[2] == pytest.approx(sigma)
    assert e[2] == pytest.approx(predicted, abs=TOL)
    assert abs(e[0]) <= TOL and abs(e[1]) <= TOL


def test_integral_state_resets_per_episode_and_is_per_env():
    env = gym.make(QUAD_ID, plant={"mass": 1.3})
    pol = make("se3-integral", env)
    obs, _ = env.reset(seed=0)
    a0, s0 = pol.predict(obs, None, episode_start=np.array([True]))
    state = s0
    for _ in range(50):
        obs, *_ = env.step(pol.predict(obs, state)[0])
        _, state = pol.predict(obs, state)
    assert np.abs(state).max() > 1e-3
    # episode_start resets: the same action as a fresh state on this observation
    a1, s1 = pol.predict(obs, state, episode_start=np.array([True]))
    a2, s2 = pol.predict(obs, None)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(s1, s2)


def test_without_error_the_integral_changes_nothing_at_the_reference():
    """At the reference, at rest and level, with a zero integral, se3-integral
    commands exactly se3's hover thrusts (the integrand is zero)."""
    env = gym.make(QUAD_ID)
    level = {"p": [0, 0, 0], "v": [0, 0, 0], "R": np.eye(3), "omega": [0, 0, 0]}
    obs, _ = env.reset(seed=0, options=level)
    a, s = make("se3-integral", env).predict(obs, None)
    b, _ = make("se3", env).predict(obs)
    np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(s, 0.0, atol=1e-15)


@pytest.mark.parametrize(
    "bad", [{"k_i": -1.0}, {"sigma_x": 0.0}, {"c_2": float("nan")}, {"sigma_R": "1"}]
)
def test_bad_integral_gains_are_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        make("se3-integral", gym.make(QUAD_ID), **bad)


@pytest.mark.slow
@pytest.mark.parametrize("kw", [{"plant": {"mass": 1.3}}, {"disturbance": (5.0, 0.5)}])
def test_hexarotor_integral_holds_constant_errors(kw):
    """fully-actuated-se3-integral: the same integrals on the hexarotor."""

    def final(name):
        return _final(name, env_id="ctrlgym/Hexarotor-v0", **kw)[0]

    assert final("fully-actuated-se3-integral") <= TOL
    assert final("fully-actuated-se3") > 100 * TOL


def _rms_last_10s(name, seed, **kw):
    errs = _episode(name, seed=seed, **kw)[0]
    return float(np.sqrt(np.mean(np.square(errs[1000:]))))


@pytest.mark.slow
@pytest.mark.starts_first
def test_integral_cannot_follow_a_fast_gust():
    """The integral's failure mode: its slowest pole is 0.79 rad/s (1.3 s),
    so it cancels a constant force but not a gust that changes faster. RMS
    error over the last 10 s, se3-integral over se3 (seeds 0-1; 5 N): ~0 for
    a constant wind, 0.87 measured for an Ornstein-Uhlenbeck gust of
    correlation time 0.2 s (0.54 at 1 s, 0.28 at 5 s)."""

    def ratio(**kw):
        a = [_rms_last_10s("se3-integral", s, **kw) for s in (0, 1)]
        b = [_rms_last_10s("se3", s, **kw) for s in (0, 1)]
        return float(np.mean(a) / np.mean(b))

    assert ratio(wind=(5.0, 0.0, 0.0)) < 1e-3
    fast, slow = ratio(gust=5.0, gust_tau=0.2), ratio(gust=5.0, gust_tau=5.0)
    assert fast > 0.75
    assert slow < 0.5 * fast

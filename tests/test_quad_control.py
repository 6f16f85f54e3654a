"""Geometric SE(3) control of ctrlgym/Quadrotor-v0 (Lee, Leok & McClamroch 2010; docs/theory.md (98)-(109)).

All runs act at the env's default action_dt = 0.01 s except Lee's case I,
which needs 1 kHz: there the body yaws at pi rad/s, and moments held in the
body frame for 10 ms leave a 3.5 mm RMS error (measured), above the 2 mm bar.
"""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from ctrlgym.controllers.flatness import flat_to_state
from ctrlgym.controllers.geometric import (
    SE3,
    SE3Gains,
    SE3Simple,
    SE3SimpleGains,
    attitude_error_function,
    desired_frame,
)
from ctrlgym.envs.multirotor.model import rotation

ID = "ctrlgym/Quadrotor-v0"
# Lee's case I needs about +-195 N per rotor after the first second (measured
# without limits), which is why the "lee2010" preset allows (-200, 200) N;
# narrower limits cannot yaw the vehicle at pi rad/s, see
# test_lee_case_I_with_narrow_limits.
CASE_I_LIMITS = (-200.0, 200.0)
NARROW_LIMITS = (-40.0, 80.0)
CASE_II_R0 = rotation((1.0, 0.0, 0.0), np.radians(178.0))


def run(policy, env, options=None, seed=0, attitude=True):
    """Roll out one episode; returns arrays t, |e_x|, Psi (NaN unless
    ``attitude``), actions and the last info."""
    obs, info = env.reset(seed=seed, options=options)
    err = policy.attitude_error if attitude else (lambda o: [np.nan])
    ts, ex, psi, acts = [0.0], [info["pos_error"]], [err(obs)[0]], []
    while True:
        a, _ = policy.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        ts.append(info["time"])
        ex.append(info["pos_error"])
        psi.append(err(obs)[0])
        acts.append(a)
        if term or trunc:
            return np.array(ts), np.array(ex), np.array(psi), np.array(acts), info


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


# --- Lee 2010 case I and II -------------------------------------------------------


def test_lee_case_I_is_the_preset_and_starts_0p6_m_off():
    """Case I's set-up; its 10 s flight at 1 kHz is the one of ``train.py
    reproduce quad``, whose summary carries the claims (tests/test_cli.py,
    ``test_reproduce_quad_writes_the_lee_figures_and_numbers``: max |e_x| <
    1 cm after 2.5 s, RMS < 2 mm on [5, 10] s, no termination)."""
    env = gym.make(ID, task="helix", vehicle="lee2010", action_dt=0.001, episode_seconds=10.0)
    assert env.unwrapped.thrust_limits == CASE_I_LIMITS  # the preset
    _, info = env.reset(seed=0)
    assert info["pos_error"] == pytest.approx(0.6)  # at rest at the origin, x_d(0) = (0, 0, 0.6)


@pytest.mark.slow  # 10 s of flight at 1 kHz
def test_lee_case_I_with_narrow_limits():
    """At (-40, 80) N the yaw saturates for ~3 s (c = 8e-4 m): the "yaw-last"
    allocation keeps f, M1, M2, so the helix is still tracked (last error
    >= 1 cm measured at 3.23 s, RMS 0.36 mm on [5, 10] s); the plain clip
    loses the vehicle."""
    env = gym.make(
        ID,
        task="helix",
        vehicle="lee2010",
        thrust_limits=NARROW_LIMITS,
        action_dt=0.001,
        episode_seconds=10.0,
    )
    t, ex, _, acts, info = run(SE3(env), env, attitude=False)
    assert t[-1] == pytest.approx(10.0)
    assert acts.min() == -40.0  # the limit was reached
    assert ex[t >= 4.0].max() < 0.01
    assert rms(ex[t >= 5.0]) < 0.002
    env = gym.make(
        ID, task="helix", vehicle="lee2010", thrust_limits=NARROW_LIMITS, episode_seconds=3.0
    )
    *_, info = run(SE3(env, SE3Gains(allocation="clip")), env)
    assert info["out_of_box"]


def test_lee_case_II_recovery_from_178_degrees():
    # floor 20 m below: the vehicle drops ~1 m while it flips (measured 0.99 m)
    env = gym.make(ID, task="recovery", vehicle="lee2010", floor_depth=20.0, episode_seconds=6.0)
    pol = SE3(env)
    t, ex, psi, acts, info = run(pol, env, options={"R": CASE_II_R0, "p": np.zeros(3)})
    assert t[-1] == pytest.approx(6.0)
    assert psi[0] > 1.99  # Psi(178 deg) = 1 - cos(178 deg) = 1.9994
    # measured: Psi < 0.01 from 1.95 s, |e_x| < 0.11 mm after 5 s
    assert psi[t >= 3.0].max() < 0.01
    assert ex[t >= 5.0].max() < 0.01
    assert acts.min() < 0.0  # case II needs reversed rotors (down to -11 N)


# --- default vehicle ----------------------------------------------------------------


def _circle(policy_cls, gains=None, seconds=10.0):
    env = gym.make(ID, task="circle", episode_seconds=seconds)
    t, ex, _, _, info = run(policy_cls(env, gains), env, attitude=False)
    return t, ex, info


@pytest.mark.slow  # 10 s of closed loop
def test_circle_with_the_references_rates_only_is_centimetres_off():
    """The circle with the feed-forward of the reference's flatness rates
    only: 5.6 cm RMS on [5, 10] s measured. The commanded feed-forward
    (8e-6 m) and none (7.4 cm) are flown by ``train.py reproduce quad``,
    whose summary carries those claims (tests/test_cli.py)."""
    t, ex, info = _circle(SE3, SE3Gains(feedforward="reference"))
    assert t[-1] == pytest.approx(10.0)
    assert rms(ex[t >= 5.0]) > 0.03  # one full period after the 5 s transient


@pytest.mark.slow  # a sweep of multi-second closed-loop runs at 1 kHz
def test_without_commanded_feedforward_lees_cases_fail():
    # case II without the feed-forward ("off") is reproduce quad's
    # case_II_no_feedforward (tests/test_cli.py: 0.93 m off after 6 s)
    env = gym.make(ID, task="recovery", vehicle="lee2010", floor_depth=20.0, episode_seconds=6.0)
    t, ex, psi, _, info = run(
        SE3(env, SE3Gains(feedforward="reference")),
        env,
        options={"R": CASE_II_R0, "p": np.zeros(3)},
    )
    assert info["out_of_box"] or ex[-1] > 0.1  # measured: leaves the 10 m box at 4.8 s
    env = gym.make(
        ID,
        task="helix",
        vehicle="lee2010",
        thrust_limits=CASE_I_LIMITS,
        action_dt=0.001,
        episode_seconds=5.0,
    )
    t, ex, *_, info = run(SE3(env, SE3Gains(feedforward="off")), env)
    assert info["out_of_box"] or ex[-1] > 0.1  # measured: out of the box at 1.96 s


def hover_success(policy_cls, gains=None, n=100, seconds=3.0):
    """Success: still flying at the end (no ground contact, box or divergence)
    and |e_x| < 5 cm. Starts: the env's hover reset (+-0.5 m, +-0.5 m/s, tilt
    up to 30 deg, +-0.5 rad/s), seeds 1000..1000+n-1; all envs in lockstep."""
    envs = [gym.make(ID, task="hover", episode_seconds=seconds).unwrapped for _ in range(n)]
    pol = policy_cls(envs[0], gains)
    obs = np.array([e.reset(seed=1000 + i)[0] for i, e in enumerate(envs)])
    ok, done = np.zeros(n, bool), np.zeros(n, bool)
    while not done.all():
        a, _ = pol.predict(obs)
        for i in np.flatnonzero(~done):
            obs[i], _, term, trunc, info = envs[i].step(a[i])
            if term or trunc:
                done[i] = True
                ok[i] = (not term) and info["pos_error"] < 0.05
    return ok.mean()


@pytest.mark.slow  # 100 episodes of 3 s
def test_hover_recovery_success_rate():
    assert hover_success(SE3) >= 0.95  # measured 100/100


@pytest.mark.slow  # 50 episodes of 3 s and a 10 s circle
def test_se3_simple_hovers_and_tracks_a_slow_circle():
    assert hover_success(SE3Simple, n=50) >= 0.95  # measured 100 % of 100
    t, ex, info = _circle(SE3Simple)
    assert t[-1] == pytest.approx(10.0)
    assert rms(ex[t >= 5.0]) < 0.01  # measured 1.0 mm (no gyroscopic / Omega_d_dot terms)


# --- the analytic feed-forward ----------------------------------------------------


def test_omega_d_is_the_exact_derivative_of_R_d():
    """desired_frame's Omega_d, Omega_d_dot against central differences of a
    smooth A(t), psi(t) (h = 1e-4 s: truncation ~1e-8, rounding ~1e-12/h^2)."""

    def A(t):
        return np.array([[1.0 + 0.3 * np.sin(2 * t), -0.5 * np.cos(3 * t), 40.0 + 3 * np.sin(t)]])

    def dA(t, k):
        h = 1e-3
        if k == 1:
            return (A(t + h) - A(t - h)) / (2 * h)
        return (A(t + h) - 2 * A(t) + A(t - h)) / h**2

    def frame(t):
        yaw = np.array([[0.7 * t, 0.7, 0.0]])
        return desired_frame(A(t), dA(t, 1), dA(t, 2), yaw)

    t, h = 0.4, 1e-4
    Rd, Wd, Wd_dot = (x[0] for x in frame(t))
    Rp, Wp, _ = (x[0] for x in frame(t + h))
    Rm, Wm, _ = (x[0] for x in frame(t - h))
    np.testing.assert_allclose(Rd.T @ Rd, np.eye(3), atol=1e-12)
    Wfd = Rd.T @ (Rp - Rm) / (2 * h)
    np.testing.assert_allclose(Wd, [Wfd[2, 1], Wfd[0, 2], Wfd[1, 0]], atol=1e-5)
    np.testing.assert_allclose(Wd_dot, (Wp - Wm) / (2 * h), atol=1e-4)


def test_reference_mode_matches_flat_to_state():
    env = gym.make(ID, task="helix", vehicle="lee2010")
    pol = SE3(env)
    obs, _ = env.reset(seed=0)
    s = env.unwrapped.obs_slices
    for _ in range(37):
        obs, *_ = env.step(pol.predict(obs)[0])
    a, j, sn, yaw = obs[s["acc_des"]], obs[s["jerk_des"]], obs[s["snap_des"]], obs[s["yaw_des"]]
    m = pol.m
    Rd, Wd, Wd_dot = (
        x[0]
        for x in desired_frame(
            (m * 9.81 * np.eye(3)[2] - m * a)[None], -m * j[None], -m * sn[None], yaw[None]
        )
    )
    ref = flat_to_state(a, j, sn, *yaw, m, pol.J)
    np.testing.assert_allclose(Rd, ref.R, atol=1e-12)
    np.testing.assert_allclose(Wd, ref.Omega, atol=1e-10)
    np.testing.assert_allclose(Wd_dot, ref.Omega_dot, atol=1e-9)
    # and at zero error the commanded R_d is the reference's
    zero = obs.copy()
    zero[s["pos_error"]] = 0.0
    zero[s["vel_error"]] = 0.0
    np.testing.assert_allclose(pol.commands(zero)[2][0], ref.R, atol=1e-12)
    assert attitude_error_function(ref.R, ref.R) == pytest.approx(0.0, abs=1e-15)


# --- conformance ----------------------------------------------------------------


def _observations(k=4, **kw):
    env = gym.make(ID, task="hover", **kw)
    out = []
    for i in range(k):
        obs, _ = env.reset(seed=10 + i)
        for _ in range(3):
            obs, *_ = env.step(np.full(4, env.unwrapped.hover_thrust))
        out.append(obs)
    return env, np.array(out)


@pytest.mark.parametrize("cls", [SE3, SE3Simple])
def test_single_and_batched_identical(cls):
    env, obs = _observations()
    pol = cls(env)
    batch, state = pol.predict(obs)
    assert batch.shape == (4, 4) and state is None
    for i in range(4):
        single, _ = pol.predict(obs[i])
        np.testing.assert_array_equal(single, batch[i])


@pytest.mark.parametrize("cls", [SE3, SE3Simple])
def test_actions_are_clipped_to_the_box(cls):
    env, obs = _observations(thrust_limits=(0.0, 5.0))  # hover needs 10.6 N per rotor
    for alloc in ("yaw-last", "clip"):
        acts, _ = cls(env, cls.Gains(allocation=alloc)).predict(obs)
        assert np.all((acts >= 0.0) & (acts <= 5.0))
        assert np.any(acts == 5.0)


@pytest.mark.parametrize("cls", [SE3, SE3Simple])
def test_never_reads_the_env_state(cls):
    env, obs = _observations()
    pol = cls(env)
    a1, _ = pol.predict(obs)
    env.unwrapped.data.qpos[:] = 123.0
    env.unwrapped.data.qvel[:] = -7.0
    a2, _ = pol.predict(obs)
    np.testing.assert_array_equal(a1, a2)
    assert pol.model is not env.unwrapped.model and pol.data is not env.unwrapped.data
    heavy = cls(env, perturb={"body_mass": 1.2})
    assert heavy.m == pytest.approx(1.2 * pol.m)
    assert not np.allclose(heavy.predict(obs)[0], a1)


@pytest.mark.parametrize(
    "gains, match",
    [
        (lambda: SE3Gains(k_x=-1.0), "k_x must be"),
        (lambda: SE3Gains(k_v=float("nan")), "k_v must be"),
        (lambda: SE3Gains(k_R=0.0), "k_R must be"),
        (lambda: SE3Gains(k_Omega="2"), "k_Omega must be"),
        (lambda: SE3Gains(feedforward=False), "feedforward must be"),
        (lambda: SE3Gains(allocation="pinv"), "allocation must be"),
        (lambda: SE3SimpleGains(k_R=-3.0), "k_R must be"),
    ],
)
def test_bad_gains_raise_naming_them(gains, match):
    with pytest.raises(ValueError, match=match):
        gains()


def test_gains_are_frozen_with_units_and_lee_defaults():
    g = SE3Gains()
    assert (g.k_x, g.k_v, g.k_R, g.k_Omega) == pytest.approx((16 * 4.34, 5.6 * 4.34, 8.81, 2.54))
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.k_x = 1.0
    for cls in (SE3Gains, SE3SimpleGains):
        assert all(f.metadata["unit"] for f in dataclasses.fields(cls))
    with pytest.raises(ValueError, match="gains must be"):
        SE3(gym.make(ID), SE3SimpleGains())


@pytest.mark.parametrize("cls", [SE3, SE3Simple])
def test_sb3_evaluate_policy_accepts_them(cls):
    venv = make_vec_env(ID, n_envs=2, seed=0, env_kwargs={"episode_seconds": 0.3})
    pol = cls(gym.make(ID))
    rewards, lengths = evaluate_policy(pol, venv, n_eval_episodes=4, return_episode_rewards=True)
    assert len(rewards) == 4 and all(n == 30 for n in lengths)
    assert all(np.isfinite(rewards))

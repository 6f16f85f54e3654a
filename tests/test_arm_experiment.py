"""The 2-link null-space damping experiment (docs/theory.md §2) and the other arm policies, as numbers.

One 60 s run of all five damping coefficients (``experiments.arm.run_experiment``,
the real env at 1 kHz with ``make("joint-damping", env, D=D)``) is shared by the
module; it takes ~35 s on 2 cores (env.step is ~125 us here, 5 x 60,000
steps, run in parallel processes). The measured values quoted next to each
tolerance are from that run with the default initial condition
q0 = (-pi/4, pi/2) rad, q_d0 = (0.5, 0) rad/s (see the module docstring of
``ctrlgym.baselines.experiments.arm``).
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import ctrlgym  # noqa: F401  (registers the env)
from ctrlgym.baselines.experiments import arm as ra
from ctrlgym.controllers import make
from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv

# one worker runs the module: the 5 x 60 s experiment is computed once (conftest.py)
pytestmark = pytest.mark.xdist_group("arm-experiment")

SECONDS = 60.0
X_D = 1.5
#: window [s] of the sim_dt-coarsening run for the energy-drift check
ZOH_SECONDS = 15.0
#: its sim_dt = action_dt [s] (twice the experiment's; ~1 s of CPU)
ZOH_COARSE_DT = 2e-3
#: seeded reset of the default env for the nullspace-pi / gradient tests:
#: initial null speed 0.56, comparable with the experiment's 0.5 rad/s, and
#: nullspace-pi is never clipped by the default tau_max = 10 N m from it
SEED = 1
POLICY_SECONDS = 10.0


@pytest.fixture(scope="module")
def experiment():
    """(result, summary, coarse): the five 60 s runs, their summary, and a
    D = 0 run of ZOH_SECONDS at sim_dt = action_dt = 2 ms (run alongside)."""
    with ProcessPoolExecutor(max_workers=1, mp_context=ra._pool_context()) as pool:
        fut = pool.submit(
            ra.run_one, 0.0, ZOH_SECONDS, sim_dt=ZOH_COARSE_DT, action_dt=ZOH_COARSE_DT
        )
        result = ra.run_experiment(ra.DAMPING, SECONDS)
        coarse = fut.result()
    return result, ra.summarize(result), coarse


def _index(t, when):
    return int(np.searchsorted(t, when - 1e-9))


# --- the experiment's set-up --------------------------------------------------


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_experiment_is_the_seeds_setup(experiment):
    result, summary, _ = experiment
    assert tuple(sorted(result["runs"])) == (0.0, 0.5, 1.0, 1.5, 10.0)
    for D, r in result["runs"].items():
        assert r["t"].shape == (60001,)
        assert r["t"][-1] == pytest.approx(SECONDS, abs=1e-6)
        assert np.abs(np.diff(r["t"]) - 1e-3).max() < 1e-9
        assert r["x_target"] == X_D
        # the start: x = 2.121 m, y = 0 (away from x_d), a pure null-space velocity
        assert r["x"][0] == pytest.approx(1.5 * math.sqrt(2), abs=1e-12)
        assert r["y"][0] == pytest.approx(0.0, abs=1e-12)
        assert r["joint_speed"][0] == pytest.approx(0.5, abs=1e-12)
        assert r["null_speed"][0] > 0.1
        # the null torque -D q_d was never clipped (by the policy or by the env)
        assert r["clipped_fraction"] == 0.0
        assert r["max_action_fraction"] < 0.05  # measured <= 0.019 (D = 10)
        # the first action is -D q_d0
        assert r["tau_null"][0] == pytest.approx(-D * np.array([0.5, 0.0]), abs=1e-12)


def test_clipping_is_detected():
    """The no-clipping check of run_one can fail: with tau_max = 1 N m,
    D = 10 asks for 5 N m at the start."""
    with pytest.raises(RuntimeError, match="clipped"):
        ra.run_one(10.0, seconds=0.01, tau_max=1.0)


def test_run_experiment_rejects_bad_damping():
    with pytest.raises(ValueError, match=">= 0"):
        ra.run_experiment((-1.0,), seconds=0.01)
    with pytest.raises(ValueError, match="distinct"):
        ra.run_experiment((1.0, 1.0), seconds=0.01)


def test_settling_time_helper():
    t = np.arange(6.0)
    assert ra.settling_time(t, [1, 1, 1e-4, 1, 1e-4, 1e-4], 1e-3) == 4.0
    assert ra.settling_time(t, [1e-4] * 6, 1e-3) == 0.0
    assert ra.settling_time(t, [1e-4] * 5 + [1.0], 1e-3) is None


# --- the claims ---------------------------------------------------------------


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_task_x_trajectories_coincide(experiment):
    """Figure 3 of the experiment: the x curves of all D coincide. Measured: max pairwise
    |x_D - x_D'| = 1.98e-5 m (the 1 kHz zero-order hold of the task torque
    under the D = 0 self-motion; 3.5e-7 m between D = 0.5 and 1.5)."""
    result, summary, _ = experiment
    runs = result["runs"]
    worst = 0.0
    for a in runs:
        for b in runs:
            worst = max(worst, float(np.abs(runs[a]["x"] - runs[b]["x"]).max()))
    assert worst == pytest.approx(summary["max_dx_all"], rel=1e-12)
    assert worst < 1e-4, f"x trajectories differ by {worst:.3e} m"
    # the difference is an integration error, not a zero test: it is there
    assert worst > 1e-9


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_zero_damping_self_motion_never_stops(experiment):
    """Figure 1 of the experiment: with D = 0 the joints and y keep moving. Measured: joint
    speed 0.500 rad/s at t = 0, 0.584 at 60 s, >= 0.566 over the last 10 s;
    y sweeps the whole chord x = 1.5 m (5.196 m) in the last 10 s."""
    result, summary, _ = experiment
    p = summary["per_D"][0.0]
    js0 = p["joint_speed_start"]
    assert p["joint_speed_end"] > 0.5 * js0
    assert p["joint_speed_min_last"] > 0.5 * js0
    assert p["null_speed_end"] > 0.5 * result["runs"][0.0]["null_speed"][0]
    assert p["settling_time"] is None
    assert p["y_excursion_last"] > 5.0
    chord = 2 * math.sqrt(3.0**2 - X_D**2)  # reach 3 m at x = 1.5 m
    # (x itself wanders by ~2e-5 m, so y can overshoot the chord's end by ~1e-5)
    assert chord - 1e-4 <= p["y_excursion"] <= chord + 1e-4


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_zero_damping_conserves_null_energy(experiment):
    """With tau_null = 0 and the task at rest, tau = J^T F does no work and
    the inertia is block-diagonal in (x, n): the null-space kinetic energy
    E_n is conserved. Measured at 1 kHz: max |E_n(t)/E_n(5 s) - 1| = 2.7e-2
    over t in [5, 60] s. The drift is the zero-order hold of the task torque
    over each physics step, first order in sim_dt: over [5, 15] s it is
    +2.93e-3 at 1 ms and +5.88e-3 at 2 ms (checked here; 0.5 ms gives half of
    the 1 ms value), so it is not a modelling error and 5e-2 over 55 s is the
    tolerance."""
    result, summary, coarse = experiment
    p = summary["per_D"][0.0]
    assert p["null_energy_drift"] < 5e-2
    drifts = []
    for r in (result["runs"][0.0], coarse):
        E, t = r["null_energy"], r["t"]
        i5, i15 = _index(t, 5.0), _index(t, ZOH_SECONDS)
        assert t[i5] == pytest.approx(5.0) and t[i15] == pytest.approx(ZOH_SECONDS)
        drifts.append(E[i15] / E[i5] - 1.0)
    d1, d2 = drifts  # sim_dt = 1 ms, 2 ms
    assert 0 < d1 < 1e-2
    # first order: doubling sim_dt doubles the drift (measured ratio 2.006)
    assert d2 / d1 == pytest.approx(2.0, rel=0.1)
    # so the extrapolation to sim_dt -> 0 (Richardson) conserves E_n
    assert abs(2 * d1 - d2) < 0.1 * d1


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_damping_stops_the_null_motion_faster_for_larger_D(experiment):
    """Figures 2, 4, 5 of the experiment: with D > 0 the self-motion stops, faster for larger
    D. Measured settling times (joint speed < 1e-3 rad/s for good):
    10.72, 9.11, 7.43, 1.82 s for D = 0.5, 1, 1.5, 10; end speeds < 1e-13."""
    result, summary, _ = experiment
    per = summary["per_D"]
    settle = []
    for D in (0.5, 1.0, 1.5, 10.0):
        p, r = per[D], result["runs"][D]
        assert p["joint_speed_end"] < 1e-9
        assert p["null_speed_end"] < 1e-9 * r["null_speed"][0]
        # once the task is at rest the damping only removes null energy:
        # dE_n/dt = -D |q_d|^2 <= 0 (to round-off)
        E = r["null_energy"]
        i5 = _index(r["t"], ra.TASK_SETTLED_AFTER)
        assert np.diff(E[i5:]).max() <= 1e-10 * E[i5] + 1e-28
        assert E[-1] < 1e-20
        assert p["settling_time"] is not None and p["settling_time"] < SECONDS - 10
        settle.append(p["settling_time"])
    assert all(a > b for a, b in zip(settle, settle[1:])), settle


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_y_excursion_decreases_with_D(experiment):
    """Figure 3 of the experiment: the larger D, the smaller the y movement. Measured y
    excursions (max - min over 60 s): 5.196, 2.426, 1.856, 1.515, 0.690 m for
    D = 0, 0.5, 1, 1.5, 10; over the last 10 s 5.196 m for D = 0, 0 else."""
    _, summary, _ = experiment
    per = summary["per_D"]
    exc = [per[D]["y_excursion"] for D in ra.DAMPING]
    assert all(a > b for a, b in zip(exc, exc[1:])), exc
    assert exc[0] > 2 * exc[1]
    for D in (0.5, 1.0, 1.5, 10.0):
        assert per[D]["y_excursion_last"] < 1e-9


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_x_converges_to_x_d_for_every_D(experiment):
    """Figure 3 of the experiment: x converges to x_des = 1.5 m for every D. Measured:
    |x - x_d| <= 1.98e-5 m over the last 10 s for D = 0 (the held-torque
    error under the self-motion), <= 2.4e-14 m at 60 s for D > 0."""
    result, summary, _ = experiment
    for D, r in result["runs"].items():
        i = _index(r["t"], SECONDS - ra.LAST_WINDOW)
        assert np.abs(r["x"][i:] - X_D).max() < 1e-4
        if D > 0:
            assert summary["per_D"][D]["x_error_end"] < 1e-12
    # and it really moved there: the start is 0.62 m away
    assert abs(result["runs"][0.0]["x"][0] - X_D) > 0.6


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_d10_torque_split(experiment):
    """Figure 6 of the experiment: with D = 10 the two joints' torques are very different.
    At t = 0 J = (0, -1.061) m/rad, so joint 1 gets only the damping torque
    -D q_d1 = -5 N m and joint 2 the task torque (34.1 N m). Measured RMS
    0.283 / 0.695 N m, and joint 1's RMS grows with D (0.124 at D = 0.5)."""
    result, summary, _ = experiment
    split = summary["torque_split"]
    assert summary["torque_split_D"] == 10.0
    tau0 = result["runs"][10.0]["torque"][0]
    assert tau0[0] == pytest.approx(-5.0, abs=1e-9)
    assert tau0[1] > 30.0
    assert split["rms_ratio"] < 0.5 and split["peak_ratio"] < 0.2
    rms1 = [summary["per_D"][D]["torque_rms"][0] for D in (0.5, 1.0, 1.5, 10.0)]
    assert all(a < b for a, b in zip(rms1, rms1[1:])), rms1


@pytest.mark.slow  # reads the 5 x 60 s experiment
def test_summary_table_and_figures(experiment, tmp_path):
    result, summary, _ = experiment
    text = ra.format_summary(summary)
    for D in ("0.0", "0.5", "1.0", "1.5", "10.0"):
        assert f"\n{D:>5} |" in text
    files = ra.make_figures(result, summary, tmp_path)
    assert [p.rsplit("/", 1)[-1][:4] for p in files] == [f"fig{i}" for i in range(1, 7)]
    for p in files:
        with open(p, "rb") as f:
            data = f.read()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, p


# --- the other reference policies on the default env --------------------------


def _rollout(policy_name, seed=SEED, seconds=POLICY_SECONDS, **gains):
    """Default env (action_dt 0.01 s), seeded reset; state passed through."""
    env = RedundantArmEnv(episode_seconds=seconds)
    obs, info = env.reset(seed=seed)
    policy = make(policy_name, env, **gains)
    base = env.unwrapped
    d, sid = base.data, base.site_id
    x, q, null_speed, amax = [d.site_xpos[sid, 0]], [d.qpos.copy()], [info["null_speed"]], 0.0
    state, start = None, np.array([True])
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start)
        start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated
        amax = max(amax, float(np.abs(action).max()))
        x.append(d.site_xpos[sid, 0])
        q.append(d.qpos.copy())
        null_speed.append(info["null_speed"])
        if truncated:
            break
    return {
        "x": np.array(x),
        "q": np.array(q),
        "null_speed": np.array(null_speed),
        "amax": amax,
        "tau_max": base.tau_max,
        "env": env,
        "policy": policy,
    }


@pytest.fixture(scope="module")
def zero_run():
    return _rollout("zero")


def test_nullspace_pi_stops_null_motion_without_touching_the_task(zero_run):
    """docs/theory.md (31)-(36): n_ddot = u_n = -K_nd n_dot - K_np int n_dot. Measured on the
    seeded start (n_d0 = 0.56): |n_d| = 9.7e-7 at 10 s, decay rate 1.133416 /s
    = the slow eigenvalue of the 100 Hz sampled PI loop to 1e-8; x differs from
    the zero policy's by 1.8e-5 m (the zero policy's own held-torque error)."""
    pi = _rollout("nullspace-pi")
    ns = pi["null_speed"]
    assert pi["amax"] < pi["tau_max"]  # never clipped: the law is exact
    assert ns[0] > 0.3
    assert ns[-1] < 1e-5 * ns[0]
    # the closed loop is the designed one: discrete-time (ZOH of u over
    # action_dt, Euler integral) eigenvalues of [[1 - dt K_nd, -dt K_np], [dt, 1]]
    g, dt = pi["policy"].gains, pi["env"].unwrapped.action_dt
    lam = np.abs(np.linalg.eigvals(np.array([[1 - dt * g.K_nd, -dt * g.K_np], [dt, 1.0]])))
    rate_theory = -math.log(lam.max()) / dt
    k5, k10 = int(round(5 / dt)), int(round(10 / dt))
    rate = math.log(ns[k5] / ns[k10]) / 5.0
    assert rate == pytest.approx(rate_theory, rel=1e-4)
    # the task is untouched: same start, same x as with tau_null = 0
    assert pi["x"][0] == zero_run["x"][0]
    assert np.abs(pi["x"] - zero_run["x"]).max() < 1e-4
    assert abs(pi["x"][-1] - X_D) < 1e-9
    # while the zero policy's self-motion goes on
    assert zero_run["null_speed"][-1] > 0.3 * zero_run["null_speed"][0]


def _manipulability_closed_form(q, l1=1.5, l2=1.5):
    s1, s12 = math.sin(q[0]), math.sin(q[0] + q[1])
    return math.hypot(-l1 * s1 - l2 * s12, -l2 * s12)


@pytest.mark.parametrize("V", ["manipulability", "posture"])
def test_gradient_climbs_V(V, zero_run):
    """tau_null = kappa grad V - D q_d climbs V along the self-motion to its
    maximum on the manifold x = 1.5 m. Measured (seed 1): manipulability
    1.727 -> 2.920 m (zero policy at 10 s: 1.735), posture -2.294 -> -0.427
    rad^2 (zero policy: -1.901)."""
    run = _rollout("gradient", V=V)
    policy = run["policy"]
    values = np.array([policy.value(q) for q in run["q"]])
    zero_values = np.array([policy.value(q) for q in zero_run["q"]])
    assert values[0] == zero_values[0]
    assert values[-1] > values[0] + 0.1
    assert values[-1] > zero_values[-1] + 0.1
    # it reaches the best V that the self-motion manifold offers (the zero
    # policy's orbit sweeps it) and stays there
    assert values[-1] >= zero_values.max() - 1e-3
    assert np.ptp(values[-100:]) < 1e-5
    # the task is untouched (measured 1.5e-4 / 2.2e-4 m: the gradient drives a
    # faster self-motion than the zero policy, and the held-torque error of x
    # grows with the null speed)
    assert np.abs(run["x"] - zero_run["x"]).max() < 1e-3
    if V == "manipulability":
        assert values[-1] == pytest.approx(_manipulability_closed_form(run["q"][-1]), rel=1e-9)

"""Model-based tracking on the flexible-joint arm (docs/theory.md §3.6): singular
perturbation, cascade joint-torque control, and the rigid computed torque
they are measured against; plus controller conformance of the three.

All scenario runs are deterministic (seeded env, analytic policies), so a
threshold below is a margin on a reproducible number, not a noise band; the
measured values are quoted next to each.
"""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from ctrlgym import controllers
from ctrlgym.baselines.experiments import fjr_tracking as X
from ctrlgym.controllers.fjr_model_based import (
    CascadeTorque,
    RigidComputedTorque,
    SingularPerturbation,
)

ID = "ctrlgym/FlexibleJointArm-v0"
CLASSES = (SingularPerturbation, CascadeTorque, RigidComputedTorque)
NAMES = [c.name for c in CLASSES]


# --- singular perturbation -------------------------------------------------


@pytest.mark.slow  # a sweep of multi-second closed-loop runs at 1 kHz
def test_sp_error_decreases_as_the_stiffness_grows():
    r = X.sp_error_vs_stiffness(Ks=(300.0, 1000.0, 3000.0, 3e5))
    rms = r["rms"]
    print(
        "singular-perturbation RMS error [rad] vs K:",
        dict(zip(r["K"], rms)),
        "sim_dt:",
        r["sim_dt"],
    )
    assert not any(r["diverged"])
    # measured 6.2e-4, 2.0e-4, 7.7e-5, 2.0e-5 rad: the eps = K^-1/2 -> 0
    # limit of the reduced model (error ~ 1/K until the 1 ms hold's floor)
    for a, b in zip(rms, rms[1:]):
        assert b < a / 1.5  # strictly monotone, and by a real factor (measured >= 2.6)
    # the env resolves the stiffest joint by itself (omega*dt < 2)
    assert r["sim_dt"][:3] == [0.001] * 3 and r["sim_dt"][3] < 0.001
    # with K = 1000 N m/rad the reduced-model law tracks to well under a mrad
    assert rms[1] < 1e-3


def test_sp_without_the_fast_term_is_much_worse_or_diverges():
    r = X.sp_without_fast_term(K_f=5.0)
    print(
        f"singular-perturbation K=1000: K_f=5 RMS {r['rms_with']:.3g} rad; K_f=0 RMS "
        f"{r['rms_without']:.3g} rad, diverged={r['diverged_without']} at "
        f"t={r['without_fast']['t_end']:.3f} s"
    )
    assert not r["diverged_with"] and r["rms_with"] < 1e-3  # measured 2.0e-4
    # the undamped elastic mode grows until the env stops the episode
    # (measured: diverged at t = 3.88 s, RMS 1.05 rad, 5300x worse)
    assert r["diverged_without"] or r["rms_ratio"] > 100


def test_sp_default_gains_track_at_the_default_action_rate():
    # the env's own defaults (action_dt = 0.01 s, 100 Hz zero-order hold)
    run = X.run_episode("singular-perturbation", {"action_dt": 0.01})
    print(f"singular-perturbation at action_dt=0.01 s: RMS {run['rms']:.3g} rad")
    # measured 3.4e-4 rad; 1e-3 rad is the design's order of magnitude (1.8e-3
    # for the prototype) with a 3x margin
    assert not run["diverged"] and run["rms"] < 1e-3


# --- cascade joint-torque control ------------------------------------------


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_cascade_tracks_the_torque_and_the_reference_and_beats_the_rigid_law():
    r = X.cascade_vs_rigid()
    print(
        f"cascade-torque: RMS(tau_j - tau_d) {r['tau_rms']:.3g} N m after 0.5 s "
        f"({r['tau_rms_all']:.3g} over the episode; RMS tau_d {r['tau_d_rms']:.3g} N m); "
        f"link RMS {r['rms_cascade']:.3g} rad ({r['rms_settled']:.3g} after 0.5 s); "
        f"rigid-computed-torque RMS {r['rms_rigid']:.3g} rad, diverged={r['rigid_diverged']} "
        f"at t={r['rigid_t_end']:.3f} s; ratio {r['rms_ratio']:.0f}"
    )
    assert not r["cascade_diverged"]
    # joint torque follows tau_d to < 0.1 % of its size once the inner loop
    # (50 rad/s) has settled: measured 4.8e-3 N m of 6.9 N m RMS
    assert r["tau_rms"] < 1e-3 * r["tau_d_rms"]
    # the link follows the reference: measured 5.0e-4 rad RMS
    assert r["rms_cascade"] < 1e-3
    # the rigid law (same outer gains) excites the undamped elastic mode:
    # measured diverged at t = 3.54 s with 1.05 rad RMS, 2100x the cascade
    assert r["rms_ratio"] > 100


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_torque_reference_derivatives_match_finite_differences_along_a_trajectory():
    r = X.torque_reference_check(dt=0.0005)
    print(
        f"tau_d' vs FD: max err {r['err_dot']:.2g} x RMS; tau_d'' vs FD: {r['err_ddot']:.2g} x RMS"
    )
    # The trajectory is smooth (constant input) with the elastic mode
    # (omega ~ 150 rad/s) excited; central differences over h = 0.5 ms then
    # err ~ (omega h)^2 / 6 = 9e-4 (first) and (omega h)^2 / 12 = 5e-4
    # (second derivative) of that component. Tolerances 2e-3 and 1e-2 keep
    # a peak factor of 2-20 above those; measured 2.0e-4 and 1.7e-3.
    assert r["err_dot"] < 2e-3
    assert r["err_ddot"] < 1e-2
    # Negative control: a nominal K 2 % off corrupts the joint-torque rate and
    # with it q''' and tau_d'' (measured 0.12 x RMS), and must fail the check.
    bad = X.torque_reference_check(dt=0.0005, perturb={"jnt_stiffness": 1.02})
    assert bad["err_ddot"] > 1e-2


# --- conformance of the three classes --------------------------------------


def _env(**kw):
    return gym.make(ID, task="tracking", **kw)


def _observations(env, k=4, steps=5):
    """k real observations from seeded tracking episodes, a little way in."""
    out = []
    base = env.unwrapped
    for s in range(k):
        obs, _ = env.reset(seed=200 + s)
        for _ in range(steps):
            q = obs[base.obs_slices["q"]]
            obs, *_ = env.step(
                base.link_gravity(q) + 0.5 * env.action_space.sample() / base.tau_max
            )
        out.append(obs)
    return np.array(out)


def test_registry_has_the_three_policies():
    assert set(NAMES) <= set(controllers.names(ID))


@pytest.mark.parametrize("name", NAMES)
def test_single_and_batched_observations_give_identical_actions(name):
    env = _env()
    pol = controllers.make(name, env)
    obs = _observations(env)
    batch, state = pol.predict(obs)
    assert batch.shape == (4, 2) and state is None
    for i in range(4):
        single, _ = pol.predict(obs[i])
        assert single.shape == (2,)
        np.testing.assert_array_equal(single, batch[i])


@pytest.mark.parametrize("name", NAMES)
def test_actions_are_clipped_to_the_action_space(name):
    env = _env(tau_max=0.05)
    pol = controllers.make(name, env)
    acts, _ = pol.predict(_observations(env))
    assert np.all(np.abs(acts) <= 0.05)
    assert np.any(np.abs(acts) == 0.05)  # gravity alone needs ~7 N m: the clip acted


@pytest.mark.parametrize("name", NAMES)
def test_policies_never_read_the_env_mjdata(name):
    env = _env()
    pol = controllers.make(name, env)
    obs = _observations(env, k=2)
    before, _ = pol.predict(obs)
    env.unwrapped.data.qpos[:] = 123.0  # scribble on the env's MjData
    env.unwrapped.data.qvel[:] = -7.0
    env.unwrapped.data.qfrc_bias[:] = 1e3
    after, _ = pol.predict(obs)
    np.testing.assert_array_equal(before, after)
    assert pol.data is not env.unwrapped.data and pol.model is not env.unwrapped.model


@pytest.mark.parametrize("cls", CLASSES)
def test_bad_gains_raise_naming_the_gain(cls):
    env = _env()
    fields = dataclasses.fields(cls.Gains)
    for f in fields:
        bad_values = [-1.0, float("nan"), float("inf"), "10"]
        if f.name != "K_f":
            bad_values.append(0.0)  # K_f = 0 is allowed (the no-fast-term study)
        for v in bad_values:
            with pytest.raises(ValueError, match=f.name):
                controllers.make(cls.name, env, **{f.name: v})
    with pytest.raises(ValueError, match="nonsense"):
        controllers.make(cls.name, env, nonsense=1.0)
    g = cls.Gains()
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.K_P = 1.0
    for f in fields:
        assert f.metadata["unit"]  # every gain has a unit


# parameters each law depends on, and those it must ignore
_USES = {
    "rigid-computed-torque": ({"body_mass": 1.2}, {"jnt_stiffness": 1.2, "dof_armature": 1.2}),
    "singular-perturbation": ({"body_mass": 1.2, "dof_armature": 1.2}, {"jnt_stiffness": 1.2}),
    "cascade-torque": ({"body_mass": 1.2, "dof_armature": 1.2, "jnt_stiffness": 1.2}, {}),
}


@pytest.mark.parametrize("name", NAMES)
def test_perturbing_the_nominal_model_changes_the_action(name):
    env = _env()
    obs = _observations(env)
    nominal, _ = controllers.make(name, env).predict(obs)
    uses, ignores = _USES[name]
    for field, scale in uses.items():
        act, _ = controllers.make(name, env, perturb={field: scale}).predict(obs)
        # a 20 % model change moves the action by more than round-off
        assert np.max(np.abs(act - nominal)) > 1e-3, field
    for field, scale in ignores.items():
        act, _ = controllers.make(name, env, perturb={field: scale}).predict(obs)
        np.testing.assert_allclose(act, nominal, rtol=1e-12, atol=1e-12, err_msg=field)


@pytest.mark.parametrize("name", NAMES)
def test_evaluate_policy_accepts_the_policy(name):
    env = Monitor(_env(episode_seconds=0.05, action_dt=0.001))
    mean, _ = evaluate_policy(controllers.make(name, env), env, n_eval_episodes=1)
    assert np.isfinite(mean)

"""The learner-side action interfaces (baselines/rl/interfaces.py): the
multirotors' ``wrench`` (collective thrust, body moments) and ``rates``
(collective thrust, body rates through a rate loop), checked against the
allocation and against the simulated vehicle; the flexible-joint arm's
``pd-target`` (a motor target for a PD loop), checked against its static
equilibrium; their plumbing through training, the run directory and
loading."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

from ctrlgym import ENV_IDS
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl import train as T
from ctrlgym.baselines.rl.agent import ActionMap, LearnerAction, load_agent
from ctrlgym.baselines.rl.interfaces import (
    PD_TARGET_KD,
    PD_TARGET_KP,
    PD_TARGET_RANGE,
    RATE_MAX,
    RATE_TAU,
)
from ctrlgym.envs.multirotor.model import allocation_matrix, wrench_matrix

ARM, FJR, QUAD, HEXA = list(ENV_IDS)[:4]
MULTIROTORS = [QUAD, HEXA]
INTERFACES = [
    "wrench",
    "rates",
    "wrench-priority",
    "rates-priority",
    "wrench-yaw-last",
    "rates-yaw-last",
]


def _model(env):
    import mujoco

    return mujoco.MjModel.from_xml_string(env.unwrapped.mjcf)


@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_wrench_actions_are_the_collective_and_moments_of_the_thrusts(env_id):
    """Where no thrust limit is active, A u = c + h a exactly (A the
    allocation (94)/(128)); the hexarotor's thrusts have no lateral body
    force."""
    env = gym.make(env_id)
    amap = ActionMap(env, interface="wrench")
    mr = amap.interface_map
    A, W = allocation_matrix(_model(env)), wrench_matrix(_model(env))
    a = np.random.default_rng(0).uniform(-0.3, 0.3, (200, 4))
    a[:, 0] += amap.learner_action(env.unwrapped.neutral_action())[0]
    u, _ = amap(None, a)
    inside = np.all((u > amap.low) & (u < amap.high), axis=1)
    assert inside.sum() > 100
    np.testing.assert_allclose(
        u[inside] @ A.T, (mr.center + mr.half * a)[inside], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(u[inside] @ W[:2].T, 0.0, atol=1e-12)
    assert np.all(u >= amap.low) and np.all(u <= amap.high)


@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_full_moment_action_puts_a_rotor_exactly_on_its_limit(env_id):
    """h_M is the largest moment about each axis that hover thrust can take:
    at a_j = +-1 (the rest at hover) some rotor touches its limit and none
    passes it; 1 % more would leave the box."""
    env = gym.make(env_id)
    amap = ActionMap(env, interface="wrench")
    mr = amap.interface_map
    a0 = amap.learner_action(env.unwrapped.neutral_action())
    for j in (1, 2, 3):
        for sign in (1.0, -1.0):
            a = a0.copy()
            a[j] = sign
            w = mr.center + mr.half * a
            u = w @ mr.B.T  # unclipped
            room = np.minimum(u - amap.low, amap.high - u)
            assert room.min() == pytest.approx(0.0, abs=1e-9)
            assert room.min() >= -1e-9
            w[j] *= 1.01
            u = w @ mr.B.T
            assert np.minimum(u - amap.low, amap.high - u).min() < -1e-6


@pytest.mark.parametrize("interface", ["direct", *INTERFACES])
@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_learner_action_inverts_the_map_at_hover(env_id, interface):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0, options={"omega": [0.0, 0.0, 0.0]})
    amap = ActionMap(env, interface=interface)
    hover = env.unwrapped.neutral_action()
    a0 = amap.learner_action(hover)
    assert np.all(np.abs(a0) <= 1)
    np.testing.assert_allclose(amap(obs, a0)[0], hover, rtol=1e-13)


@pytest.mark.parametrize("suffix", ["-priority", "-yaw-last"])
@pytest.mark.parametrize("kind", ["wrench", "rates"])
@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_the_priority_allocation_is_the_plain_one_inside_the_limits(env_id, kind, suffix):
    """Where the thrusts B [f, M] of the demand are inside the box,
    ``-priority`` and ``-yaw-last`` allocate them unchanged (desaturation
    only acts on a demand that does not fit): ``wrench-priority`` is
    ``wrench`` there, bit for bit; ``rates-priority``, whose rate loop has
    its own time constants, gives B times its own demand."""
    env = gym.make(env_id)
    obs = np.tile(env.reset(seed=0)[0], (300, 1))
    prio = ActionMap(env, interface=f"{kind}{suffix}")
    mr = prio.interface_map
    a = np.random.default_rng(1).uniform(-0.6, 0.6, (300, 4))
    a[:, 0] += prio.learner_action(env.unwrapped.neutral_action())[0]
    w = mr.wrench(obs, a)
    u_demand = w @ mr.B.T
    inside = np.all((u_demand > prio.low) & (u_demand < prio.high), axis=1)
    assert 10 < inside.sum() < 290  # both kinds of row
    u = prio(obs, a)[0]
    np.testing.assert_allclose(u[inside], u_demand[inside], rtol=0, atol=1e-12)
    assert not np.allclose(u[~inside], np.clip(u_demand[~inside], prio.low, prio.high))
    if kind == "wrench" or suffix == "-yaw-last":
        plain = ActionMap(env, interface=kind)
        np.testing.assert_array_equal(u[inside], plain(obs, a)[0][inside])


@pytest.mark.parametrize("interface", ["wrench-priority", "wrench-yaw-last"])
@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_the_priority_allocation_gives_roll_and_pitch_before_yaw(env_id, interface):
    """A full yaw demand with a roll and pitch demand that fit at M3 = 0:
    ``wrench-priority``'s and ``wrench-yaw-last``'s thrusts deliver f, M1
    and M2 exactly (A u, the allocation (94)) and the largest yaw moment of
    the demand's sign that the box leaves (a rotor on its limit); plain
    ``wrench`` clips the
    thrusts of the whole demand and loses part of the roll and pitch. This
    is the clip that let a learned hover on two rotors fall (at RATE_TAU, a
    yaw-rate error of 0.012 rad/s saturates Lee's vehicle's yaw)."""
    env = gym.make(env_id)
    A = allocation_matrix(_model(env))
    prio, plain = ActionMap(env, interface=interface), ActionMap(env, interface="wrench")
    mr = prio.interface_map
    a = prio.learner_action(env.unwrapped.neutral_action())
    a[1:] = (0.3, -0.2, 1.0)
    demand = mr.center + mr.half * a
    u = prio(None, a)[0]
    got = A @ u
    np.testing.assert_allclose(got[:3], demand[:3], rtol=0, atol=1e-12)
    assert 0.0 < got[3] < demand[3]
    assert np.minimum(u - prio.low, prio.high - u).min() == pytest.approx(0.0, abs=1e-12)
    lost = np.abs(A @ plain(None, a)[0] - demand)[1:3] / np.abs(demand[1:3])
    assert lost.max() > 0.1


@pytest.mark.parametrize("scale", [0.7, 1.0, 1.3])
def test_a_clipped_yaw_demand_raises_the_collective_below_the_nominal_hover(scale):
    """Plain ``wrench``'s yaw margin h_M3 is the nominal hover's: a full yaw
    demand asks rotors 1 and 3 for f/4 - f_h and rotors 2 and 4 for f/4 + f_h
    (f_h = m g / 4 the nominal hover thrust per rotor). Below the nominal
    collective, f = 4 s f_h with s < 1, the clip lifts the first pair from
    f_h (s - 1) to 0 and adds 2 f_h (1 - s) to the collective: 6.4 N, 21 % of
    the weight, on a vehicle flying at x0.7 its mass (from x1.0 to x1.5 the
    clip leaves the collective alone: the other pair's (s + 1) f_h stays
    within the upper limit 2.5 f_h).
    ``wrench-priority`` and ``wrench-yaw-last`` keep the collective and give
    up yaw instead: the largest yaw moment that fits, a pair of rotors at
    0 N and the other at 2 s f_h. This is how the plain-``rates`` hover
    agents lose light vehicles."""
    env = gym.make(QUAD)
    A = allocation_matrix(_model(env))
    f_h = env.unwrapped.hover_thrust
    added = 2 * f_h * max(1.0 - scale, 0.0)
    for interface, expected in (
        ("wrench", added),
        ("wrench-priority", 0.0),
        ("wrench-yaw-last", 0.0),
    ):
        m = ActionMap(env, interface=interface)
        a = m.learner_action(np.full(4, scale * f_h))
        a[3] = 1.0
        u = m(None, a)[0]
        got = A @ u
        assert got[0] - 4 * scale * f_h == pytest.approx(expected, abs=1e-9), interface
        if interface != "wrench" and scale <= 1.0:
            np.testing.assert_allclose(u, 2 * scale * f_h * np.array([0, 1, 0, 1]), atol=1e-9)


@pytest.mark.parametrize(
    "env_id, interface, axis, tau",
    [
        (QUAD, "rates", 0, RATE_TAU),
        (HEXA, "rates6", 0, RATE_TAU),
        (QUAD, "rates-priority", 0, RATE_TAU),
        (QUAD, "rates-priority", 2, 0.1377 * RATE_MAX / (4 * 8.004e-4 * 4.34 * 9.81 / 4)),
    ],
)
def test_rate_loop_makes_the_body_rate_first_order_in_simulation(env_id, interface, axis, tau):
    """``rates`` on the simulated quadrotor, ``rates6`` on the hexarotor: a
    roll-rate command from rest (a principal axis, so Ω × JΩ = 0 and the
    moment is constant over each 10 ms hold) gives Ωₖ = Ω_cmd (1 − (1 −
    h/τ)ᵏ), h = 10 ms, τ = RATE_TAU, exactly (RK4 integrates a constant
    moment exactly), the other rates 0. ``rates-priority`` on Lee's vehicle
    (J₃₃ = 0.1377 kg m², c_tf = 8.004e-4 m, m = 4.34 kg): roll as ``rates``,
    yaw at τ₃ = J₃₃ RATE_MAX / h_M3 with the yaw margin h_M3 = c_tf · 4 ·
    m g / 4 (the hover thrust m g / 4 taken off two rotors and put on the
    other two), about 12 s."""
    env = gym.make(env_id, task="setpoint")
    amap = ActionMap(env, interface=interface)
    obs, _ = env.reset(seed=0)
    sl = env.unwrapped.obs_slices["omega"]
    cmd = 1.0  # rad/s
    a = amap.learner_action(env.unwrapped.neutral_action())
    a[amap.n_actions - 3 + axis] = cmd / RATE_MAX
    h = env.unwrapped.action_dt
    others = [j for j in range(3) if j != axis]
    for k in range(1, 16):
        obs, *_ = env.step(amap(obs, a)[0])
        omega = obs[sl]
        assert omega[axis] == pytest.approx(cmd * (1 - (1 - h / tau) ** k), rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(omega[others], 0.0, atol=1e-12)


def test_rate_loop_cancels_the_gyroscopic_moment():
    """Commanding the current body rate leaves M = Ω × JΩ (Euler's equation
    at zero angular acceleration), to rounding."""
    env = gym.make(QUAD)
    amap = ActionMap(env, interface="rates")
    mr = amap.interface_map
    obs = np.zeros(env.observation_space.shape)
    omega = np.array([0.4, -0.7, 0.9])
    obs[env.unwrapped.obs_slices["omega"]] = omega
    a = np.concatenate([[0.0], omega / RATE_MAX])
    J = mr.J
    np.testing.assert_allclose(
        mr.wrench(obs, a)[1:], np.cross(omega, J @ omega), rtol=0, atol=1e-15
    )


@pytest.mark.parametrize(
    "env_id, interface",
    [(QUAD, i) for i in INTERFACES] + [(HEXA, "wrench6"), (HEXA, "rates6"), (FJR, "pd-target")],
)
def test_a_batch_maps_as_its_rows(env_id, interface):
    env = gym.make(env_id)
    amap = ActionMap(env, interface=interface)
    rng = np.random.default_rng(1)
    obs = np.array([env.reset(seed=s)[0] for s in range(8)])
    a = rng.uniform(-1.2, 1.2, (8, amap.n_actions))
    batch = amap(obs, a)[0]
    rows = np.array([amap(o, x)[0] for o, x in zip(obs, a)])
    np.testing.assert_array_equal(batch, rows)


@pytest.mark.parametrize(
    "env_id, residual, interface, match",
    [
        (ARM, None, "wrench", "multirotors"),
        (FJR, None, "rates", "multirotors"),
        (QUAD, "se3", "wrench", "plain agents"),
        (QUAD, None, "moments", "action_interface must be one of"),
        (QUAD, None, "pd-target", "flexible-joint arm"),
        (ARM, None, "pd-target", "flexible-joint arm"),
        (FJR, "motor-pd", "pd-target", "plain agents"),
    ],
)
def test_a_bad_interface_is_refused_by_name(tmp_path, env_id, residual, interface, match):
    with pytest.raises(C.ConfigError, match=match):
        T.train(
            env_id,
            "ppo",
            timesteps=64,
            residual=residual,
            overrides={"action_interface": interface},
            run_dir=tmp_path / "run",
            progress=False,
        )
    assert not (tmp_path / "run" / "config.yaml").exists()


@pytest.mark.parametrize("interface", INTERFACES)
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_initial_action_neutral_starts_an_interface_agent_at_hover(tmp_path, interface):
    env = gym.make(QUAD)
    amap = ActionMap(env, interface=interface)
    obs = np.array([env.reset(seed=s, options={"omega": [0, 0, 0]})[0] for s in range(10)])
    cfg = C.resolve(
        "ppo",
        QUAD,
        {
            "n_steps": 128,
            "batch_size": 128,
            "initial_action": "neutral",
            "action_interface": interface,
        },
    )
    model = T.build_model(QUAD, "ppo", cfg, 0, tmp_path)
    a, _ = model.predict(model.get_env().normalize_obs(obs), deterministic=True)
    # float32 network: 1e-6 of the collective half-range (53 N)
    u = amap(obs, a)[0]
    np.testing.assert_allclose(
        u, np.broadcast_to(env.unwrapped.neutral_action(), u.shape), atol=1e-4
    )
    model.get_env().close()


@pytest.mark.slow
@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("env_id, interface", [(QUAD, "rates"), (FJR, "pd-target")])
def test_an_interface_agent_trains_records_and_loads(tmp_path, n_envs, env_id, interface):
    """``action_interface=rates`` (``pd-target``): the per-env (n_envs 1) and the native-batch
    path train; the run records the interface in its config and its
    env_spec.json, and load_agent acts through it (its actions equal the
    map applied to the saved model's own)."""
    run = tmp_path / "run"
    T.train(
        env_id,
        "ppo",
        timesteps=256,
        overrides={
            "n_steps": 128,
            "batch_size": 64,
            "n_envs": n_envs,
            "action_interface": interface,
            "eval_episodes": 1,
            "eval_env_kwargs": {"episode_seconds": 0.5},
            "env_kwargs": {"episode_seconds": 0.5},
        },
        run_dir=run,
        progress=False,
        log=lambda *a, **k: None,
    )
    spec = EnvSpec.from_json((run / "env_spec.json").read_text())
    (wrapper,) = spec.additional_wrappers
    assert wrapper.kwargs["interface"] == interface
    assert gym.make(spec).get_wrapper_attr("map").interface == interface
    agent = load_agent(run)
    assert agent.map.interface == interface
    env = agent.env
    amap = ActionMap(env, interface=interface)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(10):
            u, _ = agent.predict(obs)
            a, _ = agent.model.predict(agent.normalizer.normalize_obs(obs), deterministic=True)
            np.testing.assert_array_equal(u, amap(obs, a)[0])
            obs, *_ = env.step(u)
    cfg = json.loads(json.dumps(C.resolve("ppo", env_id, {"action_interface": interface})))
    assert cfg["action_interface"] == interface


@pytest.mark.parametrize(
    "env_id, interface", [(e, i) for i in INTERFACES for e in MULTIROTORS] + [(FJR, "pd-target")]
)
def test_the_native_batch_maps_as_learner_action_per_env(env_id, interface):
    """The native training batch (BatchLearnerAction) and DummyVecEnv of
    LearnerAction give bit-identical episodes through an interface."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ctrlgym.baselines.rl import vec as V
    from ctrlgym.baselines.rl.agent import LearnerAction

    kw, n = {"episode_seconds": 0.25}, 3
    native = V.BatchLearnerAction(
        V.make_native_vec_env(env_id, n, env_kwargs=kw), interface=interface
    )
    dummy = DummyVecEnv(
        [lambda: LearnerAction(gym.make(env_id, **kw), interface=interface) for _ in range(n)]
    )
    native.seed(4)
    dummy.seed(4)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(3)
    ends = 0
    for t in range(40):
        a = rng.uniform(-1.2, 1.2, (n, *native.action_space.shape)).astype(np.float32)
        o1, r1, d1, _ = native.step(a)
        o2, r2, d2, _ = dummy.step(a)
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {t}")
        np.testing.assert_array_equal(r1, r2, err_msg=f"step {t}")
        np.testing.assert_array_equal(d1, d2)
        ends += int(d1.sum())
    assert ends >= n


def test_rl_zoo3_builds_the_interface_from_its_wrapper_keyword():
    """The zoo's env_wrapper with keywords, as the README writes it."""
    from rl_zoo3.utils import get_wrapper_class

    wrapper = get_wrapper_class({"env_wrapper": [{C.ENV_WRAPPER: {"interface": "rates"}}]})
    env = wrapper(gym.make(QUAD))
    assert env.map.interface == "rates"
    obs, _ = env.reset(seed=0)
    a = np.zeros(4, np.float32)
    expect = ActionMap(gym.make(QUAD), interface="rates")(obs, a)[0]
    inner = env.env.step
    sent = []
    env.env.step = lambda u: (sent.append(np.array(u)), inner(u))[1]
    env.step(a)
    np.testing.assert_array_equal(sent[0], expect)


@pytest.mark.slow
def test_a_run_recorded_before_the_interface_key_resumes_as_direct(tmp_path):
    """config.yaml of earlier runs has no action_interface: resume (and
    load_agent) read it as direct."""
    import yaml

    run = tmp_path / "run"
    quiet = {"progress": False, "log": lambda *a, **k: None}
    small = {"n_steps": 128, "batch_size": 64, "env_kwargs": {"episode_seconds": 0.5}}
    T.train(
        QUAD, "ppo", timesteps=128, overrides=small, run_dir=run, evaluate_at_end=False, **quiet
    )
    path = run / "config.yaml"
    record = yaml.safe_load(path.read_text())
    del record["hyperparams"]["action_interface"]
    path.write_text(yaml.safe_dump(record))
    T.resume(run, timesteps=1024, evaluate_at_end=False, **quiet)
    record = yaml.safe_load(path.read_text())
    assert record["num_timesteps"] == 1024
    assert load_agent(run).map.interface == "direct"


def test_the_report_names_interface_agents_apart():
    from ctrlgym.baselines.evaluation.report import agent_name

    def rec(interface=None, residual=None):
        hp = {} if interface is None else {"action_interface": interface}
        return {"algo": "ppo", "residual": residual, "hyperparams": hp}

    assert agent_name(rec()) == "ppo"  # a run recorded before the key existed
    assert agent_name(rec("direct")) == "ppo"
    assert agent_name(rec("wrench")) == "ppo-wrench"
    assert agent_name(rec("rates")) == "ppo-rates"
    assert agent_name(rec("direct", "se3")) == "ppo-residual-se3"


def test_wrench6_commands_the_hexarotors_whole_body_wrench():
    """``wrench6`` on the fully actuated hexarotor: where no thrust limit is
    active, W u = w_h + h a exactly for all six entries (lateral body forces
    included), a = 0 is the hover thrust, and each +-1 is a margin the rotors
    can add to hover (the thrusts stay inside the limits)."""
    env = gym.make(HEXA)
    amap = ActionMap(env, interface="wrench6")
    mr = amap.interface_map
    W = wrench_matrix(_model(env))
    hover = env.unwrapped.neutral_action()
    np.testing.assert_allclose(amap(None, np.zeros(6))[0], hover, rtol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-0.15, 0.15, 6)  # six axes at once: 0.9 of one margin at most
        u = amap(None, a)[0]
        assert np.all(u > amap.low) and np.all(u < amap.high)
        np.testing.assert_allclose(W @ u, mr.center + mr.half * a, rtol=0, atol=1e-9)
    for j in range(6):  # the margin of each axis alone is within the limits
        e = np.zeros(6)
        e[j] = 1.0
        for sign in (1, -1):
            u = mr.B @ (mr.center + sign * mr.half * e)
            assert np.all(u >= amap.low - 1e-9) and np.all(u <= amap.high + 1e-9)
    assert mr.half[0] > 1.0 and mr.half[1] > 1.0  # lateral force [N]: tilted rotors
    assert LearnerAction(env, interface="wrench6").action_space.shape == (6,)
    assert LearnerAction(env, interface="wrench").action_space.shape == (4,)


@pytest.mark.parametrize("interface", ["wrench6", "rates6"])
def test_wrench6_is_refused_on_a_vehicle_that_is_not_fully_actuated(interface):
    with pytest.raises(ValueError, match=f"{interface}' needs a fully actuated vehicle.*rank 4"):
        ActionMap(gym.make(QUAD), interface=interface)


def test_rates6_is_wrench6_with_the_rate_loop_on_the_moments():
    """``rates6``: the force part is ``wrench6``'s, the moments those of the
    rate loop (134) clipped to ``wrench6``'s margins; at hover (Ω = 0,
    a = its learner action of the hover thrusts) both give the hover
    thrusts."""
    env = gym.make(HEXA)
    obs, _ = env.reset(seed=3)
    r6, w6 = ActionMap(env, interface="rates6"), ActionMap(env, interface="wrench6")
    m6 = r6.interface_map
    hover = env.unwrapped.neutral_action()
    np.testing.assert_allclose(r6(obs * 0, r6.learner_action(hover))[0], hover, rtol=1e-12)
    a = np.random.default_rng(2).uniform(-1, 1, (50, 6))
    w = m6.wrench(np.tile(obs, (50, 1)), a)
    np.testing.assert_array_equal(w[:, :3], w6.interface_map.wrench(None, a)[:, :3])
    omega = obs[env.unwrapped.obs_slices["omega"]]
    M = (RATE_MAX * a[:, 3:] - omega) @ m6.J.T / RATE_TAU + np.cross(omega, m6.J @ omega)
    np.testing.assert_allclose(w[:, 3:], np.clip(M, -m6.h_M, m6.h_M), rtol=0, atol=1e-12)


def test_pd_target_is_the_pd_loop_on_the_observed_motor_state():
    """tau_m = clip(K_P (q_des + R a - theta) - K_D theta_dot) at random
    states and actions, rows and a batch alike."""
    env = gym.make(FJR)
    sl = env.unwrapped.obs_slices
    amap = ActionMap(env, interface="pd-target")
    assert amap.n_actions == 2
    rng = np.random.default_rng(2)
    obs = rng.uniform(-1, 1, (16, env.observation_space.shape[0]))
    a = rng.uniform(-1, 1, (16, 2))
    want = PD_TARGET_KP * (obs[:, sl["q_des"]] + PD_TARGET_RANGE * a - obs[:, sl["theta"]])
    want = np.clip(want - PD_TARGET_KD * obs[:, sl["theta_dot"]], -50.0, 50.0)
    np.testing.assert_array_equal(amap(obs, a)[0], want)
    assert np.any(np.abs(want) == 50.0) and np.any(np.abs(want) < 50.0)  # both cases met


def _fixed_point(q_des, c, gravity):
    """q with q = q_des - c g(q) (a contraction here: c ||dg/dq|| < 0.2)."""
    q = np.array(q_des, float)
    for _ in range(200):
        q = q_des - c * gravity(q)
    return q


@pytest.mark.parametrize("offset", [True, False])
def test_pd_target_rests_where_its_static_equilibrium_says(offset):
    """At rest K (theta - q) = g(q) and K_P (theta_ref - theta) = g(q), so with
    c = 1/K + 1/K_P (interfaces.py, ``pd-target``) the constant action
    a = c g(q_des) / R holds q = q_des exactly, and a = 0 rests at the fixed
    point q = q_des - c g(q), 95-111 mrad off on these episodes: the gravity
    offset the learner must find. The loop is exponentially stable, so after
    the 5 s episode both are met to 1e-6 rad (measured: 1e-13)."""
    from ctrlgym import controllers

    env = gym.make(FJR)
    sl = env.unwrapped.obs_slices
    amap = ActionMap(env, interface="pd-target")
    model = controllers.make("motor-pd", env)  # its nominal K and g(q) (the env's own)
    c = 1.0 / np.asarray(model.K) + 1.0 / PD_TARGET_KP
    offsets = []
    for seed in (1000, 1001, 1002):
        obs, _ = env.reset(seed=seed)
        q_des = obs[sl["q_des"]].copy()
        a = c * model.gravity(q_des) / PD_TARGET_RANGE if offset else np.zeros(2)
        assert np.all(np.abs(a) <= 1)
        done = False
        while not done:
            obs, _, term, trunc, _ = env.step(amap(obs, a)[0])
            done = term or trunc
        want = q_des if offset else _fixed_point(q_des, c, model.gravity)
        np.testing.assert_allclose(obs[sl["q"]], want, rtol=0, atol=1e-6)
        offsets.append(np.linalg.norm(want - q_des))
    if not offset:
        assert min(offsets) > 0.09  # ten times the success test: the offset matters


def test_initial_action_neutral_is_refused_for_pd_target():
    with pytest.raises(C.ConfigError, match="pd-target"):
        C.resolve("sac", FJR, {"action_interface": "pd-target", "initial_action": "neutral"})

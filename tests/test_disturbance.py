"""The multirotors' per-episode disturbance wrench (``disturbance``) and the
privileged state of every env (``privileged_state()``), single and batched.

Frames (docs/theory.md (93), (136)-(137)): Lee's world e3 down, body b1
forward, b2 right, b3 down; MuJoCo's are related by P = diag(1, -1, -1).
The force F is in Lee's world frame, the torque tau in Lee's body frame.

Tolerances, from the neglected terms:

- the force test starts level at rest with every rotor at the hover thrust
  (or at zero thrust, in free fall): the rotor moments cancel and F acts at
  the centre of mass, so the body does not turn and its acceleration is
  constant; RK4 integrates a constant acceleration exactly, and what is left
  is rounding (sum of four hover thrusts vs m g: a few ulp of 42.6 N, i.e.
  1e-15 m/s^2, ~1e-18 m in 0.05 s; 50 RK4 steps of ~1e-3 m positions:
  ~1e-17 m). Tolerance 1e-15 m against displacements of ~1e-3 m;
- the torque test over one action of h = 1 ms from rest: Omega(h)/h =
  J^-1 tau + delta, with |delta| <= Delta_J alpha^2 h^2 / (3 J_min) (the
  gyroscopic term, |Omega x J Omega| <= Delta_J |Omega|^2, |Omega(s)| <=
  alpha s) + |tau| alpha h^2 / (6 J_min) (the torque held fixed in the
  world while the body turns by alpha s^2 / 2), alpha = |J^-1 tau|; a wrong
  frame or sign is off by ~alpha.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from ctrlgym.envs import registration
from ctrlgym.envs.multirotor.model import rotation, vehicle_parameters
from ctrlgym.envs.registration import ARM_ID, FJR_ID, HEXA_ID, QUAD_ID

MULTIROTORS = [QUAD_ID, HEXA_ID]
PM = np.diag([1.0, -1.0, -1.0])
G = 9.81
REST = {"p": np.zeros(3), "v": np.zeros(3), "R": np.eye(3), "omega": np.zeros(3)}
#: a generic attitude (1 rad about (1, 2, 3)): body and world axes all differ
R_TILTED = rotation([1.0, 2.0, 3.0], 1.0)
N = 3


def _same(a, b) -> bool:
    """Bit-identical values: arrays (dtype, shape, bytes), floats, dicts."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return type(a) is type(b) and (a == b or (a != a and b != b))


def _actions(env, n, seed=0):
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(seed)
    return [low + rng.random(low.shape) * (high - low) for _ in range(n)]


def _state_bytes(env) -> bytes:
    d = env.data
    return b"".join(
        np.asarray(getattr(d, k)).tobytes() for k in ("qpos", "qvel", "act", "xfrc_applied")
    )


# --- the option --------------------------------------------------------------------


@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_off_and_zero_disturbance_are_bit_identical_to_the_default_env(env_id):
    """None and (0, 0) change nothing: observations, rewards, flags, step
    info and the simulated state, bit for bit (with a gust and motor lag,
    so that the generator and the actuator state are exercised)."""
    kw = {"gust": 0.8, "motor_tau": 0.03, "wind": (0.5, -1.0, 0.2), "episode_seconds": 0.3}
    envs = [
        gym.make(env_id, **kw).unwrapped,
        gym.make(env_id, disturbance=None, **kw).unwrapped,
        gym.make(env_id, disturbance=(0, 0), **kw).unwrapped,
    ]
    resets = [e.reset(seed=7) for e in envs]
    for obs, info in resets[1:]:
        assert _same(obs, resets[0][0])
        assert _same({k: info[k] for k in resets[0][1]}, resets[0][1])
    # (0, 0) is set: it reports its (zero) draw; None reports nothing
    assert "disturbance_force" not in resets[1][1]
    assert _same(resets[2][1]["disturbance_force"], np.zeros(3))
    assert _same(resets[2][1]["disturbance_torque"], np.zeros(3))
    for a in _actions(envs[0], 30):
        out = [e.step(a) for e in envs]
        for o in out[1:]:
            assert all(_same(x, y) for x, y in zip(o, out[0]))
        assert all(_state_bytes(e) == _state_bytes(envs[0]) for e in envs[1:])
    for e in envs:
        np.testing.assert_array_equal(e.disturbance_wrench, np.zeros(6))


@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_the_draw_is_seeded_new_each_episode_and_moves_no_other_draw(env_id):
    """Same seed, same wrench; each episode its own; the start states and
    the gusts (the env's own stream) are those of the env without the
    option, and so are, in the episode after a seed, the observation noise
    and a randomised plant (children spawned before the disturbance's;
    later episodes' children have other spawn indices, as with obs_noise
    and randomize together)."""
    common = {
        "gust": 1.0,
        "obs_noise": {"pos_error": 0.01},
        "randomize": {"mass": (0.8, 1.2)},
        "episode_seconds": 0.2,
    }
    a = gym.make(env_id, disturbance=(2.0, 0.3), **common).unwrapped
    b = gym.make(env_id, disturbance=(2.0, 0.3), **common).unwrapped
    plain = gym.make(env_id, **common).unwrapped
    seen = set()
    for episode in range(4):
        seed = 3 if episode == 0 else None
        (oa, ia), (ob, _), (op, ip) = (e.reset(seed=seed) for e in (a, b, plain))
        wa = a.disturbance_wrench
        np.testing.assert_array_equal(wa, b.disturbance_wrench)  # seeded
        np.testing.assert_array_equal(ia["disturbance_force"], wa[:3])
        np.testing.assert_array_equal(ia["disturbance_torque"], wa[3:])
        assert np.all(wa != 0.0)
        seen.add(tuple(wa))
        # the start state is unmoved; after the seed, the noise and the plant too
        np.testing.assert_array_equal(a.data.qpos, plain.data.qpos)
        np.testing.assert_array_equal(a.data.qvel, plain.data.qvel)
        if episode == 0:
            np.testing.assert_array_equal(oa, op)
            assert ia["plant_mass"] == ip["plant_mass"]
        for act in _actions(a, 5, seed=episode):
            a.step(act)
            plain.step(act)
            # the gust comes from the env's own generator: the same draws
            np.testing.assert_array_equal(a.wind_model.value, plain.wind_model.value)
            assert a.np_random.bit_generator.state == plain.np_random.bit_generator.state
    assert len(seen) == 4  # a new wrench every episode


def test_the_draw_is_gaussian_with_the_given_standard_deviations():
    """F = force_std z[:3], tau = torque_std z[3:] of the same standard
    normals: scaling the deviations scales the draw exactly; over 300
    episodes the sample deviation of the 900 entries of each part is within
    4 standard errors (sigma / sqrt(2 n) = 2.4 %) of the given one, and the
    mean within 4 sigma / sqrt(n)."""
    unit = gym.make(QUAD_ID, disturbance=(1.0, 1.0)).unwrapped
    scaled = gym.make(QUAD_ID, disturbance=(2.0, 0.25)).unwrapped
    draws = []
    for episode in range(300):
        seed = 0 if episode == 0 else None
        unit.reset(seed=seed)
        scaled.reset(seed=seed)
        w = unit.disturbance_wrench
        np.testing.assert_array_equal(scaled.disturbance_wrench, w * [2, 2, 2, 0.25, 0.25, 0.25])
        draws.append(w)
    d = np.array(draws)
    n = d[:, :3].size
    for part in (d[:, :3], d[:, 3:]):
        assert abs(part.std() - 1.0) < 4 / math.sqrt(2 * n)
        assert abs(part.mean()) < 4 / math.sqrt(n)


@pytest.mark.parametrize(
    "value",
    [
        (-1.0, 0.0),
        (1.0, -0.1),
        (float("nan"), 0.0),
        (1.0, float("inf")),
        (1e300, 0.0),  # finite, but past the documented 1000 N
        (0.0, 1001.0),
        (1.0,),
        (1.0, 2.0, 3.0),
        True,
        (True, 0.1),
        (1.0, np.bool_(False)),
        "1, 1",
        ("1", 0.1),
        1.0,
        {"force_std": 1.0},
        np.zeros((2, 1)),
    ],
    ids=repr,
)
@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_bad_disturbance_values_are_refused_naming_them(env_id, value):
    with pytest.raises(ValueError) as err:
        gym.make(env_id, disturbance=value)
    msg = str(err.value)
    assert msg.startswith(f"{env_id}: disturbance must be a (force_std, torque_std) pair"), msg
    assert repr(value) in msg


@pytest.mark.parametrize(
    "value",
    [(np.float32(1.5), np.int64(2)), [np.int64(1), 0.25], np.array([1.5, 2.0]), (0, 0.0)],
    ids=repr,
)
def test_numpy_scalars_and_sequences_are_accepted_in_canonical_form(value):
    env = gym.make(QUAD_ID, disturbance=value).unwrapped
    expect = tuple(float(x) for x in value)
    assert env.config["disturbance"] == expect
    assert all(type(x) is float for x in env.config["disturbance"])


# --- physics -----------------------------------------------------------------------


@pytest.mark.parametrize("env_id", MULTIROTORS)
@pytest.mark.parametrize("start", ["hover", "free-fall-tilted"])
def test_a_drawn_force_accelerates_the_vehicle_by_F_over_m_in_lees_world_frame(env_id, start):
    """Level at rest with every rotor at the hover thrust: p(t) = 1/2 (F/m)
    t^2; at zero thrust from a generic attitude (free fall): p(t) = 1/2 (g
    e3 + F/m) t^2 -- the force is in Lee's world frame (e3 down), whatever
    the attitude. The body does not turn (the force acts at the centre of
    mass). Over 8 seeds every component of F takes both signs."""
    env = gym.make(env_id, disturbance=(3.0, 0.0)).unwrapped
    m = vehicle_parameters(env.model)["m"]
    signs = set()
    for seed in range(8):
        R0 = np.eye(3) if start == "hover" else R_TILTED
        env.reset(seed=seed, options=dict(REST, R=R0))
        F = env.disturbance_wrench[:3]
        np.testing.assert_array_equal(env.disturbance_wrench[3:], 0.0)
        signs.update(zip(range(3), np.sign(F)))
        thrust = env.neutral_action() if start == "hover" else np.zeros(env.n_rotors)
        for _ in range(5):
            _, _, term, _, info = env.step(thrust)
        assert not term
        t = env.data.time
        assert t == pytest.approx(0.05, abs=1e-12)
        acc = F / m + (0.0 if start == "hover" else G * np.array([0.0, 0.0, 1.0]))
        np.testing.assert_allclose(info["position"], 0.5 * acc * t * t, rtol=0, atol=1e-15)
        # the wrong frame (MuJoCo's, F not mapped by P) would be this far off
        assert np.abs(PM @ F - F).max() / m * t * t / 2 > 1e-6
        # no rotation: R and Omega stay as they were (to rounding)
        np.testing.assert_allclose(env.data.qvel[3:], 0.0, atol=1e-15)
    assert signs == {(k, s) for k in range(3) for s in (-1.0, 1.0)}


@pytest.mark.parametrize("env_id", MULTIROTORS)
@pytest.mark.parametrize("R0", [np.eye(3), R_TILTED], ids=["level", "tilted"])
def test_a_drawn_torque_gives_omega_dot_J_inverse_tau_in_lees_body_frame(env_id, R0):
    """From rest at hover thrust (no rotor moment), one action of h = 1 ms:
    Omega(h) / h = J^-1 tau to the bound of the module docstring; tau is in
    Lee's body frame (b3 down): at the tilted start a world-frame torque
    (J^-1 R^T tau) or a torque not mapped by P (J^-1 P tau) is off by ~alpha,
    far beyond the bound. MuJoCo receives xfrc_applied[3:] = P R tau (its
    world frame: R_mj P tau with R_mj = P R P). Over 8 seeds every component
    of tau takes both signs."""
    env = gym.make(env_id, disturbance=(0.0, 0.1), action_dt=0.001).unwrapped
    J = vehicle_parameters(env.model)["J"]  # Lee's body frame, diagonal
    Jd = np.diag(J)
    h = env.action_dt
    signs = set()
    for seed in range(8):
        env.reset(seed=seed, options=dict(REST, R=R0))
        tau = env.disturbance_wrench[3:]
        np.testing.assert_array_equal(env.disturbance_wrench[:3], 0.0)
        signs.update(zip(range(3), np.sign(tau)))
        obs, *_ = env.step(env.neutral_action())
        np.testing.assert_allclose(
            env.data.xfrc_applied[env.body_id, 3:], PM @ R0 @ tau, rtol=0, atol=1e-15
        )
        omega_dot = obs[env.obs_slices["omega"]] / h
        expect = tau / Jd
        alpha = np.linalg.norm(expect)
        bound = (Jd.max() - Jd.min()) * alpha**2 * h**2 / (3 * Jd.min()) + np.linalg.norm(
            tau
        ) * alpha * h**2 / (6 * Jd.min())
        assert np.linalg.norm(omega_dot - expect) <= bound
        assert bound < 1e-4 * alpha
        wrong = [PM @ tau / Jd]  # the torque in MuJoCo's frame, not mapped by P
        if R0 is R_TILTED:
            wrong.append(R0.T @ tau / Jd)  # taken as Lee's world frame
        for w in wrong:
            assert np.linalg.norm(omega_dot - w) > 0.1 * alpha
    assert signs == {(k, s) for k in range(3) for s in (-1.0, 1.0)}


# --- the native batch ---------------------------------------------------------------


def _check_info(bv: dict, i: int, single: dict, where: str) -> None:
    for k, v in single.items():
        assert bv["_" + k][i], f"{where}: info[{k!r}] missing"
        assert np.array_equal(np.asarray(bv[k][i]), np.asarray(v)), f"{where}: info[{k!r}]"


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
@pytest.mark.parametrize("env_id", MULTIROTORS)
@pytest.mark.parametrize(
    "dist", [(2.0, 0.3), (0.0, 0.3), (1.5, 0.0)], ids=["force+torque", "torque", "force"]
)
def test_the_native_batch_is_the_single_env_world_by_world(env_id, mode, dist):
    """World i of reset(seed=s) is the single env reset with seed s + i, bit
    for bit through autoresets: observations, rewards, flags, info (the
    reset's disturbance_force/torque too), the wrench and the privileged
    state, with a gust and motor lag."""
    kw = {"disturbance": dist, "gust": 0.5, "motor_tau": 0.03, "episode_seconds": 0.15}
    vec = gym.make_vec(
        env_id, N, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw
    ).unwrapped
    singles = [gym.make(env_id, **kw).unwrapped for _ in range(N)]
    obs, info = vec.reset(seed=21)
    for i, s in enumerate(singles):
        so, sinfo = s.reset(seed=21 + i)
        np.testing.assert_array_equal(obs[i], so)
        _check_info(info, i, sinfo, "reset")
    np.testing.assert_array_equal(vec.disturbance_wrench, [s.disturbance_wrench for s in singles])
    np.testing.assert_array_equal(vec.privileged_state(), [s.privileged_state() for s in singles])
    space = singles[0].action_space
    rng = np.random.default_rng(1)
    pending, resets = [False] * N, 0
    for t in range(40):
        a = rng.uniform(space.low, space.high, (N,) + space.shape)
        obs, rew, term, trunc, info = vec.step(a)
        for i, s in enumerate(singles):
            where = f"step {t} world {i}"
            if pending[i]:
                so, sinfo = s.reset()
                sr, ste, stu, pending[i] = 0.0, False, False, False
            else:
                so, sr, ste, stu, sinfo = s.step(a[i])
            assert (term[i], trunc[i], rew[i]) == (ste, stu, sr), where
            if ste or stu:
                resets += 1
                if mode == "SameStep":
                    np.testing.assert_array_equal(info["final_obs"][i], so, err_msg=where)
                    so, sinfo = s.reset()
                else:
                    pending[i] = True
            np.testing.assert_array_equal(obs[i], so, err_msg=where)
            _check_info(info, i, sinfo, where)
        np.testing.assert_array_equal(
            vec.disturbance_wrench, [s.disturbance_wrench for s in singles]
        )
        np.testing.assert_array_equal(
            vec.privileged_state(), [s.privileged_state() for s in singles]
        )
    assert resets >= 2 * N


# --- the privileged state -------------------------------------------------------------

#: a plant parameter and scale per env, for the plant= test
PLANT_CHANGE = {
    ARM_ID: ("link_masses", 1.25),
    FJR_ID: ("K", 0.75),
    QUAD_ID: ("mass", 1.125),
    HEXA_ID: ("J", 1.5),
}


@pytest.mark.parametrize("env_id", list(registration.ENV_IDS))
def test_privileged_state_has_the_declared_length_and_slices(env_id):
    """A 1-D float64 array tiled by privileged_slices: plant_<name> for each
    PLANT parameter the env has, in PLANT's order, equal to env.plant[name]
    (nominal here); then the multirotors' external_force (3),
    disturbance_torque (3), thrust (one per rotor). Its length stays fixed."""
    env = gym.make(env_id, episode_seconds=0.05).unwrapped
    sl = env.privileged_slices
    keys = [k for k in env.PLANT if k in env.plant_nominal]
    names = [f"plant_{k}" for k in keys]
    if env_id in MULTIROTORS:
        names += ["external_force", "disturbance_torque", "thrust"]
    assert list(sl) == names
    stops = [0] + [s.stop for s in sl.values()]
    assert all(s.start == stops[j] and s.step is None for j, s in enumerate(sl.values()))
    dim = stops[-1]
    env.reset(seed=0)
    for a in [None, *_actions(env, 6)]:
        if a is not None:
            env.step(a)
        x = env.privileged_state()
        assert x.dtype == np.float64 and x.shape == (dim,)
        for k in keys:
            np.testing.assert_array_equal(x[sl[f"plant_{k}"]], np.ravel(env.plant_nominal[k]))
    if env_id in MULTIROTORS:
        assert sl["external_force"].stop - sl["external_force"].start == 3
        assert sl["disturbance_torque"].stop - sl["disturbance_torque"].start == 3
        assert sl["thrust"].stop - sl["thrust"].start == env.n_rotors
        with_lag = gym.make(env_id, motor_tau=0.02).unwrapped
        assert "plant_motor_tau" in with_lag.privileged_slices
        assert with_lag.privileged_state().shape == (dim + 1,)


@pytest.mark.parametrize("env_id", list(registration.ENV_IDS))
def test_privileged_state_shows_a_fixed_and_a_randomised_plant(env_id):
    """plant={name: s}: the slice is s times the nominal value, bit for bit
    (what plant.scaled computes); randomize: each episode's drawn plant
    (info["plant_<name>"]), which changes between episodes."""
    name, scale = PLANT_CHANGE[env_id]
    env = gym.make(env_id, plant={name: scale}).unwrapped
    env.reset(seed=0)
    sl = env.privileged_slices[f"plant_{name}"]
    nominal = np.ravel(env.plant_nominal[name])
    np.testing.assert_array_equal(env.privileged_state()[sl], nominal * scale)
    env = gym.make(env_id, randomize={name: (0.8, 1.2)}).unwrapped
    drawn = []
    for episode in range(3):
        _, info = env.reset(seed=4 if episode == 0 else None)
        x = env.privileged_state()[sl]
        np.testing.assert_array_equal(x, np.ravel(info[f"plant_{name}"]))
        assert np.all(np.abs(x / nominal - 1.0) <= 0.2 + 1e-12) and np.any(x != nominal)
        drawn.append(x.copy())
    assert not np.array_equal(drawn[0], drawn[1]) and not np.array_equal(drawn[1], drawn[2])


@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_privileged_state_shows_the_disturbance_and_the_external_force(env_id):
    """external_force = (wind + gust) + F in Lee's world frame, the force
    the env applies (its MuJoCo image P(...) is the body's xfrc_applied
    force); disturbance_torque = tau; before the first action the gust is 0."""
    wind = np.array([1.0, -2.0, 0.5])
    env = gym.make(env_id, disturbance=(2.0, 0.2), wind=tuple(wind), gust=0.7).unwrapped
    sl = env.privileged_slices
    env.reset(seed=5)
    F, tau = env.disturbance_wrench[:3], env.disturbance_wrench[3:]
    x = env.privileged_state()
    np.testing.assert_array_equal(x[sl["external_force"]], wind + 0.0 + F)
    np.testing.assert_array_equal(x[sl["disturbance_torque"]], tau)
    for a in _actions(env, 5):
        env.step(a)
        x = env.privileged_state()
        force = x[sl["external_force"]]
        np.testing.assert_array_equal(force, wind + env.wind_model.value + F)
        np.testing.assert_array_equal(env.data.xfrc_applied[env.body_id, :3], PM @ force)
        np.testing.assert_array_equal(x[sl["disturbance_torque"]], tau)
    assert np.all(env.wind_model.value != 0.0)  # the gust is in it


@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_privileged_thrust_is_the_lagging_actual_thrust(env_id):
    """With motor_tau = 0.05 s, one 10 ms action of the hover thrust u from
    rest (act = 0): the actual thrust is u (1 - q^10), q = 1 - x + x^2/2 -
    x^3/6 + x^4/24 the RK4 factor of the filter per 1 ms step (x = h /
    tau_m = 0.02), 18 % of the command (to rounding, 1e-13 relative); it is
    info["thrust"], not the command info["thrust_cmd"]. Without lag it is
    the command."""
    tau_m, h = 0.05, 0.001
    env = gym.make(env_id, motor_tau=tau_m).unwrapped
    env.reset(seed=0, options=REST)
    sl = env.privileged_slices["thrust"]
    np.testing.assert_array_equal(env.privileged_state()[sl], 0.0)  # MuJoCo's act at reset
    u = env.neutral_action()
    _, _, _, _, info = env.step(u)
    x = h / tau_m
    q = 1 - x + x * x / 2 - x**3 / 6 + x**4 / 24
    f = env.privileged_state()[sl]
    np.testing.assert_allclose(f, u * (1 - q**10), rtol=1e-13, atol=0)
    assert np.all(np.abs(f / u - (1 - math.exp(-0.01 / tau_m))) < 1e-8)  # the lag's 18 %
    np.testing.assert_array_equal(f, info["thrust"])
    assert np.all(f < 0.2 * info["thrust_cmd"])
    plain = gym.make(env_id).unwrapped
    plain.reset(seed=0, options=REST)
    plain.step(u)
    np.testing.assert_array_equal(plain.privileged_state()[plain.privileged_slices["thrust"]], u)


@pytest.mark.parametrize("env_id", list(registration.ENV_IDS))
def test_the_batch_privileged_state_is_the_single_envs(env_id):
    """(N, dim), row i bit for bit world i's single-env privileged_state()
    after reset and each step, with a fixed plant (one model per batch: the
    arm's and the FJR's privileged state is their plant, the same in every
    row) and the multirotors' disturbance and motor lag."""
    name, scale = PLANT_CHANGE[env_id]
    kw = {"plant": {name: scale}, "episode_seconds": 0.1}
    if env_id in MULTIROTORS:
        kw.update(disturbance=(1.0, 0.1), motor_tau=0.03)
    vec = gym.make_vec(env_id, N, vectorization_mode="vector_entry_point", **kw).unwrapped
    singles = [gym.make(env_id, **kw).unwrapped for _ in range(N)]
    assert vec.privileged_slices == singles[0].privileged_slices
    vec.reset(seed=2)
    for i, s in enumerate(singles):
        s.reset(seed=2 + i)
    dim = singles[0].privileged_state().size
    rng = np.random.default_rng(0)
    space = singles[0].action_space
    for _ in range(5):
        x = vec.privileged_state()
        assert x.shape == (N, dim) and x.dtype == np.float64
        for i, s in enumerate(singles):
            np.testing.assert_array_equal(x[i], s.privileged_state())
        a = rng.uniform(space.low, space.high, (N,) + space.shape)
        vec.step(a)
        for i, s in enumerate(singles):
            s.step(a[i])


@pytest.mark.parametrize("env_id", MULTIROTORS)
def test_a_pickled_env_keeps_its_disturbance_and_continues_bit_identically(env_id):
    import pickle

    env = gym.make(env_id, disturbance=(2.0, 0.3), gust=0.5).unwrapped
    env.reset(seed=9)
    acts = _actions(env, 10)
    for a in acts[:4]:
        env.step(a)
    copy = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(copy.disturbance_wrench, env.disturbance_wrench)
    for a in acts[4:]:
        s1, s2 = env.step(a), copy.step(a)
        assert all(_same(x, y) for x, y in zip(s1, s2))
        np.testing.assert_array_equal(copy.privileged_state(), env.privileged_state())
    _, i1 = env.reset()
    _, i2 = copy.reset()
    assert _same(i1, i2)

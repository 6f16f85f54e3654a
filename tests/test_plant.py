"""Plants that differ from the nominal model (``plant=``, ``randomize=``).

What must hold: scale factors of 1 are the nominal env bit for bit; a plant
changes the simulated model and never the policies' nominal one; draws are
seeded, reproducible, inside their ranges and leave the env's own random
stream (start states, observation noise) alone; a plant the step cannot
resolve is refused by name. And the theory under model error, each test
able to fail: the FJR's motor-pd with a wrong stiffness settles where the
true plant's static equilibrium under the mismatched theta_des says, and
the quadrotor's se3 with a wrong mass hovers at the altitude offset its
position loop predicts, k_x e_z = (m - m_hat) g.
"""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ctrlgym import controllers
from ctrlgym.envs.fjr import model as fjr_model
from ctrlgym.envs.registration import ARM_ID, FJR_ID, QUAD_ID

PLANTS = {
    ARM_ID: {"link_masses": (1.3, 0.8), "link_lengths": (1.1, 0.9)},
    FJR_ID: {"link_masses": 1.2, "K": (0.8, 1.25), "B": 1.1, "link_lengths": 0.95},
    QUAD_ID: {"mass": 1.15, "J": 1.3, "arm_length": 0.9, "c_tf": 1.2},
}


def _episode(env, seed, steps, policy=None):
    obs, info = env.reset(seed=seed)
    rows = [obs]
    for _ in range(steps):
        a = policy.predict(obs)[0] if policy is not None else env.unwrapped.neutral_action()
        obs, r, term, trunc, info = env.step(a)
        rows.append(np.append(obs, r))
        if term or trunc:
            break
    return rows


def _float_fields_equal(a: mujoco.MjModel, b: mujoco.MjModel) -> list[str]:
    return [
        f
        for f in dir(a)
        if not f.startswith("_")
        and isinstance(getattr(a, f, None), np.ndarray)
        and getattr(a, f).dtype == np.float64
        and not np.array_equal(getattr(a, f), getattr(b, f))
    ]


@pytest.mark.parametrize("env_id", [ARM_ID, FJR_ID, QUAD_ID])
def test_unit_scales_are_the_nominal_env_bit_for_bit(env_id):
    nominal = gym.make(env_id).unwrapped
    ones = {k: 1.0 for k in PLANTS[env_id]}
    env = gym.make(env_id, plant=ones).unwrapped
    assert _float_fields_equal(env.model, nominal.model) == []
    policy = controllers.make(controllers.default_name(env_id), env)
    a = _episode(env, 5, 150, policy)
    b = _episode(nominal, 5, 150, controllers.make(controllers.default_name(env_id), nominal))
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("env_id", [ARM_ID, FJR_ID, QUAD_ID])
def test_a_plant_changes_the_simulation_and_not_the_policies_model(env_id):
    nominal = gym.make(env_id).unwrapped
    env = gym.make(env_id, plant=PLANTS[env_id]).unwrapped
    # the reported values are the nominal ones times the factors
    info = env.reset(seed=0)[1]
    for name, s in PLANTS[env_id].items():
        np.testing.assert_allclose(info[f"plant_{name}"], np.multiply(env.plant_nominal[name], s))
        np.testing.assert_array_equal(env.plant_nominal[name], nominal.plant_nominal[name])
    assert env.mjcf == nominal.mjcf  # the policies' model
    assert _float_fields_equal(env.model, nominal.model)  # the simulated one differs
    for name in controllers.names(env_id):
        p = controllers.make(name, env)
        if hasattr(p, "model"):
            assert _float_fields_equal(p.model, nominal.model) == [], name
    # and the simulated physics differs from the nominal one's under the same actions
    a = _episode(env, 5, 50)
    b = _episode(nominal, 5, 50)
    assert max(np.abs(x - y).max() for x, y in zip(a[1:], b[1:])) > 1e-6


def test_quadrotor_plant_values_are_the_compiled_vehicle():
    from ctrlgym.envs.multirotor.model import vehicle_parameters

    env = gym.make(QUAD_ID, plant={"mass": 1.2, "J": (1.1, 1.2, 1.3), "arm_length": 0.8})
    p = vehicle_parameters(env.unwrapped.model)
    assert p["m"] == pytest.approx(4.34 * 1.2, rel=1e-15)
    np.testing.assert_allclose(np.diag(p["J"]), [0.082 * 1.1, 0.0845 * 1.2, 0.1377 * 1.3])
    assert p["d"] == pytest.approx(0.315 * 0.8, rel=1e-14)
    assert p["c"] == 8.004e-4


RANGES = {
    ARM_ID: {"link_masses": (0.5, 1.5), "link_lengths": (0.9, 1.1)},
    FJR_ID: {"K": (0.7, 1.3), "B": (0.8, 1.2), "coulomb_friction": (0.5, 2.0)},
    QUAD_ID: {"mass": (0.8, 1.2), "J": (0.7, 1.3), "c_tf": (0.5, 1.5)},
}
FJR_FRICTION = {"coulomb_friction": 0.2, "coulomb_smoothing": 0.05}


def _kw(env_id):
    return dict(FJR_FRICTION) if env_id == FJR_ID else {}


@pytest.mark.parametrize("env_id", [ARM_ID, FJR_ID, QUAD_ID])
def test_randomized_plants_are_seeded_inside_their_ranges(env_id):
    ranges = RANGES[env_id]
    env = gym.make(env_id, randomize=ranges, **_kw(env_id)).unwrapped
    draws = []
    for seed in range(60):
        info = env.reset(seed=seed)[1]
        draws.append({k: np.atleast_1d(info[f"plant_{k}"]) for k in ranges})
        for k, (lo, hi) in ranges.items():
            s = draws[-1][k] / np.atleast_1d(env.plant_nominal[k])
            assert np.all((lo <= s) & (s <= hi)), (k, s)
    # the draws spread over their ranges (60 uniform draws: each quarter hit)
    for k, (lo, hi) in ranges.items():
        s = np.concatenate([d[k] / np.atleast_1d(env.plant_nominal[k]) for d in draws])
        counts = np.histogram(s, bins=4, range=(lo, hi))[0]
        assert counts.min() > 0, (k, counts)
    # reproducible: the same seeds give the same plants in a new env
    again = gym.make(env_id, randomize=ranges, **_kw(env_id)).unwrapped
    for seed in (0, 17, 59):
        info = again.reset(seed=seed)[1]
        for k in ranges:
            np.testing.assert_array_equal(np.atleast_1d(info[f"plant_{k}"]), draws[seed][k])
    # a new episode without a seed draws a new plant
    first = np.atleast_1d(again.reset()[1][f"plant_{next(iter(ranges))}"])
    second = np.atleast_1d(again.reset()[1][f"plant_{next(iter(ranges))}"])
    assert not np.array_equal(first, second)


def test_the_quadrotor_inertia_is_scaled_as_a_whole():
    env = gym.make(QUAD_ID, randomize={"J": (0.5, 2.0)}).unwrapped
    for seed in range(20):
        J = env.reset(seed=seed)[1]["plant_J"]
        s = J / env.plant_nominal["J"]
        np.testing.assert_allclose(s, s[0], rtol=1e-15)


@pytest.mark.parametrize("env_id", [ARM_ID, FJR_ID, QUAD_ID])
def test_randomizing_leaves_start_states_and_noise_alone(env_id):
    noise = {ARM_ID: {"q": 0.01}, FJR_ID: {"q": 0.01}, QUAD_ID: {"pos_error": 0.01}}[env_id]
    base = gym.make(env_id, obs_noise=noise, **_kw(env_id)).unwrapped
    rand = gym.make(env_id, obs_noise=noise, randomize=RANGES[env_id], **_kw(env_id)).unwrapped
    for seed in (0, 1, 2):
        base.reset(seed=seed)
        rand.reset(seed=seed)
        np.testing.assert_array_equal(base.noise.table, rand.noise.table)
        if env_id == ARM_ID and "link_lengths" in RANGES[env_id]:
            continue  # the start search runs on the plant's own kinematics
        keys = {ARM_ID: ("q",), FJR_ID: ("q", "q_dot", "q_des"), QUAD_ID: ("pos_error", "R")}
        ob = base._observe()[0]
        orr = rand._observe()[0]
        for k in keys[env_id]:
            sl = base.obs_slices[k]
            np.testing.assert_array_equal(ob[sl], orr[sl])


def test_fjr_refuses_a_plant_its_step_cannot_resolve():
    # K x 100: sim_dt * omega = 2.65 at the default 1 ms step (omega = 265 rad/s x 10)
    with pytest.raises(ValueError, match=r"does not resolve the plant K=\[100000.0"):
        gym.make(FJR_ID, plant={"K": 100.0})
    # the high corner of a range is checked at construction
    with pytest.raises(ValueError, match=r"does not resolve the plant K=\[100000.0"):
        gym.make(FJR_ID, randomize={"K": (0.5, 100.0)})
    gym.make(FJR_ID, randomize={"K": (0.5, 2.0)})  # resolvable: accepted


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"plant": {"mass": 1.0}}, "plant parameter 'mass'"),
        ({"plant": {"K": (1.0, 2.0, 3.0)}}, r"plant\['K'\] needs one scale factor or 2"),
        ({"plant": {"K": -1.0}}, r"plant\['K'\] must be a scale factor > 0"),
        ({"plant": {"K": float("nan")}}, r"plant\['K'\] must be a scale factor > 0"),
        ({"randomize": {"K": (1.3, 0.7)}}, r"randomize\['K'\] must be a \(low, high\)"),
        ({"randomize": {"K": 1.1}}, r"randomize\['K'\] must be a \(low, high\)"),
        ({"randomize": {"B": (0.0, 1.0)}}, r"randomize\['B'\] must be a \(low, high\)"),
    ],
)
def test_bad_plant_keywords_are_named(kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make(FJR_ID, **kw)


def test_numpy_scalars_are_scales():
    env = gym.make(QUAD_ID, plant={"mass": np.float32(1.25)}, randomize={"J": np.array([0.9, 1.1])})
    assert env.reset(seed=0)[1]["plant_mass"] == pytest.approx(4.34 * 1.25)


def test_the_arm_refuses_links_too_short_for_its_target():
    with pytest.raises(ValueError, match="outside the reach"):
        gym.make(ARM_ID, plant={"link_lengths": 0.4})


@pytest.mark.parametrize("env_id", [ARM_ID, FJR_ID, QUAD_ID])
def test_the_native_batch_runs_a_fixed_plant_and_refuses_randomize(env_id):
    kw = {"plant": PLANTS[env_id]}
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", **kw)
    single = gym.make(env_id, **kw)
    obs_v, _ = venv.reset(seed=7)
    obs_s, _ = single.reset(seed=8)  # world 1 is the single env seeded 7 + 1
    np.testing.assert_array_equal(obs_v[1], obs_s)
    a = np.stack([single.unwrapped.neutral_action()] * 2)
    for _ in range(20):
        obs_v, r_v, *_ = venv.step(a)
        obs_s, r_s, *_ = single.step(a[1])
    np.testing.assert_allclose(obs_v[1], obs_s, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        gym.make_vec(
            env_id, num_envs=2, vectorization_mode="vector_entry_point", randomize=RANGES[env_id]
        )
    # the sync vector env takes it: one plant per world
    sync = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", randomize=RANGES[env_id])
    info = sync.reset(seed=0)[1]
    k = f"plant_{next(iter(RANGES[env_id]))}"
    assert not np.array_equal(info[k][0], info[k][1])


# --- the theory under model error ----------------------------------------------


def _fjr_equilibrium(model, K_true, K_hat, K_P, q_des):
    """(q, theta) at rest of the true plant (stiffness K_true, gravity g of
    ``model``) under motor-pd with theta_des = q_des + K_hat^-1 g(q_des)
    (docs/theory.md (68)): g(q) = K (theta - q) and K (theta - q) = K_P
    (theta_des - theta) + g(q_des). Newton on q with theta = q + g(q) / K."""
    data = mujoco.MjData(model)

    def g(q):
        return fjr_model.link_gravity(model, data, q)

    gd = g(q_des)
    th_des = q_des + gd / K_hat

    def residual(q):
        gq = g(q)
        theta = q + gq / K_true
        return gq - K_P * (th_des - theta) - gd

    q = np.array(q_des, float)
    for _ in range(50):
        r = residual(q)
        if np.abs(r).max() < 1e-13:
            break
        J = np.empty((q.size, q.size))
        for j in range(q.size):
            dq = np.zeros(q.size)
            dq[j] = 1e-7
            J[:, j] = (residual(q + dq) - residual(q - dq)) / 2e-7
        q = q - np.linalg.solve(J, r)
    return q, q + g(q) / K_true


@pytest.mark.parametrize("k_scale", [0.7, 0.85, 1.0, 1.3])
def test_motor_pd_with_a_wrong_stiffness_settles_at_the_predicted_offset(k_scale):
    """The true joints are k_scale stiffer than the policy's model: the
    static equilibrium of the true plant under the mismatched offset
    compensation is where the arm comes to rest (<= 1e-6 rad); with the
    true K (k_scale 1) the offset vanishes."""
    env = gym.make(FJR_ID, plant={"K": k_scale}, episode_seconds=8.0).unwrapped
    policy = controllers.make("motor-pd", env)
    q_des = np.array([0.6, -0.9])
    obs, _ = env.reset(seed=0, options={"q_des": q_des, "q": [0.2, -0.3]})
    for _ in range(800):
        obs, *_ = env.step(policy.predict(obs)[0])
    s = env.obs_slices
    q, theta = obs[s["q"]], obs[s["theta"]]
    K_hat = env.plant_nominal["K"]
    q_eq, th_eq = _fjr_equilibrium(
        mujoco.MjModel.from_xml_string(env.mjcf), K_hat * k_scale, K_hat, policy.gains.K_P, q_des
    )
    np.testing.assert_allclose(q, q_eq, rtol=0, atol=1e-6)
    np.testing.assert_allclose(theta, th_eq, rtol=0, atol=1e-6)
    offset = np.abs(q - q_des).max()
    if k_scale == 1.0:
        assert offset < 1e-9
    else:
        assert offset > 1e-4  # a real offset, far above the tolerance


@pytest.mark.parametrize("policy_name", ["se3", "se3-simple"])
@pytest.mark.parametrize("m_scale", [0.85, 1.15])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_se3_with_a_wrong_mass_hovers_at_the_predicted_altitude_offset(policy_name, m_scale):
    """Level hover of a vehicle m_scale heavier than the controller's model:
    f = k_x e_z + m_hat g must carry m g, so e_z = (m - m_hat) g / k_x
    (z down: a heavier vehicle hangs below the reference) and e_x = e_y = 0."""
    env = gym.make(QUAD_ID, plant={"mass": m_scale}).unwrapped
    policy = controllers.make(policy_name, env)
    obs, _ = env.reset(
        seed=0, options={"p": [0.0, 0.0, 0.0], "v": [0, 0, 0], "R": np.eye(3), "omega": [0, 0, 0]}
    )
    for _ in range(1000):
        obs, _, term, _, _ = env.step(policy.predict(obs)[0])
        assert not term
    e = obs[env.obs_slices["pos_error"]]
    m_hat = env.plant_nominal["mass"]
    predicted = (m_scale - 1.0) * m_hat * 9.81 / policy.gains.k_x
    assert abs(predicted) > 0.05  # far from zero at these errors
    assert e[2] == pytest.approx(predicted, rel=1e-6)
    np.testing.assert_allclose(e[:2], 0.0, atol=1e-9)


def test_fjr_joint_torque_and_spring_preload_are_the_true_plants():
    """tau_j = -K phi is a measurement of the true spring, and the reset
    preloads the true springs so that they carry the true links' gravity:
    tau_j = g(q) of the plant at the start (not the nominal g or K)."""
    env = gym.make(FJR_ID, plant={"K": 1.3, "link_masses": 1.2}).unwrapped
    obs, _ = env.reset(seed=3)
    s = env.obs_slices
    q, theta, tau_j = obs[s["q"]], obs[s["theta"]], obs[s["tau_j"]]
    g_true = fjr_model.link_gravity(env.model, mujoco.MjData(env.model), q)
    nominal = mujoco.MjModel.from_xml_string(env.mjcf)
    g_nominal = fjr_model.link_gravity(nominal, mujoco.MjData(nominal), q)
    np.testing.assert_allclose(tau_j, g_true, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tau_j, 1.3 * env.plant_nominal["K"] * (theta - q), rtol=1e-12)
    assert np.abs(g_true - g_nominal).max() > 0.1  # the plant's gravity is another


# --- the arm's built-in controller with a wrong model -----------------------------

TAU_NULL = np.array([4.0, -3.0, 2.0])  # [N m]


def _task_velocity_change(controller_model, h=0.001):
    """x_dot after one physics step of h from rest under TAU_NULL minus the
    same under zero tau_null (3-link arm, 1-D task), and the prediction
    h J M^-1 N_hat^T tau_null of docs/theory.md (10)-(13): the controller's
    torque is N_hat^T tau_null + (terms without tau_null), with N_hat^T = I -
    J^T Lambda_hat J M_hat^-1 from its model, and the plant's task
    acceleration is J M^-1 (tau - h) + J_dot q_dot, so tau_null moves the
    task by J M^-1 N_hat^T tau_null (zero for M_hat = M)."""
    from ctrlgym.envs.arm import dynamics

    kw = dict(n_links=3, link_lengths=1.0, x_target=1.5, action_dt=h, sim_dt=h)
    env = gym.make(ARM_ID, controller_model=controller_model, **kw).unwrapped
    env.reset(seed=2)
    start = {"q": env.data.qpos.copy(), "q_dot": np.zeros(3)}  # at rest: hold error O(h^2)
    x_dot = []
    for tau in (TAU_NULL, np.zeros(3)):
        env.reset(seed=2, options=start)
        env.step(tau)
        J = dynamics.site_jacobian(env.model, env.data, env.site_id)[:1]
        x_dot.append((J @ env.data.qvel).item())
    env.reset(seed=2, options=start)
    M = dynamics.mass_matrix(env.model, env.data)
    J = dynamics.site_jacobian(env.model, env.data, env.site_id)[:1]
    cm = env._ctrl.model
    cd = mujoco.MjData(cm)
    cd.qpos[:] = env.data.qpos
    mujoco.mj_forward(cm, cd)
    M_hat = dynamics.mass_matrix(cm, cd)
    lam_hat = np.linalg.inv(J @ np.linalg.solve(M_hat, J.T))
    N_hat_T = np.eye(3) - J.T @ lam_hat @ J @ np.linalg.inv(M_hat)
    predicted = h * (J @ np.linalg.solve(M, N_hat_T @ TAU_NULL)).item()
    return x_dot[0] - x_dot[1], predicted


def test_a_wrong_controller_model_leaks_tau_null_into_the_task_as_predicted():
    hold, zero = _task_velocity_change("exact")
    assert zero == 0.0 or abs(zero) < 1e-15
    assert 0 < abs(hold) < 1e-7  # the hold error of one 1 ms step from rest
    leaks = []
    for e in (0.1, 0.2, 0.4):  # heavier first link, lighter last one
        leak, predicted = _task_velocity_change({"link_masses": (1 + e, 1.0, 1 / (1 + e))})
        assert abs(leak - predicted) <= 2 * abs(hold)  # the prediction, to the hold error
        assert abs(leak) > 1000 * abs(hold)
        leaks.append(abs(leak))
    assert leaks[0] < leaks[1] < leaks[2]  # grows with the model error


def test_a_uniform_mass_error_leaves_the_projector_exact():
    """M_hat = s M gives N_hat^T = N^T (Lambda_hat = Lambda / s): tau_null
    still cannot move the task, however wrong the mass."""
    leak, predicted = _task_velocity_change({"link_masses": 1.3})
    hold, _ = _task_velocity_change("exact")
    assert abs(predicted) < 1e-15
    assert abs(leak) <= 2 * abs(hold)


def test_controller_model_of_unit_scales_is_the_exact_controller_bit_for_bit():
    a = _episode(gym.make(ARM_ID), 4, 100, None)
    b = _episode(gym.make(ARM_ID, controller_model={"link_masses": 1.0}), 4, 100, None)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_the_nominal_controller_model_ignores_the_plant():
    env = gym.make(ARM_ID, plant={"link_masses": 1.3}, controller_model="nominal").unwrapped
    info = env.reset(seed=0)[1]
    np.testing.assert_array_equal(info["controller_link_masses"], [1.0, 1.0])
    np.testing.assert_allclose(info["plant_link_masses"], [1.3, 1.3])
    assert env._ctrl.model.body_mass[2] == 1.0 and env.model.body_mass[2] == 1.3
    with pytest.raises(ValueError, match="controller_model='wrong' must be|controller_model must"):
        gym.make(ARM_ID, controller_model="wrong")
    with pytest.raises(ValueError, match="numpy backend only"):
        gym.make(ARM_ID, controller_model="nominal", backend="compiled")


def test_the_batch_steps_a_controller_model_through_the_numpy_path():
    kw = {"controller_model": {"link_masses": (1.2, 0.9)}}
    venv = gym.make_vec(ARM_ID, num_envs=2, vectorization_mode="vector_entry_point", **kw)
    single = gym.make(ARM_ID, **kw)
    venv.reset(seed=3)
    single.reset(seed=4)
    a = np.array([[1.0, -2.0], [0.5, 1.5]])
    for _ in range(30):
        obs_v, r_v, *_ = venv.step(a)
        obs_s, r_s, *_ = single.step(a[1])
    np.testing.assert_array_equal(obs_v[1], obs_s)
    assert r_v[1] == r_s


def test_a_plant_that_is_no_rigid_body_is_refused_by_name():
    with pytest.raises(ValueError, match=r"inertia J=\[0.082, 0.0845, 0.413.*no rigid body"):
        gym.make(QUAD_ID, plant={"J": (1.0, 1.0, 3.0)})
    with pytest.raises(ValueError, match=r"motor_tau=0.0002 s is too fast"):
        gym.make(QUAD_ID, motor_tau=0.02, plant={"motor_tau": 0.01})

"""The SB3 VecEnv adapter over the native batch (``ctrlgym.baselines.rl.vec``)
against ``DummyVecEnv`` of the same single envs.

Same seeds (``seed(s)`` + ``reset()``) and actions through several episode
ends must give the same observations, rewards, dones, terminal observations,
``TimeLimit.truncated`` and ``is_success``; the monitors the same episode
returns and lengths; ``evaluate_policy`` with an analytic controller the
same episodes; PPO the same trained parameters.

Tolerances: the flexible-joint arm and the quadrotor are bit-identical. The
arm's batch computes its energies as stacked products (1e-12 relative, see
tests/test_vector_envs.py): its ``kinetic_energy``/``null_energy`` infos and
the float64 rewards differ by at most that, so its float32 rewards may differ
in the last bit (one float32 ulp, 1.2e-7 relative) and its monitor returns
(rounded to 1e-6) by one unit of the rounding; everything else, observations
included, is bit-identical.
"""

from __future__ import annotations

import csv
import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    VecEnv,
    VecMonitor,
    VecNormalize,
    is_vecenv_wrapped,
)

from ctrlgym import controllers
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl import train as T
from ctrlgym.baselines.rl import vec as V
from ctrlgym.baselines.rl.agent import LearnerAction
from ctrlgym.envs.registration import ARM_ID, ENV_IDS, FJR_ID, QUAD_ID

N = 3
SHORT = {"episode_seconds": 0.25}


def _pair(env_id, kw, n=N):
    """(native adapter, DummyVecEnv of the same single envs)."""
    native = V.make_native_vec_env(env_id, n, env_kwargs=kw)
    dummy = DummyVecEnv([lambda: gym.make(env_id, **kw) for _ in range(n)])
    return native, dummy


def _same(a, b, key, where):
    # exact for every env: the two-link arm's energies are one function too
    assert np.array_equal(np.asarray(a), np.asarray(b)), f"{where}: {key} {a!r} != {b!r}"


def _rewards_equal(r1, r2, where):
    assert r1.dtype == r2.dtype == np.float32, where
    np.testing.assert_array_equal(r1, r2, err_msg=where)


def _random_actions(space, rng, n=N):
    lo, hi = space.low, space.high
    return rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (n,) + space.shape)


CASES = [
    pytest.param(ARM_ID, SHORT, id="arm"),
    pytest.param(FJR_ID, SHORT, id="fjr"),
    pytest.param(QUAD_ID, SHORT, id="quad"),
    # a low max_qvel: full-torque steps diverge, so episodes also end by termination
    pytest.param(FJR_ID, dict(SHORT, max_qvel=3.0), id="fjr-diverging"),
]


@pytest.mark.parametrize("env_id,kw", CASES)
def test_native_adapter_is_dummy_vec_env_of_the_single_envs(env_id, kw):
    native, dummy = _pair(env_id, kw)
    assert native.seed(5) == dummy.seed(5) == [5, 6, 7]
    o1, o2 = native.reset(), dummy.reset()
    assert o1.dtype == o2.dtype and o1.shape == o2.shape == (N,) + native.observation_space.shape
    np.testing.assert_array_equal(o1, o2)
    for i in range(N):
        assert native.reset_infos[i].keys() == dummy.reset_infos[i].keys()
        for k, v in dummy.reset_infos[i].items():
            _same(native.reset_infos[i][k], v, k, f"reset {i}")
    rng = np.random.default_rng(0)
    ends = {"truncated": 0, "terminated": 0, "success": 0}
    for t in range(60):
        a = _random_actions(native.action_space, rng)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = dummy.step(a)
        where = f"{env_id} {kw} step {t}"
        np.testing.assert_array_equal(o1, o2, err_msg=where)
        assert o1.dtype == o2.dtype
        _rewards_equal(r1, r2, where)
        assert d1.dtype == d2.dtype == bool
        np.testing.assert_array_equal(d1, d2, err_msg=where)
        for i in range(N):
            if not d1[i]:
                assert i1[i] == {}, where  # the info policy: nothing for running worlds
                continue
            assert i1[i].keys() == i2[i].keys(), f"{where}: {set(i1[i]) ^ set(i2[i])}"
            for k, v in i2[i].items():
                _same(i1[i][k], v, k, f"{where} world {i}")
            for k, v in dummy.reset_infos[i].items():
                _same(native.reset_infos[i][k], v, k, f"{where} reset {i}")
            ends["truncated" if i2[i]["TimeLimit.truncated"] else "terminated"] += 1
            ends["success"] += bool(i2[i]["is_success"])
    assert ends["truncated"] + ends["terminated"] >= 2 * N, ends
    if "max_qvel" in kw:
        assert ends["terminated"] >= N, ends
    native.close()
    dummy.close()


def test_info_keys_are_given_for_running_worlds():
    native = V.make_native_vec_env(FJR_ID, N, seed=0, env_kwargs=SHORT, info_keys=("tau_m",))
    single = gym.make(FJR_ID, **SHORT)
    native.reset()
    single.reset(seed=0)
    a = np.full((N, 2), 3.0)
    _, _, dones, infos = native.step(a)
    _, _, _, _, sinfo = single.step(a[0])
    assert not dones.any() and all(set(inf) == {"tau_m"} for inf in infos)
    np.testing.assert_array_equal(infos[0]["tau_m"], sinfo["tau_m"])


def test_per_world_seeds_and_options_reset_as_dummy_vec_env():
    native, dummy = _pair(FJR_ID, SHORT)
    opts = [{"q": [0.1, 0.2]}, {}, {"q": [0.1, 0.2]}]
    for venv in (native, dummy):
        venv.seed(11)
        venv.set_options(opts)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    # seeds and options are used once; the next reset continues each generator
    np.testing.assert_array_equal(native.reset(), dummy.reset())


# --------------------------------------------------------------------------- wrappers


def _monitor_rows(directory):
    out = {}
    for f in sorted(directory.glob("*.monitor.csv")):
        lines = f.read_text().splitlines()
        header = json.loads(lines[0][1:])
        out[f.name] = (header["env_id"], [(r["r"], r["l"]) for r in csv.DictReader(lines[1:])])
    return out


def test_vecnormalize_and_monitor_over_the_adapter_match_the_per_env_path(tmp_path):
    env_id, kw = FJR_ID, SHORT
    native = V.BatchMonitor(V.make_native_vec_env(env_id, N, env_kwargs=kw), tmp_path / "new")
    (tmp_path / "old").mkdir()
    dummy = DummyVecEnv(
        [
            (lambda i=i: Monitor(gym.make(env_id, **kw), str(tmp_path / "old" / str(i))))
            for i in range(N)
        ]
    )
    assert isinstance(native, VecMonitor) and is_vecenv_wrapped(native, VecMonitor)
    new, old = (VecNormalize(v, norm_obs=True, norm_reward=True) for v in (native, dummy))
    new.seed(2)
    old.seed(2)
    np.testing.assert_array_equal(new.reset(), old.reset())
    rng = np.random.default_rng(1)
    episodes = 0
    for t in range(60):
        a = _random_actions(new.action_space, rng)
        o1, r1, d1, i1 = new.step(a)
        o2, r2, d2, i2 = old.step(a)
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {t}")
        np.testing.assert_array_equal(r1, r2, err_msg=f"step {t}")
        np.testing.assert_array_equal(d1, d2)
        for i in np.flatnonzero(d1):
            episodes += 1
            e1, e2 = i1[i]["episode"], i2[i]["episode"]
            assert (e1["r"], e1["l"]) == (e2["r"], e2["l"])
            assert type(e1["r"]) is type(e2["r"]) and type(e1["l"]) is type(e2["l"])
            np.testing.assert_array_equal(
                i1[i]["terminal_observation"], i2[i]["terminal_observation"]
            )
    assert episodes >= 2 * N
    np.testing.assert_array_equal(new.obs_rms.mean, old.obs_rms.mean)
    np.testing.assert_array_equal(new.ret_rms.var, old.ret_rms.var)
    new.close()
    old.close()
    rows_new, rows_old = _monitor_rows(tmp_path / "new"), _monitor_rows(tmp_path / "old")
    assert list(rows_new) == ["0.monitor.csv", "1.monitor.csv", "2.monitor.csv"]
    assert rows_new == rows_old
    # appending (a resumed run) keeps the earlier episodes and adds no header
    again = V.BatchMonitor(
        V.make_native_vec_env(env_id, N, env_kwargs=kw), tmp_path / "new", override_existing=False
    )
    again.close()
    assert _monitor_rows(tmp_path / "new") == rows_new


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_evaluate_policy_with_an_analytic_controller_gives_the_per_env_episodes(env_id):
    kw = {"episode_seconds": 0.3}
    native = V.BatchMonitor(V.make_native_vec_env(env_id, N, env_kwargs=kw))
    dummy = DummyVecEnv([lambda: Monitor(gym.make(env_id, **kw)) for _ in range(N)])
    name = controllers.default_name(env_id)
    results = []
    for venv in (native, dummy):
        venv.seed(100)
        policy = controllers.make(name, venv)  # its predict acts on the batch
        results.append(
            evaluate_policy(policy, venv, n_eval_episodes=2 * N, return_episode_rewards=True)
        )
    (r1, l1), (r2, l2) = results
    assert l1 == l2 and len(r1) == 2 * N
    assert r1 == r2


@pytest.mark.parametrize("env_id,residual", [(ARM_ID, "nullspace-pi"), (QUAD_ID, "se3")])
def test_the_residual_map_on_the_batch_is_learner_action_per_env(env_id, residual):
    kw = SHORT
    gains = {}
    native = V.BatchLearnerAction(
        V.make_native_vec_env(env_id, N, env_kwargs=kw), residual, 0.3, gains
    )
    dummy = DummyVecEnv(
        [lambda: LearnerAction(gym.make(env_id, **kw), residual, 0.3, gains) for _ in range(N)]
    )
    assert native.action_space == dummy.action_space
    assert native.env_is_wrapped(LearnerAction) == dummy.env_is_wrapped(LearnerAction)
    amap = native.get_attr("map", [0])[0]
    assert amap.residual == residual and amap.controller is not None
    if residual == "nullspace-pi":
        assert amap.controller.state_dim > 0  # a stateful controller, reset per world
    sent_new, sent_old = [], []  # the env actions, after the map
    step = native.venv.step_async
    native.venv.step_async = lambda u: (sent_new.append(np.array(u)), step(u))[1]
    for i, e in enumerate(dummy.envs):
        inner = e.env.step
        e.env.step = lambda u, f=inner, i=i: (sent_old.append((i, np.array(u))), f(u))[1]
    native.seed(4)
    dummy.seed(4)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(2)
    ends = 0
    for t in range(60):
        a = rng.uniform(-1.2, 1.2, (N,) + native.action_space.shape).astype(np.float32)
        o1, r1, d1, _ = native.step(a)
        o2, r2, d2, _ = dummy.step(a)
        u_old = sent_old[-N:]
        assert [i for i, _ in u_old] == list(range(N))
        np.testing.assert_array_equal(sent_new[-1], [u for _, u in u_old], err_msg=f"step {t}")
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {t}")
        _rewards_equal(r1, r2, f"step {t}")
        np.testing.assert_array_equal(d1, d2)
        ends += int(d1.sum())
    assert ends >= 2 * N and len(sent_new) == 60


@pytest.mark.slow
def test_ppo_learns_the_same_parameters_on_both_paths(tmp_path):
    cfg = C.resolve(
        "ppo",
        FJR_ID,
        {
            "n_envs": 2,
            "n_steps": 64,
            "batch_size": 64,
            "n_epochs": 1,
            "policy_kwargs.net_arch": [16],
            "env_kwargs.episode_seconds": 0.3,
        },
    )
    params, returns = [], []
    for native in (False, True):
        venv = T.make_train_env(FJR_ID, cfg, 3, tmp_path / str(native), None, native=native)
        assert isinstance(venv, V.BatchLearnerAction) == native
        venv = VecNormalize(venv, **C.normalize_kwargs(cfg))
        model = PPO(cfg["policy"], venv, seed=3, device="cpu", **C.algo_kwargs("ppo", cfg, 2))
        model.learn(128)  # one rollout of 2 x 64 steps and its update
        params.append(torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach())
        returns.append([e["r"] for e in model.ep_info_buffer])
        venv.close()
    assert torch.equal(params[0], params[1])
    assert returns[0] == returns[1] and len(returns[0]) >= 4
    assert _monitor_rows(tmp_path / "True" / "monitor") == _monitor_rows(
        tmp_path / "False" / "monitor"
    )


# --------------------------------------------------------------------------- the VecEnv API


def test_the_vec_env_api_contract():
    native = V.make_native_vec_env(QUAD_ID, N, env_kwargs=SHORT)
    assert isinstance(native, VecEnv) and native.unwrapped is native
    assert native.num_envs == N
    assert native.observation_space == native.single_env.observation_space
    assert native.action_space == native.single_env.action_space
    assert native.render_mode is None and native.metadata == native.single_env.metadata
    assert native.seed(0) == [0, 1, 2]
    obs = native.reset()
    assert isinstance(obs, np.ndarray) and obs.shape == (N, 30) and obs.dtype == np.float64
    assert len(native.reset_infos) == N and all(native.reset_infos)
    out = native.step(np.full((N, 4), 5.0))
    assert isinstance(out, tuple) and len(out) == 4
    o, r, d, infos = out
    assert o.shape == (N, 30) and r.shape == d.shape == (N,)
    assert isinstance(infos, list) and len(infos) == N and all(isinstance(x, dict) for x in infos)
    # attributes of the single env, for each index; data is each world's own
    assert native.get_attr("env_id") == [QUAD_ID] * N
    assert native.get_attr("env_id", 1) == [QUAD_ID]
    assert native.get_attr("data", [2])[0] is native.batch.world_data(2)
    assert native.has_attr("action_dt") and not native.has_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        native.get_attr("no_such_attribute")
    times = native.env_method("get_wrapper_attr", "data", indices=[0, 2])
    assert [x.time for x in times] == [native.batch.world_data(i).time for i in (0, 2)]
    with pytest.raises(AttributeError, match="share one model"):
        native.set_attr("crash_penalty", 1.0)
    with pytest.raises(AttributeError, match="reset"):
        native.env_method("reset")
    assert native.env_is_wrapped(Monitor) == [False] * N
    with pytest.raises(ValueError, match="shape"):
        native.step(np.zeros((N + 1, 4)))
    # the analytic controllers take it as an env
    assert controllers.make("se3", native).env_id == QUAD_ID
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert native.get_images() == [None] * N
    native.close()


def test_rgb_array_frames_are_tiled():
    native = V.make_native_vec_env(
        FJR_ID, 2, env_kwargs={"render_mode": "rgb_array", "width": 32, "height": 24}
    )
    native.reset()
    frames = native.get_images()
    assert len(frames) == 2 and frames[0].shape == (24, 32, 3)
    assert native.render().shape == (48, 32, 3)  # SB3 tiles them
    native.close()


def test_refuses_a_batch_that_does_not_reset_in_the_same_step():
    vec = gym.make_vec(FJR_ID, 2, vectorization_mode="vector_entry_point")  # NextStep
    with pytest.raises(ValueError, match="SameStep"):
        V.NativeVecEnv(vec)
    with pytest.raises(TypeError, match="DummyVecEnv"):
        V.NativeVecEnv(gym.make_vec(FJR_ID, 2, vectorization_mode="sync"))
    assert V.has_native_batch(FJR_ID) and not V.has_native_batch("Pendulum-v1")


def test_make_train_env_picks_the_native_batch_for_several_envs(tmp_path):
    base = C.resolve("ppo", FJR_ID, {})
    for n, native in ((1, False), (2, True)):
        venv = T.make_train_env(FJR_ID, dict(base, n_envs=n), 0, tmp_path, None)
        assert isinstance(venv, V.BatchLearnerAction) == native
        assert isinstance(venv.unwrapped, V.NativeVecEnv) == native
        venv.close()
    # an env without a native batch keeps the per-env path; native=True is refused
    pend = C.resolve("ppo", "Pendulum-v1", {})
    venv = T.make_train_env("Pendulum-v1", pend, 0, tmp_path / "p", None)
    assert isinstance(venv, DummyVecEnv)
    venv.close()
    with pytest.raises(C.ConfigError, match="native"):
        T.make_train_env("Pendulum-v1", pend, 0, tmp_path / "p", None, native=True)


def test_training_with_randomize_takes_the_per_env_path_with_a_plant_per_env(tmp_path):
    """The native batch steps one model for all worlds, so a randomised
    plant trains on DummyVecEnv; each env draws its own plants from its seed."""
    cfg = C.resolve("ppo", FJR_ID, {"n_envs": 2, "env_kwargs": {"randomize": {"K": [0.6, 1.4]}}})
    venv = T.make_train_env(FJR_ID, cfg, 0, tmp_path, None)
    assert isinstance(venv, DummyVecEnv)
    venv.reset()
    K = [e.unwrapped.plant["K"] for e in venv.envs]
    assert not np.array_equal(K[0], K[1])
    for k in K:
        assert np.all((0.6 * 1000 <= k) & (k <= 1.4 * 1000))
    venv.close()
    with pytest.raises(C.ConfigError, match="refused the env keywords"):
        T.make_train_env(FJR_ID, cfg, 0, tmp_path / "n", None, native=True)


# --------------------------------------------------------------------------- train


@pytest.mark.slow
def test_train_with_several_envs_uses_the_native_batch_and_loads_in_sb3(tmp_path, monkeypatch):
    built = []
    real = T.make_native_vec_env

    def spy(*args, **kwargs):
        built.append(real(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(T, "make_native_vec_env", spy)
    run = tmp_path / "run"
    overrides = {
        "n_envs": 2,
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
        "policy_kwargs.net_arch": [16],
        "env_kwargs.episode_seconds": 0.3,
    }
    record = T.train(
        FJR_ID,
        "ppo",
        timesteps=256,
        overrides=overrides,
        run_dir=run,
        progress=False,
        evaluate_at_end=False,
        log=lambda m: None,
    )
    assert len(built) == 1 and isinstance(built[0], V.NativeVecEnv) and built[0].num_envs == 2
    assert record["num_timesteps"] == 256
    assert sorted(p.name for p in (run / "monitor").iterdir()) == [
        "0.monitor.csv",
        "1.monitor.csv",
    ]
    # SB3's own loading on the single env of env_spec.json
    spec = gym.envs.registration.EnvSpec.from_json((run / "env_spec.json").read_text())
    venv = VecNormalize.load(str(run / "vecnormalize.pkl"), DummyVecEnv([lambda: gym.make(spec)]))
    venv.training, venv.norm_reward = False, False
    model = PPO.load(run / "model.zip", env=venv, device="cpu")
    returns, lengths = evaluate_policy(model, venv, n_eval_episodes=1, return_episode_rewards=True)
    assert lengths == [gym.make(spec).unwrapped.max_steps] and np.isfinite(returns).all()
    # and resume continues on the native batch, appending to the monitors
    before = _monitor_rows(run / "monitor")
    T.resume(run, timesteps=512, progress=False, evaluate_at_end=False, log=lambda m: None)
    assert len(built) == 2
    after = _monitor_rows(run / "monitor")
    for name, (_, rows) in before.items():
        assert after[name][1][: len(rows)] == rows and len(after[name][1]) > len(rows)

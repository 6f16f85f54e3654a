"""The learner side of the RL baselines: observation features (history, error
integral, privileged state), the reward curriculum with replay relabelling,
asymmetric actor-critic policies, and the SBX (JAX) backend.

Budgets are tiny; what is asserted is arithmetic and bookkeeping (the
features are what their equations say on every path, an agent reloads bit
for bit, a curriculum changes the training reward and never the
evaluation's), never learning quality.
"""

from __future__ import annotations

import importlib.util
import json
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

from ctrlgym import ENV_IDS
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl import train as T
from ctrlgym.baselines.rl.agent import learner_env, load_agent
from ctrlgym.baselines.rl.curriculum import (
    RewardCurriculum,
    TermReplayBuffer,
    parse_schedule,
    stage_index,
)
from ctrlgym.baselines.rl.features import FeatureMap, FeatureSpec, LearnerFeatures

ARM, FJR, QUAD, HEXA = list(ENV_IDS)[:4]
SHORT = {"episode_seconds": 0.5}

# a mark, not importorskip: collecting the suite then imports no JAX (seconds
# per worker); the tests that build an SBX model import it when they run
pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("sbx") is None, reason="needs the sbx extra (install.sh)"
)


def quiet(_msg):
    pass


# --------------------------------------------------------------------------- the arithmetic


def test_features_are_the_history_and_the_clamped_integral_of_their_equations():
    """x_t = [o_t, o_{t-1..t-H}, a_{t-1..t-K}, I_t] with
    I_t = clip(I_{t-1} + dt e(o_t), -L, L), I_0 = 0, e = q - q_des on the
    FJR; a row with episode_start starts afresh. Checked against a loop
    written from the equations, on two rows that start at different steps."""
    env = gym.make(FJR)
    spec = FeatureSpec(action_history=3, obs_history=2, error_integral=True, integral_limit=0.02)
    fm = FeatureMap(env, spec, n_actions=2)
    s = env.unwrapped.obs_slices
    rng = np.random.default_rng(0)
    n_obs = env.observation_space.shape[0]
    state = fm.initial_state(2)
    obs_seq = rng.normal(size=(12, 2, n_obs))
    act_seq = rng.uniform(-1.5, 1.5, size=(12, 2, 2))  # beyond [-1, 1]: clipped
    starts = np.zeros((12, 2), bool)
    starts[0] = True
    starts[7, 1] = True  # row 1 starts a new episode at step 7
    ref = [{"o": [], "a": [], "I": np.zeros(2)} for _ in range(2)]
    dt = env.unwrapped.action_dt
    for t in range(12):
        x = fm.observe(state, obs_seq[t], starts[t], act_seq[t - 1] if t else None)
        for r in range(2):
            m = ref[r]
            if starts[t, r]:
                m.update(o=[], a=[], I=np.zeros(2))
            else:
                m["o"].insert(0, obs_seq[t - 1, r])
                m["a"].insert(0, np.clip(act_seq[t - 1, r], -1, 1))
                e = obs_seq[t, r, s["q"]] - obs_seq[t, r, s["q_des"]]
                m["I"] = np.clip(m["I"] + dt * e, -0.02, 0.02)
            hist_o = (m["o"] + [np.zeros(n_obs)] * 2)[:2]
            hist_a = (m["a"] + [np.zeros(2)] * 3)[:3]
            want = np.concatenate([obs_seq[t, r], *hist_o, *hist_a, m["I"]])
            np.testing.assert_array_equal(x[r], want)
    assert np.abs(state.integral).max() == 0.02  # the clamp was reached


def test_the_feature_layout_and_box_name_every_part():
    env = gym.make(QUAD)
    fm = FeatureMap(env, FeatureSpec(action_history=4, error_integral=True, integral_limit=0.5), 4)
    n = env.observation_space.shape[0]
    assert fm.slices["obs"] == slice(0, n)
    assert fm.slices["action_history"] == slice(n, n + 16)
    assert fm.slices["error_integral"] == slice(n + 16, n + 19)  # pos_error: 3 entries
    assert fm.dim == fm.actor_dim == n + 19
    box = fm.observation_space(env.observation_space)
    assert box.shape == (n + 19,) and box.dtype == np.float64
    assert box.high[fm.slices["error_integral"]].tolist() == [0.5] * 3
    assert box.low[fm.slices["action_history"]].tolist() == [-1.0] * 16


def test_features_the_env_cannot_give_are_refused_naming_the_env():
    class NoError(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (2,))
        action_space = gym.spaces.Box(-1, 1, (1,))
        action_dt = 0.01
        env_id = "test/NoError"

    with pytest.raises(ValueError, match="test/NoError declares no tracking error"):
        FeatureMap(NoError(), FeatureSpec(error_integral=True), 1)
    with pytest.raises(ValueError, match="test/NoError has no privileged_state"):
        FeatureMap(NoError(), FeatureSpec(privileged=True), 1)
    with pytest.raises(C.ConfigError, match="action_history must be an integer >= 0"):
        C.resolve("ppo", QUAD, {"action_history": -1})
    with pytest.raises(C.ConfigError, match="integral_limit must be a positive finite"):
        C.resolve("ppo", QUAD, {"integral_limit": float("inf")})
    # extreme values are refused by name; numpy scalars are numbers
    with pytest.raises(C.ConfigError, match=r"action_history must be an integer >= 0 and <= 1000"):
        C.resolve("ppo", QUAD, {"action_history": 10**9})
    assert C.resolve("ppo", QUAD, {"action_history": np.int64(4)})["action_history"] == 4
    for bad in (1e-300, 1e300, float("nan")):
        with pytest.raises(C.ConfigError, match="integral_limit must be a positive finite"):
            C.resolve("ppo", QUAD, {"integral_limit": bad})
    assert C.resolve("ppo", QUAD, {"integral_limit": np.float64(0.5)})["integral_limit"] == 0.5
    with pytest.raises(
        C.ConfigError, match=r"a multiplier must be a finite number >= 0 and <= 1e\+06"
    ):
        C.resolve("ppo", QUAD, {"curriculum": [[0, {"pos": 1e300}]]})
    with pytest.raises(C.ConfigError, match="error_integral must be true or false"):
        C.resolve("ppo", QUAD, {"error_integral": 1})


@pytest.mark.parametrize("env_id", [ARM, FJR, QUAD])
def test_the_per_env_and_native_training_paths_give_the_same_augmented_observations(env_id):
    """LearnerFeatures in DummyVecEnv and BatchLearnerFeatures on the native
    batch: the same observations, rewards, dones and terminal observations
    bit for bit, across episode ends (0.5 s episodes, random actions)."""
    cfg = C.resolve(
        "ppo",
        env_id,
        {
            "n_envs": 3,
            "env_kwargs": SHORT,
            "action_history": 2,
            "obs_history": 1,
            "error_integral": True,
        },
    )
    out = []
    for native in (False, True):
        with tempfile.TemporaryDirectory() as tmp:
            venv = T.make_train_env(env_id, cfg, 7, Path(tmp), None, native=native)
            rng = np.random.default_rng(1)
            obs = [venv.reset()]
            rec = []
            for _ in range(120):
                a = rng.uniform(-1, 1, (3, venv.action_space.shape[0])).astype(np.float32)
                o, r, d, infos = venv.step(a)
                term = [infos[i]["terminal_observation"] for i in np.flatnonzero(d)]
                rec.append((o, r, d, term))
            venv.close()
            out.append((obs, rec))
    (o0, r0), (o1, r1) = out
    np.testing.assert_array_equal(o0[0], o1[0])
    ends = 0
    for (a, b, c, d), (e, f, g, h) in zip(r0, r1):
        np.testing.assert_array_equal(a, e)
        np.testing.assert_array_equal(b, f)
        np.testing.assert_array_equal(c, g)
        for x, y in zip(d, h):
            np.testing.assert_array_equal(x, y)
        ends += len(d)
    assert ends >= 6  # several episodes ended in every world


# --------------------------------------------------------------------------- reloading


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sbx-td3"])
def test_a_history_and_integral_agent_reloads_bit_for_bit_through_sb3s_own_loader(tmp_path, algo):
    """Train a tiny agent with action/observation history and the error
    integral; then SB3's (SBX's) own ``load`` + ``VecNormalize.load`` on
    ``gym.make(EnvSpec.from_json(env_spec.json))`` and ctrlgym's
    ``load_agent`` on the plain env act identically, bit for bit, over a
    whole episode (the features are recomputed by the policy itself)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    over = {
        "n_envs": 2,
        "action_history": 3,
        "obs_history": 1,
        "error_integral": True,
        "eval_episodes": 1,
        "eval_env_kwargs": SHORT,
        "env_kwargs": SHORT,
        "policy_kwargs": {"net_arch": [16, 16]},
    }
    if algo == "ppo":
        over.update(n_steps=128, batch_size=64, n_epochs=1)
    else:
        over.update(learning_starts=100, batch_size=32, buffer_size=2000, gradient_steps=2)
    run = tmp_path / algo
    T.train(QUAD, algo, timesteps=600, overrides=over, run_dir=run, progress=False, log=quiet)
    spec = EnvSpec.from_json((run / "env_spec.json").read_text())
    assert [w.name for w in spec.additional_wrappers] == ["LearnerAction", "LearnerFeatures"]
    venv = VecNormalize.load(str(run / "vecnormalize.pkl"), DummyVecEnv([lambda: gym.make(spec)]))
    venv.training, venv.norm_reward = False, False
    model = C.algo_class(algo).load(run / "model.zip")
    agent = load_agent(run)
    venv.seed(1000)
    x = venv.reset()
    obs, _ = agent.env.reset(seed=1000)
    state, start = None, True
    for _ in range(50):
        a, _ = model.predict(x, deterministic=True)
        u_sb3 = venv.get_attr("map")[0](None, a[0])[0]  # the training action map
        u, state = agent.predict(obs, state, np.array([start]))
        np.testing.assert_array_equal(u, u_sb3)
        x, _, done, _ = venv.step(a)
        obs, _, term, trunc, _ = agent.env.step(u)
        start = False
        assert done[0] == (term or trunc)
        if done[0]:
            break


# --------------------------------------------------------------------------- curriculum


def test_a_curriculum_schedule_is_checked_and_its_stages_found():
    stages = parse_schedule([[0, {"thrust": 0.1}], [100, {"thrust": 0.5, "vel": 2}], [300, {}]])
    assert [stage_index(stages, t) for t in (0, 99, 100, 299, 300, 10**9)] == [0, 0, 1, 1, 2, 2]
    for bad, match in (
        ([], "list of"),
        ([[5, {}]], "start at 0"),
        ([[0, {}], [0, {}]], "increase"),
        ([[0, {"pos": -1}]], "finite number >= 0"),
        ([[0, {"pos": True}]], "finite number >= 0"),
        ([[0, "pos"]], "must be a mapping"),
    ):
        with pytest.raises(ValueError, match=match):
            parse_schedule(bad)
    with pytest.raises(C.ConfigError, match="unknown reward term"):
        T._check_env_kwargs(QUAD, C.resolve("td3", QUAD, {"curriculum": [[0, {"nope": 2}]]}))


def test_the_curriculum_reward_is_the_weighted_sum_of_the_envs_terms_on_both_paths(tmp_path):
    """r' = sum_k c_k r_k + b with the env's own terms, per world, on the
    native batch and on DummyVecEnv; the monitor keeps the env's own
    returns."""
    sched = [[0, {"thrust": 0.0, "pos": 3.0, "bonus": 0.5}], [10**9, {}]]
    cfg = C.resolve("td3", QUAD, {"n_envs": 2, "env_kwargs": SHORT, "curriculum": sched})
    for native in (False, True):
        venv = T.make_train_env(QUAD, cfg, 3, tmp_path / str(native), None, native=native)
        assert isinstance(venv, RewardCurriculum)
        venv.reset()
        rng = np.random.default_rng(0)
        own = np.zeros(2)
        for _ in range(60):
            a = rng.uniform(-1, 1, (2, 4)).astype(np.float32)
            _, r, d, infos = venv.step(a)
            for i in range(2):
                terms = dict(zip(venv.terms, infos[i]["reward_terms"]))
                want = 0.5 + sum(
                    v * (3.0 if k == "pos" else 0.0 if k == "thrust" else 1.0)
                    for k, v in terms.items()
                )
                assert r[i] == np.float32(want)
                own[i] += sum(terms.values())
                if d[i]:
                    # the monitor's episode return is the env's own reward
                    assert infos[i]["episode"]["r"] == pytest.approx(own[i], abs=1e-5)
                    own[i] = 0.0
        venv.close()


def test_a_stage_change_relabels_every_stored_reward():
    """TermReplayBuffer keeps each transition's terms; relabel(c) makes every
    stored reward terms . c (float32), as Eschmann et al. recompute theirs."""
    space = gym.spaces.Box(-1, 1, (3,))
    # SB3 splits buffer_size over the envs: 50 / 2 = 25 slots of 2 transitions
    buf = TermReplayBuffer(50, space, gym.spaces.Box(-1, 1, (1,)), n_envs=2, n_terms=3)
    rng = np.random.default_rng(0)
    T_all = []
    for _ in range(70):  # wraps round the 25 slots
        terms = rng.normal(size=(2, 3))
        T_all.append(terms)
        infos = [{"reward_terms": terms[i]} for i in range(2)]
        buf.add(
            np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 1)), terms.sum(1), np.zeros(2), infos
        )
    assert buf.full and buf.pos == 20
    c = np.array([0.5, 2.0, 0.0])
    buf.relabel(c)
    # slot k holds add 50 + k for k < 20, add 25 + k for k >= 20
    order = np.array(T_all[50:70] + T_all[45:50])
    np.testing.assert_array_equal(
        buf.rewards, (order.astype(np.float32).astype(np.float64) @ c).astype(np.float32)
    )


@pytest.mark.slow
def test_a_curriculum_changes_the_training_reward_and_never_the_evaluation_reward(tmp_path):
    """TD3 with a two-stage curriculum on the quadrotor: after the stage at
    step 400 every reward in the replay buffer is the second stage's, the
    monitor files hold the env's own returns, and the evaluation at the
    end (the default env, its own reward) equals a rollout of the loaded
    agent summed from the env's rewards by hand."""
    sched = [[0, {"pos": 0.0, "thrust": 5.0}], [400, {"pos": 2.0}]]
    run = tmp_path / "cur"
    over = {
        "n_envs": 2,
        "learning_starts": 100,
        "batch_size": 32,
        "buffer_size": 5000,
        "policy_kwargs": {"net_arch": [16, 16]},
        "curriculum": sched,
        "env_kwargs": SHORT,
        "eval_episodes": 1,
        "eval_env_kwargs": SHORT,
    }
    rec = T.train(
        QUAD, "td3", timesteps=600, overrides=over, run_dir=run, progress=False, log=quiet
    )
    from stable_baselines3 import TD3

    model = TD3.load(run / "model.zip")
    model.load_replay_buffer(
        run
        / "checkpoints"
        / json.loads((run / "checkpoints" / "latest.json").read_text())["replay_buffer"]
    )
    buf = model.replay_buffer
    assert isinstance(buf, TermReplayBuffer) and buf.pos == 300
    terms = buf.terms[: buf.pos].astype(np.float64)
    names = T.reward_terms(QUAD, SHORT)
    c = np.array([2.0 if k == "pos" else 1.0 for k in names] + [0.0])  # no bonus
    np.testing.assert_array_equal(buf.rewards[: buf.pos], (terms @ c).astype(np.float32))
    # the evaluation: the env's own reward
    agent = load_agent(run, env=gym.make(QUAD, **SHORT))
    obs, _ = agent.env.reset(seed=1000)
    total, state, done = 0.0, None, False
    while not done:
        u, state = agent.predict(obs, state)
        obs, r, term, trunc, _ = agent.env.step(u)
        total, done = total + r, term or trunc
    assert rec["eval"]["policies"][f"sb3:{run}"]["episodes"][0]["return"] == pytest.approx(
        total, rel=1e-12
    )


# --------------------------------------------------------------------------- asymmetric critic


def _obs_space(n):
    return gym.spaces.Box(-10, 10, (n,), np.float32)


@pytest.mark.parametrize(
    "algo",
    [
        "ppo",
        "sac",
        "td3",
        pytest.param("sbx-td3", marks=pytest.mark.slow),  # JIT compiles: seconds each
        pytest.param("sbx-sac", marks=pytest.mark.slow),
        pytest.param("sbx-tqc", marks=pytest.mark.slow),
        pytest.param("sbx-ppo", marks=pytest.mark.slow),
    ],
)
def test_the_asymmetric_critic_sees_what_the_actor_does_not(algo, tmp_path):
    """With actor_dim = 5 of 8 entries: perturbing entries 5-7 leaves the
    actor's action bit-identical and changes the critic's value; perturbing
    entry 0 changes the action."""
    import torch

    from ctrlgym.baselines.rl.policies import policy_class

    class Probe(gym.Env):
        observation_space = _obs_space(8)
        action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

        def reset(self, *, seed=None, options=None):
            return np.zeros(8, np.float32), {}

        def step(self, a):
            return np.zeros(8, np.float32), 0.0, False, False, {}

    kw = {"policy_kwargs": {"net_arch": [16, 16], "actor_dim": 5}, "seed": 0}
    if C.is_off_policy(algo):
        kw.update(learning_starts=10**9, buffer_size=100)
    else:
        kw.update(n_steps=16, batch_size=16)
    model = C.algo_class(algo)(policy_class(algo), Probe(), **kw)
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (4, 8)).astype(np.float32)
    y = x.copy()
    y[:, 5:] += 3.0
    z = x.copy()
    z[:, 0] += 0.5
    a_x = model.predict(x, deterministic=True)[0]
    np.testing.assert_array_equal(model.predict(y, deterministic=True)[0], a_x)
    assert np.abs(model.predict(z, deterministic=True)[0] - a_x).max() > 1e-4

    def value(obs):
        if C.backend(algo) == "sbx":
            p = model.policy
            if algo == "sbx-ppo":
                return np.asarray(p.vf_state.apply_fn(p.vf_state.params, obs))
            qf = p.qf1_state if algo == "sbx-tqc" else p.qf_state
            return np.asarray(qf.apply_fn(qf.params, obs, a_x))
        with torch.no_grad():
            obs_t = torch.as_tensor(obs)
            if algo == "ppo":
                return model.policy.predict_values(obs_t).numpy()
            return model.critic(obs_t, torch.as_tensor(a_x))[0].numpy()

    assert np.abs(value(y) - value(x)).max() > 1e-4
    # saved and loaded by the learner's own load, it acts the same (SBX pickles
    # the whole policy: its masked actor must come back as the same module)
    model.save(tmp_path / "model.zip")
    again = C.algo_class(algo).load(tmp_path / "model.zip", device="cpu")
    np.testing.assert_array_equal(again.predict(x, deterministic=True)[0], a_x)
    np.testing.assert_array_equal(again.predict(y, deterministic=True)[0], a_x)


def test_an_asymmetric_critic_the_learner_cannot_have_is_refused():
    from ctrlgym.baselines.rl.policies import policy_class

    with pytest.raises(C.ConfigError, match="asymmetric_critic is not available for sbx-crossq"):
        policy_class("sbx-crossq")


# --------------------------------------------------------------------------- SBX


@pytest.mark.slow
def test_sbx_saves_loads_and_resumes_with_its_replay_buffer(tmp_path, monkeypatch):
    """An SBX TD3 run stopped at step 400 of 800 resumes from its checkpoint
    (model, normalisation, replay buffer) and ends at 800 with the replay
    buffer holding all 800 transitions; the loaded model predicts what the
    saved one did."""
    over = {
        "n_envs": 2,
        "learning_starts": 100,
        "batch_size": 32,
        "buffer_size": 5000,
        "gradient_steps": 2,
        "policy_kwargs": {"net_arch": [16, 16]},
        "env_kwargs": SHORT,
        "checkpoint_freq": 200,
        "eval_episodes": 1,
        "eval_env_kwargs": SHORT,
    }
    run = tmp_path / "sbx"
    T.train(
        QUAD,
        "sbx-td3",
        timesteps=400,
        overrides=over,
        run_dir=run,
        progress=False,
        log=quiet,
        evaluate_at_end=False,
    )
    rec = T.resume(run, timesteps=800, progress=False, log=quiet)
    assert rec["num_timesteps"] == 800 and rec["status"] == "done"
    model = C.algo_class("sbx-td3").load(run / "model.zip")
    latest = json.loads((run / "checkpoints" / "latest.json").read_text())
    model.load_replay_buffer(run / "checkpoints" / latest["replay_buffer"])
    assert model.replay_buffer.pos == 400  # 800 transitions of 2 worlds
    obs = np.random.default_rng(0).normal(size=(3, model.observation_space.shape[0]))
    again = C.algo_class("sbx-td3").load(run / "model.zip")
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], again.predict(obs, deterministic=True)[0]
    )


def test_an_sbx_algo_without_sbx_says_how_to_install_it(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_sbx(name, *args, **kwargs):
        if name == "sbx" or name.startswith("sbx."):
            raise ImportError("No module named 'sbx'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_sbx)
    with pytest.raises(C.ConfigError, match=r"pip install -e '\.\[sbx\]'"):
        C.algo_class("sbx-td3")


def test_learner_env_wraps_the_action_map_then_the_features():
    env = learner_env(gym.make(QUAD), features={"action_history": 2})
    assert isinstance(env, LearnerFeatures)
    assert env.observation_space.shape == (gym.make(QUAD).observation_space.shape[0] + 8,)
    plain = learner_env(gym.make(QUAD))
    assert not isinstance(plain, LearnerFeatures)


# --------------------------------------------------------------------------- reports


def test_a_report_names_an_agent_by_its_recipe_and_a_zero_correction_as_no_improvement():
    from ctrlgym.baselines.evaluation.report import agent_name, no_improvement, recipe

    def rec(residual=None, selected=None, **hp):
        out = {"algo": "sbx-td3", "residual": residual, "hyperparams": dict(hp)}
        if selected is not None:
            out["selected"] = {"step": selected}
        return out

    assert agent_name(rec()) == "sbx-td3"
    full = rec(
        action_interface="rates",
        action_history=8,
        error_integral=True,
        asymmetric_critic=True,
        curriculum=[[0, {"thrust": 0.1}]],
        env_kwargs={"disturbance": (1.0, 0.01)},
    )
    assert agent_name(full) == "sbx-td3-rates [h8 I asym cur dist]"
    r = recipe(full)
    assert r["backend"] == "sbx" and r["features"] == {"action_history": 8, "error_integral": True}
    assert r["train_env_kwargs"] == {"disturbance": (1.0, 0.01)}
    shaped = rec(action_interface="pd-target", env_kwargs={"w_precision": 0.3})
    assert agent_name(shaped) == "sbx-td3-pd-target [prec]"
    assert agent_name(rec(env_kwargs={"w_precision": 0.0})) == "sbx-td3"  # no term
    assert no_improvement(rec("se3", selected=0))
    assert not no_improvement(rec("se3", selected=20000))
    assert not no_improvement(rec(None, selected=0))  # a plain agent has no zero correction
    # model selection is part of the recipe, with the validation episodes it used
    from ctrlgym.baselines.evaluation.report import recipe_text

    picked = rec(None, selected=50000, select_best=True, checkpoint_freq=25000)
    picked["selected"]["validation_seed"] = 5000
    picked["hyperparams"]["validation_episodes"] = 10
    assert recipe_text(dict(recipe(picked), budget=10**5)).endswith(
        "model selection: the best on 10 validation episodes (seeds 5000...) of every 25,000 steps"
    )
    assert recipe(rec())["select_best"] is None


def test_validation_episodes_are_the_evaluation_envs_not_the_shaped_training_envs():
    """select_best scores on the env the agent is evaluated on (its
    eval_env_kwargs, the defaults here), with the agent's map and features;
    a training keyword that changes the action Box keeps the training env."""
    from ctrlgym.baselines.rl.select import validation_env

    cfg = C.resolve("td3", QUAD, {"env_kwargs": {"box": 2.0}, "action_history": 2})
    env = validation_env(QUAD, cfg, None)
    assert isinstance(env, LearnerFeatures)
    assert env.unwrapped.box == 10.0  # the default env's, not the training env's 2 m
    cfg = C.resolve("td3", ARM, {"env_kwargs": {"tau_max": 2.0}})
    assert validation_env(ARM, cfg, None).unwrapped.action_space.high.tolist() == [2.0, 2.0]

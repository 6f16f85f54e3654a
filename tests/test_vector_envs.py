"""The native vector envs (the ``*_batch`` modules beside the envs, on
``ctrlgym.envs.vector.base``) against the single envs.

World i of ``gym.make_vec(ID, N, vectorization_mode="vector_entry_point",
**kw)`` after ``reset(seed=s)`` must be the single env ``gym.make(ID, **kw)``
after ``reset(seed=s + i)``, driven by the same actions: observations,
rewards, termination, truncation and every ``info`` entry, through
autoresets (both modes), clipping and every variant of the single env.

No tolerances: every entry is bit-identical. Each env's observation,
``info``, reward and success are functions of its module that the single
env calls on Python floats and the batch on columns of worlds
(``ctrlgym.envs.columns``), or on arrays with a leading axis of worlds (the
arm with n > 2), so the two agree by construction and this test checks
that nothing else differs. The arm's batch runs the C control law, so it is
compared with the single env's ``backend="compiled"``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from ctrlgym.envs import registration
from ctrlgym.envs.registration import ARM_ID, FJR_ID, HEXA_ID, QUAD_ID, env_class

N = 3


def _cases():
    """Every variant of every env in both autoreset modes; the default
    variants in NextStep mode are the fast tier, the rest are slow."""
    for env_id in registration.ENV_IDS:
        cls = env_class(env_id)
        for name, kw in cls.VARIANTS.items():
            for mode in ("NextStep", "SameStep"):
                fast = name == "default" and mode == "NextStep"
                yield pytest.param(
                    env_id,
                    dict(kw),
                    mode,
                    id=f"{env_id.split('/')[1]}-{name}-{mode}",
                    marks=() if fast else pytest.mark.slow,
                )


def _check_info(bv: dict, i: int, single: dict, where: str) -> None:
    for k, v in single.items():
        assert bv.get("_" + k) is not None and bv["_" + k][i], f"{where}: info[{k!r}] missing"
        got = bv[k][i]
        assert np.array_equal(np.asarray(got), np.asarray(v)), (
            f"{where}: info[{k!r}] {got!r} != single {v!r}"
        )


def _drive(env_id, kw, mode, steps, seed=11, compare_kw=None):
    """Step a batch and N single envs with the same random actions (20 %
    beyond the Box, so clipping happens); returns the number of autoresets."""
    vec = gym.make_vec(
        env_id, N, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw
    )
    singles = [gym.make(env_id, **(compare_kw or kw)).unwrapped for _ in range(N)]
    obs, info = vec.reset(seed=seed)
    for i, s in enumerate(singles):
        so, sinfo = s.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], so)
        _check_info(info, i, sinfo, "reset")
    space = singles[0].action_space
    rng = np.random.default_rng(seed)
    pending = [False] * N
    resets = 0
    for t in range(steps):
        lo, hi = space.low, space.high
        a = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (N,) + space.shape)
        obs, rew, term, trunc, info = vec.step(a)
        for i, s in enumerate(singles):
            where = f"{env_id} {kw} {mode} step {t} world {i}"
            if pending[i]:  # NextStep: this step resets world i
                so, sinfo = s.reset()
                sr, ste, stu = 0.0, False, False
                pending[i] = False
            else:
                so, sr, ste, stu, sinfo = s.step(a[i])
            assert (term[i], trunc[i]) == (ste, stu), where
            if ste or stu:
                resets += 1
                if mode == "SameStep":
                    assert info["_final_obs"][i]
                    np.testing.assert_array_equal(info["final_obs"][i], so, err_msg=where)
                    _check_info({**_masked(info["final_info"][i])}, 0, sinfo, where)
                    so, sinfo = s.reset()
                else:
                    pending[i] = True
            np.testing.assert_array_equal(obs[i], so, err_msg=where)
            assert rew[i] == sr, where
            _check_info(info, i, sinfo, where)
    vec.close()
    return resets


def _masked(single_info: dict) -> dict:
    """A single world's info dict in the vector layout (one world)."""
    out = {}
    for k, v in single_info.items():
        out[k] = [v]
        out["_" + k] = [True]
    return out


@pytest.mark.parametrize("env_id,kw,mode", list(_cases()))
def test_world_i_is_the_single_env_with_seed_plus_i(env_id, kw, mode):
    # short episodes, so that every world ends and autoresets several times
    kw = dict(kw, episode_seconds=0.25)
    compare = None
    if env_id == ARM_ID and "task_stack" not in kw and "push" not in kw:
        compare = dict(kw, backend="compiled")  # the batch's control law is the C one
    resets = _drive(env_id, kw, mode, steps=70, compare_kw=compare)
    assert resets >= 2 * N


def test_the_arm_batch_agrees_with_the_numpy_backend():
    # the batch always runs the C law; the numpy backend is the reference
    kw = {"n_links": 3, "task": "xy", "x_target": 1.0, "y_target": 0.5, "link_lengths": 1.0}
    vec = gym.make_vec(ARM_ID, N, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(ARM_ID, backend="numpy", **kw).unwrapped for _ in range(N)]
    obs, _ = vec.reset(seed=3)
    for i, s in enumerate(singles):
        np.testing.assert_array_equal(obs[i], s.reset(seed=3 + i)[0])
    rng = np.random.default_rng(0)
    for _ in range(100):
        a = rng.uniform(-10, 10, (N, 3))
        obs, *_ = vec.step(a)
        for i, s in enumerate(singles):
            np.testing.assert_allclose(obs[i], s.step(a[i])[0], rtol=1e-9, atol=1e-9)


def test_make_vec_uses_the_native_batch_by_default_and_sync_on_request():
    vec = gym.make_vec(FJR_ID, 2)
    assert type(vec.unwrapped).__name__ == "FlexibleJointArmVectorEnv"
    assert vec.observation_space.shape == (2,) + vec.single_observation_space.shape
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    sync = gym.make_vec(FJR_ID, 2, vectorization_mode="sync")
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    vec.close()
    sync.close()


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.zeros((N, 3)), "shape"),
        (np.zeros(N * 2), "shape"),
        ([["a", "b"]] * N, "real numbers"),
        (np.array([[0.0, 0.0], [np.nan, 0.0], [0.0, np.inf]]), r"worlds \[1, 2\]"),
    ],
)
def test_a_refused_action_batch_touches_no_world(bad, match):
    vec = gym.make_vec(FJR_ID, N, vectorization_mode="vector_entry_point").unwrapped
    vec.reset(seed=0)
    vec.step(np.ones((N, 2)))
    before = [(d.time, d.qpos.copy(), d.qvel.copy(), d.ctrl.copy()) for d in vec._datas]
    with pytest.raises(ValueError, match=match):
        vec.step(bad)
    for (t, qpos, qvel, ctrl), d in zip(before, vec._datas):
        assert d.time == t
        np.testing.assert_array_equal(d.qpos, qpos)
        np.testing.assert_array_equal(d.qvel, qvel)
        np.testing.assert_array_equal(d.ctrl, ctrl)


def test_clipped_fraction_per_world():
    vec = gym.make_vec(FJR_ID, N, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    a = np.array([[0.0, 0.0], [60.0, 0.0], [-99.0, 70.0]])  # tau_max 50
    _, _, _, _, info = vec.step(a)
    np.testing.assert_array_equal(info["clipped_fraction"], [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(info["tau_m"], np.clip(a, -50, 50))


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_divergence_of_one_world_undoes_and_resets_only_that_world(mode):
    # max_qvel so low that a full-torque step (only world 1's) exceeds it
    kw = {"max_qvel": 3.0}
    vec = gym.make_vec(
        FJR_ID, N, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw
    ).unwrapped
    single = gym.make(FJR_ID, **kw).unwrapped
    obs, _ = vec.reset(seed=4)
    s_obs, _ = single.reset(seed=5)  # world 1
    before = [(d.time, d.qpos.copy(), d.qvel.copy()) for d in vec._datas]
    a = np.zeros((N, 2))
    a[1] = 50.0
    obs2, rew, term, trunc, info = vec.step(a)
    s_obs2, s_rew, s_term, _, s_info = single.step(a[1])
    assert s_term and s_info["diverged"]
    np.testing.assert_array_equal(term, [False, True, False])
    assert rew[1] == s_rew
    # SameStep: world 1's step info is its final_info (the info is the reset's)
    last = info if mode == "NextStep" else info["final_info"][1]
    assert last["diverged"][1] if mode == "NextStep" else last["diverged"]
    assert not (last["is_success"][1] if mode == "NextStep" else last["is_success"])
    assert not info["diverged"][0] and not info["diverged"][2]
    for i in (0, 2):  # stepped normally
        assert vec._datas[i].time > before[i][0]
    d1 = vec._datas[1]
    if mode == "NextStep":  # undone: back to the state before the step
        assert d1.time == before[1][0]
        np.testing.assert_array_equal(d1.qpos, before[1][1])
        np.testing.assert_array_equal(obs2[1], s_obs2)
        np.testing.assert_array_equal(s_obs2, s_obs)
        obs3, rew3, term3, _, _ = vec.step(np.zeros((N, 2)))
        assert rew3[1] == 0.0 and not term3[1]  # the reset step
        assert d1.time == 0.0
    else:  # undone, then reset in the same step
        np.testing.assert_array_equal(info["final_obs"][1], s_obs2)
        assert info["final_info"][1]["diverged"] and d1.time == 0.0
        assert not info["_final_obs"][0] and not info["_final_obs"][2]


@pytest.mark.parametrize("env_id", list(registration.ENV_IDS))
def test_step_before_reset_is_refused_as_the_single_env_refuses_it(env_id):
    single = gym.make(env_id)
    with pytest.raises(gym.error.ResetNeeded):
        single.step(single.action_space.sample())
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    a = np.stack([single.unwrapped.neutral_action()] * 2)
    with pytest.raises(gym.error.ResetNeeded, match=r"worlds \[0, 1\] have no episode yet"):
        venv.step(a)
    # a masked reset of world 0 alone leaves world 1 unseeded
    venv.reset(seed=3, options={"reset_mask": np.array([True, False])})
    with pytest.raises(gym.error.ResetNeeded, match=r"worlds \[1\]"):
        venv.step(a)
    venv.reset(seed=3)
    obs, reward, *_ = venv.step(a)
    assert np.isfinite(reward).all()


def test_disabled_autoreset_needs_a_masked_reset():
    kw = {"episode_seconds": 0.02}  # two steps
    vec = gym.make_vec(
        FJR_ID, N, vectorization_mode="vector_entry_point", autoreset_mode="Disabled", **kw
    )
    vec.reset(seed=0)
    vec.step(np.zeros((N, 2)))
    _, _, _, trunc, _ = vec.step(np.zeros((N, 2)))
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(np.zeros((N, 2)))
    mask = np.array([True, False, True])
    obs, info = vec.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(info["_tau_m"], mask)
    with pytest.raises(RuntimeError, match=r"worlds \[1\]"):
        vec.step(np.zeros((N, 2)))
    vec.reset(options={"reset_mask": ~mask})
    vec.step(np.zeros((N, 2)))


def test_a_list_of_seeds_gives_one_per_world_and_none_continues_each_generator():
    vec = gym.make_vec(QUAD_ID, N, vectorization_mode="vector_entry_point")
    single = gym.make(QUAD_ID).unwrapped
    obs, _ = vec.reset(seed=[5, np.int64(9), 2])  # numpy ints as sweep tools hand them out
    np.testing.assert_array_equal(obs[1], single.reset(seed=9)[0])
    obs, _ = vec.reset()  # continues world 1's generator, as the single env's
    np.testing.assert_array_equal(obs[1], single.reset()[0])
    with pytest.raises(ValueError, match=r"3 ints \(or None\), got \[1, 2.5, 3\]"):
        vec.reset(seed=[1, 2.5, 3])


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": True}, "num_envs"),
        ({"num_threads": 0}, "num_threads"),
        ({"autoreset_mode": "Sometimes"}, "autoreset_mode"),
        ({"render_mode": "human"}, "rgb_array"),
        ({"tau_max": -1.0}, "tau_max"),
    ],
)
def test_bad_vector_keywords_are_refused_naming_them(kw, match):
    kw = {"num_envs": 2, **kw}
    n = kw.pop("num_envs")
    with pytest.raises(ValueError, match=match):
        gym.make_vec(FJR_ID, n, vectorization_mode="vector_entry_point", **kw)


def test_threads_give_the_same_worlds():
    kw = {"episode_seconds": 0.2}
    a = np.random.default_rng(1).uniform(0, 20, (40, 8, 4))
    runs = []
    for threads in (1, 2):
        vec = gym.make_vec(
            QUAD_ID, 8, vectorization_mode="vector_entry_point", num_threads=threads, **kw
        )
        out = [vec.reset(seed=0)[0]]
        for x in a:
            out.append(vec.step(x)[0])
        runs.append(np.array(out))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_rgb_array_renders_one_frame_per_world():
    vec = gym.make_vec(
        FJR_ID,
        2,
        vectorization_mode="vector_entry_point",
        render_mode="rgb_array",
        width=64,
        height=48,
    )
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3)
    assert not np.array_equal(frames[0], frames[1])  # two worlds, two random starts
    vec.close()


def test_gymnasiums_vector_wrappers_work_on_the_batch():
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

    kw = {"episode_seconds": 0.05}  # 5 steps
    vec = RecordEpisodeStatistics(
        NormalizeObservation(gym.make_vec(FJR_ID, N, vectorization_mode="vector_entry_point", **kw))
    )
    vec.reset(seed=0)
    total = np.zeros(N)
    for _ in range(5):
        _, rew, term, trunc, info = vec.step(np.full((N, 2), 3.0))
        total += rew
    assert trunc.all() and "episode" in info
    np.testing.assert_allclose(info["episode"]["r"], total, rtol=1e-6)
    np.testing.assert_array_equal(info["episode"]["l"], [5] * N)


@pytest.mark.parametrize("env_id", list(registration.ENV_IDS))
def test_the_reference_policy_drives_the_batch_as_it_drives_each_world(env_id):
    from ctrlgym import controllers

    kw = {"episode_seconds": 0.3}
    vec = gym.make_vec(env_id, N, vectorization_mode="vector_entry_point", **kw)
    single_kw = dict(kw, backend="compiled") if env_id == ARM_ID else kw
    name = controllers.default_name(env_id)
    policy = controllers.make(name, vec)
    obs, _ = vec.reset(seed=2)
    returns = np.zeros(N)
    state, start = None, np.ones(N, bool)
    for _ in range(30):
        action, state = policy.predict(obs, state, episode_start=start)
        obs, rew, term, trunc, _ = vec.step(action)
        returns += rew
        start = term | trunc
    for i in range(N):
        env = gym.make(env_id, **single_kw).unwrapped
        p = controllers.make(name, env)
        o, _ = env.reset(seed=2 + i)
        total, st = 0.0, None
        for _ in range(30):
            a, st = p.predict(o, st)
            o, r, *_ = env.step(a)
            total += r
        np.testing.assert_allclose(returns[i], total, rtol=1e-12, atol=0)


@pytest.mark.slow
def test_bench_vec_and_bench_step_report_a_ratio_per_case():
    from ctrlgym.baselines.tools import bench, bench_vec

    r = bench_vec.bench_vec(sizes=(2,), threads=(1, 2), rounds=1, seconds=0.02)
    table = bench_vec.format_bench_vec(r)
    assert set(r["envs"]) == set(registration.ENV_IDS)
    for e in r["envs"].values():
        assert e["raw"] > 0 and all(v > 0 for v in e["batch"].values())
    assert table.count("\n| ctrlgym/") == 2 * len(registration.ENV_IDS)
    s = bench.bench_step(steps=20, rounds=1)
    assert all(c["ratio"] > 0 for c in s["cases"].values())
    assert "ratio env / raw" in bench.format_bench_step(s)


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_the_push_runs_in_the_c_loop_as_in_the_single_env(backend):
    # a push of 40 N on link 2 during 0.05-0.25 s: the batch's C loop against
    # the single env's compiled loop (bit-identical) and numpy path (the law's
    # rounding, as the two backends agree)
    push = {"body": "link2", "force": (40.0, -10.0), "start": 0.05, "duration": 0.2}
    kw = {"push": push, "episode_seconds": 0.4}
    vec = gym.make_vec(ARM_ID, N, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(ARM_ID, backend=backend, **kw).unwrapped for _ in range(N)]
    obs, _ = vec.reset(seed=8)
    for i, s in enumerate(singles):
        s.reset(seed=8 + i)
    rng = np.random.default_rng(3)
    active = 0
    for _ in range(39):
        a = rng.uniform(-10, 10, (N, 2))
        obs, _, _, _, info = vec.step(a)
        for i, s in enumerate(singles):
            so, _, _, _, sinfo = s.step(a[i])
            if backend == "compiled":
                np.testing.assert_array_equal(obs[i], so)
            else:
                np.testing.assert_allclose(obs[i], so, rtol=1e-9, atol=1e-9)
            assert info["push_active"][i] == sinfo["push_active"]
            active += sinfo["push_active"]
    assert active == N * 20  # steps starting in [0.05, 0.25) s


def _threaded_batch_in_child(build_in_child, q):
    try:
        vec = _PARENT_VEC if not build_in_child else None
        if build_in_child:
            vec = gym.make_vec(FJR_ID, 4, vectorization_mode="vector_entry_point", num_threads=2)
            vec.reset(seed=0)
        vec.step(np.zeros((4, 2)))
        q.put("stepped")
    except RuntimeError as exc:
        q.put(str(exc))


_PARENT_VEC = None


@pytest.mark.parametrize("build_in_child", [True, False])
def test_a_threaded_batch_after_fork_is_refused_instead_of_hanging(build_in_child):
    # GNU OpenMP's pool does not survive fork: the child's first parallel
    # region would hang (measured); one thread stays usable there
    import multiprocessing as mp

    global _PARENT_VEC
    _PARENT_VEC = gym.make_vec(FJR_ID, 4, vectorization_mode="vector_entry_point", num_threads=2)
    _PARENT_VEC.reset(seed=0)
    _PARENT_VEC.step(np.zeros((4, 2)))  # the parent's pool now exists
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_threaded_batch_in_child, args=(build_in_child, q))
    p.start()
    p.join(60)
    if p.is_alive():
        p.kill()
        pytest.fail("the child hung")
    msg = q.get(timeout=5)
    assert "forked after its parent used OpenMP threads" in msg and "num_threads=1" in msg


@pytest.mark.parametrize("cap", [0.05, None])
def test_the_fjr_error_cap_is_the_single_envs_in_the_batch(cap):
    """A cap small enough to bind on most steps (and none): rewards equal
    the single env's bit for bit."""
    _drive(FJR_ID, {"error_cap": cap}, "NextStep", 40)


def test_the_fjr_precision_term_is_the_single_envs_in_the_batch():
    """w_precision > 0 with a width the errors cross: rewards and the term
    in info equal the single env's bit for bit."""
    _drive(FJR_ID, {"w_precision": 0.1, "precision_scale": 0.5}, "NextStep", 40)


@pytest.mark.parametrize("env_id", [QUAD_ID, HEXA_ID])
def test_the_multirotor_precision_term_is_the_single_envs_in_the_batch(env_id):
    """w_precision > 0 with a width the errors cross, and a box that worlds
    leave (the term is in the crash's cost-to-go): rewards and the term in
    info equal the single env's bit for bit."""
    kw = {"w_precision": 0.2, "precision_scale": 0.3, "box": 0.55, "episode_seconds": 2.0}
    assert _drive(env_id, kw, "NextStep", 120) >= 1


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_the_quadrotor_crash_cost_to_go_is_the_single_envs_in_the_batch(mode):
    """A box just larger than the hover start, so that worlds leave it (and
    pay the crash cost to go) at different steps: rewards bit-identical."""
    kw = {"box": 0.55, "episode_seconds": 5.0}
    assert _drive(QUAD_ID, kw, mode, 150) >= N
    steps = _random_steps(QUAD_ID, kw, 150)
    crashes = sum(int((term & (info["reward_crash"] < 0)).sum()) for term, info in steps)
    assert crashes >= 2  # the case the test is for did happen


def _random_steps(env_id, kw, steps):
    """(terminated, info) of ``steps`` uniformly random action batches."""
    vec = gym.make_vec(env_id, N, vectorization_mode="vector_entry_point", **kw)
    vec.reset(seed=11)
    vec.action_space.seed(0)
    out = []
    for _ in range(steps):
        _, _, term, _, info = vec.step(vec.action_space.sample())
        out.append((term, info))
    vec.close()
    return out


@pytest.mark.parametrize("env_id", [QUAD_ID, HEXA_ID])
def test_a_floor_that_does_not_end_the_episode_is_the_single_envs_in_the_batch(env_id):
    """floor_ends_episode=False with the floor 0.6 m below: worlds touch it
    at different steps and fly on, bit-identical to the single envs."""
    kw = {"floor_ends_episode": False, "floor_depth": 0.6, "hover_radius": 0.3}
    kw["episode_seconds"] = 1.0
    _drive(env_id, kw, "NextStep", 150)
    steps = _random_steps(env_id, kw, 150)
    assert not any(term.any() for term, _ in steps)  # nothing else ends these episodes
    touches = sum(int(info["ground_contact"].sum()) for _, info in steps)
    assert touches >= 2  # the case the test is for did happen


NOISE = {
    ARM_ID: {"q": 0.01, "null_dot": 0.05},
    FJR_ID: {"q": (0.001, 0.002), "tau_j": 0.5},
    QUAD_ID: {"pos_error": 0.01, "omega": 0.02},
    HEXA_ID: {"pos_error": 0.01, "R": 0.005, "omega_des": 0.01},
}


@pytest.mark.parametrize("mode", ["NextStep", pytest.param("SameStep", marks=pytest.mark.slow)])
@pytest.mark.parametrize("env_id", [*registration.ENV_IDS, "stack"])
def test_noise_and_delay_are_the_single_envs_in_the_batch(env_id, mode):
    """Observation noise and action delay through autoresets: each world's
    noise and queue are the single env's, bit for bit; "stack" is the arm's task-stack
    variant, whose batch steps each world through the single env's step."""
    kw = {"episode_seconds": 0.25, "action_delay": 3}
    if env_id == "stack":
        env_id = ARM_ID
        kw.update(env_class(ARM_ID).VARIANTS["stack"])
        compare = None
    else:
        compare = dict(kw, backend="compiled") if env_id == ARM_ID else None
    kw["obs_noise"] = NOISE[env_id]
    if compare is not None:
        compare["obs_noise"] = NOISE[env_id]
    assert _drive(env_id, kw, mode, steps=70, compare_kw=compare) >= 2 * N

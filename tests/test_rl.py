"""RL baselines: hyperparameter tables, the action map, training, checkpoints,
resume, loading, and evaluation of agents beside analytic controllers.

Budgets are tiny (~1-2k env steps); nothing here measures learning quality,
which the README's results table does with the command that regenerates it.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import pickle
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from conftest import REPO
from conftest import train_py as _cli

from ctrlgym import ENV_IDS, controllers
from ctrlgym.baselines import cli
from ctrlgym.baselines.commands import training as training_command
from ctrlgym.baselines.rl import callbacks, rundir
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl import train as T
from ctrlgym.baselines.rl.agent import ActionMap, LearnerAction, load_agent

ARM, FJR, QUAD = list(ENV_IDS)[:3]  # the arm, the FJR, the quadrotor

#: tiny, fast settings per algo; short training episodes so monitors fill
TINY = {
    "ppo": {"n_steps": 128, "batch_size": 128, "n_epochs": 2, "policy_kwargs.net_arch": [32, 32]},
    "sac": {
        "learning_starts": 200,
        "batch_size": 64,
        "buffer_size": 2000,
        "policy_kwargs.net_arch": [32, 32],
    },
    "td3": {
        "learning_starts": 200,
        "batch_size": 64,
        "buffer_size": 2000,
        "policy_kwargs.net_arch": [32, 32],
    },
}
# the SBX learners take their SB3 algorithm's tiny settings (CrossQ's: SAC's),
# with the SB3 tables' number of envs (theirs run 16, which a budget of 600
# steps would leave without one finished episode to log)
TINY.update(
    {
        a: {
            **TINY[C.base_algo(a) if C.base_algo(a) in TINY else "sac"],
            "n_envs": 4 if C.base_algo(a) == "ppo" else 2,
        }
        for a in C.ALGOS
        if a not in TINY
    }
)
SHORT_EPISODES = {"env_kwargs.episode_seconds": 1.0}
QUICK_EVAL = {"eval_episodes": 1, "eval_env_kwargs": {"episode_seconds": 1.0}}


def tiny(algo, **extra):
    out = dict(TINY[algo])
    out.update(SHORT_EPISODES)
    out.update(extra)
    return out


# --------------------------------------------------------------------------- tables


def _walk(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _walk(v)
    elif isinstance(x, list):
        for v in x:
            yield from _walk(v)
    else:
        yield x


@pytest.mark.parametrize("algo", sorted(C.ALGOS))
def test_yaml_tables_parse_to_numbers_and_resolve_for_every_env(algo):
    table = C.load_table(algo)
    assert "default" in table
    for value in _walk(table):
        if isinstance(value, str):  # a number PyYAML left as a string would be a bug
            with pytest.raises(ValueError):
                float(value)
    lr = table["default"]["learning_rate"]
    assert isinstance(lr, float) and 0 < lr < 0.01
    for env_id in ENV_IDS:
        cfg = C.resolve(algo, env_id)
        assert cfg["n_timesteps"] >= 10_000
        assert set(cfg) <= C.algo_keys(algo) | set(C.META_KEYS)


def test_overrides_reach_into_mappings_and_read_1e_minus_3_as_a_float():
    o = C.parse_overrides(
        [
            "learning_rate=1e-3",
            "policy_kwargs.net_arch=[16, 16]",
            "env_kwargs.episode_seconds=2",
            "normalize=false",
        ]
    )
    assert o["learning_rate"] == 1e-3 and isinstance(o["learning_rate"], float)
    cfg = C.resolve("ppo", ARM, o)
    assert cfg["policy_kwargs"]["net_arch"] == [16, 16]
    assert cfg["policy_kwargs"]["log_std_init"] == -1.0  # the rest of the mapping stays
    assert cfg["env_kwargs"] == {"episode_seconds": 2}
    assert cfg["normalize"] is False and C.normalize_kwargs(cfg) is None


@pytest.mark.parametrize(
    "override, match",
    [
        ({"not_a_key": 1}, "unknown ppo hyperparameter"),
        ({"learning_rate": -1.0}, "learning_rate"),
        ({"learning_rate": "fast"}, "learning_rate"),
        ({"n_steps": "abc"}, "n_steps"),
        ({"gamma": 1.5}, "gamma"),
        ({"batch_size": 100}, "multiple of batch_size"),
        ({"normalize": {"norm_everything": True}}, "normalize"),
        ({"policy_kwargs.activation_fn": "sigmoid"}, "activation_fn"),
        ({"noise_type": "normal"}, "off-policy"),
        ({"residual_scale": 2.0}, "residual_scale"),
        ({"n_timesteps": 0}, "n_timesteps"),
        ({"seed.x": 1}, "dotted"),
        ({"initial_action": "hover"}, "initial_action"),
    ],
)
def test_bad_hyperparameters_are_refused_by_name(override, match):
    with pytest.raises(C.ConfigError, match=match):
        C.resolve("ppo", ARM, override)


def test_a_linear_schedule_string_becomes_a_linear_schedule():
    kw = C.algo_kwargs("ppo", C.resolve("ppo", ARM, {"learning_rate": "lin_1.0e-3"}), 2)
    lr = kw["learning_rate"]
    assert lr(1.0) == pytest.approx(1e-3) and lr(0.25) == pytest.approx(2.5e-4) and lr(0.0) == 0.0


# --------------------------------------------------------------------------- action map


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_action_map_is_affine_onto_the_box(env_id):
    env = gym.make(env_id)
    amap = ActionMap(env)
    space = env.unwrapped.action_space
    k = space.shape[0]
    assert np.array_equal(amap(None, np.ones(k))[0], space.high)
    assert np.array_equal(amap(None, -np.ones(k))[0], space.low)
    assert np.allclose(
        amap(None, np.zeros(k))[0], 0.5 * (space.low + space.high), rtol=0, atol=1e-12
    )
    assert np.array_equal(amap(None, 7 * np.ones(k))[0], space.high)  # clipped to [-1, 1] first


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_learner_env_equals_the_plain_env_driven_through_the_map(env_id):
    """The wrapper changes only the action's units: the same learner actions give
    bit-identical observations and rewards on the wrapped and the plain env."""
    wrapped, plain = LearnerAction(gym.make(env_id)), gym.make(env_id)
    rng = np.random.default_rng(1)
    o1, _ = wrapped.reset(seed=5)
    o2, _ = plain.reset(seed=5)
    amap = ActionMap(plain)
    for _ in range(30):
        a = rng.uniform(-1, 1, wrapped.action_space.shape)
        o1, r1, *_ = wrapped.step(a)
        o2, r2, *_ = plain.step(amap(o2, a)[0])
        assert np.array_equal(o1, o2) and r1 == r2


@pytest.mark.parametrize("env_id, ctrl", [(ARM, "nullspace-pi"), (FJR, "motor-pd"), (QUAD, "se3")])
def test_residual_with_zero_agent_action_is_the_controller_itself(env_id, ctrl):
    """u = u_ctrl(obs) + s h a: with a = 0 the residual env reproduces the analytic
    controller's closed loop bit for bit (stateful controllers included)."""
    wrapped = LearnerAction(gym.make(env_id), residual=ctrl, residual_scale=0.3)
    plain = gym.make(env_id)
    policy = controllers.make(ctrl, plain)
    o1, _ = wrapped.reset(seed=2)
    o2, _ = plain.reset(seed=2)
    state, start = None, True
    for _ in range(50):
        o1, r1, *_ = wrapped.step(np.zeros(wrapped.action_space.shape))
        u, state = policy.predict(o2, state=state, episode_start=np.array([start]))
        start = False
        o2, r2, *_ = plain.step(u)
        assert np.array_equal(o1, o2) and r1 == r2
    # and a nonzero action moves the action by s * h * a, clipped to the box
    amap = wrapped.map
    a = np.full(wrapped.action_space.shape, 0.5)
    u0, _ = amap(o1, np.zeros_like(a))
    u1, _ = amap(o1, a)
    expect = np.clip(u0 + 0.3 * amap.half * a, amap.low, amap.high)
    assert np.allclose(u1, expect, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- training

EXPECTED_FILES = [
    "config.yaml",
    "model.zip",
    "vecnormalize.pkl",
    "monitor/0.monitor.csv",
    "logs/part0/progress.csv",
    "checkpoints/latest.json",
    "eval/eval.json",
    "eval/eval_returns.png",
    "eval/eval_rollout.png",
]


def _monitor_episodes(run):
    rows = []
    for f in sorted((run / "monitor").glob("*.monitor.csv")):
        lines = f.read_text().splitlines()[1:]  # first line: json header
        rows += list(csv.DictReader(lines))
    return rows


def _complete_run(trained_run, algo):
    """(run, record, steps): the arm run evaluated at its end; trained once a
    session (``trained_run``, conftest.py), the PPO one shared by the tests
    that need any trained arm agent."""
    steps = 1024 if C.base_algo(algo) == "ppo" else 600
    run, record = trained_run(
        T.train, ARM, algo, timesteps=steps, seed=3, overrides=tiny(algo, **QUICK_EVAL)
    )
    return run, record, steps


def _other_env_run(trained_run, env_id, algo):
    """(run, record, steps) on FJR or QUAD, not evaluated; trained once a session."""
    steps = 1024 if C.base_algo(algo) == "ppo" else 500
    run, record = trained_run(
        T.train, env_id, algo, timesteps=steps, evaluate_at_end=False, overrides=tiny(algo)
    )
    return run, record, steps


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(C.ALGOS))
def test_each_algo_trains_into_a_complete_run_directory(trained_run, algo):
    run, record, steps = _complete_run(trained_run, algo)
    for name in EXPECTED_FILES:
        assert (run / name).is_file() and (run / name).stat().st_size > 0, name
    assert list((run / "logs/part0").glob("events.out.tfevents.*")), "no TensorBoard events"
    latest = json.loads((run / "checkpoints/latest.json").read_text())
    assert latest["step"] == record["num_timesteps"] == steps
    assert (run / "checkpoints" / latest["model"]).is_file()
    if C.is_off_policy(algo):
        assert (run / "checkpoints" / latest["replay_buffer"]).is_file()
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["status"] == "done" and saved["num_timesteps"] == steps
    assert saved["hyperparams"]["env_kwargs"] == {"episode_seconds": 1.0}
    # 100-step training episodes: the monitors hold every finished one
    n_envs = saved["hyperparams"]["n_envs"]
    eps = _monitor_episodes(run)
    assert len(eps) == n_envs * (steps // n_envs // 100) and all(int(e["l"]) == 100 for e in eps)
    result = json.loads((run / "eval/eval.json").read_text())
    assert list(result["policies"]) == [f"sb3:{run}", "ctrl:joint-damping", "zero"]
    assert result["episodes"] == 1 and result["seed"] == 1000


#: the SB3 learners on both other envs, and one SBX learner of each kind on one
#: env each (the SBX learners share their code path: sbx_policy(), the same run
#: directory, no per-env table entry; each is trained on the arm above, and SBX
#: TD3 on the quadrotor in tests/test_learner.py)
OTHER_ENV_RUNS = [
    *((algo, env_id) for algo in ("ppo", "sac", "td3") for env_id in (FJR, QUAD)),
    ("sbx-ppo", FJR),
    ("sbx-tqc", QUAD),
]


@pytest.mark.slow
@pytest.mark.parametrize("algo, env_id", OTHER_ENV_RUNS)
def test_each_algo_trains_on_the_other_envs(trained_run, env_id, algo):
    run, record, steps = _other_env_run(trained_run, env_id, algo)
    assert record["num_timesteps"] == steps and record["status"] == "trained"
    env = gym.make(env_id)
    agent = load_agent(run, env)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        a, _ = agent.predict(obs)
        assert np.all(np.isfinite(a)) and env.action_space.contains(a)
        obs, *_ = env.step(a)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_initial_action_neutral_starts_the_quadrotor_policy_at_hover_thrust(tmp_path, algo):
    """initial_action: neutral makes the untrained policy's deterministic
    action the env's neutral_action() (the hover thrust m g / 4 on each
    rotor) for any observation, through the learner's action map; null
    (default) leaves SB3's initialisation, whose actions vary with the
    observation."""
    env = gym.make(QUAD)
    hover = env.unwrapped.params["m"] * 9.81 / 4
    np.testing.assert_allclose(env.unwrapped.neutral_action(), hover, rtol=1e-15)
    amap = ActionMap(env)
    obs = np.array([env.reset(seed=s)[0] for s in range(20)])
    for start in ("neutral", None):
        cfg = C.resolve(algo, QUAD, {**tiny(algo), "initial_action": start})
        model = T.build_model(QUAD, algo, cfg, 0, tmp_path / f"{algo}-{start}")
        a, _ = model.predict(model.get_env().normalize_obs(obs), deterministic=True)
        u = amap(obs, a)[0]
        if start == "neutral":  # float32 network: 1e-6 of the half-range (13.3 N)
            np.testing.assert_allclose(u, hover, atol=2e-5 * 13.3)
        else:
            assert np.ptp(u, axis=0).max() > 1e-3
        model.get_env().close()


@pytest.mark.slow
def test_loaded_agent_predicts_exactly_what_the_trained_model_did(tmp_path):
    """In-memory model + its VecNormalize vs load_agent(run_dir): identical
    deterministic actions on 200 observations (normalisation frozen on load)."""
    cfg = C.resolve("ppo", FJR, tiny("ppo"))
    model = T.build_model(FJR, "ppo", cfg, 0, tmp_path)
    model.learn(1024)
    callbacks.save_final(model, tmp_path)
    rundir.write_record(
        tmp_path, {"env_id": FJR, "algo": "ppo", "residual": None, "hyperparams": cfg}
    )
    venv = model.get_env()
    env = gym.make(FJR)
    agent = load_agent(tmp_path, env)
    amap = ActionMap(env)
    rng = np.random.default_rng(0)
    obs = np.array([env.reset(seed=int(s))[0] for s in rng.integers(0, 10**6, 200)])
    a_mem, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    expect = amap(obs, a_mem)[0]
    got, _ = agent.predict(obs)
    assert np.array_equal(got, expect)
    # one at a time: float32 rounding of a batched vs a single matmul only
    # (a few ulp of 1 in learner units, scaled by the half-range)
    single = np.array([agent.predict(o)[0] for o in obs[:20]])
    assert np.all(np.abs(single - expect[:20]) <= 1e-6 * amap.half)
    # the normalisation is really used: without it the actions differ
    a_raw, _ = model.predict(obs, deterministic=True)
    assert not np.allclose(amap(obs, a_raw)[0], got)


def _progress_rows(run, part):
    with open(run / "logs" / f"part{part}" / "progress.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_killed_run_keeps_a_checkpoint_and_resume_continues_steps_and_schedule(tmp_path, capsys):
    """SIGKILL mid-run: the newest checkpoint loads; --resume continues the step
    count, appends to the monitors and keeps the linear learning-rate schedule
    on the run's total budget (lr = 1e-3 (1 - t / T) at every update)."""
    run = tmp_path / "run"
    total = 2048
    proc = subprocess.Popen(
        [
            sys.executable,
            str(REPO / "train.py"),
            "train",
            "--env",
            FJR,
            "--algo",
            "ppo",
            "--timesteps",
            str(total),
            "--run-dir",
            str(run),
            "--no-progress",
            "--set",
            "checkpoint_freq=512",
            "--set",
            "learning_rate=lin_1.0e-3",
            *[f"--set={k}={json.dumps(v)}" for k, v in tiny("ppo", **QUICK_EVAL).items()],
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    latest = run / "checkpoints" / "latest.json"
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None:
        if latest.exists() and json.loads(latest.read_text())["step"] >= 512:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    killed = json.loads(latest.read_text())
    killed_at = killed["step"]
    assert 512 <= killed_at < total
    # the training time up to the checkpoint is in it (the record, never
    # updated by the killed process, still says 0)
    assert killed["train_seconds"] > 0
    assert yaml.safe_load((run / "config.yaml").read_text())["train_seconds"] == 0.0
    # a long first session, as a sweep trial killed after an hour would have had
    latest.write_text(json.dumps(dict(killed, train_seconds=1000.0)))
    assert not (run / "model.zip").exists()  # never finished: the checkpoint is what is left
    agent = load_agent(run, gym.make(FJR))  # usable as it is
    assert np.all(np.isfinite(agent.predict(gym.make(FJR).reset(seed=0)[0])[0]))
    episodes_before = len(_monitor_episodes(run))

    assert cli.main(["train", "--resume", str(run), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert f"from step {killed_at} of {total}" in out
    record = yaml.safe_load((run / "config.yaml").read_text())
    assert record["num_timesteps"] == total and record["status"] == "done"
    # both sessions counted: "(..., A this session, B in total)", B - A = the
    # killed session's time, which the checkpoint said was 1000 s (set below)
    m = re.search(r"(?:(\d+) min )?(\d+) s this session, (?:(\d+) min )?(\d+) s in total", out)
    this, whole = (int(m[1] or 0) * 60 + int(m[2])), (int(m[3] or 0) * 60 + int(m[4]))
    assert abs((whole - this) - 1000.0) <= 1.0, out
    assert record["train_seconds"] == pytest.approx(whole, abs=0.5)
    assert len(_monitor_episodes(run)) > episodes_before  # appended, not overwritten
    rows = _progress_rows(run, 1)
    assert int(float(rows[0]["time/total_timesteps"])) > killed_at
    rows = [r for r in rows if r.get("train/learning_rate")]  # rows of an update
    assert len(rows) >= 2
    rollout = TINY["ppo"]["n_steps"] * 4  # n_envs = 4
    for row in rows:
        # a row holds the time of this rollout and the rate of the previous update,
        # made at step t - rollout with progress remaining 1 - (t - rollout) / total
        t = float(row["time/total_timesteps"])
        expect = 1e-3 * (1 - (t - rollout) / total)
        assert float(row["train/learning_rate"]) == pytest.approx(expect, rel=1e-6)


@pytest.mark.slow
def test_sigterm_saves_and_exits_130_then_resume_finishes(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            str(REPO / "train.py"),
            "train",
            "--env",
            ARM,
            "--algo",
            "sac",
            "--timesteps",
            "100000",
            "--run-dir",
            str(run),
            "--no-progress",
            *[f"--set={k}={json.dumps(v)}" for k, v in tiny("sac", **QUICK_EVAL).items()],
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    monitor = run / "monitor" / "0.monitor.csv"
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None:
        if monitor.exists() and len(monitor.read_text().splitlines()) >= 5:  # 3 episodes
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err and len(err.strip().splitlines()) == 1
    record = yaml.safe_load((run / "config.yaml").read_text())
    assert record["status"] == "interrupted"
    step = record["num_timesteps"]
    latest = json.loads((run / "checkpoints/latest.json").read_text())
    # 3 episodes of 100 steps were seen ended: the Monitor writes the third
    # row inside the 300th env.step, and SB3 counts that step (and stores its
    # transition) only after env.step returns, so a signal landing in between
    # leaves 299 counted steps (seen once under load); the buffer check below
    # holds either way
    assert latest["step"] == step >= 299 and (run / "model.zip").is_file()
    with open(run / "checkpoints" / latest["replay_buffer"], "rb") as fh:
        assert pickle.load(fh).size() == step  # every transition kept
    assert (
        cli.main(
            [
                "train",
                "--resume",
                str(run),
                "--timesteps",
                str(step + 200),
                "--no-progress",
                "--threads",
                "1",
            ]
        )
        == 0
    )
    assert yaml.safe_load((run / "config.yaml").read_text())["num_timesteps"] == step + 200


@pytest.mark.slow
def test_eval_mixes_agents_controllers_and_zero_on_the_same_seeds(tmp_path, trained_run):
    run, _, _ = _other_env_run(trained_run, QUAD, "ppo")  # any quadrotor agent
    out = tmp_path / "eval"
    code = cli.main(
        [
            "eval",
            "--env",
            QUAD,
            "--policy",
            f"sb3:{run}",
            "--policy",
            "ctrl:se3",
            "--set",
            "se3.k_x=50.0",
            "--policy",
            "zero",
            "--episodes",
            "3",
            "--seed",
            "7",
            "--env-kw",
            "episode_seconds=3.0",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    result = json.loads((out / "eval.json").read_text())
    env = gym.make(QUAD, episode_seconds=3.0)
    expect = [hashlib.sha256(env.reset(seed=7 + i)[0].tobytes()).hexdigest() for i in range(3)]
    hashes = result["initial_obs_sha256"]
    assert list(hashes) == [f"sb3:{run}", "ctrl:se3", "zero"]
    assert all(h == expect for h in hashes.values())
    assert result["policies"]["zero"]["mean"]["success"] == 0.0  # it falls
    assert result["policies"]["ctrl:se3"]["mean"]["success"] == 1.0


@pytest.mark.slow  # renders and encodes two videos
def test_eval_video_writes_one_mp4_per_policy(tmp_path):
    out = tmp_path / "eval"
    code = cli.main(
        [
            "eval",
            "--env",
            FJR,
            "--policy",
            "motor-pd",
            "--policy",
            "zero",
            "--episodes",
            "1",
            "--env-kw",
            "episode_seconds=0.2",
            "--out",
            str(out),
            "--video",
        ]
    )
    assert code == 0
    for name in ("motor-pd", "zero"):
        data = (out / "videos" / f"{name}-episode-0.mp4").read_bytes()
        assert data[4:8] == b"ftyp" and len(data) > 1000  # an MP4 container with frames


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_evaluation_progress_comes_every_few_episodes_and_while_a_video_records(tmp_path):
    """evaluate(progress_every=k): a line after every k-th episode of each
    policy and its last; a video says how far its frames are, then that it
    encodes them (an MP4 of 5 agent steps: quick)."""
    from ctrlgym.baselines.evaluation.evaluate import evaluate

    said = []
    kw = {"episode_seconds": 0.05}
    evaluate(ARM, ["zero"], 7, 0, env_kwargs=kw, progress=said.append, progress_every=5)
    assert [m.split(" return ")[0] for m in said] == ["zero: episode 5/7", "zero: episode 7/7"]
    said.clear()
    evaluate(ARM, ["zero"], 1, 0, env_kwargs=kw, out_dir=tmp_path, progress=said.append, video=True)
    frames = [m for m in said if "video frame" in m]
    assert frames == [f"zero: video frame {k}/5" for k in range(1, 6)], said
    assert said[-1] == "zero: encoding 6 frames"
    assert (tmp_path / "videos" / "zero-episode-0.mp4").stat().st_size > 1000


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_the_end_of_training_evaluation_reports_progress_and_the_budget_is_said_once(
    tmp_path, capsys
):
    """With progress on, the evaluation after training prints a line every
    EVAL_PROGRESS_EVERY episodes of each policy (stderr, as the training's
    lines); ``say_budget=False`` (the default job, whose header states the
    rounded budget) leaves out train's own budget line."""
    logs = []
    T.train(
        ARM,
        "ppo",
        timesteps=500,  # 4 x 128 per rollout: rounded up to 512
        run_dir=tmp_path / "run",
        overrides=tiny("ppo", eval_episodes=6, eval_env_kwargs={"episode_seconds": 0.05}),
        progress=True,
        log=logs.append,
        say_budget=False,
    )
    assert not any("requested" in m for m in logs), logs
    err = [l.strip() for l in capsys.readouterr().err.splitlines()]
    evals = [l for l in err if l.startswith("evaluating ")]
    counts = [re.search(r"episode (\d+)/6", l).group(1) for l in evals]
    assert counts == ["5", "6"] * 3, evals  # the agent, joint-damping, zero
    assert evals[0].startswith(f"evaluating sb3:{tmp_path / 'run'}: episode 5/6")


@pytest.mark.slow
def test_default_job_trains_evaluates_and_names_its_run_dir(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(
        training_command.DEFAULT_JOB, "overrides", {**tiny("ppo", **QUICK_EVAL), "n_timesteps": 512}
    )
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    assert "| ctrl:joint-damping |" in out and "| zero |" in out and "| sb3:runs/" in out
    line = next(l for l in out.splitlines() if l.startswith("run directory: "))
    run = Path(line.split(": ", 1)[1])
    assert (run / "model.zip").is_file() and run.parent == (tmp_path / "runs").resolve()


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "argv, match",
    [
        (["train", "--env", "ctrlgym/Nope-v0"], "unknown env"),
        (["train", "--algo", "dqn"], "unknown algo"),
        (["train", "--set", "colour=blue"], "unknown ppo hyperparameter"),
        (["train", "--set", "learning_rate=-3"], "learning_rate"),
        (["train", "--set", "n_steps"], "key=value"),
        (["train", "--set", "env_kwargs.n_links=0"], "n_links"),
        (["train", "--threads", "0"], "--threads"),
        (["train", "--device", "cuda:7"], "cuda"),
        (["train", "--residual", "se3"], "residual"),
        (["train", "--resume", "/nonexistent/run"], "not a run directory"),
        (["eval", "--policy", "sb3:/nonexistent/run"], "not a run directory"),
    ],
)
def test_config_errors_are_one_line_and_exit_2(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and match in err[0], err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").rglob("config.yaml"))


@pytest.mark.slow
def test_an_existing_run_is_never_overwritten(tmp_path, capsys, trained_run):
    run = tmp_path / "run"
    shutil.copytree(_complete_run(trained_run, "ppo")[0], run)  # a copy of a shared run
    before = (run / "model.zip").read_bytes()
    assert cli.main(["train", "--run-dir", str(run)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert (run / "model.zip").read_bytes() == before


@pytest.mark.slow  # a fresh interpreter importing torch and SB3
def test_config_error_from_the_command_line_has_no_traceback():
    r = _cli("train", "--algo", "ppo", "--set", "gamma=2")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["error: gamma must be a number in (0, 1], got 2"]
    assert "Traceback" not in r.stderr + r.stdout


@pytest.mark.slow
def test_an_agent_keeps_its_training_action_map_on_another_env(tmp_path):
    """Trained with tau_max = 20 N m, evaluated on the default env (50 N m): the
    agent's a = 1 still means 20 N m, as in training, not 50."""
    run = tmp_path / "run"
    T.train(
        FJR,
        "ppo",
        timesteps=256,
        run_dir=run,
        progress=False,
        evaluate_at_end=False,
        overrides=tiny("ppo", **{"env_kwargs.tau_max": 20.0}),
        log=lambda m: None,
    )
    env = gym.make(FJR)
    agent = load_agent(run, env)
    assert np.array_equal(agent.map.high, [20.0, 20.0]) and np.array_equal(
        agent.map.low, [-20.0, -20.0]
    )
    assert env.unwrapped.action_space.high[0] == 50.0
    obs = np.array([env.reset(seed=s)[0] for s in range(50)])
    a_model, _ = agent.model.predict(agent.normalizer.normalize_obs(obs), deterministic=True)
    u, _ = agent.predict(obs)
    assert np.allclose(u, 20.0 * np.clip(a_model.astype(float), -1, 1), rtol=0, atol=1e-12)


@pytest.mark.slow
def test_sb3_evaluate_policy_accepts_a_loaded_agent(trained_run):
    """SB3's evaluate_policy takes every policy, trained agents too;
    on a 1-env VecEnv it gives the return our own evaluation gives."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ctrlgym.baselines.evaluation.evaluate import evaluate

    run, _, _ = _complete_run(trained_run, "ppo")  # any arm agent
    venv = DummyVecEnv([lambda: Monitor(gym.make(ARM, episode_seconds=1.0))])
    venv.seed(11)
    agent = load_agent(run, venv.envs[0])
    mean, _ = evaluate_policy(agent, venv, n_eval_episodes=1, deterministic=True)
    ours = evaluate(ARM, [f"sb3:{run}"], episodes=1, seed=11, env_kwargs={"episode_seconds": 1.0})
    assert math.isfinite(mean)
    assert mean == pytest.approx(ours["policies"][f"sb3:{run}"]["mean"]["return"], rel=1e-5)


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_select_best_keeps_the_best_validation_policy_and_a_zero_residual_starts_as_its_base(
    tmp_path,
):
    """select_best: the policy is scored at the start, at every checkpoint
    and at the end on the same seeded validation episodes, and model.zip is
    the best one's. With initial_action: neutral a residual agent starts with
    an exactly zero correction, so its start score is the controller's own
    return on those episodes (to rounding of the sum), and the selected agent
    scores at least that."""
    from ctrlgym.baselines.rl import select

    kw = {**tiny("ppo"), **QUICK_EVAL, "n_envs": 1, "select_best": True}
    kw.update({"initial_action": "neutral", "validation_episodes": 3, "checkpoint_freq": 256})
    logs = []
    T.train(
        FJR,
        "ppo",
        timesteps=768,
        overrides=kw,
        run_dir=tmp_path,
        residual="motor-pd",
        progress=False,
        evaluate_at_end=False,
        log=logs.append,
    )
    best = select.read_best(tmp_path)
    steps = [h["step"] for h in best["history"]]
    assert steps == [0, 256, 512, 768]
    # the start policy is motor-pd: its validation return, recomputed directly
    env = gym.make(FJR, episode_seconds=1.0)
    pd = controllers.make("motor-pd", env)
    direct = []
    for s in range(select.VALIDATION_SEED, select.VALIDATION_SEED + 3):
        obs, _ = env.reset(seed=s)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(pd.predict(obs)[0])
            total += r
            done = term or trunc
        direct.append(total)
    assert best["history"][0]["mean_return"] == pytest.approx(np.mean(direct), rel=1e-12)
    top = max(best["history"], key=lambda h: h["mean_return"])
    assert best["best"]["step"] == top["step"]
    assert best["best"]["mean_return"] >= best["history"][0]["mean_return"]
    record = rundir.read_record(tmp_path)
    assert record["selected"]["step"] == top["step"]
    assert any("selected the policy of step" in m for m in logs)
    # model.zip is the selected policy: scoring it again gives its validation score
    agent = load_agent(tmp_path, gym.make(FJR, episode_seconds=1.0))
    again = []
    for s in range(select.VALIDATION_SEED, select.VALIDATION_SEED + 3):
        obs, _ = agent.env.reset(seed=s)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = agent.env.step(agent.predict(obs)[0])
            total += r
            done = term or trunc
        again.append(total)
    assert np.mean(again) == pytest.approx(top["mean_return"], rel=1e-9)


class _CountingModel:
    """Saves its step as the model file (BestOnValidation's view of a model)."""

    num_timesteps = 0

    def save(self, path):
        Path(path).write_text(str(self.num_timesteps))

    def get_vec_normalize_env(self):
        return None


def _scored(tmp_path, monkeypatch, episodes, select_on="return"):
    """Score steps 0, 10, 20 with the given (returns, successes) in turn."""
    from ctrlgym.baselines.rl import select

    it = iter(episodes)
    monkeypatch.setattr(select, "validation_episodes", lambda model, env, seeds: next(it))
    cb = select.BestOnValidation(tmp_path, env=None, every=10, episodes=2, select_on=select_on)
    cb.model = _CountingModel()
    for step in (0, 10, 20):
        cb.model.num_timesteps = step
        cb._score()
    return select.install_best(tmp_path)


#: (returns, successes) of the validations at steps 0, 10 and 20
SCORES = [
    ([-3.0, -3.0], [True, True]),
    ([-1.0, -1.0], [False, False]),
    ([-2.0, -2.0], [True, False]),
]


def test_best_on_validation_keeps_the_best_score_not_the_last(tmp_path, monkeypatch):
    """Mean returns -3, -1, -2 at steps 0, 10, 20: the kept policy is step
    10's, and install_best reports it against the final one."""
    sel = _scored(
        tmp_path,
        monkeypatch,
        SCORES,
    )
    assert (tmp_path / "best" / "model.zip").read_text() == "10"
    assert (sel["step"], sel["validation_return"], sel["validation_success"]) == (10, -1.0, 0.0)
    assert (sel["final_step"], sel["final_validation_return"]) == (20, -2.0)
    assert sel["select_on"] == "return"
    assert (tmp_path / "model.zip").read_text() == "10"


def test_selection_on_success_keeps_the_most_successful_policy_ties_by_return(
    tmp_path, monkeypatch
):
    """The same scores with select_on=success: step 0 succeeds in 2 of 2
    episodes (return -3), steps 10 and 20 in 0 and 1 of 2, so step 0 is
    kept; among equal success rates the higher return wins."""
    sel = _scored(
        tmp_path,
        monkeypatch,
        SCORES,
        select_on="success",
    )
    assert (sel["step"], sel["validation_success"], sel["select_on"]) == (0, 1.0, "success")
    assert (tmp_path / "model.zip").read_text() == "0"
    # a tie in success is broken by the return
    sel = _scored(
        tmp_path / "tie",
        monkeypatch,
        [
            ([-3.0, -3.0], [True, False]),
            ([-1.0, -1.0], [False, True]),
            ([-2.0, -2.0], [True, False]),
        ],
        select_on="success",
    )
    assert (sel["step"], sel["validation_return"], sel["validation_success"]) == (10, -1.0, 0.5)


def test_select_on_refuses_an_unknown_ranking():
    from ctrlgym.baselines.rl import select

    with pytest.raises(ValueError, match="select_on must be one of .*'median'"):
        select.BestOnValidation(Path("."), env=None, every=10, episodes=1, select_on="median")

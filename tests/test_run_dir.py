"""A run directory is self-describing (``env_spec.json``: SB3's own loading
scores what ``train.py eval`` scores), damaged checkpoints fall back or fail
with one clear error, and progress counts against the rounded step budget.

Budgets are tiny (~1k env steps), as in ``test_rl.py``.
"""

from __future__ import annotations

import importlib
import json
import re
import shutil

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.envs.registration import EnvSpec

import ctrlgym
from ctrlgym import ENV_IDS
from ctrlgym.baselines import cli
from ctrlgym.baselines.rl import callbacks, rundir
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl import train as T
from ctrlgym.baselines.rl.agent import LearnerAction, load_agent, train_env_spec

ARM, FJR, QUAD = list(ENV_IDS)[:3]  # the arm, the FJR, the quadrotor

# the same settings as test_rl.py's _complete_run("ppo"): trained_run shares that run
TINY_PPO = {
    "n_steps": 128,
    "batch_size": 128,
    "n_epochs": 2,
    "policy_kwargs.net_arch": [32, 32],
    "env_kwargs.episode_seconds": 1.0,
    "eval_episodes": 1,
    "eval_env_kwargs": {"episode_seconds": 1.0},
}


def _arm_run(trained_run):
    run, _ = trained_run(T.train, ARM, "ppo", timesteps=1024, seed=3, overrides=dict(TINY_PPO))
    return run


# --------------------------------------------------------------------------- env_spec.json


@pytest.mark.parametrize("env_id, residual", [(FJR, "motor-pd"), (QUAD, None)])
def test_the_saved_env_spec_rebuilds_the_learner_env_bit_for_bit(env_id, residual):
    """EnvSpec -> JSON -> EnvSpec -> gym.make: the action map is an importable
    gymnasium.Wrapper with JSON keywords, and the rebuilt env steps exactly as
    the training wrapper does."""
    spec = train_env_spec(env_id, {"episode_seconds": 1.0}, residual, 0.3, {})
    (wspec,) = spec.additional_wrappers
    module, name = wspec.entry_point.split(":")
    cls = getattr(importlib.import_module(module), name)
    assert issubclass(cls, gym.Wrapper) and cls is LearnerAction
    assert (
        json.loads(json.dumps(wspec.kwargs))
        == wspec.kwargs
        == {
            "residual": residual,
            "residual_scale": 0.3,
            "residual_gains": {},
            "interface": "direct",
        }
    )
    rebuilt = gym.make(EnvSpec.from_json(spec.to_json()))
    direct = LearnerAction(gym.make(env_id, episode_seconds=1.0), residual, 0.3)
    assert rebuilt.action_space == direct.action_space
    o1, _ = rebuilt.reset(seed=4)
    o2, _ = direct.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, direct.action_space.shape)
        o1, r1, t1, tr1, _ = rebuilt.step(a)
        o2, r2, t2, tr2, _ = direct.step(a)
        assert np.array_equal(o1, o2) and r1 == r2 and (t1, tr1) == (t2, tr2)


@pytest.mark.slow
def test_sb3_loading_through_the_env_spec_scores_exactly_like_train_py_eval(trained_run, tmp_path):
    """The README's snippet: gym.make(EnvSpec.from_json(...)), VecNormalize.load
    (frozen), PPO.load and evaluate_policy, one episode per seed (evaluate_policy
    does not seed; venv.seed(s) seeds the next reset), against ``train.py eval``
    on the same seeds.

    SB3's DummyVecEnv stores each reward as float32 (``buf_rews``), so its
    return is eval's episode with every reward rounded to float32: equal to
    1e-9 to the float32-rounded sum of eval's own per-step rewards (the same
    trajectory), and to eval's float64 returns within that rounding (~1e-7
    here). The naive gym.make(ID) without the action map scores differently."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from ctrlgym.baselines.rollout import rollout

    run = _arm_run(trained_run)
    seeds = [1000, 1001, 1002]
    out = tmp_path / "eval"
    argv = ["eval", "--env", ARM, "--policy", f"sb3:{run}", "--episodes", str(len(seeds))]
    argv += ["--seed", "1000", "--env-kw", "episode_seconds=1.0", "--out", str(out)]
    assert cli.main(argv) == 0
    ours = json.loads((out / "eval.json").read_text())["policies"][f"sb3:{run}"]
    ours_eps = [e["return"] for e in ours["episodes"]]
    # eval's per-step rewards: the same rollout eval ran (its return to the bit)
    env = gym.make(ARM, episode_seconds=1.0)
    agent = load_agent(run, env)
    steps = [rollout(env, agent, seed=s).rewards for s in seeds]
    assert [float(sum(r.tolist())) for r in steps] == ours_eps
    as_float32 = [float(sum(r.astype(np.float32).astype(float).tolist())) for r in steps]

    def sb3_returns(make_env):
        env = make_env()
        venv = VecNormalize.load(str(run / "vecnormalize.pkl"), DummyVecEnv([lambda: env]))
        venv.training, venv.norm_reward = False, False
        model = PPO.load(run / "model.zip", device="cpu")
        rets = []
        for s in seeds:
            venv.seed(s)
            mean, _ = evaluate_policy(model, venv, n_eval_episodes=1, deterministic=True)
            rets.append(mean)
        return rets

    spec = EnvSpec.from_json((run / "env_spec.json").read_text())
    got = sb3_returns(lambda: gym.make(spec))
    assert np.allclose(got, as_float32, rtol=0, atol=1e-9), (got, as_float32)
    assert abs(np.mean(got) - np.mean(as_float32)) <= 1e-9
    assert abs(np.mean(got) - ours["mean"]["return"]) <= 1e-6  # float32 rewards only
    # the usual SB3 way without the spec: actions in [-1, 1] taken as N m
    naive = sb3_returns(lambda: gym.make(ARM, episode_seconds=1.0))
    assert not np.allclose(naive, ours_eps, rtol=0, atol=1e-3)


@pytest.mark.slow
def test_ctrlgym_load_agent_builds_its_env_from_the_spec(trained_run, tmp_path):
    run = _arm_run(trained_run)
    agent = ctrlgym.load_agent(run)  # no env: the training env of env_spec.json
    env = agent.env
    assert env.spec.kwargs == {"episode_seconds": 1.0} and env.spec.additional_wrappers == ()
    assert not isinstance(env, LearnerAction) and env.action_space == env.unwrapped.action_space
    given = load_agent(run, gym.make(ARM, episode_seconds=1.0))
    obs = np.array([env.reset(seed=s)[0] for s in range(20)])
    a1, _ = agent.predict(obs)
    a2, _ = given.predict(obs)
    assert np.array_equal(a1, a2) and np.all(np.abs(a1) <= 10.0)
    # a run made before env_spec.json: the env from config.yaml's env_kwargs
    old = tmp_path / "old"
    shutil.copytree(run, old)
    (old / "env_spec.json").unlink()
    agent = ctrlgym.load_agent(old)
    assert agent.env.spec.kwargs == {"episode_seconds": 1.0}
    assert np.array_equal(agent.predict(obs)[0], a1)


# --------------------------------------------------------------------------- damaged files


def _ckpt_run(trained_run, tmp_path):
    """A copy of a finished arm PPO run with checkpoints at steps 512 and 1024."""
    base, _ = trained_run(
        T.train,
        ARM,
        "ppo",
        timesteps=1024,
        evaluate_at_end=False,
        overrides={**TINY_PPO, "checkpoint_freq": 512},
    )
    run = tmp_path / "run"
    shutil.copytree(base, run)
    ck = run / "checkpoints"
    assert sorted(p.name for p in ck.glob("step_*.zip")) == ["step_1024.zip", "step_512.zip"]
    return run, ck


def _resume(run, **kw):
    logs, warns = [], []
    record = T.resume(
        run,
        timesteps=1536,
        progress=False,
        evaluate_at_end=False,
        log=logs.append,
        warn=warns.append,
        **kw,
    )
    return record, logs, warns


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["empty_vecnormalize", "truncated_zip"])
def test_a_damaged_newest_checkpoint_falls_back_to_the_previous_one(trained_run, tmp_path, damage):
    run, ck = _ckpt_run(trained_run, tmp_path)
    if damage == "empty_vecnormalize":
        bad = ck / "step_1024_vecnormalize.pkl"
        bad.write_bytes(b"")
    else:
        bad = ck / "step_1024.zip"
        data = bad.read_bytes()
        bad.write_bytes(data[: len(data) // 2])
    record, logs, warns = _resume(run)
    assert len(warns) == 1 and str(bad) in warns[0] and "falling back to step 512" in warns[0]
    assert ("empty file" in warns[0]) == (damage == "empty_vecnormalize")
    assert any("from step 512 of 1536" in m for m in logs), logs
    assert record["num_timesteps"] == 1536 and record["status"] == "trained"
    latest = json.loads((ck / "latest.json").read_text())
    assert latest["step"] == 1536 and (ck / latest["model"]).is_file()


@pytest.mark.slow
def test_an_empty_replay_buffer_pkl_falls_back_to_the_previous_sac_checkpoint(
    trained_run, tmp_path
):
    base, _ = trained_run(
        T.train,
        ARM,
        "sac",
        timesteps=600,
        evaluate_at_end=False,
        overrides={
            "learning_starts": 200,
            "batch_size": 64,
            "buffer_size": 2000,
            "policy_kwargs.net_arch": [32, 32],
            "env_kwargs.episode_seconds": 1.0,
            "checkpoint_freq": 300,
        },
    )
    run = tmp_path / "run"
    shutil.copytree(base, run)
    bad = run / "checkpoints" / "step_600_replay_buffer.pkl"
    bad.write_bytes(b"")  # was: EOFError out of train --resume
    logs, warns = [], []
    record = T.resume(
        run,
        timesteps=700,
        progress=False,
        evaluate_at_end=False,
        log=logs.append,
        warn=warns.append,
    )
    assert len(warns) == 1 and str(bad) in warns[0] and "empty file (EOFError" in warns[0]
    assert any("from step 300 of 700" in m for m in logs), logs
    assert record["num_timesteps"] == 700


@pytest.mark.slow
def test_a_garbage_latest_json_is_named_and_the_newest_intact_files_are_used(
    trained_run, tmp_path, capsys
):
    run, ck = _ckpt_run(trained_run, tmp_path)
    (ck / "latest.json").write_text('{"step": 10')
    # a reader of the run (no model.zip) gets one error naming the file
    moved = run / "model.zip.away"
    (run / "model.zip").rename(moved)
    with pytest.raises(C.ConfigError, match=re.escape(str(ck / "latest.json"))):
        load_agent(run, gym.make(ARM))
    moved.rename(run / "model.zip")
    (run / "env_spec.json").unlink()  # as in a run made before it was saved
    record, logs, warns = _resume(run)
    assert len(warns) == 1 and str(ck / "latest.json") in warns[0] and "not JSON" in warns[0]
    assert any("from step 1024 of 1536" in m for m in logs), logs
    assert record["num_timesteps"] == 1536
    assert EnvSpec.from_json((run / "env_spec.json").read_text()).kwargs == {"episode_seconds": 1.0}


@pytest.mark.slow
def test_all_checkpoints_damaged_is_one_error_line_exit_2_and_nothing_lost(
    trained_run, tmp_path, capsys
):
    run, ck = _ckpt_run(trained_run, tmp_path)
    (ck / "step_1024.zip").write_bytes(b"PK\x03\x04 not a zip")
    (ck / "step_512_vecnormalize.pkl").write_bytes(b"")
    before = {p.name: p.read_bytes() for p in [*ck.iterdir(), run / "model.zip"]}
    code = cli.main(["train", "--resume", str(run), "--timesteps", "1536", "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("warning: ") and str(ck / "step_1024.zip") in err[0]
    assert len(err) == 2 and err[1].startswith("error: "), err
    assert str(ck / "step_1024.zip") in err[1] and str(ck / "step_512_vecnormalize.pkl") in err[1]
    assert "Traceback" not in "\n".join(err)
    after = {p.name: p.read_bytes() for p in [*ck.iterdir(), run / "model.zip"]}
    assert after == before  # nothing deleted or rewritten
    assert yaml.safe_load((run / "config.yaml").read_text())["num_timesteps"] == 1024


def test_checkpoint_listing_skips_incomplete_and_newer_than_latest(tmp_path):
    """checkpoints(): latest.json's entry first, then older complete sets; a set
    missing its statistics and a step newer than latest.json are not offered."""
    ck = tmp_path / "checkpoints"
    ck.mkdir()
    for n in (256, 512, 768, 1024):
        (ck / f"step_{n}.zip").write_bytes(b"x")
        if n != 256:
            (ck / f"step_{n}_vecnormalize.pkl").write_bytes(b"x")
    entry = {"step": 768, "model": "step_768.zip", "vecnormalize": "step_768_vecnormalize.pkl"}
    (ck / "latest.json").write_text(json.dumps(entry))
    got = rundir.checkpoints(tmp_path, vecnormalize=True, replay_buffer=False)
    assert [e["step"] for e in got] == [768, 512]
    (ck / "latest.json").write_text("garbage")
    warns = []
    got = rundir.checkpoints(tmp_path, vecnormalize=True, replay_buffer=False, warn=warns.append)
    assert [e["step"] for e in got] == [1024, 768, 512] and "latest.json" in warns[0]


# --------------------------------------------------------------------------- progress


@pytest.mark.slow
def test_the_rounded_budget_is_stated_and_progress_never_passes_100_percent(tmp_path, capsys):
    logs = []
    record = T.train(
        ARM,
        "ppo",
        timesteps=700,
        run_dir=tmp_path / "run",
        progress=True,  # stderr is not a terminal under pytest: plain lines
        evaluate_at_end=False,
        overrides={k: v for k, v in TINY_PPO.items() if not k.startswith("eval")},
        log=logs.append,
    )
    assert "700 steps requested -> 1024 (whole rollouts of 4 x 128)" in logs
    assert record["num_timesteps"] == 1024
    lines = [l for l in capsys.readouterr().err.splitlines() if l.strip().startswith("step ")]
    assert lines, "no progress lines"
    parsed = [re.search(r"step (\d+)/(\d+) \((\d+) %\)", l).groups() for l in lines]
    assert all(int(tot) == 1024 and int(n) <= 1024 and int(p) <= 100 for n, tot, p in parsed)
    assert parsed[-1][0] == "1024" and parsed[-1][2] == "100"


@pytest.mark.slow
def test_the_terminal_bar_is_sb3s_and_ends_at_the_rounded_total(tmp_path, monkeypatch):
    cfg = C.resolve("ppo", ARM, {k: v for k, v in TINY_PPO.items() if not k.startswith("eval")})
    model = T.build_model(ARM, "ppo", cfg, 0, tmp_path)
    assert callbacks.step_budget(model, 700) == (1024, "whole rollouts of 4 x 128")
    model.num_timesteps = 100  # as after a resume from step 100
    assert callbacks.step_budget(model, 700)[0] == 100 + 2 * 512
    model.num_timesteps = 0
    monkeypatch.setattr("sys.stdout.isatty", lambda: True)
    cb = callbacks.Progress(1024)
    model.learn(700, callback=cb)
    assert cb.pbar is not None and type(cb.pbar).__module__ == "tqdm.rich"
    assert cb.pbar.n == cb.pbar.total == 1024 == model.num_timesteps


# --------------------------------------------------------------------------- failed runs

FLAKY = "ctrlgym-test/FlakyReset-v0"
# a tiny PPO on the test pendulum: 10-step episodes, a checkpoint every 64 steps
FLAKY_PPO = {
    "n_timesteps": 256,
    "n_envs": 1,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "policy_kwargs.net_arch": [8],
    "env_kwargs.episode_seconds": 0.1,
    "checkpoint_freq": 64,
    "eval_episodes": 1,
    "eval_env_kwargs": {"episode_seconds": 0.1},
}


def _flaky_env():
    """The test pendulum (tests/pendulum_plugin.py) whose reset raises once
    ``FlakyReset.resets_left`` resets (of all its instances) are used up
    (None: never), registered as FLAKY with the pendulum's policies."""
    import pendulum_plugin as P

    from ctrlgym import controllers
    from ctrlgym.controllers.base import ZeroPolicy

    class FlakyReset(P.PendulumEnv):
        env_id = FLAKY
        resets_left = None

        def reset(self, *, seed=None, options=None):
            cls = type(self)
            if cls.resets_left is not None:
                if cls.resets_left <= 0:
                    raise RuntimeError("reset broken on purpose")
                cls.resets_left -= 1
            return super().reset(seed=seed, options=options)

    if FLAKY not in gym.registry:
        gym.register(id=FLAKY, entry_point=FlakyReset)
        controllers.register(FLAKY, ZeroPolicy, P.PendulumPD, default="pd")
    return gym.registry[FLAKY].entry_point


def _flaky_train(run, **kwargs):
    return T.train(FLAKY, "ppo", run_dir=run, overrides=dict(FLAKY_PPO), progress=False, **kwargs)


def test_a_run_failing_at_a_reset_records_why_and_resumes_from_its_checkpoint(
    tmp_path, monkeypatch
):
    """The env raises at its 13th training reset (~step 120; checkpoints at
    64 and 128 steps): the record says failed, with the exception's type and
    message, where and at which step; the sweep's view is resumable; and
    ``resume`` continues from the newest checkpoint to a finished run."""
    from ctrlgym.baselines.rl import sweep as S

    cls = _flaky_env()
    monkeypatch.setattr(cls, "resets_left", 1 + 1 + 12)  # check_run, the first, 12 episodes
    run, logs = tmp_path / "run", []
    with pytest.raises(RuntimeError, match="reset broken on purpose") as exc:
        _flaky_train(run, log=logs.append)
    assert exc.value.failed_run == run
    record = rundir.read_record(run)
    assert record["status"] == "failed"
    error = record["error"]
    assert error["type"] == "RuntimeError" and error["message"] == "reset broken on purpose"
    assert error["during"] == "training" and 64 <= error["step"] < 256
    latest = rundir.latest_checkpoint(run)["step"]
    assert 64 <= latest <= error["step"]
    assert S.trial_state(run) == "checkpointed"

    monkeypatch.setattr(cls, "resets_left", None)
    logs.clear()
    record = T.resume(run, progress=False, log=logs.append)
    assert record["status"] == "done" and record["num_timesteps"] == 256
    assert "error" not in rundir.read_record(run)
    assert (
        f"resuming ppo on {FLAKY} from step {latest} of 256 (it failed during training at "
        f"step {error['step']}: RuntimeError: reset broken on purpose)" in logs
    ), logs


def test_a_run_that_failed_before_its_first_checkpoint_is_trained_again_on_resume(
    tmp_path, monkeypatch, capsys
):
    """From the command line: the failure is exit 1 with the traceback and
    how to continue; ``--resume`` of a run without any checkpoint (which
    ``train`` would refuse: the directory holds a run) starts it again from
    step 0 with its recorded configuration, saying so."""
    cls = _flaky_env()
    # two check_run resets (the command's and train()'s), the first, one episode
    monkeypatch.setattr(cls, "resets_left", 2 + 1 + 1)
    run = tmp_path / "run"
    argv = ["train", "--env", FLAKY, "--run-dir", str(run), "--no-progress"]
    for key, value in FLAKY_PPO.items():
        argv += ["--set", f"{key}={json.dumps(value)}"]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback (most recent call last):" in err  # where it failed
    record = rundir.read_record(run)
    assert record["status"] == "failed" and record["error"]["step"] < 64
    assert err[-1] == (
        f"error: training failed during training at step {record['error']['step']} "
        f"(RuntimeError: reset broken on purpose); {run}/config.yaml records it (status "
        f"failed); continue with: python train.py train --resume {run}"
    )
    assert rundir.latest_checkpoint(run) is None

    monkeypatch.setattr(cls, "resets_left", None)
    assert cli.main(["train", "--resume", str(run), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert f"{run} has no checkpoint (it failed during training at step " in out
    assert f"training ppo on {FLAKY} again from step 0 with its recorded configuration" in out
    record = rundir.read_record(run)
    assert record["status"] == "done" and record["num_timesteps"] == 256


def test_a_run_whose_evaluation_failed_is_finished_by_resume(tmp_path, monkeypatch):
    """Trained to its budget, then the evaluation fails (a full disk): the
    record says failed during the evaluation; ``resume`` trains nothing more
    and only saves and evaluates it. A finished run without checkpoints is
    refused, not trained again."""
    _flaky_env()
    evaluate_run = T.evaluate_run

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(T, "evaluate_run", full_disk)
    run = tmp_path / "run"
    with pytest.raises(OSError, match="No space left"):
        _flaky_train(run, log=lambda m: None)
    error = rundir.read_record(run)["error"]
    assert error == {
        "type": "OSError",
        "message": "[Errno 28] No space left on device",
        "during": "evaluation",
        "step": 256,
    }
    monkeypatch.setattr(T, "evaluate_run", evaluate_run)
    logs = []
    record = T.resume(run, progress=False, log=logs.append)
    assert record["status"] == "done" and record["num_timesteps"] == 256
    assert (run / "eval" / "eval.json").exists()
    shutil.rmtree(run / "checkpoints")  # a finished run is never trained over from step 0
    with pytest.raises(C.ConfigError, match="is done but has no checkpoint"):
        T.resume(run, timesteps=512, log=lambda m: None)
    assert any(
        m.startswith(f"finishing ppo on {FLAKY}: its training reached step 256") for m in logs
    )

"""Edges of the command line: input refused before any work starts, algorithm
names in any case, the default job's top-level options, and the ``ctrlgym``
console script / ``python -m ctrlgym.baselines`` entry points."""

import errno
import runpy
import shutil
import subprocess
import sys
import types
from importlib.metadata import entry_points
from pathlib import Path

import pytest
from conftest import REPO

import ctrlgym.baselines.rl
from ctrlgym.baselines import cli
from ctrlgym.baselines.commands import evaluation as eval_command
from ctrlgym.baselines.commands.common import budget_text
from ctrlgym.baselines.commands.training import DEFAULT_JOB
from ctrlgym.baselines.experiments import arm
from ctrlgym.baselines.rl.config import resolve
from ctrlgym.baselines.tools import soak, starts


class Started(Exception):
    """Raised by the stand-ins of the work the CLI must not reach."""


@pytest.fixture
def fake_train(monkeypatch):
    """``ctrlgym.baselines.rl.train`` replaced: records the call of ``train`` and
    raises :class:`Started` (so nothing trains); its checks accept everything."""
    calls = []

    def train(*args, **kwargs):
        calls.append((args, kwargs))
        raise Started

    fake = types.ModuleType("ctrlgym.baselines.rl.train")
    fake.train = train
    fake.set_threads = lambda threads: None
    fake.check_device = lambda device: device
    fake.check_run = lambda env_id, algo, cfg, residual=None: None
    monkeypatch.setitem(sys.modules, "ctrlgym.baselines.rl.train", fake)
    monkeypatch.setattr(ctrlgym.baselines.rl, "train", fake, raising=False)
    return calls


@pytest.fixture
def no_evaluate(monkeypatch):
    def evaluate(*args, **kwargs):
        raise Started

    monkeypatch.setattr(eval_command, "evaluate", evaluate)


def one_error_line(capsys, match: str) -> str:
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and match in err[0], err
    return captured.out


def unwritable_dirs(tmp_path):
    """Directories that cannot be made: under a regular file, a regular file,
    and (on Linux) one in /proc."""
    (tmp_path / "file").write_text("x")
    dirs = [tmp_path / "file" / "sub", tmp_path / "file"]
    if Path("/proc/self").is_dir():
        dirs.append(Path("/proc/forbidden"))
    return dirs


# --------------------------------------------------------------------------- item 1


def test_eval_out_that_cannot_be_written_is_refused_before_any_episode(
    tmp_path, capsys, no_evaluate
):
    for out in unwritable_dirs(tmp_path):
        assert cli.main(["eval", "--policy", "zero", "--out", str(out)]) == 2
        assert one_error_line(capsys, f"--out {out}: cannot create or write") == ""


def test_eval_out_is_created_and_probed_before_the_episodes(tmp_path, capsys, no_evaluate):
    out = tmp_path / "a" / "b"
    with pytest.raises(Started):
        cli.main(["eval", "--policy", "zero", "--out", str(out)])
    # created then, on the failure, removed again as it stayed empty
    assert not (tmp_path / "a").exists()


def test_train_run_dir_that_cannot_be_made_is_refused_before_the_header(
    tmp_path, capsys, fake_train
):
    for run_dir in unwritable_dirs(tmp_path):
        assert cli.main(["train", "--run-dir", str(run_dir), "--no-progress"]) == 2
        assert one_error_line(capsys, f"--run-dir {run_dir}: cannot create") == ""
    assert fake_train == []


def test_reproduce_out_that_cannot_be_written_is_refused_before_the_experiment(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.setattr(arm, "reproduce", lambda *a, **k: pytest.fail("the experiment ran"))
    for out in unwritable_dirs(tmp_path):
        assert cli.main(["reproduce", "arm", "--out", str(out)]) == 2
        assert one_error_line(capsys, f"--out {out}: cannot create or write") == ""


@pytest.mark.parametrize(
    "argv, match",
    [
        (
            ["eval", "--policy", "zero", "--seed", "-1"],
            "--seed must be an integer in [0, 4294967295], got -1",
        ),
        (["train", "--seed", "-1"], "--seed must be an integer in [0, 4294967295], got -1"),
        (["train", "--seed", str(2**32)], "--seed must be an integer in [0, 4294967295]"),
        (["--seed", "-1"], "--seed must be an integer in [0, 4294967295], got -1"),
        (
            ["soak", "--seed", "-1", "--steps", "100"],
            "--seed must be an integer in [0, 4294967295]",
        ),
        (["eval", "--policy", "zero", "--episodes", "0"], "episodes must be a positive integer"),
    ],
)
def test_bad_seeds_are_refused_before_any_work(
    argv, match, tmp_path, monkeypatch, capsys, fake_train, no_evaluate
):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(soak, "soak", lambda **kw: pytest.fail("soak ran"))
    assert cli.main(argv) == 2
    assert one_error_line(capsys, match) == ""
    assert fake_train == [] and not (tmp_path / "runs").exists()


BIG = str(2**32)
LAST = 2**32 - 1


@pytest.mark.parametrize(
    "argv, match",
    [
        (
            ["eval", "--policy", "zero", "--seed", BIG],
            f"--seed must be an integer in [0, {LAST}], got {BIG}",
        ),
        (["starts", "--seed", BIG], f"--seed must be an integer in [0, {LAST}], got {BIG}"),
        (
            ["soak", "--seed", BIG, "--steps", "100"],
            f"--seed must be an integer in [0, {LAST}], got {BIG}",
        ),
        (
            ["ship", "nowhere", "--name", "x", "--seed", BIG],
            f"--seed must be an integer in [0, {LAST}], got {BIG}",
        ),
        (
            ["robustness", "--policy", "zero", "--vary", "episode_seconds=0.1:0.2:2"]
            + ["--seed", BIG],
            f"--seed must be an integer in [0, {LAST}], got {BIG}",
        ),
        # the episodes' seeds S..S+N-1 are in range too
        (
            ["eval", "--policy", "zero", "--seed", str(LAST), "--episodes", "2"],
            f"--seed {LAST} with 2 episodes reaches seed {BIG}, past {LAST}",
        ),
        (
            ["starts", "--seed", str(LAST - 3), "--episodes", "10"],
            f"--seed {LAST - 3} with 10 episodes reaches seed {LAST + 6}",
        ),
    ],
)
def test_every_command_refuses_seeds_outside_numpys_range_at_once(
    argv, match, tmp_path, monkeypatch, capsys, fake_train, no_evaluate
):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(soak, "soak", lambda **kw: pytest.fail("soak ran"))
    monkeypatch.setattr(starts, "starts", lambda *a, **kw: pytest.fail("starts ran"))
    assert cli.main(argv) == 2
    assert one_error_line(capsys, match) == ""
    assert not any(tmp_path.iterdir())


def test_eval_results_are_printed_when_writing_them_fails_at_the_end(tmp_path, capsys, monkeypatch):
    """An OSError that carries the finished ``result`` (evaluate's writing
    step): the table goes to stdout, then one error line, exit code 1."""
    result = {
        "env_id": "ctrlgym/RedundantArm-v0",
        "episodes": 2,
        "seed": 5,
        "same_initial_states": True,
        "metrics": {"return": "-"},
        "policies": {"zero": {"mean": {"return": -1.5}, "std": {"return": 0.25}}},
    }

    def evaluate(*args, **kwargs):
        exc = OSError(errno.ENOSPC, "No space left on device")
        exc.result = result
        raise exc

    monkeypatch.setattr(eval_command, "evaluate", evaluate)
    out = tmp_path / "ev"
    argv = ["eval", "--policy", "zero", "--episodes", "2", "--seed", "5", "--out", str(out)]
    assert cli.main(argv) == 1
    stdout = one_error_line(capsys, f"could not write the results to {out}")
    assert "seeds 5..6" in stdout and "| zero | -1.5 ± 0.25 |" in stdout


def test_a_real_evaluation_whose_files_fail_still_prints_its_table(tmp_path, capsys, monkeypatch):
    """End to end through evaluate(): the episodes run, writing the figures
    fails (disk full), and the finished table still reaches stdout."""
    from ctrlgym.baselines.evaluation import evaluate as E

    def full_disk(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(E, "plot_evaluation", full_disk)
    out = tmp_path / "ev"
    argv = [
        "eval",
        "--policy",
        "zero",
        "--policy",
        "joint-damping",
        "--episodes",
        "2",
        "--env-kw",
        "episode_seconds=0.2",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 1
    r = capsys.readouterr()
    err = r.err.strip().splitlines()  # the episodes' progress lines, then one error
    assert err[-1].startswith("error: could not write the results to") and str(out) in err[-1]
    assert "Traceback" not in r.err and not any(e.startswith("error") for e in err[:-1])
    assert "| zero |" in r.out and "| joint-damping |" in r.out
    assert (out / "eval.json").exists()  # what could be written before the failure was


def test_an_os_error_without_results_is_one_line_not_a_traceback(tmp_path, capsys, monkeypatch):
    def evaluate(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", "/somewhere")

    monkeypatch.setattr(eval_command, "evaluate", evaluate)
    assert cli.main(["eval", "--policy", "zero", "--out", str(tmp_path / "ev")]) == 1
    one_error_line(capsys, "Permission denied")
    assert not (tmp_path / "ev").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["eval", "--policy", "zero", "--policy", "sb3:"],
        ["robustness", "--policy", "sb3:", "--vary", "episode_seconds=0.1:0.2:2", "--jobs", "1"],
    ],
)
def test_an_empty_sb3_spec_is_named_not_taken_for_the_working_directory(argv, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main([*argv, "--out", str(out)]) == 2
    one_error_line(capsys, "policy 'sb3:' names no run directory after sb3: (sb3:RUN_DIR)")
    assert not out.exists()


def test_starts_with_a_randomized_plant_advises_the_commands_own_option(tmp_path, capsys):
    """The native batch cannot draw a plant per world: the command says which
    of its options can (not gym.make_vec's keyword), before any env is built."""
    argv = ["starts", "--env", "ctrlgym/Quadrotor-v0", "--out", str(tmp_path / "out")]
    argv += ["--env-kw", "randomize={'mass': (0.8, 1.2)}"]
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and captured.out == "", err
    assert "randomize={'mass': (0.8, 1.2)} draws a plant per world" in err[0]
    assert err[0].endswith("; fly these starts one env each with --vectorization sync")
    assert "make_vec" not in err[0]
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- item 2


@pytest.mark.parametrize(
    "argv, match",
    [
        (["train", "--env", "ctrlgym/Nope-v0"], "unknown env"),
        (["train", "--algo", "DQN"], "unknown algo 'dqn'"),
        (["train", "--set", "gamma=2"], "gamma"),
        (["train", "--timesteps", "0"], "n_timesteps must be a positive integer"),
        (["train", "--residual", "se3"], "--residual 'se3'"),
    ],
)
def test_train_refuses_before_printing_the_header(
    argv, match, tmp_path, monkeypatch, capsys, fake_train
):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    assert one_error_line(capsys, match) == ""  # no "training ppo on ..."
    assert fake_train == [] and not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    "sets, match",
    [
        (["policy_kwargs.nope=1"], "policy_kwargs: unknown key(s) ['nope'] for ppo's"),
        (["policy_kwargs.net_arc=[8]"], "['net_arc']"),
        (["env_kwargs.nope=1"], "unknown keyword(s) ['nope']"),
        (["env_kwargs.episode_seconds=-1"], "episode_seconds"),
    ],
)
def test_train_refuses_bad_policy_and_env_keywords_before_the_header_leaving_nothing(
    sets, match, tmp_path, capsys
):
    """The real training module: the env is built (and reset) and the policy
    kwargs checked against the policy class before the header, so the run
    directory (made for its probe) is gone again and nothing else was written."""
    run_dir = tmp_path / "runs" / "r"
    argv = ["train", "--run-dir", str(run_dir), "--no-progress"]
    for item in sets:
        argv += ["--set", item]
    assert cli.main(argv) == 2
    assert one_error_line(capsys, match) == ""  # no "training ppo on ..."
    assert not (tmp_path / "runs").exists()


def test_a_run_that_fails_while_its_model_is_built_leaves_nothing_behind(tmp_path, monkeypatch):
    """Past the checks (here: the policy keywords' check switched off), SB3
    refuses the model after the training env wrote its monitor files: train()
    removes what it made."""
    from ctrlgym.baselines.rl import config as C
    from ctrlgym.baselines.rl import train as T

    monkeypatch.setattr(T, "check_policy_kwargs", lambda algo, cfg: None)
    run_dir = tmp_path / "run"
    with pytest.raises(C.ConfigError, match="ppo rejected the hyperparameters.*nope"):
        T.train(
            DEFAULT_JOB["env"],
            "ppo",
            run_dir=run_dir,
            overrides={"policy_kwargs.nope": 1},
            log=lambda m: None,
        )
    assert not run_dir.exists()
    run_dir.mkdir()  # a directory given (the command's probe made it): it stays, empty
    with pytest.raises(C.ConfigError):
        T.train(
            DEFAULT_JOB["env"],
            "ppo",
            run_dir=run_dir,
            overrides={"policy_kwargs.nope": 1},
            log=lambda m: None,
        )
    assert list(run_dir.iterdir()) == []


@pytest.mark.parametrize("given", ["PPO", "Sac", "td3"])
def test_algorithm_names_are_case_insensitive(given, tmp_path, capsys, fake_train):
    run_dir = tmp_path / "run"
    with pytest.raises(Started):
        cli.main(["train", "--algo", given, "--run-dir", str(run_dir), "--no-progress"])
    ((args, kwargs),) = fake_train
    assert args[1] == given.lower()
    assert capsys.readouterr().out.startswith(f"training {given.lower()} on ")
    assert not run_dir.exists()  # made for the probe, removed as the run failed empty


def test_the_default_job_takes_timesteps_seed_and_no_progress(
    tmp_path, monkeypatch, capsys, fake_train
):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(Started):
        cli.main(["--timesteps", "100", "--seed", "3", "--no-progress"])
    ((args, kwargs),) = fake_train
    assert args == (DEFAULT_JOB["env"], "ppo")
    assert kwargs["seed"] == 3 and kwargs["progress"] is False
    assert kwargs["overrides"]["n_timesteps"] == 100
    assert "-s3-" in Path(kwargs["run_dir"]).name
    out = capsys.readouterr().out
    # the header states the budget PPO will run: whole rollouts, not 100 steps
    assert "100 requested, rounded up to whole rollouts of" in out
    assert "for 100 steps" not in out
    assert kwargs["say_budget"] is False  # once: train() does not say it again


def test_the_default_job_header_matches_an_exact_budget(tmp_path, monkeypatch, capsys, fake_train):
    monkeypatch.chdir(tmp_path)
    cfg = resolve("ppo", DEFAULT_JOB["env"], {})
    rollout = cfg["n_steps"] * cfg["n_envs"]
    with pytest.raises(Started):
        cli.main(["--timesteps", str(3 * rollout)])
    assert f"for {3 * rollout} steps (seed 0," in capsys.readouterr().out


@pytest.mark.parametrize(
    "algo, overrides, expected",
    [
        ("ppo", {"n_timesteps": 100, "n_steps": 64, "n_envs": 2}, "128 steps (100 requested, "),
        ("ppo", {"n_timesteps": 256, "n_steps": 64, "n_envs": 2}, "256 steps"),
        ("sac", {"n_timesteps": 10, "n_envs": 4}, "12 steps (10 requested, rounded up"),
        ("td3", {"n_timesteps": 10}, "10 steps"),
    ],
)
def test_the_stated_budget_is_what_sb3_runs(algo, overrides, expected):
    cfg = resolve(algo, DEFAULT_JOB["env"], overrides)
    assert budget_text(algo, cfg).startswith(expected)


def test_default_job_options_before_a_command_are_refused(capsys):
    assert cli.main(["--seed", "3", "list"]) == 2
    one_error_line(capsys, "--seed before the command 'list' is the default job's")


def test_help_documents_the_default_jobs_options(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: train.py ")
    assert "the default job (no command)" in out
    for flag in ("--timesteps N", "--seed S", "--no-progress"):
        assert flag in out


def test_the_console_script_is_registered_and_named_in_its_help(monkeypatch, capsys):
    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "ctrlgym"]
    assert ep.value == "ctrlgym.baselines.cli:main_entry"
    assert ep.load() is cli.main_entry
    monkeypatch.setattr(sys, "argv", ["ctrlgym", "--help"])
    with pytest.raises(SystemExit) as exc:
        ep.load()()
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("usage: ctrlgym ")


def test_python_m_names_itself_in_its_help(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["__main__.py", "train", "--help"])
    with pytest.raises(SystemExit) as exc:
        runpy.run_module("ctrlgym.baselines", run_name="__main__")
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("usage: python -m ctrlgym.baselines train ")


def _console_script() -> str:
    script = Path(sys.executable).with_name("ctrlgym")
    found = str(script) if script.exists() else shutil.which("ctrlgym")
    assert found, "no ctrlgym console script; run: pip install -e . --no-deps"
    return found


@pytest.mark.slow  # a fresh interpreter (process-level behaviour)
@pytest.mark.parametrize(
    "command",
    [[_console_script], [sys.executable, "-m", "ctrlgym.baselines"]],
    ids=["ctrlgym", "python-m"],
)
def test_installed_entry_points_run_list(command, tmp_path):
    argv = [c() if callable(c) else c for c in command]
    r = subprocess.run([*argv, "list"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "ctrlgym/RedundantArm-v0" in r.stdout and "RL algorithms" in r.stdout
    assert "Traceback" not in r.stderr


@pytest.mark.slow  # a fresh interpreter (process-level behaviour)
def test_unwritable_out_from_the_command_line_is_exit_2_without_a_traceback(tmp_path):
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "ev"
    r = subprocess.run(
        [sys.executable, str(REPO / "train.py"), "eval", "--policy", "zero", "--out", str(out)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"error: --out {out}: cannot create or write this directory (Not a directory)"
    ]
    assert r.stdout == ""


@pytest.mark.slow  # a fresh interpreter (process-level behaviour)
def test_timesteps_at_the_top_level_is_not_an_invalid_choice(tmp_path):
    """The default job's options parse; exit code 2 from the job's own seed
    check, not argparse's 'invalid choice' (refused before SB3 is imported)."""
    r = subprocess.run(
        [sys.executable, str(REPO / "train.py"), "--timesteps", "100", "--seed", "-1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "error: --seed must be an integer in [0, 4294967295], got -1"
    ]
    assert not (tmp_path / "runs").exists()


@pytest.mark.slow  # a fresh interpreter (process-level behaviour)
def test_a_reader_that_goes_away_gets_no_traceback():
    """``train.py list | head -1``: the reader closes the pipe before the
    listing is written; the command ends quietly (exit 141 = 128 + SIGPIPE)."""
    p = subprocess.Popen(
        [sys.executable, str(REPO / "train.py"), "list"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    p.stdout.close()  # long before the interpreter has started and printed
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err

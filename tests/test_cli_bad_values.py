"""Bad command-line values (issue #30, third pass): each one is a single
``error:`` line naming the value, exit code 2, before any work and with
nothing left behind (the cases of the bad-input harness that still slipped
through: ship, sweep, tune, eval, robustness)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import ctrlgym  # noqa: F401  (registers the envs)
from ctrlgym.baselines import cli
from ctrlgym.baselines.evaluation import evaluate as E
from ctrlgym.baselines.evaluation import robustness as RB

ARM = "ctrlgym/RedundantArm-v0"
QUAD = "ctrlgym/Quadrotor-v0"


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def refused(argv, *names, cwd: Path, capsys, before=None):
    """Run ``argv``; assert exit code 2, one ``error:`` line (and no other
    stderr) naming each of ``names``, no traceback, and ``cwd`` as it was."""
    before = _files(cwd) if before is None else before
    capsys.readouterr()
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, (rc, err)
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for name in names:
        assert name in lines[0], (name, lines[0])
    assert _files(cwd) == before, "left behind: " + str(set(_files(cwd)) - set(before))
    return lines[0]


@pytest.fixture
def cwd(tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    return work


# --------------------------------------------------------------------------- ship


def _run(root: Path, name: str, *, algo="ppo", status="done", model=b"junk", spec=None) -> Path:
    """A run directory with a config.yaml and a model.zip (bytes, or a directory)."""
    run = root / name
    run.mkdir()
    lines = [f"algo: {algo}", f"env_id: {ARM}", "seed: 0"]
    if status is not None:
        lines.append(f"status: {status}")
    (run / "config.yaml").write_text("\n".join(lines) + "\n")
    if model == "dir":
        (run / "model.zip").mkdir()
    elif model is not None:
        (run / "model.zip").write_bytes(model)
    if spec is not None:
        (run / "env_spec.json").write_text(spec)
    return run


def _empty_zip() -> bytes:
    import io
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w"):
        pass
    return buf.getvalue()


def test_ship_refuses_a_damaged_model_before_writing_anything(cwd, tmp_path, capsys):
    junk = _run(tmp_path, "junk", model=_empty_zip())  # #437: SB3's "No data found"
    refused(["ship", str(junk), "--name", "x"], str(junk / "model.zip"), cwd=cwd, capsys=capsys)
    corrupt = _run(tmp_path, "corrupt", model=b"not a zip")  # #439
    refused(
        ["ship", str(corrupt), "--name", "x"], str(corrupt / "model.zip"), cwd=cwd, capsys=capsys
    )
    zipdir = _run(tmp_path, "zipdir", model="dir")  # #440
    refused(["ship", str(zipdir), "--name", "x"], str(zipdir / "model.zip"), cwd=cwd, capsys=capsys)
    badalgo = _run(tmp_path, "badalgo", algo="nope")  # #438
    refused(["ship", str(badalgo), "--name", "x"], "'nope'", cwd=cwd, capsys=capsys)
    assert not (cwd / "results").exists()


def test_ship_refuses_an_untrusted_env_spec_and_an_unfinished_run(cwd, tmp_path, capsys):
    spec = json.loads(gym.spec(ARM).to_json())
    spec["entry_point"] = "os:system"
    evil = _run(tmp_path, "evil", spec=json.dumps(spec))  # #442
    refused(
        ["ship", str(evil), "--name", "x"], "os:system", "env_spec.json", cwd=cwd, capsys=capsys
    )
    for status in ("running", "failed", "trained"):  # #443
        run = _run(tmp_path, status, status=status)
        refused(["ship", str(run), "--name", "x"], f"'{status}'", cwd=cwd, capsys=capsys)


def test_ship_refuses_a_long_name_and_an_unwritable_results_dir(cwd, tmp_path, capsys):
    run = _run(tmp_path, "run")
    refused(["ship", str(run), "--name", "x" * 300], "x" * 300, cwd=cwd, capsys=capsys)  # #450
    (cwd / "afile").write_text("")
    for results in ("/proc/x", "afile", os.devnull):  # #457-#459
        refused(
            ["ship", str(run), "--name", "x", "--results", results],
            f"--results {results}",
            cwd=cwd,
            capsys=capsys,
        )


# --------------------------------------------------------------------------- sweep, tune


@pytest.fixture
def no_ray(monkeypatch):
    """Ray must not start: a valid sweep reaching it fails the test."""
    pytest.importorskip("ray")
    from ctrlgym.baselines.rl import hpo
    from ctrlgym.baselines.rl import sweep as S

    def start_ray(address, modules=()):
        raise AssertionError(f"Ray would start (address={address!r})")

    monkeypatch.setattr(S, "start_ray", start_ray)
    monkeypatch.setattr(hpo, "start_ray", start_ray, raising=False)


@pytest.mark.parametrize("key", ["env_kwargs.nope", "policy_kwargs.nope"])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_sweep_checks_env_and_policy_keywords_before_sweep_json(key, cwd, capsys, no_ray):
    # #511, #512: every trial would fail; refused before sweep.json and Ray
    refused(["sweep", "--env", ARM, "--set", f"{key}=1"], "nope", cwd=cwd, capsys=capsys)


def test_sweep_refuses_an_empty_name(cwd, capsys, no_ray):  # #517
    refused(["sweep", "--env", ARM, "--name", ""], "--name", "''", cwd=cwd, capsys=capsys)


@pytest.mark.parametrize("text", ["not json", "[1, 2]", '{"trials": 3}', '{"trials": [1]}'])
def test_sweep_resume_names_a_damaged_sweep_json(text, cwd, capsys, no_ray):  # #522, #523
    spec = cwd / "runs" / "sweeps" / "bad" / "sweep.json"
    spec.parent.mkdir(parents=True)
    spec.write_text(text)
    refused(["sweep", "--resume", "--name", "bad"], str(spec.resolve()), cwd=cwd, capsys=capsys)


def test_sweep_joins_the_cluster_before_writing_sweep_json(cwd, capsys, monkeypatch):  # #524
    pytest.importorskip("ray")
    from ctrlgym.baselines.rl import sweep as S

    def start_ray(address, modules=()):
        raise S.SweepError(f"--address {address!r}: cannot join the Ray cluster: refused")

    monkeypatch.setattr(S, "start_ray", start_ray)
    argv = ["sweep", "--env", ARM, "--seeds", "0", "--timesteps", "64", "--name", "addr"]
    refused([*argv, "--address", "nonsense:1"], "nonsense:1", cwd=cwd, capsys=capsys)


def test_tune_checks_the_sampler_before_ray(cwd, capsys, no_ray):  # #528
    pytest.importorskip("optuna")
    if importlib.util.find_spec("sbx") is None:  # (found, not imported: the check needs no JAX)
        pytest.skip("sbx is not installed")
    refused(["tune", "--algo", "sbx-crossq"], "crossq", cwd=cwd, capsys=capsys)


@pytest.mark.slow  # a fresh interpreter (~4 s)
def test_bad_sweep_and_tune_input_is_refused_before_ray_tune_and_jax_load(tmp_path):
    """In a fresh interpreter a refused ``tune`` (no search space) and a refused
    ``sweep --resume`` (a damaged sweep.json) import neither Ray Tune nor JAX:
    the user waits for the error, not for 3-4 s of imports."""
    pytest.importorskip("optuna")
    pytest.importorskip("ray")
    spec = tmp_path / "runs" / "sweeps" / "bad" / "sweep.json"
    spec.parent.mkdir(parents=True)
    spec.write_text("not json")
    code = (
        "import sys\n"
        "from ctrlgym.baselines import cli\n"
        "for argv in (['tune', '--algo', 'sbx-crossq'], ['sweep', '--resume', '--name', 'bad']):\n"
        "    rc = cli.main(argv)\n"
        "    print(rc, [m for m in ('ray.tune', 'jax', 'sbx') if m in sys.modules])\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert r.stdout.split("\n")[:2] == ["2 []", "2 []"], (r.stdout, r.stderr)
    assert "no search space for 'crossq'" in r.stderr and str(spec.resolve()) in r.stderr


# --------------------------------------------------------------------------- eval, robustness


def test_eval_human_render_mode_without_a_display(cwd, capsys, monkeypatch):  # #310
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    argv = ["eval", "--policy", "zero", "--episodes", "1", "--out", "o"]
    refused(
        [*argv, "--env-kw", "render_mode='human'"], "render_mode='human'", cwd=cwd, capsys=capsys
    )


@pytest.mark.parametrize("value", ["", ".relative"])
def test_an_empty_or_relative_gym_package_is_named(value, cwd, capsys):  # #355, #572
    refused(
        ["list", "--gym-packages", value], "--gym-packages", repr(value), cwd=cwd, capsys=capsys
    )
    argv = ["eval", "--policy", "zero", "--episodes", "1", "--gym-packages", value]
    refused(argv, "--gym-packages", repr(value), cwd=cwd, capsys=capsys)


def test_eval_refuses_one_policy_in_two_spellings(cwd, capsys):  # #269
    argv = ["eval", "--policy", "joint-damping", "--policy", "ctrl:joint-damping"]
    refused([*argv, "--episodes", "1"], "'ctrl:joint-damping'", cwd=cwd, capsys=capsys)


def test_eval_refuses_gains_for_the_random_policy(cwd, capsys):  # #348
    argv = ["eval", "--policy", "random", "--episodes", "1", "--set", "random.seed=1"]
    refused(argv, "'random'", "seed", cwd=cwd, capsys=capsys)


@pytest.mark.parametrize(
    "command",
    [
        ["eval", "--policy", "zero"],
        ["robustness", "--env", QUAD, "--policy", "zero", "--vary", "gust=0:1:2"],
        ["starts", "--policy", "zero"],
        ["report", "nothing-here"],
        ["ship", "nothing-here", "--name", "x"],
    ],
)
def test_episodes_are_capped_up_front(command, cwd, capsys):  # #276
    n = str(E.MAX_EPISODES + 1)
    refused([*command, "--episodes", n], "--episodes", n, cwd=cwd, capsys=capsys)


def test_robustness_caps_the_grid(cwd, capsys):  # #388
    argv = ["robustness", "--env", QUAD, "--policy", "zero", "--episodes", "1"]
    refused([*argv, "--vary", "gust=0:2:100000"], "gust=0:2:100000", cwd=cwd, capsys=capsys)
    assert RB.parse_vary(f"gust=0:2:{RB.MAX_POINTS}")[1][-1] == 2.0


def test_robustness_refuses_gains_of_no_policy_and_checks_every_policy_first(cwd, capsys):
    argv = ["robustness", "--env", QUAD, "--episodes", "1", "--vary", "gust=0:1:2"]
    # #405: gains for se3, which is not evaluated
    refused([*argv, "--policy", "zero", "--set", "se3.k_x=abc"], "se3", cwd=cwd, capsys=capsys)
    # #409: nope refused before zero is evaluated (no progress line before the error)
    refused([*argv, "--policy", "zero", "--policy", "nope"], "'nope'", cwd=cwd, capsys=capsys)
    # a bad gain of an evaluated policy, before any episode
    refused([*argv, "--policy", "se3", "--set", "se3.k_x=abc"], "abc", cwd=cwd, capsys=capsys)

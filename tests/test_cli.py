"""The train.py commands: outputs, files, and clean failures (exit code 2)."""

import json
import subprocess
import sys
import textwrap

import pytest
from conftest import REPO
from conftest import train_py as run


def test_list_shows_envs_policies_and_gain_units():
    r = run("list")
    assert r.returncode == 0, r.stderr
    assert "ctrlgym/RedundantArm-v0" in r.stdout
    assert "joint-damping (default): D=1.0 [N m s/rad]" in r.stdout
    for name in ("zero", "nullspace-pi", "gradient"):
        assert name in r.stdout


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_eval_writes_json_and_figures_on_shared_seeds(tmp_path):
    out = tmp_path / "ev"
    r = run(
        "eval",
        "--policy",
        "zero",
        "--policy",
        "ctrl:joint-damping",
        "--policy",
        "random",
        "--episodes",
        "2",
        "--seed",
        "5",
        "--env-kw",
        "episode_seconds=0.5",
        "--gain",
        "joint-damping.D=3.0",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "| policy | return" in r.stdout and "| ctrl:joint-damping |" in r.stdout
    data = json.loads((out / "eval.json").read_text())
    assert data["same_initial_states"] is True
    assert data["env_kwargs"] == {"episode_seconds": 0.5}
    assert set(data["policies"]) == {"zero", "ctrl:joint-damping", "random"}
    for p in data["policies"].values():
        assert len(p["episodes"]) == 2
    # damping removes null-space energy, doing nothing does not
    assert (
        data["policies"]["ctrl:joint-damping"]["mean"]["return"]
        > data["policies"]["zero"]["mean"]["return"]
    )
    for f in ("eval_returns.png", "eval_rollout.png"):
        assert (out / f).stat().st_size > 5000


BAD_INPUT = [
    (["eval", "--env", "Nope-v0", "--policy", "zero"], "unknown env 'Nope-v0'"),
    (["eval", "--policy", "nope", "--episodes", "1"], "unknown policy 'nope'"),
    (
        ["eval", "--policy", "joint-damping", "--gain", "joint-damping.X=1", "--episodes", "1"],
        "unknown gain(s) ['X']",
    ),
    (["eval", "--policy", "zero", "--gain", "D=1"], "--gain must look like POLICY.key=value"),
    (["eval", "--policy", "zero", "--policy", "zero"], "more than once"),
    (["eval", "--policy", "zero", "--env-kw", "n_links=2.5", "--episodes", "1"], "n_links must be"),
    (["eval", "--policy", "zero", "--env-kw", "colour=3", "--episodes", "1"], "colour"),
    (["eval", "--policy", "zero", "--episodes", "0"], "episodes must be a positive integer"),
    (["bench", "--steps", "3"], "--steps must be >= 100"),
    (["bench", "step", "--env", "Quadrotor"], "--env is an option of bench rl"),
    (["bench", "step", "--steps", "500"], "--steps is not an option of bench step"),
    (["bench", "vec", "--steps", "500"], "--steps is not an option of bench vec"),
    (["bench", "rl", "--env", "Nope"], "bench 'Nope' matches no env"),
    (["reproduce", "arm", "--seconds", "-1"], "--seconds must be in (0, 3600]"),
    # a would-be expression is just a string: refused as a bad value, not run
    (
        [
            "eval",
            "--policy",
            "zero",
            "--episodes",
            "1",
            "--env-kw",
            "tau_max=__import__('os').getcwd()",
        ],
        "tau_max must be a positive number",
    ),
]

#: runs train.py as ``python train.py ARGS`` does (its ``__main__``, exit code
#: from SystemExit, a traceback on an uncaught exception), once per argument
#: list, in one interpreter: nine fresh ones cost ~1 s each
_BATCH = textwrap.dedent("""
    import contextlib, io, json, runpy, sys, traceback
    train, results = sys.argv[1], []
    for argv in json.loads(sys.stdin.read()):
        out, err = io.StringIO(), io.StringIO()
        sys.argv = [train, *argv]
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                runpy.run_path(train, run_name="__main__")
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
                if isinstance(exc.code, str):
                    print(exc.code, file=sys.stderr)
            except BaseException:
                traceback.print_exc()
                code = 1
        results.append([code, out.getvalue(), err.getvalue()])
    print(json.dumps(results))
""")


@pytest.fixture(scope="module")
def bad_input_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("bad-input") / "x"
    argvs = [[*a, "--out", str(out)] if a[0] == "eval" else a for a, _ in BAD_INPUT]
    r = subprocess.run(
        [sys.executable, "-c", _BATCH, str(REPO / "train.py")],
        cwd=REPO,
        input=json.dumps(argvs),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    results = json.loads(r.stdout.strip().splitlines()[-1])
    return {
        repr(a): subprocess.CompletedProcess(argv, *res)
        for (a, _), argv, res in zip(BAD_INPUT, argvs, results)
    }


@pytest.mark.xdist_group("cli-bad-input")  # one batch process for all (conftest.py)
@pytest.mark.parametrize("args, message", BAD_INPUT)
def test_bad_input_is_one_clear_line_and_exit_code_2(bad_input_runs, args, message):
    r = bad_input_runs[repr(args)]
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("error:")


@pytest.mark.slow
def test_bench_prints_the_ratio_against_raw_mj_step():
    r = run("bench", "RedundantArm", "--steps", "500")
    assert r.returncode == 0, r.stderr
    assert "raw mujoco.mj_step" in r.stdout and "ratio env / raw" in r.stdout


def test_train_py_without_the_package_says_how_to_install(tmp_path):
    # run train.py with an interpreter that cannot see ctrlgym (isolated, no site)
    r = subprocess.run(
        [sys.executable, "-S", "-I", str(REPO / "train.py"), "list"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "pip install -e ." in r.stderr


@pytest.mark.slow
def test_reproduce_arm_writes_figures_and_summary(tmp_path):
    out = tmp_path / "rep"
    r = run("reproduce", "arm", "--seconds", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "max pairwise |x_D - x_D'|" in r.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"]
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 6 and all((out / p).stat().st_size > 10000 for p in pngs)


@pytest.mark.slow
@pytest.mark.starts_first
def test_reproduce_fjr_writes_every_figure_and_the_checked_numbers(tmp_path):
    out = tmp_path / "fjr"
    r = run("reproduce", "fjr", "--out", str(out))
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    # the numbers the theory tests check, as the command reports them
    b = summary["link_pd_boundary"]
    assert b["0.9"]["rate"] < 0 < b["1.1"]["rate"]
    assert summary["gravity_offset"]["condition"]["holds"]
    assert summary["gravity_offset"]["max_final_error_with_offset"] < 1e-6
    assert summary["gravity_offset"]["min_final_error_without"] > 1e-3
    rms = summary["singular_perturbation"]["rms"]
    assert all(a > b for a, b in zip(rms, rms[1:]))
    assert summary["cascade"]["rms_cascade"] < summary["cascade"]["rms_rigid"]
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 10 and all((out / p).stat().st_size > 10000 for p in pngs)
    assert "cascade-torque" in r.stdout and "Routh" in r.stdout


@pytest.mark.slow
@pytest.mark.starts_first
def test_reproduce_quad_writes_the_lee_figures_and_numbers(tmp_path):
    out = tmp_path / "quad"
    r = run("reproduce", "quad", "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    # Lee's case I, the helix at 1 kHz: measured max 1.7 mm after 2.5 s, RMS
    # 0.35 mm on [5, 10] s; flown to the end (no ground contact, box or divergence)
    assert not s["case_I"]["terminated"] and s["case_I"]["duration"] == pytest.approx(10.0)
    assert s["case_I"]["max_ex_after_2p5"] < 0.01 and s["case_I"]["rms_ex_5_10"] < 0.002
    # the circle: the commanded feed-forward matters (measured 8e-6 m against 7.4 cm)
    on, off = s["circle_rms_5_10_commanded"], s["circle_rms_5_10_off"]
    assert on < 0.01 and off > 0.03 and off > 100 * on
    # without the Omega_d feed-forward case II no longer leaves the box since
    # the bounded force command (docs/theory.md (99a)), but it ends far off:
    # 0.93 m after 6 s, against 0.1 mm with it
    assert s["case_II_no_feedforward"]["final_ex"] > 0.5
    assert s["case_II"]["max_ex_after_5"] < 1e-3
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["quad_lee_case_I.png", "quad_lee_case_II.png", "quad_minsnap.png"]
    assert "case II" in r.stdout

"""Adding an env touches nothing in baselines/: a pendulum defined outside
ctrlgym (tests/pendulum_plugin.py, on ``MujocoControlEnv``, with a PD
reference policy) goes through the public commands as a user would run them:
``train.py eval``, ``train`` and ``soak`` with ``--gym-packages``.

Also: the light parts of ctrlgym.baselines (the episode loop, evaluation,
the experiments, the physics benchmark) import neither torch nor SB3.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pendulum_plugin as P
import pytest
from conftest import train_py

from ctrlgym import controllers
from ctrlgym.baselines.rollout import rollout
from ctrlgym.envs import registration

PLUGIN = ["--gym-packages", "pendulum_plugin"]


def test_the_plugin_registers_an_env_and_its_policies_idempotently():
    import importlib

    assert P.ENV_ID in gym.registry
    importlib.reload(P)  # registering again is harmless
    assert controllers.names(P.ENV_ID) == ["zero", "pd"]
    assert controllers.default_name(P.ENV_ID) == "pd"
    env = gym.make(P.ENV_ID)
    tr = rollout(env, controllers.make("pd", env), seed=0, record=("angle_error",))
    assert tr.truncated and tr.success and tr["angle_error"][-1] < 0.05
    assert tr.obs.shape == (tr.steps + 1, 2) and tr["q"].shape == (tr.steps + 1, 1)


def test_eval_of_the_new_env_reads_success_and_metrics_from_the_env(tmp_path, capsys):
    # the command's own entry point in this process (the plugin is imported
    # here already; the subprocess run of eval is in the training test)
    from ctrlgym.baselines.cli import main

    out = tmp_path / "eval"
    code = main(
        [
            "eval",
            "--env",
            P.ENV_ID,
            "--policy",
            "pd",
            "--policy",
            "zero",
            "--episodes",
            "3",
            "--out",
            str(out),
            *PLUGIN,
        ]
    )
    r = capsys.readouterr()
    assert code == 0, r.err
    result = json.loads((out / "eval.json").read_text())
    assert result["same_initial_states"] is True
    assert list(result["metrics"]) == [
        "return",
        "success",
        "final_angle_error",
        "rms_angle_error",
        "rms_action",
        "saturation",
        "clipped_fraction",
        "diverged",
    ]
    assert result["metrics"]["rms_action"] == "N m"
    pd, zero = result["policies"]["pd"]["mean"], result["policies"]["zero"]["mean"]
    assert pd["success"] == 1.0 and zero["success"] == 0.0
    assert pd["return"] > zero["return"] and pd["final_angle_error"] < 0.05
    assert "| pd |" in r.out and (out / "eval_rollout.png").stat().st_size > 5000


@pytest.mark.slow
def test_train_on_the_new_env_then_evaluate_the_run(tmp_path):
    run = tmp_path / "run"
    r = train_py(
        "train",
        "--env",
        P.ENV_ID,
        "--algo",
        "ppo",
        "--timesteps",
        "512",
        "--run-dir",
        str(run),
        "--no-progress",
        "--set",
        "n_steps=128",
        "--set",
        "batch_size=64",
        "--set",
        "eval_episodes=2",
        *PLUGIN,
    )
    assert r.returncode == 0, r.stderr
    assert (run / "model.zip").is_file()
    assert "| ctrl:pd |" in r.stdout  # the evaluation at the end, against the default policy
    out = tmp_path / "eval"
    r = train_py(
        "eval",
        "--env",
        P.ENV_ID,
        "--policy",
        f"sb3:{run}",
        "--policy",
        "pd",
        "--episodes",
        "1",
        "--out",
        str(out),
        *PLUGIN,
    )
    assert r.returncode == 0, r.stderr
    result = json.loads((out / "eval.json").read_text())
    assert np.isfinite(result["policies"][f"sb3:{run}"]["mean"]["return"])


@pytest.mark.slow
def test_soak_of_the_new_env_passes(tmp_path):
    r = train_py("soak", "--env", P.ENV_ID, "--steps", "2000", "--render-frames", "20", *PLUGIN)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert f"## {P.ENV_ID}: 2,000 steps" in r.stdout and "soak: passed" in r.stdout
    # its variants and the diverging configuration, from the env class
    for name in (*P.PendulumEnv.VARIANTS, "diverging"):
        assert f"| {name} |" in r.stdout


@pytest.mark.slow
def test_bench_of_the_new_env_times_each_variant():
    r = train_py("bench", P.ENV_ID, "--steps", "500", *PLUGIN)
    assert r.returncode == 0, r.stderr
    for name in P.PendulumEnv.VARIANTS:
        assert f"| {name} |" in r.stdout
    assert "raw mujoco.mj_step" in r.stdout


def test_unknown_plugin_module_is_one_clear_line():
    r = train_py("eval", "--env", P.ENV_ID, "--policy", "zero", "--gym-packages", "no_such_mod")
    assert r.returncode == 2 and "cannot import 'no_such_mod'" in r.stderr
    assert "Traceback" not in r.stderr


LIGHT = [
    "rollout",
    "evaluation.evaluate",
    "evaluation.tables",
    "evaluation.figures",
    "evaluation.video",
    "experiments.arm",
    "experiments.fjr",
    "experiments.fjr_pd",
    "experiments.fjr_tracking",
    "experiments.hierarchy",
    "experiments.quad",
    "tools.bench",
    "tools.soak",
    "rl.config",
    "rl.agent",
    "rl.rundir",
    "cli",
]


def test_light_modules_do_not_import_torch():
    """One fresh interpreter imports the light modules one after the other:
    torch/SB3 absent after each import means none of them pulls it in."""
    code = (
        "import importlib, sys\n"
        f"for mod in {LIGHT!r}:\n"
        "    importlib.import_module('ctrlgym.baselines.' + mod)\n"
        "    heavy = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]\n"
        "    print(mod, heavy)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = r.stdout.strip().splitlines()
    assert lines == [f"{mod} []" for mod in LIGHT], r.stdout


def _package_modules():
    """(path relative to the package root, parsed AST) of every module of
    the package: not the tests, a build, run directories or a venv."""
    root = Path(registration.__file__).resolve().parents[1]
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] in ("tests", "build", "runs") or "site-packages" in rel.parts:
            continue
        yield rel, ast.parse(path.read_text())


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_no_module_imports_the_cli_but_the_entry_points():
    """The command-line hub imports sweep, hpo, report and the rest; none of
    them imports it back (the cycle they had, through the 9-line
    ``import_gym_packages`` that now lives in the registration): a scan of
    every module's import statements, function-level ones included."""
    importers = []
    for rel, tree in _package_modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""] + [a.name for a in node.names]
                if any(n == "cli" or n.endswith(".cli") for n in names):
                    importers.append(str(rel))
    assert sorted(set(importers)) == ["baselines/__main__.py", "train.py"], importers
    assert registration.import_gym_packages(["json"]) == []
    with pytest.raises(ValueError, match=r"--gym-packages: cannot import 'no_such_mod_x'"):
        registration.import_gym_packages(["no_such_mod_x"])


#: other libraries' private attributes the package reads, each for want of a
#: public one: MuJoCo's struct pointers (for ctypes) and its renderer's GL
#: contexts (the soak's release check), SB3's run length and noise scale
FOREIGN_PRIVATE = {
    "_address",
    "_gl_context",
    "_mjr_context",
    "_total_timesteps",
    "_sigma",
}


def test_no_module_reads_another_objects_private_attributes():
    """Every ``x._name`` in the package is on ``self``, ``cls`` or
    ``super()``, or one of the foreign privates above: the native batches,
    the experiments and the tools use the envs' and controllers' public
    names (an AST scan of every module)."""
    reaches = []
    for rel, tree in _package_modules():
        for node in ast.walk(tree):
            if not isinstance(node, ast.Attribute) or not node.attr.startswith("_"):
                continue
            if node.attr.startswith("__") or node.attr in FOREIGN_PRIVATE:
                continue
            v = node.value
            if isinstance(v, ast.Name) and v.id in ("self", "cls"):
                continue
            if isinstance(v, ast.Call) and getattr(v.func, "id", None) == "super":
                continue
            reaches.append(f"{rel}:{node.lineno} {ast.unparse(node)}")
    assert reaches == []


def test_the_batch_facing_accessors_read_and_restore_an_episode():
    """``generator`` is None before a seeded reset (reading it creates
    none, unlike ``np_random``), and a generator set back restores the
    episode draws (the native batch keeps one per world this way); anything
    but a Generator or None is refused by name. ``steps`` and
    ``max_steps`` count the episode."""
    env = gym.make("ctrlgym/Quadrotor-v0").unwrapped
    assert env.generator is None and env.steps == 0 and env.max_steps == 1000
    env.reset(seed=3)
    env.step(env.neutral_action())
    assert env.steps == 1
    saved = env.generator.bit_generator.state
    starts = []
    for _ in range(2):
        rng = np.random.default_rng()
        rng.bit_generator.state = saved
        env.generator = rng
        starts.append(env.reset()[0])
    np.testing.assert_array_equal(starts[0], starts[1])
    assert env.steps == 0
    with pytest.raises(TypeError, match="Quadrotor-v0: generator must be a numpy Generator"):
        env.generator = 7
    env.generator = None
    assert env.generator is None

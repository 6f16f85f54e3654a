"""Packaging contract: one import name, a clean wheel, no
second copy under the folders' bare names."""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import gymnasium as gym
import pytest
from conftest import REPO

import ctrlgym


def test_import_registers_envs_once():
    assert "ctrlgym/RedundantArm-v0" in gym.registry
    ids = [k for k in gym.registry if k.startswith("ctrlgym/")]
    assert sorted(ids) == sorted(ctrlgym.ENV_IDS)
    ctrlgym.register_envs()  # idempotent: no error, no duplicate
    assert sorted(k for k in gym.registry if k.startswith("ctrlgym/")) == sorted(ids)


def test_registration_does_not_import_mujoco():
    code = "import sys, ctrlgym; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("folder", ["envs", "controllers", "baselines"])
def test_bare_folder_import_fails_clearly(folder):
    r = subprocess.run(
        [sys.executable, "-c", f"import {folder}"], cwd=REPO, capture_output=True, text=True
    )
    assert r.returncode != 0
    assert f"import ctrlgym.{folder}" in r.stderr


def test_bare_submodule_import_fails_before_loading_anything():
    code = (
        "import sys\ntry:\n    import envs.arm.redundant_arm\nexcept ImportError as e:\n"
        "    print('refused', 'envs.arm.redundant_arm' in sys.modules, 'mujoco' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.stdout.split() == ["refused", "False", "False"]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    src = tmp_path_factory.mktemp("src")
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for f in files:
        if (REPO / f).is_file():
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / f, src / f)
    dist = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(dist),
            str(src),
        ],
        check=True,
        capture_output=True,
    )
    (whl,) = dist.glob("ctrlgym-*.whl")
    return whl


@pytest.mark.slow
@pytest.mark.xdist_group("wheel")  # one wheel build for both (conftest.py)
def test_wheel_contains_only_ctrlgym(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert {t for t in top if not t.endswith(".dist-info")} == {"ctrlgym"}
    for required in (
        "ctrlgym/__init__.py",
        "ctrlgym/envs/arm/redundant_arm.py",
        "ctrlgym/envs/arm/assets/planar_arm.xml",
        "ctrlgym/envs/fjr/assets/flexible_joint_arm.xml",
        "ctrlgym/envs/multirotor/assets/quadrotor.xml",
        "ctrlgym/controllers/nullspace.py",
        "ctrlgym/baselines/cli.py",
        "ctrlgym/baselines/commands/training.py",
        "ctrlgym/baselines/rl/hyperparams/ppo.yml",
        "ctrlgym/baselines/rl/hyperparams/sac.yml",
        "ctrlgym/baselines/rl/hyperparams/td3.yml",
    ):
        assert required in names
    assert not any(n.startswith("ctrlgym/tests") for n in names)


@pytest.mark.slow
@pytest.mark.xdist_group("wheel")
def test_wheel_works_installed_non_editable(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    # the dependencies come from this interpreter's site-packages as a plain
    # path entry (its .pth files, e.g. the editable ctrlgym finder, are not run)
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    zipfile.ZipFile(wheel).extractall(site)  # what pip does for a pure wheel
    code = (
        "import ctrlgym, gymnasium as gym, numpy as np; print(ctrlgym.__file__);"
        "env = gym.make('ctrlgym/RedundantArm-v0'); env.reset(seed=0);"
        "o, r, te, tr, i = env.step(np.zeros(2));"
        "from ctrlgym.baselines.rl import config;"
        "n = config.resolve('ppo', 'ctrlgym/RedundantArm-v0')['n_timesteps'];"
        "print(bool(np.isfinite(o).all()) and n > 0)"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([str(py), "-c", code], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    file, finite = r.stdout.split()
    assert Path(file).resolve().is_relative_to(site.resolve())
    assert finite == "True"

"""backend="compiled" (the C loop) computes the same law as the numpy path."""

import os
import shutil
import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ctrlgym.envs.arm import dynamics
from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv
from ctrlgym.envs.arm.task_space import physics_step

pytestmark = pytest.mark.skipif(
    not (shutil.which("cc") or shutil.which("gcc")), reason="backend='compiled' needs a C compiler"
)

CONFIGS = [
    {},
    {"task": "xy", "n_links": 3, "x_target": 1.2, "y_target": 1.0},
    {"n_links": 4, "gravity": True, "x_target": 2.0},
]


@pytest.mark.parametrize("kwargs", CONFIGS, ids=["x-2link", "xy-3link", "x-4link-gravity"])
def test_one_physics_step_matches_numpy(kwargs):
    """From the same random states, one step of each path lands on the same
    state. Tolerance 1e-13 relative: the two compute the same sums in
    possibly different order (a few ulp of torques ~10 N m), then identical
    MuJoCo calls."""
    env = RedundantArmEnv(backend="compiled", **kwargs)
    rng = np.random.default_rng(0)
    ref = mujoco.MjData(env.model)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, env.n)
        qd = rng.normal(0, 2, env.n)
        tau_null = rng.uniform(-5, 5, env.n)
        dynamics.set_state(env.model, env.data, q, qd)
        dynamics.set_state(env.model, ref, q, qd)
        env.tau_null[:] = tau_null
        env._loop(
            env._model_ptr,
            env._data_ptr,
            1,
            env.site_id,
            env.m,
            env.loop_params.ctypes.data,
            env.tau_null.ctypes.data,
            env._loop_work.ctypes.data,
        )
        env._ctrl.bind(ref)
        physics_step(env.model, ref, env._ctrl, tau_null)
        env._ctrl.bind(env.data)
        np.testing.assert_allclose(env.data.qfrc_applied, ref.qfrc_applied, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(env.data.qvel, ref.qvel, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(env.data.qpos, ref.qpos, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("kwargs", CONFIGS, ids=["x-2link", "xy-3link", "x-4link-gravity"])
def test_episodes_agree_with_the_numpy_backend(kwargs):
    """0.5 s of random actions: observations agree to 1e-11 (round-off of
    ~1e-15 per step, grown by the arm's sensitivity over 500 physics steps;
    measured ~1e-14 for the 2-link arm)."""
    a = gym.make("ctrlgym/RedundantArm-v0", backend="numpy", **kwargs)
    b = gym.make("ctrlgym/RedundantArm-v0", backend="compiled", **kwargs)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    np.testing.assert_array_equal(oa, ob)
    rng = np.random.default_rng(1)
    for _ in range(50):
        u = rng.uniform(-5, 5, a.action_space.shape)
        oa, ra, *_ = a.step(u)
        ob, rb, *_ = b.step(u)
        np.testing.assert_allclose(oa, ob, rtol=1e-11, atol=1e-11)
    assert ra == pytest.approx(rb, rel=1e-9, abs=1e-12)


def test_the_default_backend_is_the_c_loop_wherever_it_runs_the_law():
    """``backend="auto"`` is decided by the keywords alone: the C loop for the
    single built-in task with the exact model, the numpy path for a task
    stack or a model error (which the C loop does not run). The default env
    is then bit-identical to an explicit ``backend="compiled"``."""
    stack = RedundantArmEnv.VARIANTS["stack"]
    assert RedundantArmEnv().backend == "compiled"
    assert RedundantArmEnv(**CONFIGS[1]).backend == "compiled"
    assert RedundantArmEnv(**stack).backend == "numpy"
    assert RedundantArmEnv(controller_model="nominal").backend == "numpy"
    assert RedundantArmEnv(backend="numpy").backend == "numpy"
    a = gym.make("ctrlgym/RedundantArm-v0")
    b = gym.make("ctrlgym/RedundantArm-v0", backend="compiled")
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    rng = np.random.default_rng(2)
    for _ in range(30):
        u = rng.uniform(-5, 5, a.action_space.shape)
        oa, ra, *_ = a.step(u)
        ob, rb, *_ = b.step(u)
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


def test_without_a_compiler_the_default_arm_says_so_instead_of_switching(tmp_path):
    """No silent fallback: with no C compiler (and no cached library) the
    default arm is a RuntimeError that names backend='numpy'; asking for the
    numpy path works."""
    code = (
        "import gymnasium as gym, ctrlgym\n"
        "assert gym.make('ctrlgym/RedundantArm-v0', backend='numpy').unwrapped.backend == 'numpy'\n"
        "try:\n"
        "    gym.make('ctrlgym/RedundantArm-v0')\n"
        "except RuntimeError as exc:\n"
        "    print('REFUSED', exc)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env.update(PATH=str(tmp_path), CTRLGYM_CACHE=str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "REFUSED" in r.stdout and "backend='numpy'" in r.stdout, r.stdout

"""ctrlgym/RedundantArm-v0 as an env: what its
observation, reset, reward and image mean, and its keyword messages. The
contract every env keeps (checkers, clipping, invalid actions, divergence,
determinism, pickling, vector envs, rendering modes, keywords) is
tests/test_env_contract.py."""

import gymnasium as gym
import numpy as np
import pytest

from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv

ID = "ctrlgym/RedundantArm-v0"


def test_obs_slices_match_the_state():
    env = gym.make(ID, task="xy", n_links=4, x_target=1.0, y_target=0.5).unwrapped
    obs, _ = env.reset(seed=1)
    obs, *_ = env.step(env.action_space.sample())
    s = env.obs_slices
    assert obs.shape == env.observation_space.shape
    np.testing.assert_array_equal(obs[s["q_dot"]], env.data.qvel)
    np.testing.assert_allclose(np.cos(obs[s["q"]]), np.cos(env.data.qpos), atol=1e-12)
    assert np.all(obs[s["q"]] >= -np.pi) and np.all(obs[s["q"]] < np.pi)
    np.testing.assert_allclose(
        obs[s["task_error"]], env.data.site_xpos[env.site_id, :2] - env.target, atol=1e-15
    )
    assert obs[s["null_dot"]].shape == (2,)


def test_reset_is_on_the_task_with_null_motion():
    env = gym.make(ID).unwrapped
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        s = env.obs_slices
        assert info["task_error"] <= env.init_task_error + 1e-9
        assert abs(obs[s["task_dot"]][0]) < 1e-12  # moving in the null space only
        lo, hi = env.init_null_speed
        assert lo - 1e-12 <= info["joint_speed"] <= hi + 1e-12
        assert info["manipulability"] > env.singularity_threshold


def test_reset_options_set_the_state():
    env = gym.make(ID).unwrapped
    obs, _ = env.reset(options={"q": [0.4, 1.1], "q_dot": [0.0, 0.0]})
    np.testing.assert_allclose(obs[:4], [0.4, 1.1, 0.0, 0.0])
    with pytest.raises(ValueError, match="q"):
        env.reset(options={"q": [0.4]})


def test_rgb_array_frame_shows_the_arm_and_the_target_line():
    env = gym.make(ID, render_mode="rgb_array", width=320, height=240)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    r, g, b = (img[..., i].astype(int) for i in range(3))
    red = (r > 150) & (g < 120) & (b < 120)  # target line
    blue = (b > 120) & (r < 100)  # links
    assert red.sum() > 100, "target line not visible"
    assert blue.sum() > 100, "arm not visible"
    # the target line is vertical: its pixels share (almost) one column range
    cols = np.nonzero(red.any(axis=0))[0]
    assert cols.max() - cols.min() < 10
    env.close()
    env.close()  # closing twice is allowed


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"action_dt": 0.0015}, "integer multiple"),
        ({"sim_dt": -1.0}, "sim_dt"),
        ({"task": "z"}, "task must be one of"),
        ({"task": "xy", "n_links": 2}, "n_links > m"),
        ({"x_target": 3.5}, "outside the reach"),
        ({"link_lengths": (1.0, 1.0, 1.0)}, "one per link"),
        ({"link_masses": -1.0}, "link_masses"),
        ({"tau_max": 0.0}, "tau_max"),
        ({"objective": "fun"}, "objective"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"n_links": 2.5}, "n_links"),
        ({"init_null_speed": (2.0, 1.0)}, "init_null_speed"),
        ({"backend": "cuda"}, "backend"),
    ],
)
def test_bad_keywords_raise_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RedundantArmEnv(**kwargs)


def test_reward_terms_add_up_and_are_documented():
    env = gym.make(ID, w_torque=0.1)
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.array([1.0, 2.0]))
    # the terms (their sum is the reward: tests/test_env_contract.py)
    assert [k for k in info if k.startswith("reward_")] == ["reward_null_energy", "reward_torque"]
    assert info["reward_torque"] == pytest.approx(-0.1 * 5.0)
    assert info["reward_null_energy"] == pytest.approx(-info["null_energy"])
    doc = RedundantArmEnv.__module__
    import importlib

    text = importlib.import_module(doc).__doc__
    for key in (
        "task_error",
        "null_energy",
        "null_speed",
        "joint_torque",
        "manipulability",
        "clipped_fraction",
        "diverged",
        "kinetic_energy",
        "tau_null",
    ):
        assert key in info and f"``{key}``" in text

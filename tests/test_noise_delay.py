"""Observation noise (``obs_noise``) and action delay (``action_delay``), the
options every env has.

Each is checked against what it must mean physically: the noise is on the
measurement only (the plant, the rewards and ``info`` are those of the
noise-free env, bit for bit), it has the declared standard deviation per
slice and no bias (sample statistics within bounds derived from the sample
size), and it leaves the env's own random stream alone; a delay of k steps
is the undelayed env driven by the same actions shifted by k, the neutral
action first. The batched envs' agreement is in test_vector_envs.py.
"""

import gymnasium as gym
import numpy as np
import pytest

from ctrlgym import controllers
from ctrlgym.envs.registration import ARM_ID, FJR_ID, QUAD_ID

STEPS = 400


def _actions(env, seed=3):
    """The env's default analytic policy's actions over STEPS steps from the
    start of ``seed`` (so the quadrotor stays in the air), plus 5 % of the
    action range of uniform noise: an open-loop sequence to replay."""
    policy = controllers.make(controllers.default_name(env.unwrapped.env_id), env)
    space = env.action_space
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(STEPS):
        a = policy.predict(obs)[0] + 0.05 * (space.high - space.low) * rng.uniform(-0.5, 0.5)
        out.append(np.clip(a, space.low, space.high))
        obs, _, term, trunc, _ = env.step(out[-1])
        if term or trunc:
            break
    return np.array(out)


def _run(env, actions, seed):
    obs, info = env.reset(seed=seed)
    rows, rewards, infos = [obs], [], [info]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        rows.append(obs)
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            break
    return np.array(rows), np.array(rewards), infos


CASES = {
    ARM_ID: {"q": 0.002, "q_dot": 0.01, "null_dot": (0.05,)},
    FJR_ID: {"q": (0.001, 0.003), "theta_dot": 0.02, "tau_j": 0.5},
    QUAD_ID: {"pos_error": 0.01, "R": 0.005, "omega": 0.02},
}


@pytest.mark.parametrize("env_id", list(CASES))
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_noise_is_on_the_measurement_only_with_the_declared_statistics(env_id):
    """obs - obs_true = n, n ~ N(0, sigma^2) per entry, on the same plant.
    Over n = STEPS + 1 samples per entry, the sample mean of n/sigma is within
    4.5/sqrt(n) of 0 and the sample standard deviation within 4.5/sqrt(2 n)
    of 1 (each a 4.5-sigma bound of its estimator; the entries are tested
    one by one). Entries outside the named slices get no noise at all."""
    table = CASES[env_id]
    clean = gym.make(env_id)
    noisy = gym.make(env_id, obs_noise=table)
    acts = _actions(clean)
    o0, r0, i0 = _run(clean, acts, seed=3)
    o1, r1, i1 = _run(noisy, acts, seed=3)
    assert len(o0) == len(o1) == STEPS + 1
    np.testing.assert_array_equal(r0, r1)  # rewards from the true state
    for a, b in zip(i0, i1):
        for k, v in a.items():
            np.testing.assert_array_equal(np.asarray(v), np.asarray(b[k]), err_msg=k)
    slices = noisy.unwrapped.obs_slices
    sigma = np.zeros(o0.shape[1])
    for key, std in table.items():
        sigma[slices[key]] = std
    diff = o1 - o0
    assert np.all(diff[:, sigma == 0] == 0)
    # the arm's q is clipped to +-pi by its observation space: far from it here
    z = diff[:, sigma > 0] / sigma[sigma > 0]
    n = z.shape[0]
    assert np.all(np.abs(z.mean(axis=0)) < 4.5 / np.sqrt(n)), z.mean(axis=0)
    assert np.all(np.abs(z.std(axis=0, ddof=1) - 1) < 4.5 / np.sqrt(2 * n)), z.std(axis=0)


@pytest.mark.parametrize("env_id", list(CASES))
def test_observe_is_the_noise_free_observation_of_the_current_state(env_id):
    """``env.observe()`` is the observation the noise-free env returns at
    the same state, bit for bit, while the noisy env's own differs; a new
    array each call."""
    clean = gym.make(env_id).unwrapped
    noisy = gym.make(env_id, obs_noise=CASES[env_id]).unwrapped
    acts = _actions(gym.make(env_id))[:5]
    for env in (clean, noisy):
        env.reset(seed=3)
    for a in acts:
        o_clean = clean.step(a)[0]
        o_noisy = noisy.step(a)[0]
        np.testing.assert_array_equal(noisy.observe(), o_clean)
        np.testing.assert_array_equal(clean.observe(), o_clean)
        assert not np.array_equal(o_noisy, o_clean)
    assert noisy.observe() is not noisy.observe()


def test_noise_is_seeded_fresh_each_episode_and_leaves_the_envs_stream_alone():
    """Same seed, same noise; the next episode's noise differs; and the
    start states (and the gust, drawn from the env's generator during the
    episode) of the noisy env are the noise-free env's, so policies compared
    with and without noise start from the same states."""
    kw = {"gust": 2.0}
    a = gym.make(QUAD_ID, obs_noise={"pos_error": 0.01}, **kw)
    b = gym.make(QUAD_ID, obs_noise={"pos_error": 0.01}, **kw)
    clean = gym.make(QUAD_ID, **kw)
    acts = _actions(a)[:50]
    oa, ra, _ = _run(a, acts, seed=7)
    ob, rb, _ = _run(b, acts, seed=7)
    np.testing.assert_array_equal(oa, ob)
    oc, rc, _ = _run(clean, acts, seed=7)
    np.testing.assert_array_equal(ra, rc)  # the gust is the same draw
    # two more episodes without a seed: the starts follow the same stream
    for _ in range(2):
        na, _ = a.reset()
        nc, _ = clean.reset()
        noise = na - nc
        assert np.all(noise[3:] == 0) and np.all(noise[:3] != 0)
        assert not np.allclose(noise[:3], (oa[0] - oc[0])[:3])


@pytest.mark.parametrize("env_id", list(CASES))
def test_a_delay_of_k_steps_is_the_same_actions_shifted_by_k(env_id):
    """x_{t+1} = f(x_t, a_{t-k}), a_{-k..-1} = the neutral action: the delayed
    env and the undelayed env driven by [neutral] * k + a are the same
    trajectory, bit for bit (observations, rewards, info)."""
    k = 4
    delayed = gym.make(env_id, action_delay=k)
    plain = gym.make(env_id)
    acts = _actions(plain)
    neutral = np.tile(plain.unwrapped.neutral_action(), (k, 1))
    shifted = np.concatenate([neutral, acts])[: len(acts)]
    o0, r0, i0 = _run(plain, shifted, seed=2)
    o1, r1, i1 = _run(delayed, acts, seed=2)
    np.testing.assert_array_equal(o0, o1)
    np.testing.assert_array_equal(r0, r1)
    # and it is a delay: driven by the unshifted actions the trajectories differ
    o2, _, _ = _run(plain, acts, seed=2)
    assert not np.array_equal(o1[k + 1 :], o2[k + 1 :])


def test_the_queue_starts_again_at_each_reset():
    env = gym.make(FJR_ID, action_delay=2)
    plain = gym.make(FJR_ID)
    acts = _actions(plain)[:30]
    _run(env, acts, seed=0)  # leaves actions in the queue
    o1, r1, _ = _run(env, acts, seed=1)
    neutral = np.tile(plain.unwrapped.neutral_action(), (2, 1))
    o0, r0, _ = _run(plain, np.concatenate([neutral, acts])[:30], seed=1)
    np.testing.assert_array_equal(o1, o0)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"obs_noise": {"x": 0.1}}, r"obs_noise names the slice 'x'.*its slices: \['pos_error'"),
        ({"obs_noise": {"omega": -0.1}}, r"obs_noise\['omega'\] must be a standard deviation"),
        ({"obs_noise": {"omega": (0.1, 0.2)}}, r"obs_noise\['omega'\] needs one .* or 3"),
        ({"obs_noise": {"omega": float("nan")}}, r"obs_noise\['omega'\]"),
        ({"obs_noise": {"omega": True}}, r"obs_noise\['omega'\]"),
        ({"obs_noise": {}}, "obs_noise must be a non-empty dict"),
        ({"obs_noise": 0.1}, "obs_noise must be a non-empty dict"),
        ({"action_delay": -1}, "action_delay"),
        ({"action_delay": 1.5}, "action_delay"),
        ({"action_delay": True}, "action_delay"),
    ],
)
def test_bad_noise_and_delay_are_refused_naming_the_value(kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make(QUAD_ID, **kw)


def test_a_noise_table_too_large_for_memory_is_refused_naming_the_episode():
    """10^6 steps of the arm's 7 observation entries take 56 MB; 10^7
    steps would take 560 MB, above the 160 MB the table may take: refused at
    construction, naming the episode's length."""
    gym.make(ARM_ID, obs_noise={"q": 0.01}, episode_seconds=1e4)
    with pytest.raises(ValueError, match=r"episode_seconds=100000\.0 s at action_dt=0\.01 s"):
        gym.make(ARM_ID, obs_noise={"q": 0.01}, episode_seconds=1e5)


def test_numpy_scalars_are_accepted():
    env = gym.make(QUAD_ID, obs_noise={"omega": np.float32(0.1)}, action_delay=np.int64(2))
    assert env.unwrapped.action_delay == 2
    obs, _ = env.reset(seed=0)
    assert np.isfinite(obs).all()


@pytest.mark.parametrize("env_id", list(CASES))
def test_gymnasiums_checker_accepts_the_noisy_delayed_env(env_id):
    """Gymnasium's check_env resets with the same seed twice and expects the
    same observation: the noise is seeded with the env."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, obs_noise=CASES[env_id], action_delay=2)
    check_env(env.unwrapped, skip_render_check=True)

"""Each env's observation, reward and success are written once: the single
env and its native batch both call the env module's observation function,
``reward_terms`` and ``is_success`` (a probe put in their place shows up in
both), and agree bit for bit with each other (tests/test_vector_envs.py)."""

import gymnasium as gym
import numpy as np
import pytest

from ctrlgym.envs.arm import redundant_arm
from ctrlgym.envs.fjr import flexible_joint
from ctrlgym.envs.multirotor import hexarotor, quadrotor
from ctrlgym.envs.registration import ARM_ID, FJR_ID, HEXA_ID, QUAD_ID

# env id -> (module whose reward_terms it calls, module whose is_success it calls)
CASES = {
    ARM_ID: (redundant_arm, redundant_arm),
    FJR_ID: (flexible_joint, flexible_joint),
    QUAD_ID: (quadrotor, quadrotor),
    HEXA_ID: (quadrotor, hexarotor),
}
N = 2


def _probe_reward(real):
    def reward_terms(*args, **kwargs):
        terms = real(*args, **kwargs)
        first = next(iter(terms.values()))
        terms["probe"] = 0.0 * first + 7.0  # a float, or one per world
        return terms

    return reward_terms


def _probe_success(*args):
    # success everywhere: the short zero-action episodes below succeed nowhere
    return np.logical_or(np.ones_like(args[0], dtype=bool), True)


@pytest.mark.parametrize("env_id", list(CASES))
def test_the_single_env_and_the_batch_call_the_one_reward_and_success(env_id, monkeypatch):
    rmod, smod = CASES[env_id]
    kw = {"episode_seconds": 0.05}
    single = gym.make(env_id, **kw).unwrapped
    vec = gym.make_vec(env_id, N, vectorization_mode="vector_entry_point", **kw)
    if env_id == ARM_ID:  # the arm's C loop, not its world-by-world fallback
        assert vec.unwrapped.native
    zero = np.zeros(single.action_space.shape)

    def run():
        single.reset(seed=1)
        vec.reset(seed=1)
        for _ in range(single.max_steps):
            _, r, term, trunc, info = single.step(zero)
            _, rv, tv, uv, iv = vec.step(np.stack([zero] * N))
        assert term or trunc, "the episode did not end"
        assert (tv | uv).all()
        return r, info, rv, iv

    r0, info0, rv0, iv0 = run()
    assert not info0["is_success"] and not iv0["is_success"].any()
    monkeypatch.setattr(rmod, "reward_terms", _probe_reward(rmod.reward_terms))
    monkeypatch.setattr(smod, "is_success", _probe_success)
    r1, info1, rv1, iv1 = run()
    assert info1["reward_probe"] == 7.0 and r1 == pytest.approx(r0 + 7.0, abs=1e-9)
    np.testing.assert_array_equal(iv1["reward_probe"], [7.0] * N)
    np.testing.assert_allclose(rv1, rv0 + 7.0, atol=1e-9)
    assert info1["is_success"] is True
    assert iv1["is_success"].all()


# env id (keywords) -> the module function that makes its observation and info
OBSERVERS = {
    "arm": (ARM_ID, {}, redundant_arm, "observe_two_link"),
    "arm-n3": (ARM_ID, {"n_links": 3, "link_lengths": 1.0}, redundant_arm, "observe_general"),
    "fjr": (FJR_ID, {}, flexible_joint, "observe"),
    "quad": (QUAD_ID, {}, quadrotor, "observe"),
    "hexa": (HEXA_ID, {}, quadrotor, "observe"),
    "hexa-attitude": (HEXA_ID, {}, hexarotor, "attitude_terms"),
}


@pytest.mark.parametrize("case", list(OBSERVERS))
def test_the_single_env_and_the_batch_call_the_one_observation(case, monkeypatch):
    """A probe in place of the module's observation function shows up in the
    single env's and the batch's observations alike (its first entry +7)."""
    env_id, kw, module, name = OBSERVERS[case]
    kw = {"episode_seconds": 0.05, **kw}
    real = getattr(module, name)

    def probe(*args, **kwargs):
        out = real(*args, **kwargs)
        if name == "attitude_terms":  # (Psi, angle): the angle, into info
            return out[0], out[1] + 7.0
        obs = out[0]
        obs[..., 0] += 7.0
        return out

    single = gym.make(env_id, **kw).unwrapped
    vec = gym.make_vec(env_id, N, vectorization_mode="vector_entry_point", **kw)
    zero = np.zeros(single.action_space.shape)

    def step():  # a step: a batch's reset observes its worlds through the single env
        single.reset(seed=3)
        vec.reset(seed=3)
        return single.step(zero)[::4], vec.step(np.stack([zero] * N))[::4]

    (o0, i0), (v0, vi0) = step()
    monkeypatch.setattr(module, name, probe)
    (o1, i1), (v1, vi1) = step()
    if name == "attitude_terms":
        assert i1["att_error"] == i0["att_error"] + 7.0
        np.testing.assert_array_equal(vi1["att_error"], vi0["att_error"] + 7.0)
    else:
        assert o1[0] == o0[0] + 7.0 and (o1[1:] == o0[1:]).all()
        np.testing.assert_array_equal(v1[:, 0], v0[:, 0] + 7.0)


@pytest.mark.parametrize("name", ["sqrt", "acos"])
def test_the_batchs_functions_give_the_floats_bits_world_by_world(name):
    # The functions that are not IEEE operators are where the two kinds of
    # item can part: numpy's vectorised arccos is not libm's on AVX-512 CPUs
    # (it differed in the last bit for about 10 % of these inputs).
    from ctrlgym.envs.columns import COLUMNS, FLOATS

    x = np.random.default_rng(0).uniform(-1.1, 1.1 if name == "acos" else 4.0, 20_000)
    if name == "sqrt":
        x = np.abs(x)
    got = getattr(COLUMNS, name)(x)
    want = np.array([getattr(FLOATS, name)(v) for v in x.tolist()])
    assert np.array_equal(got, want), f"{np.count_nonzero(got != want)} of {x.size} differ"

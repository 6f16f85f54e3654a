"""The ranges of the keywords that scale physical parameters (``plant``,
``randomize``, ``controller_model``, ``obs_noise``).

What must hold: every value a scale factor produces is inside its
parameter's documented range (``env.PLANT``) or refused, with the keyword and
the value named, before MuJoCo's compiler sees it; a ``randomize`` box is
proven valid for every draw at construction (each coupled check at its worst
corner) or refused, so no reset can raise; and every plant that is accepted
simulates: a few steps stay finite and MuJoCo never flags them diverged.
The properties draw factors over the whole float64 range (subnormals,
1e-300, 1e300), noise standard deviations up to 1e308 and seeds up to 2**64.

Hypothesis runs derandomised (the same examples every run) with no database.
"""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ctrlgym.envs import plant
from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv
from ctrlgym.envs.fjr.flexible_joint import FlexibleJointArmEnv, stiffness_frequency
from ctrlgym.envs.multirotor.hexarotor import HexarotorEnv
from ctrlgym.envs.multirotor.quadrotor import QuadrotorEnv
from ctrlgym.envs.registration import ARM_ID, FJR_ID, HEXA_ID, QUAD_ID

SETTINGS = dict(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
CLASSES = {
    ARM_ID: RedundantArmEnv,
    FJR_ID: FlexibleJointArmEnv,
    QUAD_ID: QuadrotorEnv,
    HEXA_ID: HexarotorEnv,
}
# the multirotors' motor_tau is a plant parameter only with the keyword set
BASE_KW = {ARM_ID: {}, FJR_ID: {}, QUAD_ID: {"motor_tau": 0.02}, HEXA_ID: {"motor_tau": 0.02}}

#: a scale factor: anywhere in float64 (subnormal to 1e308), or near 1 where
#: most plants are valid, so that both outcomes are exercised
FACTOR = st.one_of(
    st.floats(min_value=5e-324, max_value=1e308, allow_nan=False, allow_infinity=False),
    st.sampled_from([5e-324, 1e-300, 1e-30, 1e30, 1e300]),
    st.floats(min_value=1e-3, max_value=1e3).filter(lambda x: x > 0),
    st.floats(min_value=0.3, max_value=3.0),
)


def _healthy_episode(env, seed: int, steps: int = 8) -> None:
    """A few steps with the neutral action: finite, never diverged."""
    obs, info = env.reset(seed=seed)
    assert np.isfinite(obs).all(), obs
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.neutral_action())
        assert np.isfinite(obs).all() and math.isfinite(reward), (obs, reward)
        assert not info["diverged"], env.plant
        if terminated or truncated:
            break


def _build_or_refuse(env_id, keyword, kw) -> bool:
    try:
        env = CLASSES[env_id](**BASE_KW[env_id], **kw)
    except ValueError as exc:
        msg = str(exc)
        assert env_id in msg and keyword in msg, (kw, msg)
        return False
    for seed in (0, 1, 2):
        _healthy_episode(env, seed)
    return True


@st.composite
def _plant_table(draw, env_id):
    names = sorted(CLASSES[env_id].PLANT)
    keys = draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True))
    return {k: draw(FACTOR) for k in keys}


@st.composite
def _randomize_table(draw, env_id):
    names = sorted(CLASSES[env_id].PLANT)
    keys = draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True))
    out = {}
    for k in keys:
        # a centre anywhere and a spread of up to +-50 % or of many decades
        c = draw(FACTOR)
        w = draw(st.one_of(st.floats(1.0, 1.5), st.floats(1.0, 1e300)))
        out[k] = (c / w, min(c * w, 1e308))
    return out


def _run_property(env_id, keyword, strategy, n):
    outcomes = []

    @settings(max_examples=n, **SETTINGS)
    @given(strategy(env_id))
    def prop(table):
        outcomes.append(_build_or_refuse(env_id, keyword, {keyword: table}))

    prop()
    # both branches ran, so the property is not vacuous
    print(f"{env_id} {keyword}: {sum(outcomes)} of {len(outcomes)} built")
    assert 0 < sum(outcomes) < len(outcomes), (sum(outcomes), len(outcomes))


@pytest.mark.parametrize("env_id", list(CLASSES))
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_plant_factors_over_float64_build_and_simulate_or_are_refused_by_name(env_id):
    _run_property(env_id, "plant", _plant_table, 30)


@pytest.mark.parametrize("env_id", list(CLASSES))
def test_randomize_boxes_over_float64_are_proven_or_refused_by_name(env_id):
    _run_property(env_id, "randomize", _randomize_table, 25)


@pytest.mark.parametrize(
    "env_id, kw, match",
    [
        # the issue's cases: each built silently and diverged in 1-5 steps, or
        # failed in MuJoCo's compiler without the keyword's name
        (ARM_ID, {"plant": {"link_masses": 1e-4}}, r"plant\['link_masses'\]=0.0001 gives"),
        (FJR_ID, {"plant": {"link_masses": 1e6}}, r"plant\['link_masses'\]=1000000.0 gives"),
        (QUAD_ID, {"plant": {"mass": 1e300}}, r"plant\['mass'\]=1e\+300 gives mass=4.34e\+300 kg"),
        (QUAD_ID, {"plant": {"mass": 1e-300}}, r"plant\['mass'\]=1e-300 gives"),
        (
            QUAD_ID,
            {"randomize": {"mass": (0.5, 1e9)}},
            r"randomize\['mass'\]=\(0.5, 1000000000.0\) gives mass=4340000000.0 kg",
        ),
        (ARM_ID, {"controller_model": {"link_masses": 1e-9}}, r"controller_model\['link_masses'\]"),
        (
            QUAD_ID,
            {"obs_noise": {"omega": 1e308}},
            r"obs_noise\['omega'\] must be .* \[0, 1e\+06\]",
        ),
        (FJR_ID, {"viscous_friction": 1e5}, r"viscous_friction must be in \[0, 10000\]"),
        # RK4 integrates the viscous damping explicitly: b / B = 3000 1/s at 1 ms
        (
            FJR_ID,
            {"viscous_friction": 300.0, "sim_dt": 0.001},
            "does not resolve the motor friction",
        ),
        (
            FJR_ID,
            {"plant": {"viscous_friction": 30.0}, "viscous_friction": 10.0},
            r"sim_dt \* max\(b / B, c / \(B v_s\)\) = 3.00 must",
        ),
    ],
)
def test_the_issues_out_of_range_plants_are_refused_by_name(env_id, kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, **kw)


def test_an_interior_randomize_draw_is_covered_by_the_worst_corner():
    # K x 50 with the link masses x 0.3 is the corner that breaks sim_dt * omega
    # < 2; the all-low (K x 1, m x 0.3) and all-high (K x 50, m x 1) corners do
    # not (7 of 30 resets raised before)
    for corner in ({"K": (1.0, 1.0), "link_masses": (0.3, 0.3)}, {"K": (50.0, 50.0)}):
        gym.make(FJR_ID, randomize=corner)
    with pytest.raises(ValueError, match=r"the factors \{'K': 50.0, 'link_masses': 0.3\}"):
        gym.make(FJR_ID, randomize={"K": (1.0, 50.0), "link_masses": (0.3, 1.0)})


def test_a_check_that_is_not_monotone_in_a_factor_refuses_its_range():
    with pytest.raises(ValueError, match=r"randomize\['link_lengths'\].*not monotone"):
        gym.make(FJR_ID, randomize={"link_lengths": (0.9, 1.1)})
    gym.make(FJR_ID, plant={"link_lengths": 1.1})  # a fixed value is checked exactly
    gym.make(FJR_ID, n_links=1, randomize={"link_lengths": (0.5, 2.0)})  # monotone for one link


@settings(max_examples=40, **SETTINGS)
@given(
    st.floats(1.0, 2.0),
    st.floats(0.2, 1.0),
    st.floats(0.5, 1.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
)
def test_the_fjr_stiffness_check_is_monotone_as_its_constraint_declares(k_hi, m_lo, b_lo, u, v, w):
    """omega of any draw in the box is at most omega at the declared worst
    corner (K high, masses and B low): the premise of the box proof."""
    env = FlexibleJointArmEnv()
    nominal = env.plant_nominal
    box = {"K": (1.0, k_hi), "link_masses": (m_lo, 1.0), "B": (b_lo, 1.0)}
    (constraint,) = [c for c in env._plant_constraints() if "omega" in c.what]
    worst = {
        n: np.full(np.size(nominal[n]), r[1] if constraint.worse[n] > 0 else r[0])
        for n, r in box.items()
    }
    draw = {
        "K": np.array([1.0 + u * (k_hi - 1.0), 1.0 + v * (k_hi - 1.0)]),
        "link_masses": np.array([m_lo + w * (1.0 - m_lo), m_lo + u * (1.0 - m_lo)]),
        "B": np.array([b_lo + v * (1.0 - b_lo), b_lo + w * (1.0 - b_lo)]),
    }

    def omega(factors):
        values = plant.scaled(nominal, factors)
        model = mujoco.MjModel.from_xml_string(env._plant_xml(values))
        return stiffness_frequency(model, values["K"])

    assert omega(draw) <= omega(worst) * (1 + 1e-12)


@settings(max_examples=25, **SETTINGS)
@given(st.floats(0.0, 1e308), st.integers(0, 2**64 - 1))
def test_noise_up_to_1e308_and_seeds_up_to_2_64_give_finite_observations_or_an_error(std, seed):
    try:
        env = gym.make(QUAD_ID, obs_noise={"omega": std})
    except ValueError as exc:
        assert "obs_noise['omega']" in str(exc) and std > 1e6
        return
    obs, _ = env.reset(seed=seed)
    obs, *_ = env.step(env.unwrapped.neutral_action())
    assert np.isfinite(obs).all()

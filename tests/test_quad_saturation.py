"""The geometric controllers under saturation (docs/theory.md (99a), (109), (109a)):
the bounded force command and the prioritised rotor allocation of ``se3`` and
``se3-simple``.

Each property is checked against an independent computation: finite
differences for the derivatives of the bounded command, a scan over the
collective thrust for the allocation, and closed-loop flights of the default
env for the hover starts that used to crash.
"""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from ctrlgym.controllers.flatness import allocation_inverse
from ctrlgym.controllers.geometric import (
    SE3,
    SE3Gains,
    SE3Simple,
    bound_force_command,
)
from ctrlgym.envs.multirotor.model import prioritised_roll_pitch_thrust

ID = "ctrlgym/Quadrotor-v0"
ALLOCATIONS = ("priority", "yaw-last", "clip")
LIFT, TAN = 10.0, np.tan(np.radians(45.0))


def _curve(t, c):
    """A(t) = c0 + c1 t + c2 t^2 + c3 t^3 (rows of c: (4, k, 3)) and its two derivatives."""
    return (
        c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3,
        c[1] + 2 * c[2] * t + 3 * c[3] * t**2,
        2 * c[2] + 6 * c[3] * t,
    )


def _cases():
    """Rows of A with no bound active, the lift bound, the tilt bound and both."""
    rng = np.random.default_rng(3)
    base = np.array(
        [
            [1.0, -2.0, 40.0],  # inside: 3 deg of tilt
            [0.5, 0.3, 4.0],  # A3 < 10 N, horizontal within 45 deg of the clamped A3
            [30.0, -20.0, 25.0],  # 55 deg of tilt
            [12.0, 9.0, -5.0],  # pushing down and wide: both bounds
        ]
    )
    c = rng.normal(scale=0.5, size=(4, 4, 3))
    c[0] = base
    return c


def test_bounded_command_meets_its_bounds_and_leaves_free_rows_bit_for_bit():
    A, A_dot, A_ddot = _curve(0.0, _cases())
    B, B_dot, B_ddot = bound_force_command(A, A_dot, A_ddot, LIFT, TAN)
    assert np.array_equal(B[0], A[0]) and np.array_equal(B_dot[0], A_dot[0])
    assert np.array_equal(B_ddot[0], A_ddot[0])
    assert np.all(B[:, 2] >= LIFT)
    tilt = np.arctan2(np.linalg.norm(B[:, :2], axis=1), B[:, 2])
    assert np.all(tilt <= np.radians(45.0) + 1e-12)
    # the direction of the horizontal part is kept; the tilt bound is reached exactly
    for i in (2, 3):
        cross = A[i, 0] * B[i, 1] - A[i, 1] * B[i, 0]
        assert cross == pytest.approx(0.0, abs=1e-9)
        assert np.dot(A[i, :2], B[i, :2]) > 0
        assert tilt[i] == pytest.approx(np.radians(45.0), abs=1e-12)
    assert B[1, 2] == LIFT and np.array_equal(B[1, :2], A[1, :2])  # only the lift bound
    assert B[2, 2] == A[2, 2]  # only the tilt bound


def test_bounded_command_derivatives_are_its_finite_differences():
    c, h = _cases(), 1e-4
    A, A_dot, A_ddot = _curve(0.0, c)
    _, B_dot, B_ddot = bound_force_command(A, A_dot, A_ddot, LIFT, TAN)
    Bp = bound_force_command(*_curve(h, c), LIFT, TAN)[0]
    Bm = bound_force_command(*_curve(-h, c), LIFT, TAN)[0]
    B0 = bound_force_command(A, A_dot, A_ddot, LIFT, TAN)[0]
    # central differences: error h^2/6 |B'''| and h^2/12 |B''''|; the curves' third
    # derivatives are O(1) N/s^3 and the bound's curvature O(1/|A|), so 1e-6 is
    # well above the truncation error (~1e-8) and far below the derivatives (O(1))
    fd1 = (Bp - Bm) / (2 * h)
    fd2 = (Bp - 2 * B0 + Bm) / h**2
    np.testing.assert_allclose(B_dot, fd1, atol=1e-6)
    np.testing.assert_allclose(B_ddot, fd2, atol=2e-5)  # roundoff 4 eps |B| / h^2 ~ 4e-6
    assert np.abs(B_dot).max() > 0.1 and np.abs(B_ddot).max() > 0.1  # not trivially zero


D, C = 0.315, 8.004e-4
ALLOC_INV = allocation_inverse(D, C)
LO, HI = np.zeros(4), np.full(4, 26.6)


def _wrenches(n=2000, seed=0):
    """[f, M1, M2] rows from hover-like to far beyond the rotor limits."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(-20.0, 140.0, n)
    M = rng.normal(scale=rng.choice([0.5, 3.0, 20.0], size=(n, 1)), size=(n, 2))
    return np.column_stack([f, M])


def _rotors(w):
    return w @ ALLOC_INV[:, :3].T


def test_priority_fits_every_rotor_and_changes_nothing_that_fits():
    w = _wrenches()
    out = prioritised_roll_pitch_thrust(w, ALLOC_INV, LO, HI)
    rot = _rotors(out)
    assert np.all(rot >= LO - 1e-9) and np.all(rot <= HI + 1e-9)
    fits = np.all((_rotors(w) >= LO) & (_rotors(w) <= HI), axis=1)
    assert 0.1 < fits.mean() < 0.9  # both kinds of rows are tested
    assert np.array_equal(out[fits], w[fits])


@pytest.mark.parametrize("idle", [0.0, 10.6])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_priority_keeps_roll_pitch_before_thrust_and_never_raises_it(idle):
    """Against a scan over the collective f' (1 mN apart), with F = max(f,
    f_idle) for a row that does not fit: (M1, M2) is kept exactly whenever
    some f' <= F fits it, and f is then the largest such f' (lowered only as
    far as needed); otherwise (M1, M2) keeps its direction and no 0.1 %
    larger scale fits at any f' <= F. A command below every rotor's range
    (F <= 4 f_min, here f < 0 and no idle) keeps no roll/pitch and gets the smallest collective of the
    box. (10.6 N is the default env's idle collective, lift_min m g.)"""
    w = _wrenches(150, seed=1)
    out = prioritised_roll_pitch_thrust(w, ALLOC_INV, LO, HI, idle)
    grid = np.linspace(-50.0, 200.0, 250_001)
    kinds = set()
    for row, new in zip(w, out):
        if np.all((_rotors(row) >= LO) & (_rotors(row) <= HI)):
            assert np.array_equal(new, row)
            continue
        top = max(row[0], idle)
        below = grid <= top + 1e-12

        def fits(scale):
            rotors = grid[:, None] / 4 + scale * (ALLOC_INV[:, 1:3] @ row[1:])[None, :]
            return below & np.all((rotors >= LO) & (rotors <= HI), axis=1)

        if top <= 4 * LO.max():
            kinds.add("below")
            assert np.array_equal(new[1:], [0.0, 0.0])
            assert new[0] == pytest.approx(4 * LO.max(), abs=1e-9)
            continue
        ok = fits(1.0)
        if ok.any():
            kinds.add("kept")
            assert np.array_equal(new[1:], row[1:])
            assert new[0] == pytest.approx(grid[ok].max(), abs=2e-3)
            assert new[0] <= top
        else:
            kinds.add("scaled")
            s = np.linalg.norm(new[1:]) / np.linalg.norm(row[1:])
            assert 0 <= s < 1
            np.testing.assert_allclose(new[1:], s * row[1:], rtol=1e-12)
            assert new[0] <= top + 1e-9
            assert not fits(1.001 * s + 1e-9).any()  # no larger scale fits
    assert kinds == ({"below", "kept", "scaled"} if idle == 0 else {"kept", "scaled"})


@pytest.mark.parametrize("cls", [SE3, SE3Simple])
def test_unsaturated_commands_are_the_plain_inverse(cls):
    """Near hover (level, small errors) no bound is active: 'priority',
    'yaw-last' and 'clip' give the same rotor thrusts, bit for bit, and so do
    bounds that cannot bind."""
    env = gym.make(ID)
    obs, _ = env.reset(seed=1000)
    rng = np.random.default_rng(0)
    obs = np.repeat(obs[None], 50, axis=0)
    s = env.unwrapped.obs_slices
    obs[:, s["pos_error"]] = rng.uniform(-0.05, 0.05, (50, 3))
    obs[:, s["vel_error"]] = rng.uniform(-0.05, 0.05, (50, 3))
    obs[:, s["R"]] = np.eye(3).ravel()
    # the yaw authority is small (|M3| <= 4 c f_max = 0.085 N m): a yaw rate
    # of 0.1 rad/s already saturates the rotors, so the yaw rate is kept tiny
    obs[:, s["omega"]] = rng.uniform(-0.1, 0.1, (50, 3)) * [1.0, 1.0, 0.01]
    pol = cls(env)
    f, M, *_ = pol.commands(obs)
    plain = np.column_stack([f, M]) @ pol.alloc_inv.T  # (95), no saturation handling
    fits = np.all((plain >= 0.0) & (plain <= env.action_space.high), axis=1)
    assert fits.mean() > 0.5  # the rest saturate through the tiny yaw authority
    acts = {a: cls(env, cls.Gains(allocation=a)).predict(obs)[0] for a in ALLOCATIONS}
    for a in ALLOCATIONS:
        np.testing.assert_allclose(acts[a][fits], plain[fits], rtol=0, atol=1e-12)  # matmul order
        assert np.array_equal(acts[a][fits], acts["clip"][fits]), a
    loose = cls(env, cls.Gains(tilt_max=1.5, lift_min=0.0)).commands(obs)
    for x, y in zip(loose, pol.commands(obs)):
        assert np.array_equal(x, y)


def _hover(policy, env, seed):
    obs, _ = env.reset(seed=seed)
    while True:
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        if term or trunc:
            return (not term) and info["pos_error"] < 0.05, info


@pytest.mark.parametrize("cls", [SE3, SE3Simple])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_the_hover_start_that_flipped_now_holds(cls):
    """Seed 16 of the default env starts 0.41 m above the target climbing at
    0.48 m/s: the commanded lift was 6.6 % of m g. With the previous
    behaviour (only the yaw limited, no bound on the command) the vehicle
    flips and hits the floor; with the defaults it hovers within 5 cm."""
    env = gym.make(ID)
    ok, info = _hover(cls(env), env, 16)
    assert ok, info
    old = dataclasses.replace(cls.Gains(), allocation="yaw-last", tilt_max=1.5707, lift_min=0.0)
    ok, info = _hover(cls(env, old), env, 16)
    assert not ok and info["ground_contact"], info


def test_new_gains_are_checked_with_their_units():
    with pytest.raises(ValueError, match=r"tilt_max must be a number in \(0, pi/2\) \[rad\]"):
        SE3Gains(tilt_max=1.6)
    with pytest.raises(ValueError, match=r"lift_min must be a number in \[0, 1\) \[-\]"):
        SE3Gains(lift_min=-0.1)
    with pytest.raises(ValueError, match="allocation must be"):
        SE3Gains(allocation="pinv")
    assert SE3Gains(tilt_max=np.float32(0.5)).tilt_max == np.float32(0.5)

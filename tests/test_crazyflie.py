"""The Crazyflie preset of ``ctrlgym/Quadrotor-v0`` (``vehicle="crazyflie"``)
and the rotor allocation read from the compiled model.

The allocation A of [f, M1, M2, M3] = A f_i is computed from the model's
rotor sites and gears (:func:`ctrlgym.envs.multirotor.model.allocation_matrix`);
it is checked against MuJoCo's own actuator forces (the generalised force
of unit thrusts, mapped to Lee's body frame), for the "+" vehicle of Lee
2010 (where it is docs/theory.md (94)) and the "X" of the Crazyflie.
"""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ctrlgym import controllers
from ctrlgym.controllers.flatness import thrust_allocation
from ctrlgym.controllers.geometric import LEE_J_ROLL_PITCH, LEE_MASS, SE3Gains
from ctrlgym.envs.multirotor.model import (
    CRAZYFLIE,
    P,
    allocation_matrix,
    crazyflie_thrust_limits,
    vehicle_parameters,
)
from ctrlgym.envs.registration import QUAD_ID


def _wrench_of_unit_thrusts(model) -> np.ndarray:
    """Column i: [f, M1, M2, M3] in Lee's body frame of f_i = 1 N alone, from
    MuJoCo's qfrc_actuator at the level pose (free joint: force in the world
    frame = body frame here, torque in the body frame)."""
    data = mujoco.MjData(model)
    out = np.zeros((4, 4))
    for i in range(4):
        mujoco.mj_resetData(model, data)
        data.ctrl[:] = 0.0
        data.ctrl[i] = 1.0  # (no rotor lag here: the force is the control)
        mujoco.mj_forward(model, data)
        F, M = data.qfrc_actuator[:3], data.qfrc_actuator[3:6]
        F_lee, M_lee = P @ F, P @ M
        out[:, i] = (-F_lee[2], *M_lee)  # thrust f = -F . b3
    return out


@pytest.mark.parametrize("vehicle", ["default", "crazyflie"])
def test_the_allocation_is_mujocos_actuator_wrench(vehicle):
    model = gym.make(QUAD_ID, vehicle=vehicle).unwrapped.model
    np.testing.assert_allclose(
        allocation_matrix(model), _wrench_of_unit_thrusts(model), rtol=1e-12, atol=1e-15
    )


def test_the_plus_vehicle_is_theory_94_and_the_crazyflie_an_x():
    p = vehicle_parameters(gym.make(QUAD_ID).unwrapped.model)
    assert np.array_equal(p["allocation"], thrust_allocation(0.315, 8.004e-4))
    cf = vehicle_parameters(gym.make(QUAD_ID, vehicle="crazyflie").unwrapped.model)
    a = CRAZYFLIE["arm_length"] / math.sqrt(2)
    c = CRAZYFLIE["k_m"] / CRAZYFLIE["k_eta"]
    # RotorPy's r1..r4 = a (1, 1), a (1, -1), a (-1, -1), a (-1, 1) (x forward, y
    # left); in Lee's frame y flips: M1 = -r_y,Lee f = +y_mj f, M2 = x f; the
    # reaction torque about b3 (down) is -direction c f
    x = np.array([a, a, -a, -a])
    y_mj = np.array([a, -a, -a, a])
    expected = np.array([np.ones(4), y_mj, x, -c * np.array(CRAZYFLIE["directions"])])
    np.testing.assert_allclose(cf["allocation"], expected, rtol=1e-12)
    assert cf["m"] == 0.03
    np.testing.assert_allclose(np.diag(cf["J"]), CRAZYFLIE["J"])


def test_crazyflie_limits_come_from_the_rotor_speeds():
    env = gym.make(QUAD_ID, vehicle="crazyflie").unwrapped
    lo, hi = env.action_space.low, env.action_space.high
    np.testing.assert_array_equal(lo, 0.0)
    np.testing.assert_allclose(hi, 2.3e-8 * 2500.0**2)  # 0.14375 N
    assert crazyflie_thrust_limits() == (0.0, 2.3e-8 * 2500.0**2)
    # thrust to weight 1.95: hover needs half the range
    assert 4 * hi[0] / (0.03 * 9.81) == pytest.approx(1.954, rel=1e-3)


def test_gains_scale_with_the_vehicle():
    env = gym.make(QUAD_ID, vehicle="crazyflie")
    g, lee = controllers.make("se3", env).gains, SE3Gains()
    s_m = 0.03 / LEE_MASS
    s_J = 1.43e-5 / LEE_J_ROLL_PITCH
    assert g.k_x == pytest.approx(lee.k_x * s_m) and g.k_v == pytest.approx(lee.k_v * s_m)
    assert g.k_R == pytest.approx(lee.k_R * s_J) and g.k_Omega == pytest.approx(lee.k_Omega * s_J)
    # per unit mass and inertia the loops are Lee's: 16 1/s^2 and 5.6 1/s
    assert g.k_x / 0.03 == pytest.approx(16.0) and g.k_v / 0.03 == pytest.approx(5.6)
    assert controllers.make("se3", gym.make(QUAD_ID)).gains == lee  # Lee's vehicle: as stated


TASKS = ("hover", "setpoint", "circle", "figure8", "minsnap")


def _fly(env, policy, seeds):
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        while True:
            obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
            if term or trunc:
                break
        out.append((bool(info["is_success"]), bool(term), info["pos_error"]))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("motor_tau", [None, CRAZYFLIE["tau_m"]])
@pytest.mark.parametrize("name", ["se3", "se3-simple"])
@pytest.mark.parametrize("task", TASKS)
def test_se3_flies_every_task_of_the_crazyflie(task, name, motor_tau):
    """3 seeded episodes of each task, with and without RotorPy's 72 ms
    motor lag: all succeed (within 5 cm at the end, no crash); measured
    final errors <= 1.1 mm. (Many more starts: ``train.py starts --env
    ctrlgym/Quadrotor-v0 --variant crazyflie --env-kw task=...``.)"""
    env = gym.make(QUAD_ID, vehicle="crazyflie", task=task, motor_tau=motor_tau)
    results = _fly(env, controllers.make(name, env), range(3))
    assert all(ok and not crashed for ok, crashed, _ in results), results
    assert max(e for *_, e in results) < 2e-3

"""An independent simulator as referee: the Crazyflie preset of
``ctrlgym/Quadrotor-v0`` against RotorPy's multirotor (``rotorpy`` 3.0, in
the test extra), open loop on the same rotor-speed sequences.

The two sides:

- RotorPy: ``rotorpy.vehicles.multirotor.Multirotor`` with its Crazyflie
  parameters (I_zz lowered to 2.86e-5 kg m^2 as in our preset: RotorPy's
  2.89e-5 is no rigid body's), aerodynamics off (``aero=False``), and its
  equations of motion ``_s_dot_fn`` integrated by SciPy's DOP853 at
  rtol = atol = 1e-12 over each 10 ms hold. The motor lag is taken out of
  both sides: RotorPy's tau_m = inf (its rotor speeds stay where each hold
  sets them), our ``motor_tau=None``.
- ours: the env at its 1 ms RK4 step, action f_i = k_eta w_i^2.

Frames and numbering: RotorPy's world and body frames are MuJoCo's (z up;
x forward, y left) and its rotors r1..r4, at +-45 deg with directions
(1, -1, 1, -1), are our rotors 1..4 in the same places (the preset is built
from them), so position is ``data.qpos[:3]`` against RotorPy's x, and
attitude the rotation of ``data.qpos[3:7]`` (w, x, y, z) against RotorPy's q
(x, y, z, w). Our RK4's error per step is O(h^5) of the smooth rigid-body
flow; over 1 s at h = 1 ms it is far below the 1e-4 m, 1e-4 rad the
comparison allows. Measured over 1 s: at most 1.7e-11 m and 3.5e-12 rad
(the doublets move the vehicle 1.16 m and tilt it 0.375 rad; the yaw step
turns it 3.1 rad).
"""

import copy

import gymnasium as gym
import numpy as np
import pytest
from rotorpy.vehicles.crazyflie_params import quad_params as CF_PARAMS
from rotorpy.vehicles.multirotor import Multirotor
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from ctrlgym.envs.multirotor.model import CRAZYFLIE
from ctrlgym.envs.registration import QUAD_ID

HOLD = 0.01  # [s] each rotor-speed command is held this long (the env's action_dt)
W_HOVER = float(np.sqrt(CRAZYFLIE["mass"] * 9.81 / (4 * CRAZYFLIE["k_eta"])))  # 1788.5 rad/s


def _rotorpy_vehicle():
    params = copy.deepcopy(CF_PARAMS)
    params["Izz"] = CRAZYFLIE["J"][2]
    params["tau_m"] = np.inf  # no motor lag: the rotor speeds are the commands
    return Multirotor(params, aero=False, control_abstraction="cmd_motor_speeds")


def _rotorpy(speeds):
    vehicle = _rotorpy_vehicle()
    s = np.zeros(20)
    s[6:10] = (0.0, 0.0, 0.0, 1.0)
    path = [s.copy()]
    for w in speeds:
        s[16:] = w  # the hold's rotor speeds
        sol = solve_ivp(
            lambda t, y, w=w: vehicle._s_dot_fn(t, y, w),
            (0.0, HOLD),
            s,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        s = sol.y[:, -1].copy()
        s[6:10] /= np.linalg.norm(s[6:10])  # RotorPy renormalises after each step too
        path.append(s.copy())
    return np.array(path)


def _ours(speeds):
    env = gym.make(
        QUAD_ID, vehicle="crazyflie", box=100.0, floor_depth=100.0, episode_seconds=10.0
    ).unwrapped
    env.reset(seed=0, options={"p": [0, 0, 0], "v": [0, 0, 0], "R": np.eye(3), "omega": [0, 0, 0]})
    path = [np.r_[env.data.qpos[:3], env.data.qpos[3:7]]]
    for w in speeds:
        env.step(CRAZYFLIE["k_eta"] * np.asarray(w) ** 2)
        path.append(np.r_[env.data.qpos[:3], env.data.qpos[3:7]])
    return np.array(path)


def _sequence(kind, seconds=1.0):
    """Rotor speeds [rad/s] per 10 ms hold: hover, a doublet of +-3 % (about
    x: rotors 1 and 4, on +y, against 2 and 3; about y: 3 and 4, on -x,
    against 1 and 2), or a yaw step (the +1 rotors against the -1 ones)."""
    n = int(round(seconds / HOLD))
    out = np.full((n, 4), W_HOVER)
    d = 0.03 * W_HOVER
    pattern = {
        "hover": np.zeros(4),
        "roll": np.array([1.0, -1.0, -1.0, 1.0]),
        "pitch": np.array([-1.0, -1.0, 1.0, 1.0]),
        "yaw": np.array([1.0, -1.0, 1.0, -1.0]),
    }[kind]
    if kind == "yaw":
        out[10:] += d * pattern  # a step at 0.1 s
    else:  # + for 0.1 s, - for 0.1 s, then hover
        out[10:20] += d * pattern
        out[20:30] -= d * pattern
    return out


def _attitude_gap(q_mj, q_rp) -> np.ndarray:
    """Angle [rad] of R_rp^T R_mj per row (MuJoCo w,x,y,z; RotorPy x,y,z,w)."""
    R_mj = Rotation.from_quat(np.c_[q_mj[:, 1:], q_mj[:, :1]])
    R_rp = Rotation.from_quat(q_rp)
    return (R_rp.inv() * R_mj).magnitude()


@pytest.mark.parametrize("kind", ["hover", "roll", "pitch", "yaw"])
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_open_loop_rotor_speeds_fly_the_same_in_rotorpy_and_in_ctrlgym(kind):
    speeds = _sequence(kind)
    ours, ref = _ours(speeds), _rotorpy(speeds)
    pos_gap = np.abs(ours[:, :3] - ref[:, 0:3]).max()
    att_gap = _attitude_gap(ours[:, 3:7], ref[:, 6:10]).max()
    assert pos_gap < 1e-4 and att_gap < 1e-4
    assert pos_gap < 1e-9 and att_gap < 1e-9  # measured: the integrators agree this far
    # and the sequence moved the vehicle (a test that cannot fail would not)
    moved = np.abs(ref[:, 0:3]).max()
    turned = _attitude_gap(np.tile([1.0, 0, 0, 0], (len(ref), 1)), ref[:, 6:10]).max()
    if kind == "hover":
        assert moved < 1e-9 and turned < 1e-9
    else:
        assert turned > 0.05  # rad


def test_the_preset_is_rotorpys_vehicle():
    """Mass, inertia (but I_zz), rotor positions, directions and the
    allocation of RotorPy's Crazyflie are the preset's."""
    from ctrlgym.envs.multirotor.model import vehicle_parameters

    env = gym.make(QUAD_ID, vehicle="crazyflie").unwrapped
    rp = _rotorpy_vehicle()
    assert env.model.body_mass[env.body_id] == rp.mass
    np.testing.assert_array_equal(env.model.body_inertia[env.body_id][:2], [rp.Ixx, rp.Iyy])
    sites = np.array([env.model.site_pos[env.model.site(f"rotor{i}").id] for i in range(1, 5)])
    np.testing.assert_allclose(sites, rp.rotor_geometry, rtol=1e-9, atol=1e-15)
    # RotorPy's f_to_TM is [f, M_x, M_y, M_z] in its body frame (z up); ours is
    # Lee's [f, M1, M2, M3] (b2, b3 flipped: M2, M3 change sign)
    A = vehicle_parameters(env.model)["allocation"]
    np.testing.assert_allclose(A * np.array([[1], [1], [-1], [-1]]), rp.f_to_TM, rtol=1e-9)


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_closed_loop_the_simulators_agree_and_se3_tracks_better():
    """RotorPy's SE3Control and ctrlgym's se3 on the circle (3 s, with the
    72 ms motor lag), each flown in both simulators: for each controller the
    two RMS errors agree to 1 % (the motor models differ at second order:
    RotorPy lags the rotor speed, ctrlgym the thrust), and se3, which feeds
    the commanded attitude's rates forward, tracks better: 2.85 times over
    these 3 s (1.85 cm against 5.27 cm, the start transient included), 5.3
    times over 10 s (``reproduce crazyflie``)."""
    from ctrlgym.baselines.experiments import crazyflie as C

    rms = {
        (c, sim): fly(c, "circle", 0, 3.0)
        for c in ("se3", "rotorpy")
        for sim, fly in (("ctrlgym", C.fly_ctrlgym), ("rotorpy", C.fly_rotorpy))
    }
    for c in ("se3", "rotorpy"):
        assert rms[(c, "ctrlgym")] == pytest.approx(rms[(c, "rotorpy")], rel=0.01), rms
    assert rms[("rotorpy", "rotorpy")] > 2.5 * rms[("se3", "rotorpy")], rms

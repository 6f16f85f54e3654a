"""``python train.py reproduce crazyflie``: the Crazyflie preset against
RotorPy (an independent multirotor simulator, ``pip install rotorpy``),
closed loop: RotorPy's stock ``SE3Control`` and ctrlgym's ``se3``, each
flown in each simulator, on the same references.

- The vehicle: ``vehicle="crazyflie"`` with its 72 ms motor lag (the
  ``crazyflie`` variant); in RotorPy its ``Multirotor`` with the same
  parameters (I_zz 2.86e-5 kg m^2, see :data:`ctrlgym.envs.multirotor.model.CRAZYFLIE`),
  aerodynamics off, its rotor-speed lag tau_m = 0.072 s, stepped with its own
  ``step`` (SciPy's RK45, here at rtol 1e-9, atol 1e-12, since RotorPy's
  default rtol 1e-3 would add errors of the size measured).
- The references: the env's ``circle`` (1 m, 0.2 Hz) and ``minsnap``
  (seeded waypoints), 10 s, given to RotorPy's controller as its flat
  outputs (position and its derivatives to snap, yaw and its rate) in its
  z-up frame: x = P p_des, yaw = -psi (Lee's psi turns about e3, down).
- The controllers act every 10 ms in both simulators: RotorPy's as rotor
  speeds (thrust k_eta w^2 in ours), ctrlgym's ``se3`` as thrusts (speeds
  sqrt(f / k_eta) in RotorPy); ctrlgym's observation of a RotorPy state is
  built by the env's own ``observe()`` on that state.

RotorPy's ``SE3Control`` follows Lee et al. (2010) but feeds back
Omega_des = (0, 0, yaw_dot) only, without the rates of the commanded
attitude, and its own gains (k_p = (6.5, 6.5, 15) 1/s^2, k_d = (4, 4, 9) 1/s,
k_R = 310 1/s^2, k_Omega = 57 1/s, per unit mass and inertia). The result
is the RMS position error of each (controller, simulator, reference).
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from ... import controllers
from ...envs.multirotor.model import CRAZYFLIE, P
from ...envs.registration import QUAD_ID

HOLD = 0.01  # [s] the controllers' period in both simulators


def rotorpy_classes():
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as exc:
        raise RuntimeError(
            f"reproduce crazyflie needs RotorPy ({exc}): pip install 'rotorpy>=3.0,<4' "
            "(it is in ctrlgym's test extra)"
        ) from None
    return SE3Control, quad_params, Multirotor


def rotorpy_params(motor_tau=CRAZYFLIE["tau_m"]) -> dict:
    """RotorPy's Crazyflie parameters with the preset's I_zz and this lag.

    Args:
        motor_tau: the rotor-speed lag tau_m [s] (default: the preset's, 0.072 s).

    Returns:
        A copy of RotorPy's ``quad_params`` with ``Izz`` and ``tau_m`` set.

    Raises:
        RuntimeError: RotorPy is not installed.
    """
    _, quad_params, _ = rotorpy_classes()
    params = copy.deepcopy(quad_params)
    params["Izz"] = CRAZYFLIE["J"][2]
    params["tau_m"] = motor_tau
    return params


def _env(task, seed, seconds):
    env = gym.make(
        QUAD_ID,
        vehicle="crazyflie",
        motor_tau=CRAZYFLIE["tau_m"],
        task=task,
        episode_seconds=seconds,
        box=100.0,
        floor_depth=100.0,
    ).unwrapped
    env.reset(seed=seed)
    return env


def flat_outputs(ref, t) -> dict:
    """The reference at t as RotorPy's flat outputs (its z-up frame).

    Args:
        ref: a quadrotor reference (``ref(t) -> (p, v, a, j, s)`` and
            ``ref.yaw(t)``, Lee's frame, e3 down).
        t: the time [s].

    Returns:
        RotorPy's flat-output dict: ``x`` [m], ``x_dot`` [m/s], ``x_ddot`` [m/s^2],
            ``x_dddot`` [m/s^3], ``x_ddddot`` [m/s^4] (mapped by P to z up),
            ``yaw`` [rad] and ``yaw_dot`` [rad/s] (negated).
    """
    p, v, a, j, s = (P @ np.asarray(x, float) for x in ref(t)[:5])
    psi, psi_dot, _ = (float(x) for x in ref.yaw(t))
    return {
        "x": p,
        "x_dot": v,
        "x_ddot": a,
        "x_dddot": j,
        "x_ddddot": s,
        "yaw": -psi,
        "yaw_dot": -psi_dot,
    }


def rotorpy_state(env) -> dict:
    """RotorPy's state dict of the env's current state.

    Args:
        env: the unwrapped Quadrotor env (its MuJoCo ``data``).

    Returns:
        The dict of ``x`` [m] and ``v`` [m/s] (MuJoCo's world frame, z up), ``q``
            the attitude quaternion (x, y, z, w) and ``w`` the angular velocity
            [rad/s] (``qvel[3:6]``).
    """
    d = env.data
    w, x, y, z = d.qpos[3:7]
    return {
        "x": d.qpos[:3].copy(),
        "v": d.qvel[:3].copy(),
        "q": np.array([x, y, z, w]),
        "w": d.qvel[3:6].copy(),
    }


def observe_rotorpy_state(env, state) -> np.ndarray:
    """ctrlgym's observation of a RotorPy state (written into a scratch copy
    of the env's data at the state's time).

    Args:
        env: the unwrapped Quadrotor env; the state is written into its ``data``
            (the caller sets ``data.time``).
        state: a RotorPy state dict (``x``, ``v``, ``q`` as (x, y, z, w), ``w``).

    Returns:
        The env's observation (``env.observe()``) of that state.
    """
    d = env.data
    x, y, z, w = state["q"]
    d.qpos[:3], d.qpos[3:7] = state["x"], (w, x, y, z)
    d.qvel[:3], d.qvel[3:6] = state["v"], state["w"]
    mujoco.mj_forward(env.model, d)
    return env.observe()


def fly_ctrlgym(controller: str, task: str, seed: int, seconds: float) -> float:
    """RMS position error [m] of ``controller`` ('se3' or 'rotorpy') in ctrlgym.

    Args:
        controller: ``se3`` (ctrlgym's); any other name flies RotorPy's
            ``SE3Control``.
        task: the env's reference (``circle`` or ``minsnap``).
        seed: the reset seed.
        seconds: the flight time [s].

    Returns:
        The RMS position error [m] over the steps.

    Raises:
        RuntimeError: the flight crashed (terminated), or RotorPy is not installed.
    """
    SE3Control, _, _ = rotorpy_classes()
    env = _env(task, seed, seconds)  # starts level and at rest on the reference
    env.data.act[:] = env.hover_thrust  # the rotors already at hover, as in RotorPy
    mujoco.mj_forward(env.model, env.data)
    obs = env.observe()
    ours = controllers.make("se3", env)
    theirs = SE3Control(rotorpy_params())
    k_eta = CRAZYFLIE["k_eta"]
    errors = []
    for _ in range(int(round(seconds / HOLD))):
        if controller == "se3":
            action = ours.predict(obs)[0]
        else:
            t = env.data.time
            w = theirs.update(t, rotorpy_state(env), flat_outputs(env.reference, t))[
                "cmd_motor_speeds"
            ]
            w = np.clip(w, *CRAZYFLIE["rotor_speed"])
            action = k_eta * w * w
        obs, _, term, _, info = env.step(action)
        errors.append(info["pos_error"])
        if term:
            raise RuntimeError(f"{controller} crashed the Crazyflie in ctrlgym ({task}, {seed})")
    return float(np.sqrt(np.mean(np.square(errors))))


def fly_rotorpy(controller: str, task: str, seed: int, seconds: float) -> float:
    """RMS position error [m] of ``controller`` ('se3' or 'rotorpy') in RotorPy.

    Args:
        controller: ``se3`` (ctrlgym's); any other name flies RotorPy's
            ``SE3Control``.
        task: the env's reference (``circle`` or ``minsnap``).
        seed: the reset seed (of the env that gives the reference).
        seconds: the flight time [s].

    Returns:
        The RMS position error [m] over the steps.

    Raises:
        RuntimeError: RotorPy is not installed.
    """
    SE3Control, _, Multirotor = rotorpy_classes()
    env = _env(task, seed, seconds)  # its reference, and its observation code
    ref = env.reference
    ours = controllers.make("se3", env)
    params = rotorpy_params()
    theirs = SE3Control(params)
    w_hover = float(np.sqrt(CRAZYFLIE["mass"] * 9.81 / (4 * CRAZYFLIE["k_eta"])))
    flat0 = flat_outputs(ref, 0.0)
    state = {
        "x": flat0["x"].copy(),
        "v": flat0["x_dot"].copy(),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, w_hover),
    }
    vehicle = Multirotor(
        params,
        initial_state=state,
        aero=False,
        control_abstraction="cmd_motor_speeds",
        integrator_kwargs={"method": "RK45", "rtol": 1e-9, "atol": 1e-12},
    )
    k_eta = CRAZYFLIE["k_eta"]
    lo, hi = env.thrust_limits
    errors = []
    t = 0.0
    for _ in range(int(round(seconds / HOLD))):
        if controller == "se3":
            env.data.time = t
            thrust = np.clip(ours.predict(observe_rotorpy_state(env, state))[0], lo, hi)
            w = np.sqrt(thrust / k_eta)
        else:
            w = theirs.update(t, state, flat_outputs(ref, t))["cmd_motor_speeds"]
        state = vehicle.step(state, {"cmd_motor_speeds": w}, HOLD)
        t += HOLD
        p_des = P @ np.asarray(ref(t)[0], float)
        errors.append(float(np.linalg.norm(state["x"] - p_des)))
    return float(np.sqrt(np.mean(np.square(errors))))


def reproduce(out_dir, verbose: bool = False, seconds: float = 10.0, seeds=(0, 1, 2)) -> dict:
    """Fly both controllers in both simulators on ``circle`` and ``minsnap`` from
    each seed and write ``crazyflie.json`` into ``out_dir``.

    Args:
        out_dir: the output directory (created if missing).
        verbose: print the mean RMS error of each (reference, controller,
            simulator).
        seconds: the flight time [s].
        seeds: the reset seeds.

    Returns:
        The summary: ``seconds``, ``seeds``, ``rows`` (``task``, ``controller``,
            ``simulator`` and ``rms`` [m] per seed), ``elapsed`` [s] and ``files``.

    Raises:
        RuntimeError: RotorPy is not installed, or a flight in ctrlgym crashed.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = []
    for task in ("circle", "minsnap"):
        for controller in ("se3", "rotorpy"):
            for sim, fly in (("ctrlgym", fly_ctrlgym), ("rotorpy", fly_rotorpy)):
                rms = [fly(controller, task, s, seconds) for s in seeds]
                rows.append({"task": task, "controller": controller, "simulator": sim, "rms": rms})
                if verbose:
                    print(f"  {task} {controller} in {sim}: {np.mean(rms):.3g} m", flush=True)
    summary = {"seconds": seconds, "seeds": list(seeds), "rows": rows}
    summary["elapsed"] = time.perf_counter() - t0
    import json

    (out / "crazyflie.json").write_text(json.dumps(summary, indent=1))
    summary["files"] = [str(out / "crazyflie.json")]
    return summary


def format_summary(summary: dict) -> str:
    """The RMS position errors as a Markdown table: per reference and controller, in
    ctrlgym and in RotorPy (mean; per seed in brackets).

    Args:
        summary: the dict of :func:`reproduce`.

    Returns:
        The header line and the table.
    """
    names = {"se3": "ctrlgym se3", "rotorpy": "RotorPy SE3Control"}
    lines = [
        "The Crazyflie (72 ms motor lag), 10 s references, RMS position error [m] over "
        f"seeds {summary['seeds']} (mean; per seed in brackets):",
        "",
        "| reference | controller | in ctrlgym | in RotorPy |",
        "|---|---|---|---|",
    ]
    by = {(r["task"], r["controller"], r["simulator"]): r["rms"] for r in summary["rows"]}
    for task in ("circle", "minsnap"):
        for c in ("se3", "rotorpy"):
            cells = []
            for sim in ("ctrlgym", "rotorpy"):
                v = by[(task, c, sim)]
                cells.append(f"{np.mean(v):.3g} [{', '.join(f'{x:.3g}' for x in v)}]")
            lines.append(f"| {task} | {names[c]} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)

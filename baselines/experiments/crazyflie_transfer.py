"""``python train.py reproduce crazyflie-transfer [--agent DIR ...]``: the
Crazyflie hover flown by the same policies in ctrlgym and in RotorPy with
its aerodynamics on, from the same starts: the sim-to-sim gap.

- **The vehicle**: ctrlgym's ``vehicle="crazyflie"`` with its 72 ms motor
  lag; in RotorPy its ``Multirotor`` with the same parameters
  (:func:`.crazyflie.rotorpy_params`) and ``aero=True``: RotorPy's rotor
  drag (its ``k_d``, a force against the rotors' velocity through the air)
  and parasitic drag (its ``c_D``; zero in its Crazyflie parameters), which
  ctrlgym does not model. RotorPy is stepped by SciPy's RK45 at rtol 1e-9.
- **The starts**: the hover task's seeded starts of the ctrlgym env
  (position within 0.5 m per axis, velocity within 0.5 m/s, tilt up to 30
  degrees, body rates within 0.5 rad/s), episodes ``seeds``, with the
  rotors already at the hover thrust (:func:`start`); RotorPy starts from
  the same state.
- **The policies**: ctrlgym's ``se3`` and ``se3-integral``, RotorPy's stock
  ``SE3Control`` (``rotorpy``; rotor speeds, fed the hover reference as flat
  outputs), and trained agents (``--agent DIR``: a run directory or a
  shipped agent, trained on the Crazyflie; ``--group NAME DIR...``: the
  training seeds of one recipe, pooled in one row with an interval), each
  acting every 10 ms on
  ctrlgym's observation (built by the env's ``observe()`` on the RotorPy
  state), with its state (error integrals, feature memories) carried through
  the episode.
- **The measure**: success as the env defines it (still flying at the end,
  within 5 cm of the reference; in RotorPy "flying" is above the env's
  floor and inside its box), the final and the RMS position error [m] and
  whether the episode crashed, per policy and simulator. A hover that
  settles ends at rest, where drag vanishes: the aerodynamics show in the
  transient (the RMS error) more than in the final error.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from ... import controllers
from ...envs.multirotor.model import CRAZYFLIE, P
from ...envs.registration import QUAD_ID
from .crazyflie import (
    HOLD,
    flat_outputs,
    observe_rotorpy_state,
    rotorpy_classes,
    rotorpy_params,
    rotorpy_state,
)

#: the analytic policies of the table (RotorPy's own is ``rotorpy``)
POLICIES = ("se3", "se3-integral", "rotorpy")
#: success: within this distance of the reference at the end [m] (the env's)
SUCCESS_RADIUS = 0.05


def make_env(seconds: float) -> gym.Env:
    """The Crazyflie hover env of the experiment (the ``crazyflie`` variant).

    Args:
        seconds: the episode length [s].

    Returns:
        The unwrapped Quadrotor env.
    """
    return gym.make(
        QUAD_ID,
        vehicle="crazyflie",
        motor_tau=CRAZYFLIE["tau_m"],
        task="hover",
        episode_seconds=seconds,
    ).unwrapped


def start(env, seed: int) -> np.ndarray:
    """Reset ``env`` to the hover start of ``seed`` with its rotors already
    at the hover thrust (the env starts them at rest; RotorPy lags the rotor
    speed, ctrlgym the thrust, and from rest the two spin-ups differ at first
    order, from hover at second); returns the observation.

    Args:
        env: an env of :func:`make_env`.
        seed: the reset seed.

    Returns:
        The observation of the start, rotors at the hover thrust.
    """
    obs, _ = env.reset(seed=seed)
    env.data.act[:] = env.hover_thrust
    mujoco.mj_forward(env.model, env.data)
    return env.observe()


def _policy(name: str, env):
    """(kind, policy): an analytic ctrlgym policy, RotorPy's SE3Control or an agent."""
    if name == "rotorpy":
        SE3Control, _, _ = rotorpy_classes()
        return "rotorpy", SE3Control(rotorpy_params())
    if name in controllers.POLICIES.get(QUAD_ID, {}):
        return "ctrlgym", controllers.make(name, env)
    from ..rl.agent import load_agent

    return "ctrlgym", load_agent(name, env=env)


def _act(kind, policy, obs, state, rotor_state, env, t):
    """(thrusts [N], policy state) of one 10 ms step."""
    if kind == "rotorpy":
        w = policy.update(t, rotor_state, flat_outputs(env.reference, t))["cmd_motor_speeds"]
        w = np.clip(w, *CRAZYFLIE["rotor_speed"])
        return CRAZYFLIE["k_eta"] * w * w, state
    action, state = policy.predict(obs, state)
    return np.asarray(action, float), state


def fly_ctrlgym(name: str, seed: int, seconds: float) -> dict:
    """One hover episode of policy ``name`` in ctrlgym.

    Args:
        name: ``rotorpy`` (RotorPy's ``SE3Control``), an analytic policy of the
            Quadrotor env, or an agent (run directory or shipped agent).
        seed: the start's seed.
        seconds: the episode length [s].

    Returns:
        ``final_pos_error`` and ``rms_pos_error`` [m], ``success`` (the env's
            ``is_success`` at the end) and ``crashed`` (ground contact, out of
            the box or diverged).
    """
    env = make_env(seconds)
    kind, policy = _policy(name, env)
    obs = start(env, seed)
    state, errors = None, []
    while True:
        t = env.data.time
        rotor = rotorpy_state(env) if kind == "rotorpy" else None  # only RotorPy's law reads it
        thrust, state = _act(kind, policy, obs, state, rotor, env, t)
        obs, _, term, trunc, info = env.step(thrust)
        errors.append(info["pos_error"])
        if term or trunc:
            break
    crashed = bool(info["ground_contact"] or info["out_of_box"] or info["diverged"])
    return {
        "final_pos_error": float(info["pos_error"]),
        "rms_pos_error": float(np.sqrt(np.mean(np.square(errors)))),
        "success": bool(info["is_success"]),
        "crashed": crashed,
    }


def fly_rotorpy(name: str, seed: int, seconds: float, aero: bool = True) -> dict:
    """One hover episode of policy ``name`` in RotorPy, from the start of
    ctrlgym's episode ``seed``.

    Args:
        name: ``rotorpy`` (RotorPy's ``SE3Control``), an analytic policy of the
            Quadrotor env, or an agent (run directory or shipped agent).
        seed: the start's seed.
        seconds: the episode length [s].
        aero: RotorPy's aerodynamics (rotor and parasitic drag) on.

    Returns:
        ``final_pos_error`` [m] (NaN if crashed), ``rms_pos_error`` [m] (over the
            steps before a crash), ``success`` (not crashed and the final error
            below ``SUCCESS_RADIUS``) and ``crashed`` (a non-finite position, at or
            below the env's floor, or more than ``box`` from the reference on an
            axis).

    Raises:
        RuntimeError: RotorPy is not installed.
    """
    _, _, Multirotor = rotorpy_classes()
    env = make_env(seconds)
    kind, policy = _policy(name, env)
    start(env, seed)
    state = rotorpy_state(env)
    k_eta = CRAZYFLIE["k_eta"]
    state["wind"] = np.zeros(3)
    state["rotor_speeds"] = np.sqrt(np.maximum(env.data.actuator_force, 0.0) / k_eta)
    vehicle = Multirotor(
        rotorpy_params(),
        initial_state=state,
        aero=aero,
        control_abstraction="cmd_motor_speeds",
        integrator_kwargs={"method": "RK45", "rtol": 1e-9, "atol": 1e-12},
    )
    lo, hi = env.thrust_limits
    floor_z = -env.floor_depth  # MuJoCo's (and RotorPy's) z is up
    pstate, t, crashed, errors = None, 0.0, False, []
    p_des = P @ np.asarray(env.reference(0.0)[0], float)
    for _ in range(int(round(seconds / HOLD))):
        env.data.time = t
        obs = observe_rotorpy_state(env, state)
        thrust, pstate = _act(kind, policy, obs, pstate, state, env, t)
        w = np.sqrt(np.clip(thrust, max(lo, 0.0), hi) / k_eta)
        state = vehicle.step(state, {"cmd_motor_speeds": w}, HOLD)
        t += HOLD
        x = state["x"]
        if not np.all(np.isfinite(x)) or x[2] <= floor_z or np.any(np.abs(x - p_des) > env.box):
            crashed = True
            break
        errors.append(float(np.linalg.norm(x - p_des)))
    err = errors[-1] if not crashed else float("nan")
    return {
        "final_pos_error": err,
        "rms_pos_error": float(np.sqrt(np.mean(np.square(errors)))) if errors else float("nan"),
        "success": (not crashed) and err < SUCCESS_RADIUS,
        "crashed": crashed,
    }


def fly(name: str, simulator: str, seeds, seconds: float, aero: bool = True) -> list[dict]:
    """The episodes of one policy in one simulator, one per start seed.

    Args:
        name: the policy (as the ``name`` of :func:`fly_ctrlgym`).
        simulator: ``ctrlgym`` or ``rotorpy``.
        seeds: the start seeds.
        seconds: the episode length [s].
        aero: RotorPy's aerodynamics on (``rotorpy`` only).

    Returns:
        One dict per seed (:func:`fly_ctrlgym` or :func:`fly_rotorpy`).
    """
    if simulator == "ctrlgym":
        return [fly_ctrlgym(name, s, seconds) for s in seeds]
    return [fly_rotorpy(name, s, seconds, aero) for s in seeds]


def _row(policy: str, simulator: str, eps: list[dict]) -> dict:
    """The table row of pooled episodes: rates, crashes and median errors."""
    errors = [e["final_pos_error"] for e in eps if not e["crashed"]]
    rms = [e["rms_pos_error"] for e in eps if not e["crashed"]]
    return {
        "policy": policy,
        "simulator": simulator,
        "episodes": eps,
        "success": float(np.mean([e["success"] for e in eps])),
        "crashed": int(sum(e["crashed"] for e in eps)),
        "median_final_pos_error": float(np.median(errors)) if errors else None,
        "median_rms_pos_error": float(np.median(rms)) if rms else None,
    }


def transfer(
    policies=POLICIES,
    seeds=range(1000, 1020),
    seconds: float = 10.0,
    aero: bool = True,
    groups: dict | None = None,
    jobs: int = 1,
    progress=None,
) -> list[dict]:
    """Per (policy or group, simulator): the episodes and their success rate
    and median final error.

    A group (e.g. the training seeds of one recipe) gets one row per
    simulator over its members' episodes pooled, with ``success_interval``:
    the pooled success rate's 95 % stratified bootstrap interval (members,
    then their episodes, resampled: :func:`.robustness.group_interval` with
    ``trim=0``), and each member's own rate in ``member_success``.

    Args:
        policies: the policies (as the ``name`` of :func:`fly_ctrlgym`).
        seeds: the start seeds.
        seconds: the episode length [s].
        aero: RotorPy's aerodynamics on.
        groups: ``{name: [agent, ...]}``, or None.
        jobs: the (policy, simulator) flights run at once, in spawned processes
            (the same numbers: every start comes from its seed).
        progress: called with a line per (policy, simulator) flown, or None.

    Returns:
        One dict per (policy or group, simulator): ``policy``, ``simulator``
            (``ctrlgym``, ``rotorpy-aero`` or ``rotorpy``), ``episodes``,
            ``success`` (rate), ``crashed`` (count), and ``median_final_pos_error``
            and ``median_rms_pos_error`` [m] over the episodes that did not crash
            (None if all did); a group's rows also ``members``,
            ``member_success`` and ``success_interval`` ([lo, rate, hi]).

    Raises:
        ValueError: a group without members, or named like a policy.
    """
    from ..evaluation.parallel import process_pool
    from ..evaluation.robustness import REPS, group_interval

    groups = dict(groups or {})
    for g, members in groups.items():
        if not members:
            raise ValueError(f"group {g!r} has no members")
        if g in policies:
            raise ValueError(f"group {g!r} is named like a policy")
    seeds = [int(s) for s in seeds]
    names = list(dict.fromkeys([*policies, *(m for ms in groups.values() for m in ms)]))
    work = [(n, sim, seeds, seconds, aero) for n in names for sim in ("ctrlgym", "rotorpy")]
    by, t0 = {}, time.perf_counter()

    def done(w, eps):
        by[(w[0], w[1])] = eps
        if progress:
            wins = sum(e["success"] for e in eps)
            progress(
                f"flown {w[0]} in {w[1]}: {wins}/{len(eps)} succeeded "
                f"({len(by)}/{len(work)}, {time.perf_counter() - t0:.0f} s)"
            )

    if jobs == 1:
        for w in work:
            done(w, fly(*w))
    else:
        from concurrent.futures import as_completed

        with process_pool(min(int(jobs), len(work))) as pool:
            futures = {pool.submit(fly, *w): w for w in work}
            for f in as_completed(futures):
                done(futures[f], f.result())

    def sim_name(sim):
        return sim if sim == "ctrlgym" else ("rotorpy-aero" if aero else sim)

    rows = []
    for name in policies:
        for sim in ("ctrlgym", "rotorpy"):
            rows.append(_row(name, sim_name(sim), by[(name, sim)]))
    for g, members in groups.items():
        for sim in ("ctrlgym", "rotorpy"):
            per = [by[(m, sim)] for m in members]
            row = _row(g, sim_name(sim), [e for eps in per for e in eps])
            wins = [[float(e["success"]) for e in eps] for eps in per]
            row["members"] = list(members)
            row["member_success"] = [float(np.mean(w)) for w in wins]
            row["success_interval"] = group_interval(wins, REPS, trim=0.0)
            rows.append(row)
    return rows


def reproduce(
    out_dir,
    agents=(),
    seconds: float = 10.0,
    seeds=range(1000, 1020),
    groups: dict | None = None,
    jobs: int = 1,
    progress=None,
) -> dict:
    """:func:`transfer` of :data:`POLICIES`, ``agents`` and ``groups``, written
    as ``crazyflie_transfer.json`` into ``out_dir``.

    Args:
        out_dir: the output directory (created if missing).
        agents: trained Crazyflie agents (run directories or shipped agents).
        seconds: the episode length [s].
        seeds: the start seeds.
        groups: ``{name: [agent, ...]}`` pooled per row, or None.
        jobs: the flights run at once (processes).
        progress: called with a line per (policy, simulator) flown, or None.

    Returns:
        The summary: ``seconds``, ``seeds``, ``rows`` (of :func:`transfer`),
            ``elapsed`` [s] and ``files``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    groups = {g: [str(m) for m in ms] for g, ms in (groups or {}).items()}
    rows = transfer(
        tuple(POLICIES) + tuple(str(a) for a in agents),
        seeds,
        seconds,
        groups=groups,
        jobs=jobs,
        progress=progress,
    )
    summary = {"seconds": seconds, "seeds": [int(s) for s in seeds], "rows": rows}
    summary["elapsed"] = time.perf_counter() - t0
    (out / "crazyflie_transfer.json").write_text(json.dumps(summary, indent=1))
    summary["files"] = [str(out / "crazyflie_transfer.json")]
    return summary


def format_summary(summary: dict) -> str:
    """The transfer table in Markdown: per policy and simulator the success rate,
    the crashes and the median final and RMS errors [cm].

    Args:
        summary: the dict of :func:`reproduce`.

    Returns:
        The header line, the table and the elapsed time.
    """
    seeds = summary["seeds"]
    lines = [
        f"Crazyflie hover, {len(seeds)} starts (seeds {seeds[0]}..{seeds[-1]}), "
        f"{summary['seconds']:g} s; RotorPy with its aerodynamics (rotor and parasitic drag)",
        "",
        "| policy | simulator | success | crashed | median final error | median RMS error |",
        "|---|---|---|---|---|---|",
    ]

    def cm(x):
        return "–" if x is None else (f"{100 * x:.2f} cm" if x >= 1e-4 else "< 0.01 cm")

    def rate(r):
        text = f"{100 * r['success']:.0f} %"
        if "success_interval" in r:
            lo, _, hi = r["success_interval"]
            each = "/".join(f"{100 * x:.0f}" for x in r["member_success"])
            text += f" [{100 * lo:.0f}, {100 * hi:.0f}] (per seed {each})"
        return text

    for r in summary["rows"]:
        lines.append(
            f"| {r['policy']} | {r['simulator']} | {rate(r)} | "
            f"{r['crashed']} | {cm(r['median_final_pos_error'])} | "
            f"{cm(r['median_rms_pos_error'])} |"
        )
    groups = [r for r in summary["rows"] if "members" in r and r["simulator"] == "ctrlgym"]
    for r in groups:
        lines.append(f"\n{r['policy']}: {len(r['members'])} agents ({', '.join(r['members'])})")
    if groups:
        lines.append(
            "\nA group's row pools its agents' episodes; its success carries the 95 % "
            "stratified bootstrap interval (agents, then starts, resampled)."
        )
    lines.append(f"\n({summary['elapsed']:.0f} s)")
    return "\n".join(lines)

"""Reproduce the quadrotor experiments: the two cases of Lee, Leok &
McClamroch 2010 (geometric tracking control on SE(3)) and a minimum-snap
flight (Mellinger & Kumar 2011) with the ``se3`` controller, as PNG figures
(the theory: docs/theory.md "Quadrotor").

``reproduce(out_dir) -> summary`` (JSON-serialisable: floats, lists, str;
``summary["files"]`` lists the PNGs) and ``format_summary(summary) -> str``.
Settings are those of tests/test_quad_control.py: case I at 1 kHz with the
"lee2010" preset's thrust limits (-200, 200) N (narrower limits saturate the
yaw, c = 8e-4 m), case II at 100 Hz from 178 deg about e1 with the floor
20 m down, the minimum-snap flight on the default vehicle at 100 Hz.
"""

from __future__ import annotations

import math
import os

import gymnasium as gym
import numpy as np

from ...controllers.geometric import SE3, SE3Gains
from ...envs.multirotor.model import rotation
from ...envs.registration import QUAD_ID
from ..rollout import rollout

CASE_I_LIMITS = (-200.0, 200.0)
MINSNAP_SEED = 0


def _rollout(env, pol, options=None, seed=0):
    """One flight: time, position and its reference, position error, the
    controller's attitude error Psi and the rotor thrusts it commands, at
    every observation (the reset's included)."""
    tr = rollout(env, pol, seed=seed, options=options, record=("time", "position", "pos_error"))
    ref = env.unwrapped.reference
    t = tr["time"]
    last, _ = pol.predict(tr.obs[-1])  # what it would command at the last observation
    return {
        "t": t,
        "p": tr["position"],
        "p_des": np.array([ref(x)[0] for x in t]),
        "ex": tr["pos_error"],
        # one batched call (a row never depends on the batch: the same Psi as one by one)
        "psi": pol.attitude_error(np.asarray(tr.obs)),
        "thrust": np.vstack([tr.actions, last[None]]),
        "terminated": tr.terminated,
    }


def _figure(run, title, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = run["t"]
    fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    for i, lab in enumerate("xyz"):
        ax[0].plot(t, run["p"][:, i], label=f"{lab}")
        ax[0].plot(t, run["p_des"][:, i], "--", color=f"C{i}", label=f"{lab}_des")
    ax[0].set_ylabel("position [m] (e3 down)")
    ax[0].legend(ncol=6, fontsize=8)
    ax[1].semilogy(t, np.maximum(run["ex"], 1e-9))
    ax[1].set_ylabel("|e_x| [m]")
    ax[2].semilogy(t, np.maximum(run["psi"], 1e-12))
    ax[2].set_ylabel("Psi = tr(I - R_des^T R)/2")
    for i in range(4):
        ax[3].plot(t, run["thrust"][:, i], label=f"f{i + 1}")
    ax[3].set_ylabel("rotor thrust [N]")
    ax[3].set_xlabel("t [s]")
    ax[3].legend(ncol=4, fontsize=8)
    ax[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _metrics(run):
    t, ex, psi = run["t"], run["ex"], run["psi"]
    bad = np.flatnonzero(psi >= 0.01)
    return {
        "terminated": run["terminated"],
        "duration": float(t[-1]),
        "max_ex_after_2p5": float(ex[t >= 2.5].max()),
        "max_ex_after_5": float(ex[t >= 5.0].max()) if t[-1] >= 5 else math.nan,
        "rms_ex_5_10": float(np.sqrt(np.mean(ex[(t >= 5.0) & (t <= 10.0)] ** 2)))
        if t[-1] >= 5
        else math.nan,
        "max_psi_after_3": float(psi[t >= 3.0].max()) if t[-1] >= 3 else math.nan,
        "t_psi_below_0p01": float(t[bad[-1] + 1])
        if bad.size and bad[-1] + 1 < t.size
        else (0.0 if not bad.size else math.nan),
        "thrust_min": float(run["thrust"].min()),
        "thrust_max": float(run["thrust"].max()),
    }


def reproduce(out_dir) -> dict:
    """Run the three flights, write the PNGs into ``out_dir``, return the summary.

    Args:
        out_dir: the output directory (created if missing).

    Returns:
        ``case_I``, ``case_II`` (the flights' metrics), ``case_II_no_feedforward``,
            ``circle_rms_5_10_commanded`` and ``circle_rms_5_10_off`` [m],
            ``minsnap`` and ``files``.
    """
    os.makedirs(out_dir, exist_ok=True)
    summary, files = {}, []
    env = gym.make(
        QUAD_ID,
        task="helix",
        vehicle="lee2010",
        thrust_limits=CASE_I_LIMITS,
        action_dt=0.001,
        episode_seconds=10.0,
    )
    run = _rollout(env, SE3(env))
    summary["case_I"] = _metrics(run)
    path = os.path.join(out_dir, "quad_lee_case_I.png")
    _figure(run, "Lee 2010 case I (helix), se3, 1 kHz, rotors in (-200, 200) N", path)
    files.append(path)

    R0 = rotation((1.0, 0.0, 0.0), math.radians(178.0))
    env = gym.make(
        QUAD_ID, task="recovery", vehicle="lee2010", floor_depth=20.0, episode_seconds=6.0
    )
    run = _rollout(env, SE3(env), options={"R": R0, "p": np.zeros(3)})
    summary["case_II"] = _metrics(run)
    path = os.path.join(out_dir, "quad_lee_case_II.png")
    _figure(run, "Lee 2010 case II (178 deg about e1), se3, 100 Hz", path)
    files.append(path)
    off = _rollout(env, SE3(env, SE3Gains(feedforward="off")), options={"R": R0, "p": np.zeros(3)})
    summary["case_II_no_feedforward"] = {
        "terminated": off["terminated"],
        "final_ex": float(off["ex"][-1]),
    }

    for ff in ("commanded", "off"):
        env = gym.make(QUAD_ID, task="circle", episode_seconds=10.0)
        c = _rollout(env, SE3(env, SE3Gains(feedforward=ff)))
        summary[f"circle_rms_5_10_{ff}"] = float(np.sqrt(np.mean(c["ex"][c["t"] >= 5.0] ** 2)))

    env = gym.make(QUAD_ID, task="minsnap", episode_seconds=10.0)
    run = _rollout(env, SE3(env), seed=MINSNAP_SEED)
    m = _metrics(run)
    summary["minsnap"] = {
        "seed": MINSNAP_SEED,
        "terminated": m["terminated"],
        "rms_ex": float(np.sqrt(np.mean(run["ex"] ** 2))),
        "max_ex": float(run["ex"].max()),
        "thrust_min": m["thrust_min"],
        "thrust_max": m["thrust_max"],
    }
    path = os.path.join(out_dir, "quad_minsnap.png")
    _figure(run, f"minimum-snap flight (seed {MINSNAP_SEED}), se3, default vehicle", path)
    files.append(path)
    summary["files"] = files
    return summary


def format_summary(summary) -> str:
    """The summary of :func:`reproduce` as text (bounds in parentheses).

    Args:
        summary: the dict of :func:`reproduce`.

    Returns:
        The lines of the summary, one string.
    """
    c1, c2, ms = summary["case_I"], summary["case_II"], summary["minsnap"]
    lines = [
        "Quadrotor, se3 (Lee's gains, commanded Omega_d feed-forward)",
        f"  case I  (helix, 1 kHz): max |e_x| after 2.5 s {c1['max_ex_after_2p5'] * 1e3:.2f} mm (< 10), "
        f"RMS [5, 10] s {c1['rms_ex_5_10'] * 1e3:.3f} mm (< 2); rotors "
        f"[{c1['thrust_min']:.1f}, {c1['thrust_max']:.1f}] N",
        f"  case II (178 deg): Psi < 0.01 from t = {c2['t_psi_below_0p01']:.2f} s (< 3), "
        f"max |e_x| after 5 s {c2['max_ex_after_5'] * 1e3:.3f} mm (< 10); rotors "
        f"[{c2['thrust_min']:.1f}, {c2['thrust_max']:.1f}] N",
        f"  case II without feed-forward: terminated {summary['case_II_no_feedforward']['terminated']}",
        f"  circle 1 m 0.2 Hz RMS [5, 10] s: {summary['circle_rms_5_10_commanded'] * 1e3:.3f} mm with, "
        f"{summary['circle_rms_5_10_off'] * 1e3:.1f} mm without Omega_d feed-forward",
        f"  minimum snap (seed {ms['seed']}): RMS |e_x| {ms['rms_ex'] * 1e3:.2f} mm, max "
        f"{ms['max_ex'] * 1e3:.2f} mm, terminated {ms['terminated']}",
        "  files: " + ", ".join(summary["files"]),
    ]
    return "\n".join(lines)

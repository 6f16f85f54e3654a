"""``python train.py reproduce hexarotor``: a fully actuated hexarotor
(``ctrlgym/Hexarotor-v0``, rotors tilted 30 deg; Rajappa, Ryll, Buelthoff &
Franchi 2015) under ``fully-actuated-se3``, which controls position and
attitude apart (docs/theory.md §4.9, equations (128)-(132)), beside the
under-actuated quadrotor under ``se3``. All frames are Lee's (e3 down, b3
down); every run is a 10 s episode through
:func:`ctrlgym.baselines.rollout.rollout`.

- Tilted hover: ``task="hover", attitude="tilted"`` (roll = pitch = 10 deg),
  and ``ctrlgym/Quadrotor-v0``'s hover from the same seeded start. Both are
  measured against the same tilted R_des (the hexarotor env's
  ``attitude_des()``, constant); the quadrotor can only hover level, so its
  error settles at the angle between level and R_des, 14.1 deg.
- Decoupled tracking: the 1 m, 0.2 Hz ``circle`` with a ``level`` and a
  ``sway`` attitude reference (a rolling and yawing R_des): by (130) the
  position error does not depend on the attitude.

Figures (first seed): ``hexarotor_tilted_hover.png``, ``hexarotor_tracking.png``.
The table: per case, max |e_x| and max attitude error angle over the last
2 s, and the success rate (``info["is_success"]`` at the end), over the seeds.
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import numpy as np

from ... import controllers
from ...envs.registration import HEXA_ID, QUAD_ID
from ..rollout import rollout

LAST = 2.0  # [s] the window at the end of the episode the table measures
#: (key, case, policy) of the table's rows, in order
ROWS = (
    ("hover-hexarotor", "tilted hover, hexarotor", "fully-actuated-se3"),
    ("hover-quadrotor", "tilted hover, quadrotor", "se3"),
    ("circle-level", "circle, level attitude", "fully-actuated-se3"),
    ("circle-sway", "circle, sway attitude", "fully-actuated-se3"),
)


def angle(R_des, R) -> np.ndarray:
    """The angle of R_des^T R [rad], arccos((tr(R_des^T R) - 1) / 2), batched;
    computed as 2 arcsin(|R - R_des|_F / sqrt(8)) (the same angle, since
    |R - R_des|_F^2 = 2 tr(I - R_des^T R)), which resolves small angles.

    Args:
        R_des: the desired rotation matrices (..., 3, 3).
        R: the rotation matrices (..., 3, 3), broadcast against ``R_des``.

    Returns:
        The angles [rad], shape (...).
    """
    d = np.sqrt(np.sum((np.asarray(R) - R_des) ** 2, axis=(-2, -1)))
    return 2.0 * np.arcsin(np.clip(d / np.sqrt(8.0), 0.0, 1.0))


def b3_tilt(R) -> np.ndarray:
    """The angle between b3 and e3 [rad], arccos(R[2, 2]) (as an arctan2), batched.

    Args:
        R: the rotation matrices (..., 3, 3).

    Returns:
        The angles [rad], shape (...).
    """
    return np.arctan2(np.hypot(R[..., 2, 0], R[..., 2, 1]), R[..., 2, 2])


def euler_zyx(R) -> np.ndarray:
    """(roll phi, pitch theta, yaw psi) [rad] of R = Rz(psi) Ry(theta) Rx(phi), batched.

    Args:
        R: the rotation matrices (..., 3, 3).

    Returns:
        The angles [rad], shape (..., 3).
    """
    return np.stack(
        [
            np.arctan2(R[..., 2, 1], R[..., 2, 2]),
            -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0)),
            np.arctan2(R[..., 1, 0], R[..., 0, 0]),
        ],
        axis=-1,
    )


def _fly(env_id, policy, seed, **kw) -> dict:
    """One episode: time, position (Lee's frame), |e_x|, R, R_des (the
    hexarotor's, per observation; None for the quadrotor), rotor thrusts."""
    env = gym.make(env_id, **kw)
    hexa = env_id == HEXA_ID
    R_des = []
    tr = rollout(
        env,
        controllers.make(policy, env),
        seed=seed,
        record=("time", "position", "pos_error", "thrust"),
        on_step=(lambda step: R_des.append(env.unwrapped.attitude_des()[0])) if hexa else None,
    )
    t = tr["time"]
    run = {
        "t": t,
        "p": tr["position"],
        "p_des": np.array([env.unwrapped.reference(x)[0] for x in t]),
        "ex": tr["pos_error"],
        "R": tr["R"].reshape(-1, 3, 3),
        "R_des": np.array(R_des) if hexa else None,
        "thrust": tr["thrust"],
        "success": tr.success,
    }
    if hexa:
        run["thrust_limits"] = tuple(float(x) for x in env.unwrapped.thrust_limits)
    env.close()
    return run


def _runs(seed) -> dict:
    """The four runs of one seed, by row key; each with ``att`` [rad], the
    attitude error angle (the quadrotor's to the hexarotor's tilted R_des)."""
    runs = {
        "hover-hexarotor": _fly(
            HEXA_ID, "fully-actuated-se3", seed, task="hover", attitude="tilted"
        ),
        "hover-quadrotor": _fly(QUAD_ID, "se3", seed, task="hover"),
        "circle-level": _fly(HEXA_ID, "fully-actuated-se3", seed, task="circle", attitude="level"),
        "circle-sway": _fly(HEXA_ID, "fully-actuated-se3", seed, task="circle", attitude="sway"),
    }
    tilted = runs["hover-hexarotor"]["R_des"]
    if not np.allclose(tilted, tilted[0], atol=1e-12):
        raise RuntimeError("the tilted hover's R_des is not constant")
    runs["hover-quadrotor"]["R_des"] = np.broadcast_to(
        tilted[0], runs["hover-quadrotor"]["R"].shape
    )
    for run in runs.values():
        run["att"] = angle(run["R_des"], run["R"])
        run["b3_tilt"] = b3_tilt(run["R"])
    return runs


def _last(run, x) -> float:
    return float(np.max(x[run["t"] >= run["t"][-1] - LAST - 1e-9]))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _hover_figure(runs, seed, path) -> None:
    plt = _plt()
    hexa, quad = runs["hover-hexarotor"], runs["hover-quadrotor"]
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for run, label, c in (
        (hexa, "hexarotor, fully-actuated-se3", "C0"),
        (quad, "quadrotor, se3", "C1"),
    ):
        ax[0].semilogy(run["t"], np.maximum(run["ex"], 1e-14), color=c, label=label)
        ax[1].plot(run["t"], np.degrees(run["att"]), color=c, label=f"{label}: to tilted R_des")
        ax[1].plot(
            run["t"], np.degrees(run["b3_tilt"]), "--", color=c, label=f"{label}: b3 from e3"
        )
    ax[0].set_ylabel("|e_x| [m]")
    ax[0].legend(fontsize=8)
    ax[1].set_ylabel("angle [deg]")
    ax[1].legend(fontsize=8)
    for i in range(6):  # 4-6 dotted: opposite rotors can coincide
        ls = "-" if i < 3 else ":"
        ax[2].plot(
            hexa["t"],
            hexa["thrust"][:, i],
            ls,
            color=f"C{i % 3}",
            lw=1.5 + (i >= 3),
            label=f"f{i + 1}",
        )
    for lim in hexa["thrust_limits"]:
        ax[2].axhline(lim, color="k", ls="--", lw=1)
    ax[2].set_ylabel("hexarotor rotor thrust [N]\n(limits dashed)")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(ncol=6, fontsize=8)
    ax[0].set_title(
        f"Hover with R_des tilted 10 deg roll, 10 deg pitch (seed {seed}): "
        "the hexarotor\nreaches it and holds position, the quadrotor holds position level"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _tracking_figure(runs, seed, path) -> None:
    plt = _plt()
    level, sway = runs["circle-level"], runs["circle-sway"]
    fig, ax = plt.subplots(3, 1, figsize=(8, 12), gridspec_kw={"height_ratios": [1.6, 1, 1]})
    ax[0].plot(
        level["p_des"][:, 1], level["p_des"][:, 0], "k--", lw=3, alpha=0.4, label="reference"
    )
    ax[0].plot(level["p"][:, 1], level["p"][:, 0], color="C0", label="level attitude")
    ax[0].plot(sway["p"][:, 1], sway["p"][:, 0], ":", color="C1", lw=2, label="sway attitude")
    ax[0].set_xlabel("y [m] (Lee's frame: y right, z down; seen from above)")
    ax[0].set_ylabel("x [m] (forward)")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].legend(fontsize=8)
    ax[0].set_title(
        f"Circle (1 m, 0.2 Hz) under fully-actuated-se3 (seed {seed}):\n"
        "the position does not depend on the attitude reference"
    )
    for run, label, c in ((level, "level attitude", "C0"), (sway, "sway attitude", "C1")):
        ax[1].semilogy(run["t"], np.maximum(run["ex"], 1e-9), color=c, label=label)
    ax[1].set_ylabel("|e_x| [m] (floored at 1e-9)")
    ax[1].set_xlabel("t [s]")
    ax[1].legend(fontsize=8)
    actual, ref = np.degrees(euler_zyx(sway["R"])), np.degrees(euler_zyx(sway["R_des"]))
    for i, name in enumerate(("roll phi", "pitch theta", "yaw psi")):
        ax[2].plot(sway["t"], ref[:, i], "--", color=f"C{i}", lw=3, alpha=0.4, label=f"{name} ref")
        ax[2].plot(sway["t"], actual[:, i], color=f"C{i}", lw=1, label=name)
    ax[2].set_ylabel("sway run: ZYX Euler angle [deg]")
    ax[2].set_xlabel("t [s]")
    ax[2].set_ylim(-10, 14)
    ax[2].legend(ncol=3, fontsize=8, loc="upper center")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def reproduce(out_dir, seeds=(0, 1, 2)) -> dict:
    """Run every case on every seed, write the figures (first seed) into
    ``out_dir``, return the summary (``rows`` in :data:`ROWS` order).

    Args:
        out_dir: the output directory (created if missing).
        seeds: the reset seeds.

    Returns:
        ``seeds``, ``seconds`` (the episode length [s]), ``last`` [s], ``rows``
            (per case ``key``, ``case``, ``policy`` and, per seed, ``max_ex_last``
            [m], ``max_att_last_deg`` and ``b3_tilt_end_deg`` [deg] and
            ``success``), ``elapsed`` [s] and ``files``.
    """
    os.makedirs(out_dir, exist_ok=True)
    t0 = time.perf_counter()
    seeds = [int(s) for s in seeds]
    rows = {key: {"key": key, "case": case, "policy": pol} for key, case, pol in ROWS}
    for row in rows.values():
        row.update(max_ex_last=[], max_att_last_deg=[], b3_tilt_end_deg=[], success=[])
    files = []
    for seed in seeds:
        runs = _runs(seed)
        for key, run in runs.items():
            row = rows[key]
            row["max_ex_last"].append(_last(run, run["ex"]))
            row["max_att_last_deg"].append(float(np.degrees(_last(run, run["att"]))))
            row["b3_tilt_end_deg"].append(float(np.degrees(run["b3_tilt"][-1])))
            row["success"].append(bool(run["success"]))
        if seed == seeds[0]:
            for name, draw in (
                ("hexarotor_tilted_hover.png", _hover_figure),
                ("hexarotor_tracking.png", _tracking_figure),
            ):
                path = os.path.join(out_dir, name)
                draw(runs, seed, path)
                files.append(path)
    return {
        "seeds": seeds,
        "seconds": float(runs["hover-hexarotor"]["t"][-1]),
        "last": LAST,
        "rows": list(rows.values()),
        "elapsed": time.perf_counter() - t0,
        "files": files,
    }


def format_summary(summary) -> str:
    """The table of :func:`reproduce` in Markdown (mean; per seed in brackets), the
    b3 tilts at the end and the files.

    Args:
        summary: the dict of :func:`reproduce`.

    Returns:
        The text, one string.
    """

    def cell(v, fmt):
        return f"{np.mean(v):{fmt}} [{', '.join(f'{x:{fmt}}' for x in v)}]"

    last = summary["last"]
    lines = [
        f"Hexarotor-v0 (rotors tilted 30 deg) and Quadrotor-v0, {summary['seconds']:g} s "
        f"episodes, seeds {summary['seeds']} (mean; per seed in brackets):",
        "",
        f"| case | policy | max \\|e_x\\| last {last:g} s [m] | max attitude error last "
        f"{last:g} s [deg] | success |",
        "|---|---|---|---|---|",
    ]
    for r in summary["rows"]:
        lines.append(
            f"| {r['case']} | {r['policy']} | {cell(r['max_ex_last'], '.2e')} | "
            f"{cell(r['max_att_last_deg'], '.3g')} | {np.mean(r['success']):.0%} |"
        )
    by = {r["key"]: r for r in summary["rows"]}
    lines += [
        "",
        "The quadrotor's attitude error is to the hexarotor's tilted R_des (10 deg roll, "
        "10 deg pitch). b3 from e3 at the end [deg]: hexarotor "
        f"{cell(by['hover-hexarotor']['b3_tilt_end_deg'], '.3g')}, quadrotor "
        f"{cell(by['hover-quadrotor']['b3_tilt_end_deg'], '.3g')}.",
        f"elapsed {summary['elapsed']:.1f} s; files: " + ", ".join(summary["files"]),
    ]
    return "\n".join(lines)

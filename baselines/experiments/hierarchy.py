"""``python train.py reproduce hierarchy``: prioritised (hierarchical)
task-space control, each task acting in the null space of those above it
(Khatib 1987; Sentis & Khatib 2005; docs/theory.md "Prioritised
(hierarchical) control"), on a 4-link planar arm (links 1 m, 1 kg,
horizontal plane) with a 3-task stack, as figures and a printed summary.

Stack: 1. end-effector (x, y); 2. height y of the elbow (the tip of link 2);
3. joint posture q = 0. The agent's tau_null is zero; the built-in
prioritised controller of :mod:`ctrlgym.envs.arm.hierarchy` does everything.

Figures (PNG, in ``out_dir``):

- ``hierarchy_compatible.png``: targets that all three tasks can meet at
  once as far as the stack allows (ee at (2.5, 1.0) m, elbow y = 1.2 m):
  tasks 1 and 2 converge to round-off, the posture task to its best
  restricted value (its error stays > 0: it has only n - 3 = 1 free
  direction);
- ``hierarchy_conflict.png``: an elbow target the end-effector task forbids
  (ee at (3.0, 0.0) m, elbow y = -1.9 m; the elbow can reach at most
  y = -1.32 m with the ee there): task 1 is unaffected, task 2 settles with a
  bounded error at the nearest compatible configuration, the damped inverse
  keeps the torques bounded at the algorithmic singularity;
- ``hierarchy_push.png``: a 30 N upward push at the elbow for 0.2 s (an
  external wrench at task 2's point, via ``xfrc_applied``) against the same
  force produced by task 2's own control torque (N_1^T J_2^T F): the push
  disturbs task 1 (the inverse of the stacked Jacobian's transpose is upper
  triangular), the control torque does not;
- ``hierarchy_effort.png``: bounded effort (docs/theory.md §2.8). The stack
  with the tip at (2, 1) m and the elbow sent to y = 3 m, out of its 2 m
  reach, at 1 kHz from the start of seed 4: unbounded, the controller
  commands kN m and the joints whip; with ``joint_torque_limit`` 100 N m and
  ``u_max`` 1 (tasks 2 and 3) the prioritised saturation keeps task 1 on the
  path it has with the lower tasks removed, where a plain clip of the
  summed torque at the same limit does not.
"""

from __future__ import annotations

import time
from pathlib import Path

import mujoco
import numpy as np

from ...envs.arm.redundant_arm import RedundantArmEnv
from ..rollout import Constant, rollout

ARM = {"n_links": 4, "link_lengths": 1.0, "link_masses": 1.0}


def stack(ee=(2.5, 1.0), elbow_y=1.2, kp=100.0, kd=20.0, elbow_kp=100.0, elbow_kd=20.0):
    """The 3-task stack of this experiment as plain data.

    Args:
        ee: the end-effector target (x, y) [m] (task 1).
        elbow_y: the elbow's (link 2's tip) target height y [m] (task 2).
        kp: task 1's stiffness [1/s^2].
        kd: task 1's damping [1/s].
        elbow_kp: task 2's stiffness [1/s^2].
        elbow_kd: task 2's damping [1/s].

    Returns:
        The ``task_stack``: end-effector, elbow y, posture q = 0 (kp 25 1/s^2,
            kd 10 1/s).
    """
    return [
        {
            "kind": "position",
            "body": "link4",
            "axes": "xy",
            "target": tuple(ee),
            "kp": kp,
            "kd": kd,
        },
        {
            "kind": "position",
            "body": "link2",
            "axes": "y",
            "target": (elbow_y,),
            "kp": elbow_kp,
            "kd": elbow_kd,
        },
        {"kind": "posture", "target": None, "kp": 25.0, "kd": 10.0},
    ]


#: a start at rest, about 0.3 m from the compatible targets
Q0 = (0.3, 0.5, -0.4, 0.2)


def run(
    task_stack,
    seconds=4.0,
    q0=Q0,
    push=None,
    feedforward=None,
    action_dt=0.01,
    sigma_min=None,
    **env_kw,
):
    """One run with tau_null = 0 from (q0, 0): time series of the task errors.

    Args:
        task_stack: the env's ``task_stack`` (e.g. :func:`stack`).
        seconds: the run length [s].
        q0: the initial joint angles [rad] (at rest).
        push: the env's ``push`` (an external force on a link; None: none).
        feedforward: (task index from 0, F [N or N m], start [s], duration [s]):
            F added to F_i of that task during the window (the control-torque
            counterpart of ``push``); None: none.
        action_dt: the control period [s].
        sigma_min: overrides the regularisation threshold (default
            :data:`ctrlgym.envs.arm.hierarchy.SIGMA_MIN`).
        **env_kw: further ``RedundantArmEnv`` keywords.

    Returns:
        ``t`` [s], per-task error vectors ``e<i>`` (x - x_des), their norms
            ``norms`` (steps x r), joint torques ``tau`` [N m], ``sigma`` (per task
            smallest kept eigenvalue of Phi_i; zero at the start), ``diverged`` and
            ``qpos`` (the joint angles [rad]).
    """
    env = RedundantArmEnv(
        **ARM,
        task_stack=task_stack,
        push=push,
        action_dt=action_dt,
        episode_seconds=seconds,
        **env_kw,
    )
    if sigma_min is not None:
        env.stack_controller.sigma_min = float(sigma_min)

    def set_feedforward(step):  # before the next step, at the time it starts
        k, F, start, dur = feedforward
        now = env.data.time
        on = start - 1e-12 <= now < start + dur - 1e-12
        env.stack_controller.feedforward = {k: np.atleast_1d(F)} if on else {}

    r = len(env.task_stack)
    tr = rollout(
        env,
        Constant(np.zeros(env.n)),
        seed=0,
        options={"q": np.asarray(q0, float), "q_dot": np.zeros(env.n)},
        record=("task_errors", "joint_torque", "stack_sigma_min", "time"),
        on_step=None if feedforward is None else set_feedforward,
    )
    out = {f"e{i}": tr.slice(f"task{i}_error") for i in range(1, r + 1)}
    # the reset's torque and sigma are not those of a step: zero, as a start
    tau = np.vstack([np.zeros((1, env.n)), tr["joint_torque"][1:]])
    sigma = np.vstack([np.zeros((1, r)), tr["stack_sigma_min"][1:]])
    out.update(
        t=np.r_[0.0, tr["time"][1:]],
        norms=tr["task_errors"],
        tau=tau,
        sigma=sigma,
        diverged=bool(tr.final_info["diverged"]),
        qpos=tr.slice("q"),
    )
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


LABELS = ("task 1: ee (x, y) [m]", "task 2: elbow y [m]", "task 3: posture [rad]")


def _fig_errors(runs, title, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, (r, style) in runs.items():
        for i in range(r["norms"].shape[1]):
            axes[0].semilogy(
                r["t"],
                np.maximum(r["norms"][:, i], 1e-16),
                style,
                color=f"C{i}",
                label=f"{LABELS[i]} {name}".strip(),
            )
        axes[1].plot(
            r["t"],
            np.abs(r["tau"]).max(axis=1),
            style,
            color="k",
            label=f"max |tau| {name}".strip(),
        )
    axes[0].set_xlabel("t [s]")
    axes[0].set_ylabel("task error norm")
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("t [s]")
    axes[1].set_ylabel("max |tau_j| [N m]")
    axes[1].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fig_push(base, ext, ctl, window, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, i, lab in (
        (axes[0], 1, "task 1 (ee) deviation from the undisturbed run [m]"),
        (axes[1], 2, "task 2 (elbow y) deviation from the undisturbed run [m]"),
    ):
        for r, name, style in (
            (ext, "external push (xfrc_applied)", "-"),
            (ctl, "same force via task 2's torque N_1^T J_2^T F", "--"),
        ):
            dev = np.linalg.norm(r[f"e{i}"] - base[f"e{i}"], axis=1)
            ax.semilogy(r["t"], np.maximum(dev, 1e-16), style, label=name)
        ax.axvspan(window[0], window[0] + window[1], color="0.85")
        ax.set_xlabel("t [s]")
        ax.set_title(lab, fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def push_experiment(force=30.0, start=2.0, duration=0.2, seconds=4.0):
    """Undisturbed, externally pushed and control-torque runs of the
    compatible stack; deviations of tasks 1 and 2 from the undisturbed run.

    Args:
        force: the upward force at the elbow [N].
        start: the start of the push [s].
        duration: the length of the push [s].
        seconds: the run length [s].

    Returns:
        The undisturbed, pushed and control-torque runs (:func:`run`) and
            {"external" or "control": {"task1", "task2": the largest deviation
            [m]}}, as one tuple.
    """
    st = stack()
    base = run(st, seconds)
    ext = run(
        st,
        seconds,
        push={"body": "link2", "force": (0.0, force), "start": start, "duration": duration},
    )
    ctl = run(st, seconds, feedforward=(1, force, start, duration))
    dev = {
        name: {
            f"task{i}": float(np.max(np.linalg.norm(r[f"e{i}"] - base[f"e{i}"], axis=1)))
            for i in (1, 2)
        }
        for name, r in (("external", ext), ("control", ctl))
    }
    return base, ext, ctl, dev


#: the bounded-effort scenario: limit [N m], u_max of tasks 2 and 3
EFFORT_LIMIT, EFFORT_U_MAX = 100.0, 1.0


def effort_stack(elbow_y, u_max=None, lower=True):
    """Tip (x, y) to (2, 1) m, elbow (link 2's end) y to ``elbow_y``, posture.

    Args:
        elbow_y: the elbow's target height y [m].
        u_max: the bound on tasks 2 and 3's commanded acceleration (docs/theory.md
            (51c); None: unbounded).
        lower: include tasks 2 and 3 (False: the tip task alone).

    Returns:
        The ``task_stack``.
    """
    bound = {} if u_max is None else {"u_max": u_max}
    tasks = [{"kind": "position", "body": "link4", "axes": "xy", "target": (2.0, 1.0)}]
    if lower:
        tasks += [
            {"kind": "position", "body": "link2", "axes": "y", "target": (elbow_y,), **bound},
            {"kind": "posture", "kp": 25.0, "kd": 10.0, **bound},
        ]
    return tasks


def effort_run(elbow_y, seconds=3.0, limit=None, u_max=None, lower=True, mode="priority"):
    """One run of the bounded-effort scenario (1 kHz, start of seed 4,
    tau_null = 0): t, task 1's point, task errors, joint torques and speeds.

    Args:
        elbow_y: the elbow's target height y [m].
        seconds: the run length [s].
        limit: the env's ``joint_torque_limit`` [N m] (None: none).
        u_max: the bound on tasks 2 and 3's commanded acceleration (None: none).
        lower: include tasks 2 and 3.
        mode: the controller's ``saturation_mode``: ``"priority"`` or ``"clip"``.

    Returns:
        ``t`` [s], ``norms`` (the task error norms), ``tau`` [N m] (zero at the
            start), ``speed`` (max_j |q_dot_j| [rad/s]) and ``e1`` (task 1's error
            [m]).
    """
    env = RedundantArmEnv(
        **ARM,
        task_stack=effort_stack(elbow_y, u_max, lower),
        joint_torque_limit=limit,
        action_dt=0.001,
        episode_seconds=seconds,
    )
    env.stack_controller.saturation_mode = mode
    tr = rollout(
        env,
        Constant(np.zeros(env.n)),
        seed=4,
        record=("task_errors", "joint_torque", "time"),
    )
    tau = np.vstack([np.zeros((1, env.n)), tr["joint_torque"][1:]])
    return {
        "t": np.r_[0.0, tr["time"][1:]],
        "norms": tr["task_errors"],
        "tau": tau,
        "speed": np.abs(tr.slice("q_dot")).max(axis=1),
        "e1": tr.slice("task1_error"),
    }


def effort_experiment(seconds=3.0):
    """The runs of ``hierarchy_effort.png`` and their numbers.

    Args:
        seconds: the length of each run [s].

    Returns:
        The runs by name (:func:`effort_run`) and, by name, ``max_torque``
            [N m], ``max_joint_speed`` [rad/s], ``task1_from_alone`` [m] (task
            1's largest deviation from the tip task alone) and ``final_errors``.
    """
    lim, um = EFFORT_LIMIT, EFFORT_U_MAX
    runs = {
        "reachable (elbow y = 0.5 m), no limit": effort_run(0.5, seconds),
        "no limit": effort_run(3.0, seconds),
        "u_max only": effort_run(3.0, seconds, None, um),
        "limit + u_max, prioritised": effort_run(3.0, seconds, lim, um),
        "limit + u_max, plain clip": effort_run(3.0, seconds, lim, um, mode="clip"),
        "task 1 alone, limit": effort_run(3.0, seconds, lim, lower=False),
    }
    alone = runs["task 1 alone, limit"]["e1"]
    numbers = {
        name: {
            "max_torque": float(np.abs(r["tau"]).max()),
            "max_joint_speed": float(r["speed"].max()),
            "task1_from_alone": float(np.abs(r["e1"] - alone).max()),
            "final_errors": r["norms"][-1].tolist(),
        }
        for name, r in runs.items()
    }
    return runs, numbers


def _fig_effort(runs, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    alone = runs["task 1 alone, limit"]["e1"]
    for k, (name, r) in enumerate(runs.items()):
        if name.startswith("task 1 alone"):
            continue
        dev = np.linalg.norm(r["e1"] - alone, axis=1)
        axes[0].semilogy(r["t"], np.maximum(dev, 1e-12), color=f"C{k}", label=name)
        axes[1].semilogy(r["t"], np.maximum(np.abs(r["tau"]).max(axis=1), 1e-3), color=f"C{k}")
    axes[1].axhline(EFFORT_LIMIT, color="k", ls=":", label=f"limit {EFFORT_LIMIT:g} N m")
    axes[0].set_title("task 1 (tip): distance from its path without the lower tasks", fontsize=9)
    axes[0].set_ylabel("[m]")
    axes[1].set_title("max_j |tau_j|", fontsize=9)
    axes[1].set_ylabel("[N m]")
    for ax in axes:
        ax.set_xlabel("t [s]")
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    fig.suptitle(
        f"elbow sent out of reach (y = 3 m): limit {EFFORT_LIMIT:g} N m, "
        f"u_max {EFFORT_U_MAX:g} on tasks 2 and 3, 1 kHz"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


#: the rows of the limits table: (joint_torque_limit [N m], u_max of task 2, task 3)
LIMIT_ROWS = (
    (100.0, 1.0, 1.0),
    (200.0, 1.0, 1.0),
    (200.0, 20.0, None),
    (200.0, 20.0, 20.0),
    (200.0, None, None),
    (1000.0, 20.0, 20.0),
)
#: the speed limit of the limits table [rad/s]
LIMIT_SPEED = 10.0


def limit_stack(elbow_y, u2=None, u3=None):
    """:func:`effort_stack` with u_max ``u2`` on task 2 and ``u3`` on task 3.

    Args:
        elbow_y: the elbow's target height y [m].
        u2: task 2's ``u_max`` (None: unbounded).
        u3: task 3's ``u_max`` (None: unbounded).

    Returns:
        The ``task_stack``.
    """
    st = effort_stack(elbow_y)
    for i, u in ((1, u2), (2, u3)):
        if u is not None:
            st[i]["u_max"] = u
    return st


def limit_run(tasks, seconds=3.0, mode="priority", dt=0.001, seed=4, **kw):
    """One run of the 4-link arm with ``tasks`` and env keywords ``kw``
    (limits), tau_null = 0, one physics step of ``dt`` per action: time,
    task 1's error, q, q_dot, the torques and the one-step hold error of
    q_dot, |q_dot_k+1 - q_dot_k - dt M_k^-1 (tau_k - h_k)| (max over joints;
    what holding the torque over a step adds to the box's constant-q_ddot
    prediction, docs/theory.md (51f)).

    Args:
        tasks: the env's ``task_stack``.
        seconds: the run length [s].
        mode: the controller's ``saturation_mode``: ``"priority"`` or ``"clip"``.
        dt: action_dt = sim_dt [s].
        seed: the reset seed.
        **kw: further ``RedundantArmEnv`` keywords (``joint_torque_limit``,
            ``joint_speed_limit``, ``joint_position_limits``).

    Returns:
        Arrays per step: ``t`` [s], ``e1`` [m], ``q`` [rad], ``qd`` [rad/s],
            ``tau`` [N m] and ``hold`` [rad/s].
    """
    env = RedundantArmEnv(
        **ARM, task_stack=tasks, action_dt=dt, sim_dt=dt, episode_seconds=seconds, **kw
    )
    env.stack_controller.saturation_mode = mode
    env.reset(seed=seed)
    d, M = env.data, np.zeros((env.n, env.n))
    out = {k: [] for k in ("t", "e1", "q", "qd", "tau", "hold")}
    for _ in range(int(round(seconds / dt))):
        mujoco.mj_fullM(env.model, d, M)
        v0, h0 = d.qvel.copy(), d.qfrc_bias.copy()
        obs, _, term, trunc, info = env.step(np.zeros(env.n))
        tau = info["joint_torque"]
        out["hold"].append(np.abs(d.qvel - v0 - dt * np.linalg.solve(M, tau - h0)).max())
        out["t"].append(float(d.time))
        out["e1"].append(obs[env.obs_slices["task1_error"]])
        out["q"].append(d.qpos.copy())
        out["qd"].append(d.qvel.copy())
        out["tau"].append(tau)
        if term or trunc:
            break
    return {k: np.array(v) for k, v in out.items()}


def deviation(a, b) -> float:
    """The largest distance between task 1's errors of two runs [m].

    Args:
        a: a run with ``e1`` (:func:`limit_run`).
        b: another run, of the same length.

    Returns:
        max_t ||e1_a(t) - e1_b(t)|| [m].
    """
    return float(np.linalg.norm(a["e1"] - b["e1"], axis=1).max())


def position_limit_case(seed=4):
    """Tip to (2, 1) m and a posture target 1 rad outside position limits of
    +-0.4 rad around the start of ``seed``: (tasks, limits).

    Args:
        seed: the reset seed whose start the limits are centred on.

    Returns:
        The tip and posture tasks, and the (low, high) limits [rad] per joint.
    """
    tip = effort_stack(0.5, lower=False)[0]
    env = RedundantArmEnv(**ARM, task_stack=[tip], action_dt=0.001)
    env.reset(seed=seed)
    q0 = env.data.qpos.copy()
    posture = {"kind": "posture", "target": tuple((q0 + [1.0, -1.0, 1.0, -1.0]).tolist())}
    return [tip, posture], [(a - 0.4, a + 0.4) for a in q0.tolist()]


def limits_experiment(seconds=3.0):
    """The joint-limit runs (docs/theory.md (51d)-(51h)) and their numbers:
    the bounded-effort rows with and without ``joint_speed_limit``, task 1
    measured against the same stack with a reachable elbow (y = 0.5 m) under
    the same limits; and the position-limit case (SNS against a plain clip
    of the joint accelerations, task 1 against the tip task alone).

    Args:
        seconds: the length of each run [s].

    Returns:
        The runs, by (limit, u2, u3, "no speed limit" or "speed limit") or by
            ("position", case), each a (reference, run) pair, and the numbers:
            ``speed_limit`` [rad/s], ``rows`` (per :data:`LIMIT_ROWS` row),
            ``position`` (per case: ``task1_deviation`` [m], ``max_past_limit``
            [rad]) and ``limits``.
    """
    rows, runs = [], {}
    for lim, u2, u3 in LIMIT_ROWS:
        row = {"limit": lim, "u_max": [u2, u3]}
        for key, speed in (("no speed limit", None), ("speed limit", LIMIT_SPEED)):
            kw = dict(joint_torque_limit=lim, joint_speed_limit=speed)
            ref = limit_run(limit_stack(0.5, u2, u3), seconds, **kw)
            r = limit_run(limit_stack(3.0, u2, u3), seconds, **kw)
            row[key] = {
                "task1_deviation": deviation(ref, r),
                "max_torque": float(np.abs(r["tau"]).max()),
                "max_joint_speed": float(np.abs(r["qd"]).max()),
                "max_hold_error": float(r["hold"].max()),
            }
            runs[(lim, u2, u3, key)] = (ref, r)
        rows.append(row)
    tasks, limits = position_limit_case()
    alone = limit_run(tasks[:1], seconds)
    pos = {}
    for key, kw in (
        ("no limits", {}),
        ("SNS", dict(joint_position_limits=limits)),
        ("plain clip", dict(joint_position_limits=limits, mode="clip")),
    ):
        r = limit_run(tasks, seconds, **kw)
        lo, hi = np.array(limits).T
        pos[key] = {
            "task1_deviation": deviation(alone, r),
            "max_past_limit": float(np.maximum(r["q"] - hi, lo - r["q"]).max()),
        }
        runs[("position", key)] = (alone, r)
    return runs, {"speed_limit": LIMIT_SPEED, "rows": rows, "position": pos, "limits": limits}


def _fig_limits(runs, numbers, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for k, (lim, u2, u3) in enumerate(LIMIT_ROWS):
        label = f"{lim:g} N m, u_max {u2 or '-'}/{u3 or '-'}"
        for key, ls in (("no speed limit", ":"), ("speed limit", "-")):
            ref, r = runs[(lim, u2, u3, key)]
            dev = np.linalg.norm(r["e1"] - ref["e1"], axis=1)
            axes[0].semilogy(
                r["t"], np.maximum(dev, 1e-9), ls, color=f"C{k}", label=label if ls == "-" else None
            )
            axes[1].plot(r["t"], np.abs(r["qd"]).max(axis=1), ls, color=f"C{k}")
    axes[0].axhline(1e-3, color="k", lw=0.8)
    axes[1].axhline(LIMIT_SPEED, color="k", lw=0.8)
    axes[1].set_yscale("log")
    axes[0].set_title("task 1 off its path (reachable elbow, same limits) [m]", fontsize=9)
    axes[1].set_title(
        f"max_j |q_dot_j| [rad/s]; solid: limit {LIMIT_SPEED:g}, dotted: none", fontsize=9
    )
    lo, hi = np.array(numbers["limits"]).T
    for key, ls in (("SNS", "-"), ("plain clip", "--"), ("no limits", ":")):
        _, r = runs[("position", key)]
        for j in (1, 2):
            axes[2].plot(r["t"], r["q"][:, j], ls, color=f"C{j}", label=f"q{j + 1}, {key}")
    for j in (1, 2):
        axes[2].axhline(lo[j], color=f"C{j}", lw=0.6)
        axes[2].axhline(hi[j], color=f"C{j}", lw=0.6)
    axes[2].set_title("posture target outside the position limits (lines) [rad]", fontsize=9)
    for ax in axes:
        ax.set_xlabel("t [s]")
    axes[0].legend(fontsize=7)
    axes[2].legend(fontsize=6)
    fig.suptitle("joint speed and position limits by saturation in the null space (SNS), 1 kHz")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def reproduce(out_dir, verbose: bool = False) -> dict:
    """Run the scenarios of the module docstring and the joint-limit runs, and write
    their figures into ``out_dir``.

    Args:
        out_dir: the output directory (created if missing).
        verbose: not read (nothing is printed).

    Returns:
        The summary: ``compatible``, ``conflict``, ``push``, ``effort``, ``limits``,
            ``files`` and ``elapsed`` [s].
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    files, summary = [], {}

    comp = run(stack(), 4.0)
    conf = run(stack(ee=(3.0, 0.0), elbow_y=-1.9), 4.0, q0=(0.0, -0.6, 0.6, 0.3))
    for name, r in (("compatible", comp), ("conflict", conf)):
        summary[name] = {
            "final_errors": r["norms"][-1].tolist(),
            "max_torque": float(np.abs(r["tau"]).max()),
            "min_sigma_task2": float(r["sigma"][1:, 1].min()),
            "diverged": r["diverged"],
        }
    p = out / "hierarchy_compatible.png"
    _fig_errors({"": (comp, "-")}, "3-task stack, compatible targets", p)
    files.append(str(p))
    p = out / "hierarchy_conflict.png"
    _fig_errors({"": (conf, "-")}, "3-task stack, elbow target in conflict with the ee task", p)
    files.append(str(p))

    base, ext, ctl, dev = push_experiment()
    summary["push"] = {"force": 30.0, "start": 2.0, "duration": 0.2, "max_deviation": dev}
    p = out / "hierarchy_push.png"
    _fig_push(base, ext, ctl, (2.0, 0.2), p)
    files.append(str(p))
    runs, numbers = effort_experiment()
    summary["effort"] = {"limit": EFFORT_LIMIT, "u_max": EFFORT_U_MAX, "runs": numbers}
    p = out / "hierarchy_effort.png"
    _fig_effort(runs, p)
    files.append(str(p))
    runs, numbers = limits_experiment()
    summary["limits"] = numbers
    p = out / "hierarchy_limits.png"
    _fig_limits(runs, numbers, p)
    files.append(str(p))
    summary["files"] = files
    summary["elapsed"] = time.perf_counter() - t0
    return summary


def format_summary(summary: dict) -> str:
    """The summary of :func:`reproduce` as text.

    Args:
        summary: the dict of :func:`reproduce` (``effort`` and ``limits`` are
            optional).

    Returns:
        The lines of the summary, one string.
    """
    lines = [
        "Prioritised control: 3-task stack on a 4-link arm (1. ee xy, 2. elbow y, 3. posture)",
        "",
    ]
    for name in ("compatible", "conflict"):
        r = summary[name]
        e = ", ".join(f"{v:.3g}" for v in r["final_errors"])
        lines.append(
            f"  {name:10s}: final task errors [{e}] (m, m, rad); max |tau| "
            f"{r['max_torque']:.3g} N m; min eig Phi_2 {r['min_sigma_task2']:.3g} 1/kg; "
            f"diverged {r['diverged']}"
        )
    p = summary["push"]
    d = p["max_deviation"]
    lines.append(
        f"  push {p['force']} N up at the elbow for {p['duration']} s from t = {p['start']} s:"
    )
    lines.append(
        f"    external wrench:        task 1 moves {d['external']['task1']:.3g} m, "
        f"task 2 {d['external']['task2']:.3g} m"
    )
    lines.append(
        f"    task 2's own torque:    task 1 moves {d['control']['task1']:.3g} m, "
        f"task 2 {d['control']['task2']:.3g} m"
    )
    if "effort" in summary:
        e = summary["effort"]
        lines.append(
            f"  bounded effort, elbow sent to y = 3 m (out of reach): limit {e['limit']:g} N m, "
            f"u_max {e['u_max']:g} on tasks 2 and 3"
        )
        for name, r in e["runs"].items():
            lines.append(
                f"    {name:38s} max |tau| {r['max_torque']:8.4g} N m, max |q_dot| "
                f"{r['max_joint_speed']:6.3g} rad/s, task 1 off its path alone "
                f"{r['task1_from_alone']:.3g} m"
            )
    if "limits" in summary:
        L = summary["limits"]
        lines.append(
            f"  joint limits (SNS), same scenario; task 1 against a reachable elbow under the "
            f"same limits; joint_speed_limit {L['speed_limit']:g} rad/s:"
        )
        for row in L["rows"]:
            u = "/".join("-" if x is None else f"{x:g}" for x in row["u_max"])
            for key in ("no speed limit", "speed limit"):
                r = row[key]
                lines.append(
                    f"    {row['limit']:6g} N m, u_max {u:5s} {key:15s} task 1 off "
                    f"{r['task1_deviation']:.2g} m, max |tau| {r['max_torque']:.4g} N m, "
                    f"max |q_dot| {r['max_joint_speed']:.4g} rad/s"
                )
        for key, r in L["position"].items():
            lines.append(
                f"    posture target outside +-0.4 rad position limits, {key:10s}: task 1 off "
                f"{r['task1_deviation']:.2g} m, worst past a limit {r['max_past_limit']:.2g} rad"
            )
    return "\n".join(lines)

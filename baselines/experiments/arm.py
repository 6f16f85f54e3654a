"""The classic 2-link null-space damping experiment (Figs. 1-6) on ``RedundantArm-v0``.

A 2-link planar arm with links of 1.5 m holds its end-effector x at
x_des = 1.5 m with the built-in task-space controller (Khatib 1987) at
1 kHz for 60 s, while the null-space torque is joint damping
tau_null = -D q_dot with D in {0, 0.5, 1.0, 1.5} and D = 10 (the theory:
docs/theory.md "Redundant arm"). Everything here goes through the real env
(``RedundantArmEnv`` with ``action_dt = sim_dt = 0.001``, i.e. exactly a
1 kHz control loop) and the registered policy
``make("joint-damping", env, D=D)`` (D = 0 included), every run through
:func:`~ctrlgym.baselines.rollout.rollout`.

Initial condition (the experiment's description gives none) --
``DEFAULT_QPOS0``, ``DEFAULT_QVEL0``:

- q0 = (-pi/4, pi/2) rad: elbow at a right angle, end-effector at
  (x, y) = (2.121, 0.000) m, i.e. 0.621 m away from x_des (the figures
  show x converging to 1.5), manipulability 1.06 m, far from singular;
- q_dot0 = (0.5, 0) rad/s: at q0 the task Jacobian is J = (0, -1.061) m/rad,
  so spinning joint 1 alone moves the end-effector along y only:
  J q_dot0 = 0, the start is at rest in the task with a pure null-space
  velocity (kinetic energy 0.469 J, all of it in the null space). With
  D = 0 this self-motion never stops (Fig. 1): the arm keeps swinging along
  its self-motion manifold and the end-effector y runs over the whole chord
  x = 1.5 m of the workspace.

Why not a start at rest (measured, 60 s; ``run_experiment(qvel0=(0, 0))``):
from rest the only null motion is what the task transient leaves behind
through the Coriolis coupling of task and self-motion, and, for D > 0, what
the damping torque -D q_dot of the task transient itself starts
(N^T D q_dot != 0 unless D is proportional to M, so the damping pushes the
null space while x moves). From rest at this q0 the D = 0 self-motion is
real (joint speed 0.13 rad/s at 60 s, y sweeping 4.06 m) but the y
excursion is *not* monotone in D (0.351, 0.267, 0.280, 0.425 m for
D = 0.5, 1, 1.5, 10), so the claim "the greater the damping factor, the
less the y movement" fails; from rest at q0 = (0.5, 1.0) (x0 = 1.423 m) the
D = 0 joint speed is only 2.4e-4 rad/s (below the 1e-3 rad/s settling
threshold) and the excursions are 0.011 m for D = 0 and 0.038 m for every
D > 0. With the initial null-space velocity the self-motion dominates the
transient and every claim of the experiment holds (see
``tests/test_arm_experiment.py``).

Numerical facts of this loop (measured, 60 s, RK4 at 1 kHz):

- the task controller's torque is computed at the start of each 1 ms physics
  step and held over it (zero-order hold, like a 1 kHz control cycle), so
  x_ddot = u holds only at the sampling instants. The resulting x error, and
  hence the difference between the x trajectories of different D, is first
  order in ``sim_dt`` and grows with the speed of the self-motion. Max
  pairwise |x_D - x_D'| over the five D: 3.8e-7 m from rest at
  q0 = (0.5, 1.0) (6.5e-8 m between D = 0 and 0.5), 1.4e-5 m from rest at
  the default q0, 6.6e-6 / 2.0e-5 / 1.6e-4 m with the default q0 and an
  initial null speed of 0.25 / 0.5 (default) / 1.0 rad/s: the "x does not
  depend on D" claim holds to that order, which depends on the start;
- with D = 0 the null-space kinetic energy should be conserved once the task
  is at rest (tau = J^T F does no work when x_dot_des = 0 and the inertia is
  block-diagonal in (x, n)); the same hold injects energy at a rate first
  order in ``sim_dt``: over [5, 15] s +0.29 % at 1 ms and +0.59 % at 2 ms;
  over [5, 20] s +0.60 %, +0.30 %, +0.15 % at 1, 0.5, 0.25 ms; over
  [5, 60] s 2.7 % at 1 ms (15 % with an initial null speed of 1 rad/s).

``summarize`` measures all the claims; ``tests/test_arm_experiment.py`` turns
them into tests; ``reproduce(out_dir)`` writes the six figures.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ...controllers import make
from ...envs.arm.redundant_arm import RedundantArmEnv
from ..rollout import rollout

#: the experiment's damping coefficients [N m s/rad]: Figs. 3-5 and Fig. 6 (D = 10)
DAMPING = (0.0, 0.5, 1.0, 1.5, 10.0)
#: the damping coefficients of Fig. 3 (Figs. 4-5 show all of DAMPING)
FIG3_DAMPING = (0.0, 0.5, 1.0, 1.5)
#: default initial joint angles [rad] (see the module docstring)
DEFAULT_QPOS0 = (-math.pi / 4, math.pi / 2)
#: default initial joint velocities [rad/s]: a pure null-space velocity at q0
DEFAULT_QVEL0 = (0.5, 0.0)
#: the experiment's env; tau_max is the null-torque box [N m], chosen so
#: that -D q_dot is never clipped (checked in every run)
EXPERIMENT_ENV = dict(
    n_links=2,
    link_lengths=1.5,
    x_target=1.5,
    sim_dt=0.001,
    action_dt=0.001,
    tau_max=1000.0,
)
#: joint speed [rad/s] below which the arm counts as at rest (settling time)
SETTLE_THRESHOLD = 1e-3
#: start [s] of the window in which the task counts as at rest (for the null
#: energy conservation check): the task transient (K_P = 100/s^2,
#: K_D = 20/s, critically damped) decays to ~1e-4 m within ~1.2 s
TASK_SETTLED_AFTER = 5.0
#: length [s] of the final window of the y excursion
LAST_WINDOW = 10.0


# --- the experiment -----------------------------------------------------------


def make_env(seconds: float = 60.0, **env_kwargs) -> RedundantArmEnv:
    """The experiment's env (``EXPERIMENT_ENV``, overridable by keyword).

    Args:
        seconds: the episode length [s] (``episode_seconds``).
        **env_kwargs: ``RedundantArmEnv`` keywords overriding ``EXPERIMENT_ENV``.

    Returns:
        The ``RedundantArmEnv``.
    """
    kw = dict(EXPERIMENT_ENV)
    kw.update(env_kwargs)
    kw["episode_seconds"] = seconds
    return RedundantArmEnv(**kw)


def run_one(
    D: float, seconds: float = 60.0, qpos0=DEFAULT_QPOS0, qvel0=DEFAULT_QVEL0, **env_kwargs
) -> dict:
    """One run of the experiment with tau_null = -D q_dot; arrays per step.

    Args:
        D: the damping coefficient [N m s/rad].
        seconds: the horizon [s].
        qpos0: the initial joint angles [rad].
        qvel0: the initial joint velocities [rad/s].
        **env_kwargs: keywords overriding ``EXPERIMENT_ENV`` (:func:`make_env`).

    Returns:
        A dict of arrays with N = seconds / action_dt steps, sampled at
            the N + 1 instants ``t`` (the reset state first):

            - ``t`` (N+1,) [s]; ``q`` (N+1, n) [rad], unwrapped (``data.qpos``);
            - ``x``, ``y`` (N+1,) [m]: end-effector position (site ``ee``);
            - ``null_dot`` (N+1, n-m): n_dot = Zbar q_dot; ``null_speed`` (N+1,) ||n_dot||;
            - ``joint_speed`` (N+1,) [rad/s]: ||q_dot||;
            - ``null_energy``, ``kinetic_energy`` (N+1,) [J];
            - ``t_torque`` (N,) [s] and ``torque`` (N, n) [N m]: the total joint
              torque ``info["joint_torque"]`` of each step, computed at the state at
              ``t_torque`` and held until the next sample;
            - ``tau_null`` (N, n) [N m]: the applied null-space action;
            - scalars ``D``, ``x_target``, ``tau_max``, ``max_action_fraction``
              (max |tau_null| / tau_max), ``clipped_fraction`` (max over steps of the
              env's), ``elapsed`` [s] (wall clock).

    Raises:
        RuntimeError: the env diverges or the null torque is ever clipped (by the
            policy, which clips to the action box, or by the env), or the episode
            is not truncated after its steps.
    """
    env = make_env(seconds, **env_kwargs)
    policy = make("joint-damping", env, D=float(D))
    base = env.unwrapped
    data, sid = base.data, base.site_id
    steps = int(round(seconds / base.action_dt))
    qpos, ee = [], []

    def physical_state(step):  # neither observed (q is wrapped there) nor in info
        qpos.append(data.qpos.copy())
        ee.append(data.site_xpos[sid, :2].copy())

    t0 = time.perf_counter()
    tr = rollout(
        env,
        policy,
        max_steps=steps,
        on_step=physical_state,
        options={"q": np.asarray(qpos0, float), "q_dot": np.asarray(qvel0, float)},
        record=(
            "time",
            "joint_speed",
            "null_energy",
            "kinetic_energy",
            "joint_torque",
            "clipped_fraction",
        ),
    )
    elapsed = time.perf_counter() - t0
    if tr.terminated:
        raise RuntimeError(
            f"RedundantArm experiment diverged at t = {data.time:.3f} s with D = {D}"
        )
    if not tr.truncated:
        raise RuntimeError(f"RedundantArm experiment: episode not truncated after {steps} steps")
    t, tau_null = tr["time"], tr.actions
    clipped = float(tr["clipped_fraction"].max())
    max_frac = float(np.abs(tau_null).max() / base.tau_max) if steps else 0.0
    # the policy clips to the action box before the env sees the action, so
    # the env's clipped_fraction alone cannot tell: |tau_null| must stay
    # strictly inside the box
    if clipped > 0 or max_frac >= 1.0:
        raise RuntimeError(
            f"RedundantArm experiment: tau_null = -D q_dot was clipped with D = {D} "
            f"(max |tau_null| / tau_max = {max_frac:.3g}); raise tau_max"
        )
    env.close()
    ee = np.array(ee)
    nvel = tr.slice("null_dot")
    return {
        "D": float(D),
        "t": t,
        "q": np.array(qpos),
        "x": ee[:, 0].copy(),
        "y": ee[:, 1].copy(),
        "null_dot": nvel,
        "null_speed": np.sqrt((nvel**2).sum(axis=1)),
        "joint_speed": tr["joint_speed"],
        "null_energy": tr["null_energy"],
        "kinetic_energy": tr["kinetic_energy"],
        "t_torque": t[:-1].copy(),
        "torque": tr["joint_torque"][1:],
        "tau_null": tau_null,
        "x_target": float(base.target[0]),
        "tau_max": float(base.tau_max),
        "max_action_fraction": max_frac,
        "clipped_fraction": clipped,
        "elapsed": elapsed,
    }


def _run_one_packed(args):
    D, seconds, qpos0, qvel0, env_kwargs = args
    return run_one(D, seconds, qpos0, qvel0, **env_kwargs)


def _pool_context():
    # fork is cheap and safe here (no threads, no GL context yet); elsewhere
    # the platform default (spawn) imports this module in the workers
    if sys.platform.startswith("linux"):
        return mp.get_context("fork")
    return mp.get_context()


def run_experiment(
    damping=DAMPING,
    seconds: float = 60.0,
    qpos0=DEFAULT_QPOS0,
    qvel0=DEFAULT_QVEL0,
    *,
    workers: int | None = None,
    **env_kwargs,
) -> dict:
    """Run the experiment once per damping coefficient.

    The runs are independent; ``workers`` processes run them in parallel.

    Args:
        damping: the D values [N m s/rad] of tau_null = -D q_dot (distinct, finite
            and >= 0).
        seconds: the horizon [s].
        qpos0: the initial joint angles [rad] (default: ``DEFAULT_QPOS0``, see the
            module docstring).
        qvel0: the initial joint velocities [rad/s] (default: ``DEFAULT_QVEL0``).
        workers: the number of processes (default: one per D when there are
            several CPUs -- the runs cost the same, so time-slicing all of them
            beats rounds of #CPUs; 1: serially in this process).
        **env_kwargs: keywords overriding ``EXPERIMENT_ENV`` (e.g. ``sim_dt``
            together with ``action_dt``).

    Returns:
        ``{"runs": {D: run_one(...) dict}, "damping": tuple, "seconds", "qpos0",
            "qvel0", "env_kwargs", "elapsed" [s]}``.

    Raises:
        ValueError: ``damping`` is empty, repeats a value, or has a value that is
            not finite and >= 0.
    """
    damping = tuple(float(D) for D in damping)
    if not damping:
        raise ValueError("run_experiment: damping must list at least one D")
    if len(set(damping)) != len(damping):
        raise ValueError(f"run_experiment: damping values must be distinct, got {damping}")
    if any(not (math.isfinite(D) and D >= 0) for D in damping):
        raise ValueError(f"run_experiment: damping values must be finite and >= 0, got {damping}")
    qpos0 = tuple(float(v) for v in qpos0)
    qvel0 = tuple(float(v) for v in qvel0)
    if workers is None:
        workers = len(damping) if (os.cpu_count() or 1) > 1 else 1
    t0 = time.perf_counter()
    jobs = [(D, seconds, qpos0, qvel0, env_kwargs) for D in damping]
    if workers <= 1 or len(damping) == 1:
        runs = [_run_one_packed(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context()) as pool:
            runs = list(pool.map(_run_one_packed, jobs))
    return {
        "runs": dict(zip(damping, runs)),
        "damping": damping,
        "seconds": float(seconds),
        "qpos0": qpos0,
        "qvel0": qvel0,
        "env_kwargs": dict(env_kwargs),
        "elapsed": time.perf_counter() - t0,
    }


# --- the numbers --------------------------------------------------------------


def settling_time(t, speed, threshold: float = SETTLE_THRESHOLD):
    """First time [s] after which ``speed`` stays below ``threshold``.

    None if it is not below at the last sample (never settles in the run).

    Args:
        t: the sample times [s].
        speed: the speed at those times [rad/s].
        threshold: the speed [rad/s] below which the arm counts as at rest.

    Returns:
        The settling time [s]: ``t[0]`` if ``speed`` is below ``threshold``
            throughout, None if it is not below at the last sample.
    """
    above = np.nonzero(np.asarray(speed) >= threshold)[0]
    if above.size == 0:
        return float(t[0])
    last = int(above[-1])
    if last == len(t) - 1:
        return None
    return float(t[last + 1])


def _summarize_run(r: dict, ref: dict, i_settled: int, i_last: int, threshold: float) -> dict:
    """The numbers of one run (see :func:`summarize`); ``ref`` is the run the
    x curves are compared with, ``i_settled``/``i_last`` the first samples of
    the settled and last windows."""
    x, y, js = r["x"], r["y"], r["joint_speed"]
    en = r["null_energy"]
    e_ref = float(en[i_settled])
    drift = float(np.abs(en[i_settled:] / e_ref - 1.0).max()) if e_ref > 0 else float("nan")
    rms = np.sqrt((r["torque"] ** 2).mean(axis=0))
    peak = np.abs(r["torque"]).max(axis=0)
    return {
        "max_dx": float(np.abs(x - ref["x"]).max()),
        "x_error_end": float(abs(x[-1] - r["x_target"])),
        "max_x_error_after_settled": float(np.abs(x[i_settled:] - r["x_target"]).max()),
        "y_excursion": float(y.max() - y.min()),
        "y_excursion_last": float(y[i_last:].max() - y[i_last:].min()),
        "joint_speed_start": float(js[0]),
        "joint_speed_end": float(js[-1]),
        "joint_speed_min_last": float(js[i_last:].min()),
        "null_speed_end": float(r["null_speed"][-1]),
        "settling_time": settling_time(ref["t"], js, threshold),
        "null_energy_start": float(en[0]),
        "null_energy_settled": e_ref,
        "null_energy_end": float(en[-1]),
        "null_energy_drift": drift,
        "torque_rms": [float(v) for v in rms],
        "torque_peak": [float(v) for v in peak],
        "torque_rms_ratio": float(rms[0] / rms[1]) if rms[1] > 0 else float("inf"),
        "max_action_fraction": float(r["max_action_fraction"]),
        "clipped_fraction": float(r["clipped_fraction"]),
    }


def summarize(result: dict, threshold: float = SETTLE_THRESHOLD) -> dict:
    """The claims of the experiment as numbers, per D.

    Per D (keys of ``per_D``): ``max_dx`` [m] = max_t |x_D - x_{D_ref}| with
    D_ref = 0 (or the smallest D run); ``x_error_end`` [m] = |x(T) - x_des|;
    ``max_x_error_after_settled`` [m] (t >= ``TASK_SETTLED_AFTER``);
    ``y_excursion`` [m] (max - min of y over the run) and
    ``y_excursion_last`` (over the last ``LAST_WINDOW`` s);
    ``joint_speed_start``, ``joint_speed_end`` [rad/s];
    ``null_speed_end``; ``settling_time`` [s] (first time after which the
    joint speed stays below ``threshold`` rad/s; None if it never does);
    ``null_energy_start``, ``null_energy_settled`` (at
    ``TASK_SETTLED_AFTER``), ``null_energy_end`` [J] and
    ``null_energy_drift`` = max |E_n(t) / E_n(TASK_SETTLED_AFTER) - 1| over
    t >= ``TASK_SETTLED_AFTER`` (the conservation check for D = 0);
    ``torque_rms`` and ``torque_peak`` per joint [N m] and ``torque_rms_ratio``
    (joint 1 / joint 2); ``max_action_fraction``, ``clipped_fraction``.

    Top level: ``max_dx_all`` [m] (largest pairwise max |x_D - x_D'|),
    ``torque_split_D`` (the largest D, Fig. 6) and its
    ``torque_split``, plus the run's settings. All values are plain Python
    floats (JSON-ready).

    Args:
        result: the dict of :func:`run_experiment` (``runs`` by D; its settings,
            where present, are copied).
        threshold: the joint speed [rad/s] below which the arm counts as at rest.

    Returns:
        The dict described above: ``per_D`` and the top-level numbers.
    """
    runs = result["runs"]
    damping = tuple(sorted(runs))
    ref = runs[damping[0]]
    t = ref["t"]
    T = float(t[-1])
    i_last = int(np.searchsorted(t, T - LAST_WINDOW - 1e-12))
    i_settled = int(np.searchsorted(t, min(TASK_SETTLED_AFTER, T) - 1e-12))
    per = {D: _summarize_run(runs[D], ref, i_settled, i_last, threshold) for D in damping}
    max_dx_all = 0.0
    for i, a in enumerate(damping):
        for b in damping[i + 1 :]:
            max_dx_all = max(max_dx_all, float(np.abs(runs[a]["x"] - runs[b]["x"]).max()))
    d_split = damping[-1]
    split = per[d_split]
    return {
        "per_D": per,
        "damping": list(damping),
        "seconds": float(result.get("seconds", T)),
        "qpos0": list(result.get("qpos0", ())),
        "qvel0": list(result.get("qvel0", ())),
        "settle_threshold": float(threshold),
        "task_settled_after": TASK_SETTLED_AFTER,
        "last_window": LAST_WINDOW,
        "max_dx_all": max_dx_all,
        "torque_split_D": d_split,
        "torque_split": {
            "rms": split["torque_rms"],
            "peak": split["torque_peak"],
            "rms_ratio": split["torque_rms_ratio"],
            "peak_ratio": split["torque_peak"][0] / split["torque_peak"][1]
            if split["torque_peak"][1] > 0
            else float("inf"),
        },
        "elapsed_runs": float(result.get("elapsed", float("nan"))),
    }


def _fmt(v, spec):
    if v is None:
        return "never"
    return format(v, spec)


def format_summary(summary: dict) -> str:
    """A readable table of :func:`summarize`'s numbers.

    Args:
        summary: the dict of :func:`summarize`.

    Returns:
        The table, then the lines on the x differences, the D = 0 energy drift and
            the torque split, as one string.
    """
    per = summary["per_D"]
    lines = [
        f"Null-space damping experiment: 2-link arm, x_des = 1.5 m, {summary['seconds']:.0f} s at 1 kHz, "
        f"q0 = {[round(v, 4) for v in summary['qpos0']]} rad, "
        f"q_dot0 = {[round(v, 4) for v in summary['qvel0']]} rad/s",
        f"settling: joint speed stays < {summary['settle_threshold']:g} rad/s; "
        f"'settled' window: t >= {summary['task_settled_after']:g} s; "
        f"'last': final {summary['last_window']:g} s",
        "",
        f"{'D':>5} | {'max|x-x0|':>9} | {'|x(T)-xd|':>9} | {'y exc':>7} | {'y exc last':>10} | "
        f"{'|qd|(0)':>8} | {'|qd|(T)':>9} | {'t_settle':>8} | {'E_n(0)':>8} | {'E_n(5s)':>9} | "
        f"{'E_n(T)':>9} | {'tau rms 1/2':>13} | {'tau peak 1/2':>13}",
        "-" * 150,
    ]
    for D, p in per.items():
        lines.append(
            f"{D:5.1f} | {p['max_dx']:9.2e} | {p['x_error_end']:9.2e} | {p['y_excursion']:7.4f} | "
            f"{p['y_excursion_last']:10.2e} | {p['joint_speed_start']:8.4f} | "
            f"{p['joint_speed_end']:9.2e} | {_fmt(p['settling_time'], '8.3f'):>8} | "
            f"{p['null_energy_start']:8.4f} | {p['null_energy_settled']:9.2e} | {p['null_energy_end']:9.2e} | "
            f"{p['torque_rms'][0]:6.3f}/{p['torque_rms'][1]:<6.3f} | "
            f"{p['torque_peak'][0]:6.2f}/{p['torque_peak'][1]:<6.2f}"
        )
    s = summary["torque_split"]
    lines += [
        "",
        f"max pairwise |x_D - x_D'| over the run: {summary['max_dx_all']:.3e} m",
    ]
    if 0.0 in per:
        p0 = per[0.0]
        lines.append(
            f"D = 0: null-space energy drift max|E_n(t)/E_n({summary['task_settled_after']:g} s) - 1| "
            f"= {p0['null_energy_drift']:.3e} for t >= {summary['task_settled_after']:g} s; joint speed "
            f"at the end {p0['joint_speed_end']:.4f} rad/s (min over the last {summary['last_window']:g} s "
            f"{p0['joint_speed_min_last']:.4f}, initial {p0['joint_speed_start']:.4f})"
        )
    lines.append(
        f"D = {summary['torque_split_D']:g} torque split (Fig. 6): RMS joint 1 / joint 2 = "
        f"{s['rms'][0]:.3f} / {s['rms'][1]:.3f} N m (ratio {s['rms_ratio']:.3f}); "
        f"peak {s['peak'][0]:.2f} / {s['peak'][1]:.2f} N m (ratio {s['peak_ratio']:.3f})"
    )
    return "\n".join(lines)


# --- the figures --------------------------------------------------------------


#: plot every PLOT_STRIDE-th sample (5 ms at 1 kHz): the curves are smooth on
#: that scale and the figures render several times faster
PLOT_STRIDE = 5


def _dec(a):
    """Every PLOT_STRIDE-th row of ``a``, the last one included."""
    a = np.asarray(a)
    if len(a) <= 2:
        return a
    idx = np.r_[np.arange(0, len(a) - 1, PLOT_STRIDE), len(a) - 1]
    return a[idx]


def _colors(damping):
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    k = max(len(damping) - 1, 1)
    return {D: cmap(0.9 * i / k) for i, D in enumerate(damping)}


def _fig_joints_and_ee(r, fig_no, path):
    import matplotlib.pyplot as plt

    fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True, constrained_layout=True)
    t, q = _dec(r["t"]), _dec(r["q"])
    a0.plot(t, q[:, 0], label="$q_1$ (unwrapped)")
    a0.plot(t, q[:, 1], label="$q_2$ (unwrapped)")
    a0.set_ylabel("joint angle [rad]")
    a0.legend(loc="upper right")
    a0.grid(alpha=0.3)
    a1.plot(t, _dec(r["x"]), label="end-effector $x$")
    a1.plot(t, _dec(r["y"]), label="end-effector $y$")
    a1.axhline(
        r["x_target"], color="k", lw=0.8, ls="--", label="$x_{des}$ = %.1f m" % r["x_target"]
    )
    a1.set_ylabel("position [m]")
    a1.set_xlabel("time [s]")
    a1.legend(loc="upper right")
    a1.grid(alpha=0.3)
    fig.suptitle(f"Fig. {fig_no}: joint angles and end-effector position, D = {r['D']:g} N m s/rad")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig3(runs, damping, path):
    import matplotlib.pyplot as plt

    colors = _colors(damping)
    ref = runs[damping[0]]
    fig, (a0, a1, a2) = plt.subplots(3, 1, figsize=(8, 9), sharex=True, constrained_layout=True)
    styles = ["-", "--", "-.", ":"]
    floor = 1e-12
    for i, D in enumerate(damping):
        r = runs[D]
        t = _dec(r["t"])
        a0.plot(t, _dec(r["x"]), color=colors[D], ls=styles[i % 4], lw=1.6, label=f"D = {D:g}")
        a2.plot(t, _dec(r["y"]), color=colors[D], lw=1.2, label=f"D = {D:g}")
        if D != damping[0]:
            dx = np.abs(r["x"] - ref["x"])
            a1.semilogy(
                t,
                np.maximum(_dec(dx), floor),
                color=colors[D],
                lw=0.8,
                label=f"|x_D - x_{damping[0]:g}|, D = {D:g}: max {dx.max():.1e} m",
            )
    if len(damping) >= 3:
        lo, hi = runs[damping[1]], runs[damping[-1]]
        dx = np.abs(hi["x"] - lo["x"])
        a1.semilogy(
            _dec(lo["t"]),
            np.maximum(_dec(dx), floor),
            color="k",
            ls="--",
            lw=0.8,
            label=f"|x_{damping[-1]:g} - x_{damping[1]:g}|: max {dx.max():.1e} m",
        )
    a1.set_ylim(bottom=floor)
    a0.set_ylabel("end-effector x [m]")
    a0.set_title("x: the curves coincide (the null-space torque does not move the task)")
    a0.legend(loc="upper right")
    a1.set_ylabel("x difference [m]")
    a1.set_title(
        "differences between the x curves (log scale): integration error of the 1 kHz hold"
    )
    a1.legend(loc="lower right", fontsize=8)
    a2.set_ylabel("end-effector y [m]")
    a2.set_xlabel("time [s]")
    a2.set_title("y: the self-motion; smaller excursion for larger D")
    a2.legend(loc="upper right")
    for a in (a0, a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle("Fig. 3: end-effector position for each damping coefficient")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig4(runs, damping, path):
    import matplotlib.pyplot as plt

    colors = _colors(damping)
    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    for D in damping:
        r = runs[D]
        t, q = _dec(r["t"]), _dec(r["q"])
        ax.plot(t, q[:, 0], color=colors[D], ls="-", lw=1.3, label=f"$q_1$, D = {D:g}")
        ax.plot(t, q[:, 1], color=colors[D], ls=":", lw=1.6, label=f"$q_2$, D = {D:g}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("joint angle [rad]")
    ax.grid(alpha=0.3)
    ax.legend(ncol=2, fontsize=8, loc="upper right")
    ax.set_title(
        "Fig. 4: $q_1$ (solid) and $q_2$ (dotted) for each damping coefficient D [N m s/rad]"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig5(runs, damping, path):
    import matplotlib.pyplot as plt

    colors = _colors(damping)
    fig, axes = plt.subplots(
        len(damping), 1, figsize=(8, 2.0 * len(damping) + 1), sharex=True, constrained_layout=True
    )
    axes = np.atleast_1d(axes)
    for ax, D in zip(axes, damping):
        r = runs[D]
        t, tau = _dec(r["t_torque"]), _dec(r["torque"])
        ax.plot(t, tau[:, 0], color=colors[D], ls="-", lw=1.0, label=r"$\tau_1$ (joint 1)")
        ax.plot(t, tau[:, 1], color="0.35", ls=":", lw=1.3, label=r"$\tau_2$ (joint 2)")
        # the first ~0.3 s (task transient, up to ~20 N m) would flatten the
        # rest: scale to the torques after it and say so
        i0 = int(np.searchsorted(r["t_torque"], 0.5))
        tail = np.abs(r["torque"][i0:]).max() if i0 < len(r["torque"]) else 1.0
        lim = 1.15 * max(tail, 1e-3)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel("torque [N m]")
        ax.set_title(
            f"D = {D:g} N m s/rad (y axis cut: the task transient peaks at "
            f"{np.abs(r['torque']).max():.1f} N m in the first 0.5 s)",
            fontsize=9,
        )
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Fig. 5: total joint torques for each damping coefficient")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig6(r, split, path):
    import matplotlib.pyplot as plt

    fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 7), constrained_layout=True)
    tt, tau = r["t_torque"], r["torque"]
    hi = min(2.0, tt[-1])
    m = tt <= hi
    a0.plot(tt[m], tau[m, 0], label=r"$\tau_1$ (joint 1)")
    a0.plot(tt[m], tau[m, 1], label=r"$\tau_2$ (joint 2)")
    a0.set_ylabel("torque [N m]")
    a0.set_title(
        f"first {hi:g} s; RMS over the run {split['rms'][0]:.2f} / {split['rms'][1]:.2f} N m "
        f"(ratio {split['rms_ratio']:.2f}), peak {split['peak'][0]:.1f} / {split['peak'][1]:.1f} N m",
        fontsize=9,
    )
    td, taud = _dec(tt), np.abs(_dec(tau))
    floor = 1e-16
    a1.semilogy(td, np.maximum(taud[:, 0], floor), label=r"$|\tau_1|$ (joint 1)")
    a1.semilogy(td, np.maximum(taud[:, 1], floor), label=r"$|\tau_2|$ (joint 2)")
    a1.set_ylim(bottom=floor)
    a1.set_xlim(0.0, min(15.0, tt[-1]))
    a1.set_ylabel("|torque| [N m]")
    a1.set_title(
        f"first {min(15.0, tt[-1]):g} s, log scale (zero to round-off afterwards)", fontsize=9
    )
    for a in (a0, a1):
        a.set_xlabel("time [s]")
        a.grid(alpha=0.3)
        a.legend(loc="upper right")
    fig.suptitle(f"Fig. 6: joint torques with extreme damping D = {r['D']:g} N m s/rad")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def make_figures(result: dict, summary: dict, out_dir) -> list[str]:
    """Write fig1..fig6 (PNG) of the experiment into ``out_dir``.

    Args:
        result: the dict of :func:`run_experiment`; it must hold the runs with
            D = 0, 1 and 10.
        summary: the dict of :func:`summarize` of ``result`` (its torque split is
            Fig. 6's when ``torque_split_D`` is 10).
        out_dir: the output directory (created if missing).

    Returns:
        The paths of the six PNG files.

    Raises:
        ValueError: the run with D = 0, 1 or 10 is missing.
    """
    import matplotlib

    matplotlib.use("Agg")
    runs = result["runs"]
    damping = tuple(sorted(runs))
    for D in (0.0, 1.0, 10.0):
        if D not in runs:
            raise ValueError(f"make_figures needs the run with D = {D:g} (have {damping})")
    os.makedirs(out_dir, exist_ok=True)
    fig3_d = tuple(D for D in damping if D in FIG3_DAMPING)
    paths = [
        os.path.join(out_dir, name)
        for name in (
            "fig1_damping0.png",
            "fig2_damping1.png",
            "fig3_end_effector.png",
            "fig4_joint_angles.png",
            "fig5_joint_torques.png",
            "fig6_torques_D10.png",
        )
    ]
    _fig_joints_and_ee(runs[0.0], 1, paths[0])
    _fig_joints_and_ee(runs[1.0], 2, paths[1])
    _fig3(runs, fig3_d, paths[2])
    _fig4(runs, damping, paths[3])
    _fig5(runs, damping, paths[4])
    split = (
        summary["torque_split"]
        if summary["torque_split_D"] == 10.0
        else summarize({"runs": {10.0: runs[10.0]}})["torque_split"]
    )
    _fig6(runs[10.0], split, paths[5])
    return paths


def reproduce(out_dir, seconds: float = 60.0, verbose: bool = True) -> dict:
    """Run the experiment (all five D, ``seconds`` s), write Figs. 1-6 as PNG
    into ``out_dir`` and return the summary dict plus ``files`` (the paths
    written) and ``elapsed`` [s]; prints the table if ``verbose``.

    Args:
        out_dir: the output directory.
        seconds: the simulated time per run [s].
        verbose: print the table and the files written.

    Returns:
        The dict of :func:`summarize` with ``files`` and ``elapsed`` [s].
    """
    t0 = time.perf_counter()
    result = run_experiment(DAMPING, seconds)
    summary = summarize(result)
    summary["files"] = make_figures(result, summary, out_dir)
    summary["elapsed"] = time.perf_counter() - t0
    if verbose:
        print(format_summary(summary))
        print(f"figures: {', '.join(summary['files'])}  ({summary['elapsed']:.1f} s)")
    return summary


if __name__ == "__main__":  # pragma: no cover
    reproduce(sys.argv[1] if len(sys.argv) > 1 else "reproduce_arm_figures")

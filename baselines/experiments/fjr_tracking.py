"""Tracking experiments of the flexible-joint arm (Spong 1987; docs/theory.md
"Flexible-joint robot").

Scenario functions shared by ``tests/test_fjr_tracking.py`` and the
``reproduce fjr`` figures. Each runs ``ctrlgym/FlexibleJointArm-v0`` with
``task="tracking"`` (q_ref = q_c + A sin(2 pi f t + phase), drawn from the
episode's seed) and returns time series and summary numbers:

- :func:`sp_error_vs_stiffness`: ``singular-perturbation`` at several joint
  stiffnesses K (eps = K^-1/2 -> 0); the tracking error shrinks with K.
- :func:`sp_without_fast_term`: the same law with and without its fast term
  tau_f = K_f (q_dot - theta_dot).
- :func:`cascade_vs_rigid`: ``cascade-torque`` against the rigid computed
  torque that ignores the elasticity (same outer gains).
- :func:`torque_reference_check`: the cascade's model-derived derivatives of
  its torque reference tau_des against finite differences of tau_des along a
  simulated trajectory.

The RMS tracking error is sqrt(mean over steps and joints of (q - q_ref)^2)
[rad], over the observations after each step (a diverged episode counts up to
its divergence). All policies here run at ``action_dt = sim_dt = 0.001 s``
(the policy recomputed at every physics step) unless told otherwise: the
fast term and the inner torque loop act on the elastic mode (~150 rad/s at
K = 1000 N m/rad), which the env's default 0.01 s zero-order hold aliases.
Every episode runs through :func:`~ctrlgym.baselines.rollout.rollout`.
"""

from __future__ import annotations

import numpy as np

from ...controllers import make
from ...envs.fjr.flexible_joint import FlexibleJointArmEnv
from ..rollout import Constant, rollout

#: default scenario settings: the env defaults (2 links, gravity, B = 0.1
#: kg m^2, K = 1000 N m/rad, tau_max = 50 N m) with tracking at 1 kHz
DEFAULT_ENV = dict(task="tracking", action_dt=0.001, episode_seconds=5.0)


class _TorqueReference:
    """The cascade policy (or ``action``, a fixed policy, in its place) that
    also records the cascade's torque reference (tau_des and its two
    derivatives) and the measured tau_j at each observation it acts on,
    after acting, as the policy itself computes them."""

    def __init__(self, policy, action=None):
        self.policy, self.action = policy, action
        self.sl = policy.obs_slices["tau_j"]
        self.tau_des, self.tau_j, self.derivatives = [], [], []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if self.action is None:
            out = self.policy.predict(obs, state, episode_start, deterministic)
        else:
            out = self.action.predict(obs, state)
        ref = self.policy.torque_reference(obs)
        self.tau_des.append(ref[0])
        self.derivatives.append(ref[1:])
        self.tau_j.append(obs[self.sl].copy())
        return out


def run_episode(
    policy: str,
    env_kwargs=None,
    gains=None,
    seed: int = 0,
    perturb=None,
    record_tau_d: bool = False,
) -> dict:
    """One seeded episode of ``policy`` on ``FlexibleJointArmEnv(**env_kwargs)``.

    Args:
        policy: a policy of the FlexibleJointArm env.
        env_kwargs: keywords over :data:`DEFAULT_ENV` (None: none).
        gains: the policy's gains (None: its defaults).
        seed: the reset seed.
        perturb: {model field: scale} of the policy's nominal model (None: exact).
        record_tau_d: record the cascade's torque reference (``cascade-torque``
            only).

    Returns:
        Arrays ``t`` [s] (after each step), ``q``, ``q_des`` (the
            reference) [rad], ``theta`` [rad], ``tau_j``, ``tau_m`` (applied) [N m],
            each (T, n), ``tau_d`` [N m] (the cascade's torque reference tau_des at
            the observation the action was computed from, ``record_tau_d`` and
            ``cascade-torque`` only, else None; with it ``tau_j_at_tau_d``, the
            measured tau_j there), and ``rms`` [rad], ``diverged``,
            ``t_end`` [s], ``sim_dt``, ``action_dt`` [s], ``policy``,
            ``env_kwargs`` and ``gains``.
    """
    kw = dict(DEFAULT_ENV)
    kw.update(env_kwargs or {})
    env = FlexibleJointArmEnv(**kw)
    pol = make(policy, env, perturb=perturb, **dict(gains or {}))
    recorder = _TorqueReference(pol) if record_tau_d and policy == "cascade-torque" else None
    tr = rollout(env, recorder or pol, seed=seed, record=("time", "tau_m"))
    env.close()
    out = {"t": tr["time"][1:], "tau_m": tr["tau_m"][1:]}
    out.update({k: tr.slice(k)[1:] for k in ("q", "q_des", "theta", "tau_j")})
    err = out["q"] - out["q_des"]
    out.update(
        rms=float(np.sqrt(np.mean(err**2))),
        diverged=tr.terminated and bool(tr.final_info["diverged"]),
        t_end=float(out["t"][-1]),
        sim_dt=float(env.sim_dt),
        action_dt=float(env.action_dt),
        policy=policy,
        env_kwargs=kw,
        gains=dict(gains or {}),
    )
    if recorder is not None and recorder.tau_des:
        out["tau_d"] = np.array(recorder.tau_des)
        out["tau_j_at_tau_d"] = np.array(recorder.tau_j)
    else:
        out["tau_d"] = None
    return out


def sp_error_vs_stiffness(
    Ks=(300.0, 1000.0, 3000.0, 3e5), seed: int = 0, env_kwargs=None, **gains
) -> dict:
    """``singular-perturbation`` tracking at each stiffness K [N m/rad].

    Args:
        Ks: the joint stiffnesses K [N m/rad].
        seed: the reset seed.
        env_kwargs: keywords over :data:`DEFAULT_ENV` (None: none).
        **gains: the policy's gains.

    Returns:
        ``K``, ``rms`` [rad], ``sim_dt`` [s] (the env picks it: smaller
            for large K), ``diverged`` (lists, one per K) and ``runs`` (the
            episodes).
    """
    runs = [
        run_episode("singular-perturbation", {**(env_kwargs or {}), "K": float(k)}, gains, seed)
        for k in Ks
    ]
    return dict(
        K=[float(k) for k in Ks],
        rms=[r["rms"] for r in runs],
        sim_dt=[r["sim_dt"] for r in runs],
        diverged=[r["diverged"] for r in runs],
        runs=runs,
    )


def sp_without_fast_term(K_f=5.0, seed: int = 0, env_kwargs=None, **gains) -> dict:
    """``singular-perturbation`` with its fast term (``K_f`` [N m s/rad]) and
    without (K_f = 0).

    Args:
        K_f: the fast-term gain [N m s/rad].
        seed: the reset seed.
        env_kwargs: keywords over :data:`DEFAULT_ENV` (None: none).
        **gains: the policy's other gains.

    Returns:
        ``with_fast``, ``without_fast`` (episodes), their ``rms_with``,
            ``rms_without`` [rad], ``diverged_with``, ``diverged_without`` and the
            ratio ``rms_ratio`` (without / with).
    """
    with_f = run_episode("singular-perturbation", env_kwargs, {**gains, "K_f": K_f}, seed)
    without = run_episode("singular-perturbation", env_kwargs, {**gains, "K_f": 0.0}, seed)
    return dict(
        with_fast=with_f,
        without_fast=without,
        rms_with=with_f["rms"],
        rms_without=without["rms"],
        diverged_without=without["diverged"],
        diverged_with=with_f["diverged"],
        rms_ratio=without["rms"] / with_f["rms"],
    )


def cascade_vs_rigid(
    seed: int = 0, env_kwargs=None, settle: float = 0.5, outer_gains=None, inner_gains=None
) -> dict:
    """``cascade-torque`` against ``rigid-computed-torque`` with the same outer
    gains (``outer_gains``: K_P, K_D; ``inner_gains``: L_P, L_D).

    Args:
        seed: the reset seed.
        env_kwargs: keywords over :data:`DEFAULT_ENV` (None: none).
        settle: the time [s] from which ``tau_rms`` and ``rms_settled`` are
            measured.
        outer_gains: K_P, K_D of both laws (None: the defaults).
        inner_gains: L_P, L_D of the cascade's torque loop (None: the defaults).

    Returns:
        Both episodes (``cascade``, ``rigid``), their ``rms_cascade`` and
            ``rms_rigid`` [rad], the ratio ``rms_ratio`` (rigid / cascade),
            ``rigid_diverged``, ``rigid_t_end`` [s], ``cascade_diverged``, and the
            joint-torque tracking of the cascade: ``tau_rms`` = RMS(tau_j - tau_des)
            [N m] over t >= ``settle`` [s] (after the inner loop's transient from
            the pre-loaded start), ``tau_rms_all`` over the whole episode,
            ``tau_d_rms`` = RMS(tau_des) for scale, and ``rms_settled`` [rad], the
            link error over t >= settle.
    """
    outer = dict(outer_gains or {})
    casc = run_episode(
        "cascade-torque", env_kwargs, {**outer, **(inner_gains or {})}, seed, record_tau_d=True
    )
    rigid = run_episode("rigid-computed-torque", env_kwargs, outer, seed)
    # tau_des and tau_j at the same observation (before each step)
    dtau = casc["tau_j_at_tau_d"] - casc["tau_d"]
    t_obs = casc["t"] - casc["action_dt"]  # time of the observation tau_des was computed at
    late = t_obs >= settle
    err = casc["q"] - casc["q_des"]
    return dict(
        cascade=casc,
        rigid=rigid,
        rms_cascade=casc["rms"],
        rms_rigid=rigid["rms"],
        rms_ratio=rigid["rms"] / casc["rms"],
        rigid_diverged=rigid["diverged"],
        rigid_t_end=rigid["t_end"],
        cascade_diverged=casc["diverged"],
        tau_rms=float(np.sqrt(np.mean(dtau[late] ** 2))),
        tau_rms_all=float(np.sqrt(np.mean(dtau**2))),
        tau_d_rms=float(np.sqrt(np.mean(casc["tau_d"] ** 2))),
        rms_settled=float(np.sqrt(np.mean(err[casc["t"] >= settle] ** 2))),
    )


def torque_reference_check(
    seed: int = 0, seconds: float = 1.0, dt: float = 0.0005, extra_torque=(2.0, -1.0), perturb=None
) -> dict:
    """The cascade's first and second derivatives of tau_des (from the model:
    the third and fourth derivatives of q via the measured joint torque and
    its rate) against central differences of its tau_des along a simulated
    trajectory.

    The trajectory is the tracking env (reference moving) driven by a
    constant motor torque g(q0) + ``extra_torque`` [N m] at action_dt = sim_dt
    = ``dt`` [s]: a constant input keeps the trajectory smooth (a zero-order
    hold of a varying law would put kinks into the fourth derivative of q),
    while the undamped elastic mode it excites makes the third derivative
    large, so that part of the model is exercised.

    Args:
        seed: the reset seed.
        seconds: the trajectory's length [s].
        dt: action_dt = sim_dt [s].
        extra_torque: the torque [N m] added to g(q0), one per joint.
        perturb: {model field: scale} of the policy's nominal model (None: exact;
            a wrong model must show up as a large error: the check's negative
            control).

    Returns:
        ``t`` [s], ``tau_d``, ``tau_d_dot``, ``tau_d_ddot`` (model) [N m, N m/s,
            N m/s^2], ``fd_dot``, ``fd_ddot`` (central differences of tau_des over
            dt, at the interior samples), relative errors ``err_dot``,
            ``err_ddot``: max |model - fd| / RMS(fd), and ``h`` [s], the mean
            sample spacing.
    """
    env = FlexibleJointArmEnv(task="tracking", action_dt=dt, sim_dt=dt, episode_seconds=seconds)
    pol = make("cascade-torque", env, perturb=perturb)
    obs, info = env.reset(seed=seed)
    action = env.link_gravity(obs[env.obs_slices["q"]]) + np.asarray(extra_torque, dtype=float)
    recorder = _TorqueReference(pol, action=Constant(action))
    tr = rollout(env, recorder, start=(obs, info), record=("time",))
    env.close()
    t = tr["time"][:-1]  # the observations the reference was computed at
    tau = np.array(recorder.tau_des)
    tau_dot = np.array([d[0] for d in recorder.derivatives])
    tau_ddot = np.array([d[1] for d in recorder.derivatives])
    h = np.diff(t).mean()
    fd_dot = (tau[2:] - tau[:-2]) / (2 * h)
    fd_ddot = (tau[2:] - 2 * tau[1:-1] + tau[:-2]) / h**2
    m_dot, m_ddot = tau_dot[1:-1], tau_ddot[1:-1]
    err_dot = float(np.max(np.abs(m_dot - fd_dot)) / np.sqrt(np.mean(fd_dot**2)))
    err_ddot = float(np.max(np.abs(m_ddot - fd_ddot)) / np.sqrt(np.mean(fd_ddot**2)))
    return dict(
        t=t[1:-1],
        tau_d=tau[1:-1],
        tau_d_dot=m_dot,
        tau_d_ddot=m_ddot,
        fd_dot=fd_dot,
        fd_ddot=fd_ddot,
        err_dot=err_dot,
        err_ddot=err_ddot,
        h=float(h),
    )

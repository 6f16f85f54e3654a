"""Scenarios of the flexible-joint PD policies (Tomei 1991; docs/theory.md
"Flexible-joint robot"), shared by ``tests/test_fjr_pd.py`` and the figures of
``train.py reproduce fjr``.

Each function builds its env(s), runs the policy (through
:func:`~ctrlgym.baselines.rollout.rollout`), and returns a dict of time
series (``t`` [s], ``q``, ``theta`` [rad], ``q_dot``, ``theta_dot``
[rad/s], ``tau_j``, ``tau_m`` [N m], ``q_des`` [rad], each (steps + 1, n))
and summary numbers, together with the model predictions they are compared
to.

- :func:`link_pd_boundary`: one joint, no gravity, link-pd at k_p/K = 0.9 and
  1.1: Routh column, continuous roots, exact ZOH spectral radius, measured
  envelope growth rate.
- :func:`motor_pd_sampling`: motor-pd on the 2-link arm with K scaled, at
  100 and 200 Hz: the exact sampled loop's radius (:func:`motor_pd_radius`,
  worst target :func:`sampling_boundary`) against the measured growth of the
  deflection (docs/theory.md (71a)-(71c)).
- :func:`gravity_offset`: motor-pd on the 2-link arm with and without the
  offset theta_des = q_des + K^-1 g(q_des); final error vs the static
  equilibrium.
- :func:`soft_joint`: a joint softer than gravity (K < m g l_c): Tomei's
  stiffness condition fails for every K_P and the arm settles at a spurious
  equilibrium.
- :func:`friction_shaping`: Coulomb motor friction, the steady-state error of
  inertia shaping (Ott et al. 2008) vs B_theta / B.
- :func:`inertia_equivalence`: without friction, inertia shaping on a motor
  B vs plain motor-pd on a motor B_theta (same inner law u).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq, fsolve

from ...controllers import make
from ...controllers.fjr_pd import lambda_min_KE
from ...envs.fjr import model as fjr_model
from ...envs.fjr.flexible_joint import FlexibleJointArmEnv
from ..rollout import rollout


def run(env, policy, seconds: float, options=None, seed=None) -> dict:
    """Run ``policy`` on ``env`` for ``seconds`` (or until the episode ends).

    Args:
        env: a ``FlexibleJointArmEnv``.
        policy: the policy (SB3's ``predict``).
        seconds: the time to run [s] (at most ``seconds / env.action_dt`` steps).
        options: the reset options (e.g. ``q``, ``q_des``).
        seed: the reset seed.

    Returns:
        ``t`` [s], the slices ``q``, ``theta`` [rad], ``q_dot``, ``theta_dot``
            [rad/s], ``tau_j`` [N m] and ``q_des`` [rad], each (steps + 1, n),
            ``tau_m`` [N m] (each step's, the last held at the final sample) and
            ``diverged``.
    """
    tr = rollout(
        env,
        policy,
        seed=seed,
        options=options,
        max_steps=int(round(seconds / env.action_dt)),
        record=("tau_m",),
    )
    out = {k: tr.slice(k) for k in ("q", "q_dot", "theta", "theta_dot", "tau_j", "q_des")}
    out["t"] = np.arange(tr.steps + 1) * env.action_dt
    taus = tr["tau_m"][1:]
    # the torque of each step, the last one held at the final sample
    out["tau_m"] = np.vstack([taus, taus[-1:]]) if tr.steps else np.zeros_like(out["q"])
    out["diverged"] = tr.terminated and bool(tr.final_info["diverged"])
    return out


# --------------------------------------------------------------------------
# link-pd: the Routh boundary k_p = K
# --------------------------------------------------------------------------


def link_pd_poly(B, K, M, kp, kd) -> np.ndarray:
    """(BM/K) s^4 + (kd M/K) s^3 + (B+M) s^2 + kd s + kp (one joint, no gravity).

    Args:
        B: the motor inertia [kg m^2].
        K: the joint stiffness [N m/rad].
        M: the link inertia [kg m^2].
        kp: the proportional gain [N m/rad].
        kd: the derivative gain [N m s/rad].

    Returns:
        The five coefficients, highest power first (``np.roots`` order).
    """
    return np.array([B * M / K, kd * M / K, B + M, kd, kp])


def routh_column(B, K, M, kp, kd) -> np.ndarray:
    """First Routh column of :func:`link_pd_poly`: BM/K, kd M/K, M, kd(1 - kp/K), kp.

    Args:
        B: the motor inertia [kg m^2].
        K: the joint stiffness [N m/rad].
        M: the link inertia [kg m^2].
        kp: the proportional gain [N m/rad].
        kd: the derivative gain [N m s/rad].

    Returns:
        The five entries; all positive iff the continuous loop is stable.
    """
    return np.array([B * M / K, kd * M / K, M, kd * (1.0 - kp / K), kp])


def sampled_loop_radius(A, B_u, F, T) -> float:
    """Spectral radius of the sampled loop x+ = (Phi + Gamma F) x: the plant
    x_dot = A x + B_u u under u = F x(kT) held over each period T (exact ZOH:
    [[Phi, Gamma], [0, I]] = expm([[A, B_u], [0, 0]] T); docs/theory.md (71b)).

    Args:
        A: the plant matrix ``(N, N)``.
        B_u: the input matrix ``(N, m)``.
        F: the feedback gains ``(m, N)``.
        T: the sampling period [s].

    Returns:
        The spectral radius (below 1: the sampled loop is stable).
    """
    N, m = B_u.shape
    E = np.zeros((N + m, N + m))
    E[:N, :N], E[:N, N:] = A, B_u
    P = expm(E * T)
    return float(max(abs(np.linalg.eigvals(P[:N, :N] + P[:N, N:] @ F))))


def zoh_spectral_radius(B, K, M, T, F) -> float:
    """:func:`sampled_loop_radius` of one joint without gravity, state
    x = (theta, theta_dot, q, q_dot), tau = F x.

    Args:
        B: the motor inertia [kg m^2].
        K: the joint stiffness [N m/rad].
        M: the link inertia [kg m^2].
        T: the sampling period [s].
        F: the feedback gains (4,) of tau = F x [N m/rad, N m s/rad, N m/rad,
            N m s/rad].

    Returns:
        The spectral radius (below 1: the sampled loop is stable).
    """
    A, B_u = fjr_model.linearised_at_rest([B], [K], [[M]], [[0.0]])
    F = np.asarray(F, float)[[0, 2, 1, 3]]  # to (theta, q, theta_dot, q_dot)
    return sampled_loop_radius(A, B_u, F[None, :], T)


def envelope_rate(t, x, window: float) -> float:
    """Slope [1/s] of log(max |x| per window) over the second half of the run.

    Args:
        t: the sample times [s], evenly spaced.
        x: the signal at those times.
        window: the length [s] of the windows whose peaks are fitted.

    Returns:
        The fitted slope [1/s] (positive: the envelope grows).
    """
    n = max(1, int(round(window / (t[1] - t[0]))))
    m = (len(t) - 1) // n
    peaks = np.array([np.abs(x[i * n : (i + 1) * n]).max() for i in range(m)])
    tc = np.array([t[i * n + n // 2] for i in range(m)])
    half = m // 2
    return float(np.polyfit(tc[half:], np.log(peaks[half:]), 1)[0])


def link_pd_boundary(
    kp_ratios=(0.9, 1.1),
    kd: float = 5.0,
    q0: float = 1e-3,
    seconds: float = 1.0,
    B: float = 0.1,
    K: float = 1000.0,
    link_length: float = 0.5,
    link_mass: float = 1.0,
    dt: float = 0.001,
) -> dict:
    """One joint, no gravity, link-pd with k_p = ratio * K, from q0 at rest to
    q_des = 0, policy and physics both at ``dt`` (1 kHz: at the default 100 Hz the
    sampled loop is unstable already at 0.9 K). ``tau_max`` is 1e6 N m and
    ``max_qvel`` 1e9 rad/s so that neither clipping nor the divergence guard
    hides the growth.

    Args:
        kp_ratios: the ratios k_p / K run.
        kd: the derivative gain [N m s/rad].
        q0: the initial link angle [rad].
        seconds: the length of each run [s].
        B: the motor inertia [kg m^2].
        K: the joint stiffness [N m/rad].
        link_length: the link length l [m].
        link_mass: the link mass m [kg].
        dt: the policy and physics period [s].

    Returns:
        {ratio: dict} with the series (:func:`run`) and ``rate`` (measured
            envelope growth [1/s] of theta - q), ``rate_zoh`` (ln(rho)/dt of the
            exact sampled loop), ``rate_continuous`` (max real part of the roots),
            ``routh`` (first column), ``M`` (link inertia m l^2 / 3), ``kp``,
            ``kd`` and ``omega`` (the elastic mode [rad/s]).
    """
    M = link_mass * link_length**2 / 3.0
    out = {}
    for r in kp_ratios:
        kp = r * K
        env = FlexibleJointArmEnv(
            n_links=1,
            gravity=False,
            B=B,
            K=K,
            link_lengths=link_length,
            link_masses=link_mass,
            sim_dt=dt,
            action_dt=dt,
            tau_max=1e6,
            max_qvel=1e9,
            episode_seconds=seconds,
        )
        pol = make("link-pd", env, kp=kp, kd=kd, gravity_comp=False)
        res = run(env, pol, seconds, options={"q": [q0], "q_des": [0.0]})
        omega = math.sqrt(K * (1 / B + 1 / M))
        defl = (res["theta"] - res["q"])[:, 0]
        res.update(
            kp=kp,
            kd=kd,
            M=M,
            omega=omega,
            rate=envelope_rate(res["t"], defl, 2 * (2 * math.pi / omega)),
            rate_zoh=math.log(zoh_spectral_radius(B, K, M, dt, np.array([0.0, -kd, -kp, 0.0])))
            / dt,
            rate_continuous=float(np.roots(link_pd_poly(B, K, M, kp, kd)).real.max()),
            routh=routh_column(B, K, M, kp, kd),
        )
        out[r] = res
    return out


# --------------------------------------------------------------------------
# motor-pd: gravity offset
# --------------------------------------------------------------------------


def static_equilibrium(policy, q_des, theta_des, q_guess=None) -> np.ndarray:
    """q solving the rest equations of a motor-pd-type law on the policy's
    nominal model: g(q) = K (theta - q) (link) and
    K_P (theta_des - theta) + g(q_des) = K (theta - q) (motor).

    Args:
        policy: a motor-pd-type policy (its nominal ``K``, ``gains.K_P`` and
            ``gravity``).
        q_des: the desired link angles [rad].
        theta_des: the motor set point [rad].
        q_guess: the solver's start [rad] (None: ``q_des``).

    Returns:
        The link angles q [rad] at rest.

    Raises:
        RuntimeError: the solver found no solution (residual above 1e-9 N m).
    """
    K, KP = policy.K, policy.gains.K_P
    g_des = policy.gravity(q_des)

    def residual(q):
        theta = q + policy.gravity(q) / K
        return KP * (theta_des - theta) + g_des - policy.gravity(q)

    q = fsolve(residual, q_des if q_guess is None else q_guess, xtol=1e-13)
    res = float(np.abs(residual(q)).max())
    if res > 1e-9:  # [N m]; at 1e-9 N m and >= 10 N m/rad stiffness, q is good to 1e-10 rad
        raise RuntimeError(f"static_equilibrium: no solution found (residual {res:.3g} N m)")
    return q


def gravity_offset(
    seeds=(0, 1, 2, 3, 4), offset_comp: bool = True, seconds: float = 6.0, env_kwargs=None, **gains
) -> dict:
    """motor-pd on the default 2-link arm (100 Hz) from the env's random
    (q0, q_des) of each seed.

    Args:
        seeds: the reset seeds.
        offset_comp: theta_des = q_des + K^-1 g(q_des) (False: theta_des = q_des).
        seconds: the episode length [s].
        env_kwargs: further ``FlexibleJointArmEnv`` keywords (None: none).
        **gains: further motor-pd gains (e.g. ``K_P``, ``K_D``).

    Returns:
        ``runs`` (one dict per seed, the series of :func:`run` with
            ``final_error`` q - q_des [rad], ``predicted`` exact static q - q_des,
            ``first_order`` (theta_des - q_des) - K^-1 g(q_des), i.e.
            -K^-1 g(q_des) without the offset, and ``seed``), ``condition``
            (Tomei's condition: lambda_min, alpha, holds), ``K`` and ``K_P``.
    """
    kw = dict(episode_seconds=seconds)
    kw.update(env_kwargs or {})
    env = FlexibleJointArmEnv(**kw)
    pol = make("motor-pd", env, offset_comp=offset_comp, **gains)
    runs = []
    for s in seeds:
        res = run(env, pol, seconds, seed=s)
        q_des = res["q_des"][-1]
        theta_des, g_des = pol.theta_des(q_des)
        q_eq = static_equilibrium(pol, q_des, theta_des)
        res.update(
            final_error=res["q"][-1] - q_des,
            predicted=q_eq - q_des,
            first_order=(theta_des - q_des) - g_des / pol.K,
            seed=s,
        )
        runs.append(res)
    return {"runs": runs, "condition": pol.stability_condition(), "K": pol.K, "K_P": pol.gains.K_P}


# --------------------------------------------------------------------------
# motor-pd: the sampling limit of a stiffer joint
# --------------------------------------------------------------------------


def motor_pd_radius(env, q, T: float, K_P: float = 100.0, K_D: float = 10.0) -> float:
    """Spectral radius per period T of motor-pd's loop on ``env``'s plant,
    linearised at rest at the link angles ``q`` (docs/theory.md (71a)-(71b)).
    The law's constant parts (g(q_des), the offset) set the rest point; its
    linear part is tau = -K_P dtheta - K_D dtheta_dot.

    Args:
        env: a ``FlexibleJointArmEnv`` (its compiled model is the plant).
        q: the link angles of the rest point ``(n,)`` [rad].
        T: the sampling period (the policy's ``action_dt``) [s].
        K_P: the motor stiffness gain [N m/rad].
        K_D: the motor damping gain [N m s/rad].

    Returns:
        The spectral radius (below 1: the sampled loop is stable there).
    """
    model = env.model
    data = mujoco.MjData(model)
    q = np.asarray(q, float)
    n = len(q)
    M, _ = fjr_model.link_terms(model, data, q, np.zeros(n))
    G = fjr_model.gravity_jacobian(model, data, q)
    A, B_u = fjr_model.linearised_at_rest(
        fjr_model.motor_inertia(model), fjr_model.joint_stiffness(model), M, G
    )
    Z, I = np.zeros((n, n)), np.eye(n)
    return sampled_loop_radius(A, B_u, np.hstack([-K_P * I, Z, -K_D * I, Z]), T)


def sampling_boundary(K_scales, T: float = 0.01, points: int = 13, **gains) -> dict:
    """The worst :func:`motor_pd_radius` over the targets of the default task
    (a ``points`` x ``points`` grid of q in ``q_range``^2) for the default
    2-link arm with K scaled, sampled with period T.

    Args:
        K_scales: the factors of the default K = 1000 N m/rad.
        T: the sampling period [s].
        points: grid points per joint.
        **gains: ``K_P``, ``K_D`` of :func:`motor_pd_radius`.

    Returns:
        {scale: {"radius": the worst radius, "q": where it is (2,) [rad],
            "omega_T": the fastest elastic mode times T (stiffness_frequency)}}.
    """
    out = {}
    for scale in K_scales:
        env = FlexibleJointArmEnv(K=1000.0 * scale, action_dt=T)
        grid = np.linspace(*env.q_range, points)
        worst = max(
            (motor_pd_radius(env, (q1, q2), T, **gains), (q1, q2)) for q1 in grid for q2 in grid
        )
        out[scale] = {"radius": worst[0], "q": np.array(worst[1]), "omega_T": env.omega * T}
    return out


def motor_pd_sampling(
    cases=((1.0, 0.01), (1.5, 0.01), (1.5, 0.005)),
    q_des=(0.0, 0.3),
    dq0: float = 1e-6,
    seconds: float = 1.0,
) -> dict:
    """motor-pd on the default 2-link arm with K scaled, from rest dq0 off
    the target (springs pre-loaded), at the sampling period of each case;
    ``tau_max`` 1e6 N m and ``max_qvel`` 1e9 rad/s so that neither clipping
    nor the divergence guard hides a growth.

    Args:
        cases: ``(K scale, action_dt [s])`` pairs.
        q_des: the target [rad].
        dq0: the start's offset from the target on each joint [rad].
        seconds: the length of each run [s].

    Returns:
        {case: the series of :func:`run` with ``radius`` (:func:`motor_pd_radius`
            at q_des), ``rate_zoh`` (ln(radius) / action_dt [1/s]) and ``rate``
            (the measured envelope growth of the outer joint's deflection
            theta_2 - q_2 [1/s])}.
    """
    out = {}
    for scale, dt in cases:
        env = FlexibleJointArmEnv(
            K=1000.0 * scale, action_dt=dt, tau_max=1e6, max_qvel=1e9, episode_seconds=seconds
        )
        pol = make("motor-pd", env)
        q0 = np.asarray(q_des, float) + dq0
        res = run(env, pol, seconds, options={"q": q0, "q_des": q_des})
        radius = motor_pd_radius(env, q_des, dt, pol.gains.K_P, pol.gains.K_D)
        # the deflection about its rest value K^-1 g(q_des), in windows of 4
        # action steps: the sampled mode's envelope, not its samples
        rest = pol.gravity(np.asarray(q_des, float))[-1] / pol.K[-1]
        defl = (res["theta"] - res["q"])[:, -1] - rest
        res.update(
            radius=radius,
            rate_zoh=math.log(radius) / dt,
            rate=envelope_rate(res["t"], defl, 4 * dt),
        )
        out[(scale, dt)] = res
    return out


# --------------------------------------------------------------------------
# motor-pd: soft joint, spurious equilibrium
# --------------------------------------------------------------------------


def soft_joint(
    K: float = 2.0,
    K_P: float = 5.0,
    K_D: float = 1.0,
    q_des: float = math.pi / 2,
    q0: float = math.pi / 2 - 0.01,
    seconds: float = 20.0,
    K_P_grid=(1.0, 10.0, 100.0, 1e3, 1e4, 1e5),
) -> dict:
    """One link (m = 1 kg, l = 0.5 m: m g l_c = 2.45 N m/rad) on a joint of
    stiffness K, motor-pd (with offset) asked to hold it upright
    (q_des = pi/2), starting 0.01 rad off.

    Args:
        K: the joint stiffness [N m/rad].
        K_P: motor-pd's proportional gain [N m/rad].
        K_D: motor-pd's derivative gain [N m s/rad].
        q_des: the desired link angle [rad].
        q0: the initial link angle [rad].
        seconds: the run length [s].
        K_P_grid: the K_P values [N m/rad] of ``lambda_min``.

    Returns:
        The series (:func:`run`), ``q_final`` [rad], ``spread`` (range of q over
            the last second) [rad], ``roots`` (all q in q_des +- 2 pi solving the
            static equations) [rad], ``alpha``, ``mgl`` [N m/rad] and
            ``lambda_min`` over ``K_P_grid`` ({K_P: lambda_min(K_E)}), with ``K``,
            ``K_P`` and ``q_des_value``.
    """
    env = FlexibleJointArmEnv(n_links=1, K=K, episode_seconds=seconds)
    pol = make("motor-pd", env, K_P=K_P, K_D=K_D)
    res = run(env, pol, seconds, options={"q": [q0], "q_des": [q_des]})
    theta_des, g_des = pol.theta_des(np.array([q_des]))

    def residual(x):
        q = np.array([x])
        theta = q + pol.gravity(q) / pol.K
        return float((K_P * (theta_des - theta) + g_des - pol.gravity(q))[0])

    # q_des +- 2 pi (the motor spring K_P is not periodic in q); the grid is
    # offset so that no node hits q_des itself
    grid = q_des + np.linspace(-2 * math.pi, 2 * math.pi, 4001) + 1e-4
    vals = np.array([residual(x) for x in grid])
    roots = [
        brentq(residual, a, b, xtol=1e-14)
        for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:])
        if fa * fb < 0
    ]
    last = res["t"] >= res["t"][-1] - 1.0
    res.update(
        q_final=float(res["q"][-1, 0]),
        spread=float(np.ptp(res["q"][last, 0])),
        roots=np.array(roots),
        alpha=pol.gravity_lipschitz(),
        mgl=float(env.link_masses[0] * 9.81 * env.link_lengths[0] / 2),
        lambda_min={kp: lambda_min_KE(pol.K, kp) for kp in K_P_grid},
        K=K,
        K_P=K_P,
        q_des_value=q_des,
    )
    return res


# --------------------------------------------------------------------------
# inertia shaping: friction and equivalence
# --------------------------------------------------------------------------


def friction_shaping(
    ratios=(1.0, 0.5, 0.25),
    coulomb: float = 1.0,
    smoothing: float = 2e-3,
    K_P: float = 10.0,
    K_D: float = 5.0,
    q0: float = 0.5,
    q_des: float = 0.0,
    seconds: float = 4.0,
    B: float = 0.1,
    sim_dt: float = 2e-4,
    action_dt: float = 1e-3,
) -> dict:
    """One joint, no gravity, motor Coulomb friction ``coulomb`` [N m] smoothed
    over ``smoothing`` [rad/s]; inertia-shaping with B_theta = ratio * B (ratio
    1 is plain motor-pd). ``sim_dt`` 0.2 ms keeps the explicitly applied
    friction's slope resolved (sim_dt c / (B v_s) = 1); the policy runs at
    1 kHz. At rest tau_j = 0 and q = theta, and the shaped motor sticks where
    K_P |theta_des - theta| <= (B_theta / B) c: the predicted error band is
    ``band`` = ratio c / K_P. Below |theta_dot| < v_s the smoothed friction is
    a viscous b = ratio c / v_s, so the error creeps away with time constant
    ratio c / (v_s K_P) (12.5-50 s here, long against ``seconds``).

    Args:
        ratios: the ratios B_theta / B.
        coulomb: the motor's Coulomb friction c [N m].
        smoothing: its smoothing speed v_s [rad/s].
        K_P: the proportional gain [N m/rad].
        K_D: the derivative gain [N m s/rad].
        q0: the initial angle [rad].
        q_des: the desired angle [rad].
        seconds: the run length [s].
        B: the motor inertia [kg m^2].
        sim_dt: the physics step [s].
        action_dt: the policy period [s].

    Returns:
        {ratio: dict} with the series (:func:`run`), ``error`` |q - q_des| at the
            end [rad], ``band`` [rad], ``creep_time`` [s] and ``B_theta``
            [kg m^2].
    """
    out = {}
    for r in ratios:
        env = FlexibleJointArmEnv(
            n_links=1,
            gravity=False,
            B=B,
            coulomb_friction=coulomb,
            coulomb_smoothing=smoothing,
            sim_dt=sim_dt,
            action_dt=action_dt,
            episode_seconds=seconds,
        )
        pol = make("inertia-shaping", env, B_theta=r * B, K_P=K_P, K_D=K_D)
        res = run(env, pol, seconds, options={"q": [q0], "q_des": [q_des]})
        res.update(
            error=float(abs(res["q"][-1, 0] - q_des)),
            band=r * coulomb / K_P,
            creep_time=r * coulomb / (smoothing * K_P),
            B_theta=r * B,
        )
        out[r] = res
    return out


def inertia_equivalence(
    B_theta: float = 0.05,
    dt: float = 0.001,
    seconds: float = 1.0,
    K_P: float = 100.0,
    K_D: float = 8.0,
    q0=(0.3, -0.4),
    q_des=(0.8, 0.2),
    B: float = 0.1,
    tau_max: float = 1e4,
) -> dict:
    """2-link arm with gravity, no friction, policy and physics at ``dt``:
    ``shaped``: motor B under inertia-shaping (B_theta, K_P, K_D);
    ``target``: motor B_theta under motor-pd with the same K_P, K_D (same u);
    ``plain``: motor B under that motor-pd. ``tau_max`` is large so that no
    torque is clipped (clipping breaks the shaping).

    Args:
        B_theta: the shaped motor inertia, the target's motor [kg m^2].
        dt: the policy and physics period [s].
        seconds: the run length [s].
        K_P: the proportional gain [N m/rad].
        K_D: the derivative gain [N m s/rad].
        q0: the initial link angles [rad].
        q_des: the desired link angles [rad].
        B: the motor inertia of ``shaped`` and ``plain`` [kg m^2].
        tau_max: the motor torque bound [N m].

    Returns:
        The three runs (:func:`run`) and ``dev_target`` = max
            |theta_shaped - theta_target|, ``dev_plain`` = max
            |theta_shaped - theta_plain|, ``dev_q_target`` = max
            |q_shaped - q_target| [rad] (max over time and joints), and
            ``clipped``: the largest |tau_m| [N m] of the three runs.
    """
    opts = {"q": list(q0), "q_des": list(q_des)}
    common = dict(sim_dt=dt, action_dt=dt, episode_seconds=seconds, tau_max=tau_max)
    e_b, e_t = FlexibleJointArmEnv(B=B, **common), FlexibleJointArmEnv(B=B_theta, **common)
    shaped = run(
        e_b, make("inertia-shaping", e_b, B_theta=B_theta, K_P=K_P, K_D=K_D), seconds, opts
    )
    target = run(e_t, make("motor-pd", e_t, K_P=K_P, K_D=K_D), seconds, opts)
    plain = run(e_b, make("motor-pd", e_b, K_P=K_P, K_D=K_D), seconds, opts)
    return {
        "shaped": shaped,
        "target": target,
        "plain": plain,
        "dev_target": float(np.abs(shaped["theta"] - target["theta"]).max()),
        "dev_plain": float(np.abs(shaped["theta"] - plain["theta"]).max()),
        "dev_q_target": float(np.abs(shaped["q"] - target["q"]).max()),
        "clipped": float(max(np.abs(r["tau_m"]).max() for r in (shaped, target, plain))),
    }

"""``ctrlgym/FlexibleJointArm-v0``: an arm with elastic joints, motor-torque actions.

Spong's reduced model (DESIGN.md §5, the notes' (25) and (29)):

    B th_dd + K (th - q) = tau_m + tau_f        motor side (tau_f: friction)
    M(q) q_dd + C(q, q_d) q_d + g(q) = K (th - q)  link side
    tau_j = K (th - q)                           joint torque (measured)

built in MuJoCo as, per joint, a massless rotor on hinge theta with armature B
and the link on a deflection hinge phi with stiffness K, q = theta + phi
(``assets/flexible_joint_arm.xml``). The arm moves in a vertical plane
(gravity -9.81 m/s^2 along world y; q = 0 points along +x). The action is the
motor torque tau_m [N m], held over ``action_dt``. There is no built-in
controller.

The stiffness is integrated explicitly (RK4), so the physics step must
resolve the fastest elastic mode: sim_dt * omega < 2 (RK4's own limit is
2.83), omega [rad/s] the largest frequency of the linearised plant over the
configurations (:func:`stiffness_frequency`; for one joint exactly
sqrt(K (1/B + 1/M)), for two the coupled mode, faster than that formula). Parameter sets that
violate it are refused with an error that names a ``sim_dt`` that works; with
``sim_dt=None`` (default) the env takes 0.001 s, or the largest divisor of
``action_dt`` that satisfies the bound. The smoothed Coulomb friction, applied
explicitly and held over each step, must be resolved the same way:
sim_dt * c / (B v_s) < 2.

Observation (float64, layout in ``env.obs_slices``), n entries each:
``q`` link angles [rad], ``qvel`` [rad/s], ``theta`` motor angles [rad],
``theta_vel`` [rad/s], ``tau_j`` joint torques K (theta - q) [N m], and the
reference ``q_d`` [rad], ``qd_d`` [rad/s], ``qdd_d`` [rad/s^2], ``qddd_d``
[rad/s^3], ``qdddd_d`` [rad/s^4] (the last two are the feed-forward a
cascade joint-torque controller needs: tau_d_dd involves the reference's
snap).

Tasks (``task``): ``"regulation"``: a random constant q_d, start at rest at a
random q0 with the springs pre-loaded by gravity (theta0 = q0 + K^-1 g(q0));
``"tracking"``: q_d(t) = q_c + A sin(2 pi f t + phase) per joint with random
q_c, A, f, phase in documented ranges, starting on the reference.

Reward (terms in ``info``): -w_error ||q - q_d||^2 [rad^2] - w_torque
||tau_m||^2 [N^2 m^2]. ``info``: ``tracking_error`` [rad] (||q - q_d||),
``tau_j`` [N m], ``deflection`` theta - q [rad], ``tau_m`` (applied) [N m],
``energy`` (kinetic + elastic + gravity potential) [J], ``clipped_fraction``,
``diverged``, ``time`` [s], ``reward_error``, ``reward_torque``.
"""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import mujoco
import numpy as np

from . import validation
from .base import MAX_SUBSTEPS, MujocoControlEnv
from .fjr_model import build_fjr_xml

TASKS = ("regulation", "tracking")
OBS_KEYS = ("q", "qvel", "theta", "theta_vel", "tau_j", "q_d", "qd_d", "qdd_d", "qddd_d", "qdddd_d")
NAME = "FlexibleJointArm-v0"


#: Documented ranges of the motor inertia [kg m^2] and the joint stiffness
#: [N m/rad] (below them the gravity pre-load K^-1 g or the inertia's
#: conditioning leave float64; the step count caps a stiff K by itself)
B_RANGE = (1e-6, 1e3)
K_RANGE = (1e-3, 1e12)
#: Largest tracking frequency [Hz] (its snap A (2 pi f)^4 is observed)
MAX_TRACKING_FREQUENCY = 100.0


def _suggest(action_dt: float, rate: float) -> int:
    """Physics steps per action suggested in an error message (sim_dt * rate ~ 1.9)."""
    est = action_dt * rate / 1.9
    return math.ceil(est) if est <= MAX_SUBSTEPS else MAX_SUBSTEPS


def obs_layout(n_links: int) -> dict[str, slice]:
    return {k: slice(i * n_links, (i + 1) * n_links) for i, k in enumerate(OBS_KEYS)}


_positive = functools.partial(validation.positive, NAME)
_nonneg = functools.partial(validation.nonneg, NAME)
_range = functools.partial(validation.value_range, NAME)


def _per_joint(name, value, n, allow_zero=False):
    return validation.per_item(NAME, name, value, n, "joint", allow_zero)


def stiffness_frequency(model: mujoco.MjModel, K) -> float:
    """The fastest elastic mode omega [rad/s] that the physics step must resolve.

    The largest frequency of the linearised plant M_x x_dd + K_x x = 0 in
    MuJoCo's coordinates (K_x = K on the deflection hinges), maximised over a
    grid of the outer joint's angle (M depends on q_2 only). For one joint it
    is exactly sqrt(K (1/B + 1/M)); for two, the coupled mode is up to ~1.8x
    faster than that formula with the diagonal M_ii.
    """
    n = len(K)
    data = mujoco.MjData(model)
    full = np.zeros((model.nv, model.nv))
    Kx = np.zeros((model.nv, model.nv))
    phi = np.arange(1, 2 * n, 2)
    Kx[phi, phi] = K
    omega = 0.0
    for q2 in (np.linspace(-np.pi, np.pi, 73) if n > 1 else (0.0,)):
        data.qpos[:] = 0.0
        if n > 1:
            data.qpos[3] = q2
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fullM(model, data, full)
        lam = np.linalg.eigvals(np.linalg.solve(full, Kx)).real.max()
        omega = max(omega, math.sqrt(max(lam, 0.0)))
    return omega


class FlexibleJointArmEnv(MujocoControlEnv):
    """Flexible-joint arm; see the module docstring for spaces, tasks, reward.

    Keyword arguments (units; defaults are those of this signature):

    - ``n_links`` (2; 1 or 2), ``link_lengths`` [m] (each in [0.01, 100]),
      ``link_masses`` [kg] (each in [0.001, 1000]): uniform rods, scalars or
      one value per link.
    - ``B`` [kg m^2] (in [1e-6, 1e3]): motor inertia per joint; ``K``
      [N m/rad] (in [1e-3, 1e12]): stiffness.
    - ``gravity``: True (vertical plane) or False (no gravity).
    - ``viscous_friction`` [N m s/rad], ``coulomb_friction`` [N m]: motor
      friction tau_f = -b th_d - c tanh(th_d / ``coulomb_smoothing``) with
      ``coulomb_smoothing`` [rad/s]; both off (0) by default.
    - ``task``: ``"regulation"`` or ``"tracking"``; ``q_range`` [rad]
      (inside [-2 pi, 2 pi]): range of q0, q_d (regulation) and of the
      tracking centre; ``tracking_amplitude`` [rad] (<= pi),
      ``tracking_frequency`` [Hz] (<= 100): ranges.
    - ``sim_dt`` [s] (None: 0.001 or less, see above; refused if resolving
      the stiffness needs more than 100000 physics steps per action),
      ``action_dt`` [s] (0.01), ``episode_seconds`` [s] (5), ``tau_max``
      [N m] (50, <= 1e12).
    - ``w_error`` [1/rad^2], ``w_torque`` [1/(N m)^2]: reward weights (each
      in [0, 1e6]).
    - ``max_qvel`` [rad/s], ``render_mode``, ``width``, ``height`` [px].
    """

    env_id = "ctrlgym/FlexibleJointArm-v0"

    def __init__(
        self,
        *,
        n_links: int = 2,
        link_lengths=0.5,
        link_masses=1.0,
        B=0.1,
        K=1000.0,
        gravity: bool = True,
        viscous_friction=0.0,
        coulomb_friction=0.0,
        coulomb_smoothing: float = 0.01,
        task: str = "regulation",
        q_range=(-1.2, 1.2),
        tracking_amplitude=(0.2, 0.5),
        tracking_frequency=(0.2, 0.5),
        sim_dt: float | None = None,
        action_dt: float = 0.01,
        episode_seconds: float = 5.0,
        tau_max: float = 50.0,
        w_error: float = 1.0,
        w_torque: float = 1e-4,
        max_qvel: float = 1e3,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ):
        if not (isinstance(n_links, int) and not isinstance(n_links, bool) and n_links in (1, 2)):
            raise ValueError(f"{NAME}: n_links must be 1 or 2, got {n_links!r}")
        n = n_links
        if task not in TASKS:
            raise ValueError(f"{NAME}: task must be one of {list(TASKS)}, got {task!r}")
        if not isinstance(gravity, bool):
            raise ValueError(f"{NAME}: gravity must be True or False, got {gravity!r}")
        self.n, self.task, self.gravity = n, task, gravity
        self.link_lengths = _per_joint("link_lengths", link_lengths, n)
        self.link_masses = _per_joint("link_masses", link_masses, n)
        validation.within(NAME, "link_lengths", self.link_lengths, *validation.LINK_LENGTH_RANGE, "m")
        validation.within(NAME, "link_masses", self.link_masses, *validation.LINK_MASS_RANGE, "kg")
        self.B = np.array(_per_joint("B", B, n))
        self.K = np.array(_per_joint("K", K, n))
        validation.within(NAME, "B", self.B, *B_RANGE, "kg m^2")
        validation.within(NAME, "K", self.K, *K_RANGE, "N m/rad")
        self.viscous_friction = np.array(_per_joint("viscous_friction", viscous_friction, n, True))
        self.coulomb_friction = np.array(_per_joint("coulomb_friction", coulomb_friction, n, True))
        self.coulomb_smoothing = _positive("coulomb_smoothing", coulomb_smoothing)
        self.q_range = _range("q_range", q_range, -2 * math.pi, 2 * math.pi, "rad")
        self.tracking_amplitude = _range("tracking_amplitude", tracking_amplitude)
        self.tracking_frequency = _range("tracking_frequency", tracking_frequency)
        if self.tracking_frequency[0] < 0 or self.tracking_amplitude[0] < 0:
            raise ValueError(f"{NAME}: tracking ranges must be >= 0")
        if self.tracking_amplitude[1] > math.pi or self.tracking_frequency[1] > MAX_TRACKING_FREQUENCY:
            raise ValueError(f"{NAME}: tracking ranges must stay within tracking_amplitude <= pi rad "
                             f"and tracking_frequency <= {MAX_TRACKING_FREQUENCY:g} Hz, got "
                             f"{tracking_amplitude!r}, {tracking_frequency!r}")
        self.episode_seconds = _positive("episode_seconds", episode_seconds)
        self.tau_max = _positive("tau_max", tau_max, validation.MAX_ACTION)
        self.w_error = _nonneg("w_error", w_error, validation.MAX_WEIGHT)
        self.w_torque = _nonneg("w_torque", w_torque, validation.MAX_WEIGHT)
        action_dt = _positive("action_dt", action_dt)

        # the fastest elastic mode decides the physics step
        probe = mujoco.MjModel.from_xml_string(self._xml(0.001))
        try:
            self.omega = stiffness_frequency(probe, self.K)
        except np.linalg.LinAlgError:
            raise ValueError(f"{NAME}: the inertia of B={self.B.tolist()} kg m^2 with links "
                             f"{self.link_masses} kg, {self.link_lengths} m is numerically "
                             "singular") from None
        # the smoothed Coulomb friction is applied explicitly, held over a
        # step: its slope c / v_s acts as a damping that the step must resolve
        # too (sim_dt * c / (B v_s) < 2, as for explicit viscous damping)
        self.friction_rate = float(np.max(self.coulomb_friction / (self.B * self.coulomb_smoothing)))
        if sim_dt is None:
            sim_dt = action_dt / self._auto_substeps(action_dt)
        else:
            sim_dt = _positive("sim_dt", sim_dt)
            if sim_dt * self.friction_rate >= 2.0:
                k = _suggest(action_dt, self.friction_rate)
                raise ValueError(
                    f"{NAME}: sim_dt={sim_dt} s does not resolve the smoothed Coulomb friction: "
                    f"c / (B v_s) = {self.friction_rate:.1f} 1/s (coulomb_friction="
                    f"{self.coulomb_friction.tolist()} N m, B={self.B.tolist()} kg m^2, "
                    f"coulomb_smoothing={self.coulomb_smoothing} rad/s) gives "
                    f"sim_dt * c / (B v_s) = {sim_dt * self.friction_rate:.2f} >= 2; "
                    f"sim_dt={action_dt / k!r} (or a larger coulomb_smoothing) would work"
                )
            if sim_dt * self.omega >= 2.0:
                k = _suggest(action_dt, self.omega)
                raise ValueError(
                    f"{NAME}: sim_dt={sim_dt} s does not resolve the joint stiffness: "
                    f"the fastest elastic mode, omega ~ sqrt(K (1/B + 1/M)) = {self.omega:.1f} "
                    f"rad/s (K={self.K.tolist()} N m/rad, B={self.B.tolist()} kg m^2), gives "
                    f"sim_dt*omega = {sim_dt * self.omega:.2f} >= 2; "
                    f"sim_dt={action_dt / k!r} would work"
                )
        xml = self._xml(sim_dt)
        super().__init__(xml, sim_dt, action_dt, render_mode, width, height, "front", max_qvel)
        self._max_steps = max(1, int(round(self.episode_seconds / self.action_dt)))
        self.theta_dofs = np.arange(0, 2 * n, 2)
        self.phi_dofs = np.arange(1, 2 * n, 2)
        self.obs_slices = obs_layout(n)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (len(OBS_KEYS) * n,), np.float64)
        self.action_space = gym.spaces.Box(-self.tau_max, self.tau_max, (n,), np.float64)
        self._has_coulomb = bool(np.any(self.coulomb_friction > 0))
        self._tau_m = np.zeros(n)
        self._ref = None  # (q_c, A, omega, phase) of the reference
        self._steps = 0

    def _auto_substeps(self, action_dt) -> int:
        """The smallest k (physics steps per action) with action_dt / k <= 1 ms
        resolving the stiffness and the Coulomb slope (sim_dt * rate < 2);
        refused beyond MAX_SUBSTEPS."""
        rates = (self.omega, self.friction_rate)

        def bad(k):
            h = action_dt / k
            return h > 0.001 + 1e-15 or h * rates[0] >= 2.0 or h * rates[1] >= 2.0

        est = max(action_dt / 0.001, action_dt * max(rates) / 2.0)
        if not est <= MAX_SUBSTEPS:
            raise ValueError(
                f"{NAME}: resolving the stiffness (omega = {self.omega:.3g} rad/s, K={self.K.tolist()} "
                f"N m/rad, B={self.B.tolist()} kg m^2) and the Coulomb slope ({self.friction_rate:.3g} "
                f"1/s, coulomb_friction={self.coulomb_friction.tolist()}, coulomb_smoothing="
                f"{self.coulomb_smoothing!r}) with action_dt={action_dt!r} s needs more than "
                f"{MAX_SUBSTEPS} physics steps per action"
            )
        k = max(1, int(est) - 1)  # every smaller k is bad; step up to the first good one
        while bad(k):
            k += 1
        return k

    def _xml(self, sim_dt):
        return build_fjr_xml(self.link_lengths, self.link_masses, self.B, self.K, sim_dt,
                             self.viscous_friction, 9.81 if self.gravity else 0.0)

    # --- model quantities ---------------------------------------------------

    def link_gravity(self, q) -> np.ndarray:
        """g(q) [N m] of the link side (from MuJoCo, at rest, theta = q)."""
        d = mujoco.MjData(self.model)
        d.qpos[self.theta_dofs] = q
        mujoco.mj_fwdPosition(self.model, d)
        mujoco.mj_fwdVelocity(self.model, d)
        return d.qfrc_bias[self.phi_dofs].copy()

    def reference(self, t: float) -> np.ndarray:
        """(q_d, q_d', q_d'', q_d''', q_d'''') at time t, shape (5, n)."""
        q_c, A, w, ph = self._ref
        s, c = np.sin(w * t + ph), np.cos(w * t + ph)
        return np.array([q_c + A * s, A * w * c, -A * w**2 * s, -A * w**3 * c, A * w**4 * s])

    # --- gym API ------------------------------------------------------------

    def _get_obs_info(self):
        d = self.data
        theta = d.qpos[self.theta_dofs]
        phi = d.qpos[self.phi_dofs]
        q = theta + phi
        qvel = d.qvel[self.theta_dofs] + d.qvel[self.phi_dofs]
        theta_vel = d.qvel[self.theta_dofs]
        tau_j = -self.K * phi
        ref = self.reference(d.time)
        obs = np.concatenate([q, qvel, theta, theta_vel, tau_j, ref.ravel()])
        err = q - ref[0]
        info = {
            "tracking_error": math.sqrt(float(err @ err)),
            "tau_j": tau_j.copy(),
            "deflection": theta - q,
            "tau_m": self._tau_m.copy(),
            # MuJoCo's kinetic + potential (gravity and joint springs) [J]
            "energy": float(d.energy[0] + d.energy[1]),
            "time": float(d.time),
        }
        return obs, info

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"q", "q_d"}
        if unknown:
            raise ValueError(f"{self.env_id}: unknown reset options {sorted(unknown)}; known: q, q_d")
        rng, n = self.np_random, self.n
        lo, hi = self.q_range
        if self.task == "regulation":
            q_d = rng.uniform(lo, hi, n)
            self._ref = (q_d, np.zeros(n), np.zeros(n), np.zeros(n))
        else:
            a_lo, a_hi = self.tracking_amplitude
            f_lo, f_hi = self.tracking_frequency
            self._ref = (rng.uniform(lo, hi, n), rng.uniform(a_lo, a_hi, n),
                         2 * np.pi * rng.uniform(f_lo, f_hi, n), rng.uniform(0, 2 * np.pi, n))
        if "q_d" in options:
            if self.task != "regulation":
                raise ValueError(f"{self.env_id}: reset option q_d needs task='regulation'")
            self._ref = (self._vector("q_d", options["q_d"]),) + self._ref[1:]
        mujoco.mj_resetData(self.model, self.data)
        if "q" in options:
            q0 = self._vector("q", options["q"])
            qd0 = np.zeros(n)
        elif self.task == "regulation":
            q0, qd0 = rng.uniform(lo, hi, n), np.zeros(n)
        else:
            r = self.reference(0.0)
            q0, qd0 = r[0], r[1]
        # springs pre-loaded so that the link starts at rest under gravity
        theta0 = q0 + self.link_gravity(q0) / self.K
        d = self.data
        d.qpos[self.theta_dofs] = theta0
        d.qpos[self.phi_dofs] = q0 - theta0
        d.qvel[self.theta_dofs] = qd0
        d.qvel[self.phi_dofs] = 0.0
        mujoco.mj_forward(self.model, d)
        self._steps = 0
        self._tau_m[:] = 0.0
        obs, info = self._get_obs_info()
        info.update(clipped_fraction=0.0, diverged=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _vector(self, key, value):
        v = np.asarray(value, dtype=float)
        if v.shape != (self.n,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{self.env_id}: reset option {key} must be {self.n} finite angles, got {value!r}")
        return v

    def step(self, action):
        tau_m, clipped = self._check_action(action)
        saved = self._save_state()
        self._tau_m[:] = tau_m
        d, m = self.data, self.model
        d.ctrl[:] = tau_m
        if self._has_coulomb:
            c, v, dofs = self.coulomb_friction, self.coulomb_smoothing, self.theta_dofs
            for _ in range(self.n_substeps):
                d.qfrc_applied[dofs] = -c * np.tanh(d.qvel[dofs] / v)
                mujoco.mj_step(m, d)
        else:
            mujoco.mj_step(m, d, self.n_substeps)
        diverged = self._finish_physics(saved)
        obs, info = self._get_obs_info()
        err = obs[self.obs_slices["q"]] - obs[self.obs_slices["q_d"]]
        r_err = -self.w_error * float(err @ err)
        r_tau = -self.w_torque * float(tau_m @ tau_m)
        info.update(reward_error=r_err, reward_torque=r_tau, clipped_fraction=clipped,
                    diverged=diverged)
        terminated = diverged
        return obs, r_err + r_tau, terminated, self._truncated(terminated), info

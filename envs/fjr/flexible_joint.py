"""``ctrlgym/FlexibleJointArm-v0``: an arm with elastic joints, motor-torque actions.

Spong's reduced model (Spong 1987; docs/theory.md (52)-(54)):

    B theta_ddot + K (theta - q) = tau_m + tau_f          motor side (tau_f: friction)
    M(q) q_ddot + C(q, q_dot) q_dot + g(q) = K (theta - q)  link side
    tau_j = K (theta - q)                                 joint torque (measured)

built in MuJoCo as, per joint, a massless rotor on hinge theta with armature B
and the link on a deflection hinge phi with stiffness K, q = theta + phi
(``assets/flexible_joint_arm.xml``; docs/theory.md (55)-(56)). The arm moves
in a vertical plane (gravity -9.81 m/s^2 along world y; q = 0 points along
+x). The action is the motor torque tau_m [N m], held over ``action_dt``.
There is no built-in controller.

The stiffness is integrated explicitly (RK4), so the physics step must
resolve the fastest elastic mode (docs/theory.md (58)-(60)):
sim_dt * omega < 2 (RK4's own limit is 2.83), omega [rad/s] the largest
frequency of the linearised plant over the configurations
(:func:`stiffness_frequency`; for one joint exactly sqrt(K (1/B + 1/M)), for
two the coupled mode, faster than that formula). Parameter sets that violate
it are refused with an error that names a ``sim_dt`` that works; with
``sim_dt=None`` (default) the env takes 0.001 s, or the largest divisor of
``action_dt`` that satisfies the bound. The smoothed Coulomb friction,
applied explicitly and held over each step, must be resolved the same way:
sim_dt * c / (B v_s) < 2.

Observation (float64, layout in ``env.obs_slices``), n entries each:
``q`` link angles [rad], ``q_dot`` [rad/s], ``theta`` motor angles [rad],
``theta_dot`` [rad/s], ``tau_j`` joint torques K (theta - q) [N m], and the
reference ``q_des`` [rad], ``q_dot_des`` [rad/s], ``q_ddot_des`` [rad/s^2],
``q_dddot_des`` [rad/s^3], ``q_ddddot_des`` [rad/s^4] (the last two are the
feed-forward a cascade joint-torque controller needs: the second derivative
of the desired joint torque involves the reference's snap).

Tasks (``task``): ``"regulation"``: a random constant q_des, start at rest at a
random q0 with the springs pre-loaded by gravity (theta0 = q0 + K^-1 g(q0));
``"tracking"``: q_des(t) = q_c + A sin(2 pi f t + phase) per joint with random
q_c, A, f, phase in documented ranges, starting on the reference.

``reset(options={"q": q0, "q_des": q_des})`` sets the start (at rest) and,
for regulation, the target.

Reward (terms in ``info``): -w_error sum_i min((q_i - q_des,i)^2, e_max^2)
[rad^2] - w_torque ||tau_m||^2 [N^2 m^2], e_max = ``error_cap`` (pi rad by
default): a joint's error counts at most e_max, so a link spun round by an
exploring agent costs no more than one pointing the wrong way, instead of a
quadratic in the unwrapped angle (10^4-10^7 per episode); the
flexible-joint laws stay below 2.4 rad of error on the default tasks, so
their rewards are the uncapped ones (``rigid-computed-torque``, which ignores
the elasticity, diverges and is capped). ``error_cap=None``: uncapped.
With ``w_precision`` > 0 (default 0: no term) the reward also has
+ w_precision exp(-||q - q_des||^2 / s^2), s = ``precision_scale`` [rad]: a
reward that is steep near the target, where the quadratic error term is flat
(a Gaussian "tolerance" reward, as dm_control's suite uses; for training:
``info["reward_precision"]``).
``info``: ``tracking_error`` [rad] (||q - q_des||),
``tau_j`` [N m], ``deflection`` theta - q [rad], ``tau_m`` (applied) [N m],
``energy`` (kinetic + elastic + gravity potential) [J], ``clipped_fraction``,
``diverged``, ``time`` [s], ``reward_error``, ``reward_torque``, and on the
last step of an episode ``is_success`` (:attr:`FlexibleJointArmEnv.SUCCESS`).
"""

from __future__ import annotations

import math
from operator import add as _add
from operator import mul as _mul
from operator import sub as _sub

import gymnasium as gym
import mujoco
import numpy as np

from .. import options, plant, registration
from ..base import MAX_SUBSTEPS, Metric, MujocoControlEnv, dot
from ..columns import FLOATS, Elements, precision_term, sum_sq
from .model import build_fjr_xml, link_gravity, theta_phi_dofs

#: success: the tracking error ||q - q_des|| below this at the end [rad]
SUCCESS_ERROR = 0.01


# --- the per-step math, written once: the single env calls these on Python
# floats, the native batch (envs/fjr/flexible_joint_batch.py) on arrays ---


def capped_error_sq(err_sq, err, cap_sq, el: Elements = FLOATS):
    """sum_i min(e_i^2, cap^2) [rad^2], the reward's error: ``err_sq``
    (= sum_i e_i^2) itself while it is <= ``cap_sq``, since then no term
    reaches the cap.

    Args:
        err_sq: sum_i e_i^2 [rad^2], a float or one per world (N,).
        err: the errors e_i [rad], one item per joint (floats or columns).
        cap_sq: error_cap^2 [rad^2] (inf: no cap).
        el: the items' kind (:mod:`ctrlgym.envs.columns`).

    Returns:
        The capped sum [rad^2]: a float, or an ``(N,)`` array.
    """
    if el is FLOATS and err_sq <= cap_sq:
        return err_sq
    capped = 0.0
    for e in err:
        capped = capped + el.minimum(e * e, cap_sq)
    if el is FLOATS:
        return capped
    return np.where(err_sq <= cap_sq, err_sq, capped)


def observe(theta, phi, theta_dot, phi_dot, neg_K, ref, tau_m, energy, t, el: Elements = FLOATS):
    """The observation and ``info``, written once for the single env and the
    native batch.

    Each argument is a list with one item per joint, of Python floats (the
    single env) or of ``(N,)`` columns (the batch); see
    :mod:`ctrlgym.envs.columns`.

    Args:
        theta: motor angles theta [rad].
        phi: joint deflections phi = q - theta [rad].
        theta_dot: motor velocities [rad/s].
        phi_dot: deflection rates [rad/s].
        neg_K: -K per joint [N m/rad].
        ref: the reference rows q_des, q_dot_des, ..., q_ddddot_des, one
            item per joint each (5 n items, q_des first).
        tau_m: the motor torques applied over the last action [N m], an
            array (``info["tau_m"]``, a copy).
        energy: MuJoCo's kinetic and potential energy (gravity and joint
            springs) [J], two items.
        t: the time [s], an item.
        el: the items' kind.

    Returns:
        ``(obs, err, err_sq, info)``: the observation array (q, q_dot,
        theta, theta_dot, tau_j = -K phi, reference; ``(5 + 5) n`` wide),
        the errors e = q - q_des [rad] (a list), sum_i e_i^2 [rad^2], and
        the step's ``info`` terms.
    """
    q = list(map(_add, theta, phi))
    q_dot = list(map(_add, theta_dot, phi_dot))
    tau_j = list(map(_mul, neg_K, phi))
    obs = el.pack(q + q_dot + theta + theta_dot + tau_j + ref)
    err = list(map(_sub, q, ref))  # ref starts with q_des
    err_sq = sum_sq(err)
    info = {
        "tracking_error": el.sqrt(err_sq),
        "tau_j": el.pack(tau_j),
        "deflection": el.pack(list(map(_sub, theta, q))),
        "tau_m": tau_m.copy(),
        "energy": energy[0] + energy[1],
        "time": t,
    }
    return obs, err, err_sq, info


def reward_terms(
    w_error, w_torque, capped_err_sq, torque_sq, precision=None, err_sq=None, el=FLOATS
) -> dict:
    """``{"error": -w_error sum_i min(e_i^2, cap^2), "torque": -w_torque
    ||tau_m||^2}``, and with ``precision = (w, s)``, w > 0, also
    ``"precision": w exp(-||e||^2 / s^2)``; on floats or arrays of worlds
    (the same bits).

    Args:
        w_error: the error weight [1/rad^2].
        w_torque: the torque weight [1/(N m)^2].
        capped_err_sq: sum_i min(e_i^2, cap^2) [rad^2] (:func:`capped_error_sq`).
        torque_sq: ||tau_m||^2 [(N m)^2].
        precision: ``(w_precision, precision_scale)`` [-, rad], or None (no term).
        err_sq: ||e||^2 [rad^2], uncapped (read with ``precision``).
        el: the items' kind (:mod:`ctrlgym.envs.columns`).

    Returns:
        The reward terms by name (floats, or arrays of the inputs' shape).
    """
    terms = {"error": -w_error * capped_err_sq, "torque": -w_torque * torque_sq}
    if precision is not None:
        terms["precision"] = precision_term(precision, err_sq, el)
    return terms


def is_success(tracking_error):
    """||q - q_des|| < :data:`SUCCESS_ERROR` (floats or arrays).

    Args:
        tracking_error: ||q - q_des|| [rad], a float or an array of worlds.

    Returns:
        A numpy bool (an array of bools for arrays).
    """
    return tracking_error < SUCCESS_ERROR


TASKS = ("regulation", "tracking")
OBS_KEYS = (
    "q",
    "q_dot",
    "theta",
    "theta_dot",
    "tau_j",
    "q_des",
    "q_dot_des",
    "q_ddot_des",
    "q_dddot_des",
    "q_ddddot_des",
)


#: Documented ranges of the motor inertia [kg m^2] and the joint stiffness
#: [N m/rad] (below them the gravity pre-load K^-1 g or the inertia's
#: conditioning leave float64; the step count caps a stiff K by itself)
B_RANGE = (1e-6, 1e3)
K_RANGE = (1e-3, 1e12)
#: the largest viscous [N m s/rad] and Coulomb [N m] friction of a motor
FRICTION_MAX = 1e4
#: Largest tracking frequency [Hz] (its snap A (2 pi f)^4 is observed)
MAX_TRACKING_FREQUENCY = 100.0


def _suggest(action_dt: float, rate: float) -> int:
    """Physics steps per action suggested in an error message (sim_dt * rate ~ 1.9)."""
    est = action_dt * rate / 1.9
    return math.ceil(est) if est <= MAX_SUBSTEPS else MAX_SUBSTEPS


def obs_layout(n_links: int) -> dict[str, slice]:
    """Observation slices of an arm with ``n_links`` joints: the n entries of
    each key of :data:`OBS_KEYS`, in that order.

    Args:
        n_links: the number of joints n.

    Returns:
        ``{name: slice}``.
    """
    return {k: slice(i * n_links, (i + 1) * n_links) for i, k in enumerate(OBS_KEYS)}


def friction_rate(B, viscous, coulomb, smoothing: float) -> float:
    """The fastest rate [1/s] of the motors' friction that the explicit step
    must resolve, sim_dt * rate < 2 (docs/theory.md (60)): the viscous b / B
    (RK4 integrates MuJoCo's joint damping explicitly) and the slope of the
    smoothed Coulomb term, c / (B v_s) (applied as a torque held over a step).

    Args:
        B: the motor inertias, one per joint [kg m^2].
        viscous: the viscous friction b, one per joint [N m s/rad].
        coulomb: the Coulomb friction c, one per joint [N m].
        smoothing: the Coulomb smoothing speed v_s [rad/s].

    Returns:
        max over the joints of b / B and c / (B v_s) [1/s].
    """
    B = np.asarray(B, dtype=float)
    rates = np.concatenate(
        [np.asarray(viscous, dtype=float) / B, np.asarray(coulomb, dtype=float) / (B * smoothing)]
    )
    return float(np.max(rates))


def stiffness_frequency(model: mujoco.MjModel, K) -> float:
    """The fastest elastic mode omega [rad/s] that the physics step must resolve.

    The largest frequency of the linearised plant M_x x_ddot + K_x x = 0 in
    MuJoCo's coordinates (K_x = K on the deflection hinges), maximised over a
    grid of the outer joint's angle (M depends on q_2 only). For one joint it
    is exactly sqrt(K (1/B + 1/M)); for two, the coupled mode is up to ~1.8x
    faster than that formula with the diagonal M_ii.

    Args:
        model: the compiled flexible-joint arm (its M; the stiffness is
            ``K``).
        K: the joint stiffnesses, one per joint [N m/rad].

    Returns:
        omega [rad/s].
    """
    n = len(K)
    data = mujoco.MjData(model)
    grid = np.linspace(-np.pi, np.pi, 73) if n > 1 else (0.0,)
    full = np.zeros((len(grid), model.nv, model.nv))
    Kx = np.zeros((model.nv, model.nv))
    phi = theta_phi_dofs(n)[1]
    Kx[phi, phi] = K
    for i, q2 in enumerate(grid):
        data.qpos[:] = 0.0
        if n > 1:
            data.qpos[3] = q2
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fullM(model, data, full[i])
    # one batched solve and eigenvalue call over the grid (LAPACK per matrix)
    lam = np.linalg.eigvals(np.linalg.solve(full, Kx)).real.max()
    return math.sqrt(max(lam, 0.0))


O = options
FJR_OPTIONS = (
    O.Option("n_links", 2, "", O.integer(1, 2), "number of elastic joints"),
    *O.link_options(0.5),
    O.Option(
        "B",
        0.1,
        "kg m^2",
        O.per_item("joint", *B_RANGE),
        "motor inertia per joint",
        count="n_links",
    ),
    O.Option(
        "K", 1000.0, "N m/rad", O.per_item("joint", *K_RANGE), "joint stiffness", count="n_links"
    ),
    O.Option("gravity", True, "", O.boolean(), "True: vertical plane; False: no gravity"),
    O.Option(
        "viscous_friction",
        0.0,
        "N m s/rad",
        O.per_item("joint", 0.0, FRICTION_MAX, allow_zero=True),
        "motor viscous friction b",
        count="n_links",
    ),
    O.Option(
        "coulomb_friction",
        0.0,
        "N m",
        O.per_item("joint", 0.0, FRICTION_MAX, allow_zero=True),
        "motor Coulomb friction c (smoothed: c tanh(theta_dot / coulomb_smoothing))",
        count="n_links",
    ),
    O.Option("coulomb_smoothing", 0.01, "rad/s", O.positive(), "Coulomb smoothing speed v_s"),
    O.Option("task", "regulation", "", O.choice(*TASKS), "constant q_des or a sine reference"),
    O.Option(
        "q_range",
        (-1.2, 1.2),
        "rad",
        O.pair(-2 * math.pi, 2 * math.pi, "rad"),
        "range of q0, q_des (regulation) and of the tracking centre",
    ),
    O.Option(
        "tracking_amplitude",
        (0.2, 0.5),
        "rad",
        O.pair(0.0, math.pi, "rad"),
        "range of the tracking amplitude A",
    ),
    O.Option(
        "tracking_frequency",
        (0.2, 0.5),
        "Hz",
        O.pair(0.0, MAX_TRACKING_FREQUENCY, "Hz"),
        "range of the tracking frequency f",
    ),
    O.Option(
        "sim_dt",
        None,
        "s",
        O.optional(O.positive()),
        "physics step; None: 0.001 s or the largest divisor of action_dt that "
        "resolves the stiffness",
    ),
    O.Option("episode_seconds", 5.0, "s", O.positive(), "episode length (truncation)"),
    O.Option(
        "tau_max", 50.0, "N m", O.positive(O.MAX_ACTION), "the action box is [-tau_max, tau_max]^n"
    ),
    O.Option(
        "w_error",
        1.0,
        "1/rad^2",
        O.nonneg(O.MAX_WEIGHT),
        "weight of the error term -||q - q_des||^2",
    ),
    O.Option(
        "error_cap",
        math.pi,
        "rad",
        O.optional(O.positive()),
        "a joint's error counts at most this much in the error term; None: uncapped",
    ),
    O.Option(
        "w_torque",
        1e-4,
        "1/(N m)^2",
        O.nonneg(O.MAX_WEIGHT),
        "weight of the torque term -||tau_m||^2",
    ),
    *O.precision_options("rad", "||q - q_des||", "target"),
)


class FlexibleJointArmEnv(MujocoControlEnv):
    """Flexible-joint arm; see the module docstring for spaces, tasks, reward.

    A ``sim_dt`` that does not resolve the stiffness (sim_dt * omega >= 2) or
    the Coulomb slope is refused with an error that names one that does;
    resolving them with more than 100000 physics steps per action is refused.
    """

    env_id = registration.FJR_ID
    OPTIONS = FJR_OPTIONS
    RESET_OPTIONS = ("q", "q_des")
    CAMERA = "front"
    ACTION_UNIT = "N m"
    SUCCESS = "the link is within 0.01 rad of q_des (||q - q_des||) at the end of the episode"
    METRICS = (
        Metric(
            "final_tracking_error",
            "rad",
            "link error |q - q_des| at the end",
            "tracking_error",
            "final",
        ),
        Metric(
            "rms_tracking_error", "rad", "RMS link error over the episode", "tracking_error", "rms"
        ),
        Metric(
            "max_deflection", "rad", "largest joint deflection |theta - q|", "deflection", "max"
        ),
        Metric("rms_tau_j", "N m", "RMS joint torque K (theta - q)", "tau_j", "rms"),
    )
    ERROR_SERIES = ("tracking_error", "link error |q - q_des| [rad]")
    ERROR_SLICES = (("q", "q_des"),)  # q - q_des [rad]
    VARIANTS = {
        "default": {},
        "tracking": {"task": "tracking"},
        "one-link": {"n_links": 1},
        "friction": {"viscous_friction": 0.05, "coulomb_friction": 0.2, "coulomb_smoothing": 0.05},
        "no-gravity": {"gravity": False},
    }

    def _configure(self, cfg) -> str:
        env = self.env_id
        n = cfg["n_links"]
        self.n, self.task, self.gravity = n, cfg["task"], cfg["gravity"]
        self.link_lengths, self.link_masses = cfg["link_lengths"], cfg["link_masses"]
        self.B, self.K = np.array(cfg["B"]), np.array(cfg["K"])
        self.viscous_friction = np.array(cfg["viscous_friction"])
        self.coulomb_friction = np.array(cfg["coulomb_friction"])
        self.coulomb_smoothing = cfg["coulomb_smoothing"]
        self.q_range = cfg["q_range"]
        self.tracking_amplitude = cfg["tracking_amplitude"]
        self.tracking_frequency = cfg["tracking_frequency"]
        self.tau_max = cfg["tau_max"]
        self.w_error, self.w_torque = cfg["w_error"], cfg["w_torque"]
        #: (w_precision, precision_scale), or None without the term
        self.precision = O.precision(cfg)
        cap = cfg["error_cap"]
        self.error_cap_sq = math.inf if cap is None else cap * cap
        action_dt, sim_dt = cfg["action_dt"], cfg["sim_dt"]

        # the fastest elastic mode decides the physics step
        probe = mujoco.MjModel.from_xml_string(self._xml(0.001))
        try:
            self.omega = stiffness_frequency(probe, self.K)
        except np.linalg.LinAlgError:
            raise ValueError(
                f"{env}: the inertia of B={self.B.tolist()} kg m^2 with links "
                f"{self.link_masses} kg, {self.link_lengths} m is numerically "
                "singular"
            ) from None
        self.friction_rate = friction_rate(
            self.B, self.viscous_friction, self.coulomb_friction, self.coulomb_smoothing
        )
        if sim_dt is None:
            sim_dt = action_dt / self._auto_substeps(action_dt)
        else:
            if sim_dt * self.friction_rate >= 2.0:
                k = _suggest(action_dt, self.friction_rate)
                raise ValueError(
                    f"{env}: sim_dt={sim_dt} s does not resolve the motor friction: "
                    f"max(b / B, c / (B v_s)) = {self.friction_rate:.1f} 1/s (viscous_friction="
                    f"{self.viscous_friction.tolist()} N m s/rad, coulomb_friction="
                    f"{self.coulomb_friction.tolist()} N m, B={self.B.tolist()} kg m^2, "
                    f"coulomb_smoothing={self.coulomb_smoothing} rad/s) gives "
                    f"sim_dt * rate = {sim_dt * self.friction_rate:.2f} >= 2; "
                    f"sim_dt={action_dt / k!r} (or a larger coulomb_smoothing) would work"
                )
            if sim_dt * self.omega >= 2.0:
                k = _suggest(action_dt, self.omega)
                raise ValueError(
                    f"{env}: sim_dt={sim_dt} s does not resolve the joint stiffness: "
                    f"the fastest elastic mode, omega ~ sqrt(K (1/B + 1/M)) = {self.omega:.1f} "
                    f"rad/s (K={self.K.tolist()} N m/rad, B={self.B.tolist()} kg m^2), gives "
                    f"sim_dt*omega = {sim_dt * self.omega:.2f} >= 2; "
                    f"sim_dt={action_dt / k!r} would work"
                )
        self.sim_dt = sim_dt
        return self._xml(sim_dt)

    def _setup(self) -> None:
        n = self.n
        self.theta_dofs, self.phi_dofs = (np.array(d) for d in theta_phi_dofs(n))
        self.obs_slices = obs_layout(n)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (len(OBS_KEYS) * n,), np.float64)
        self.action_space = gym.spaces.Box(-self.tau_max, self.tau_max, (n,), np.float64)
        self.has_coulomb = bool(np.any(self.coulomb_friction > 0))  # any Coulomb friction
        self.tau_m = np.zeros(n)  # the motor torque of the last step [N m]
        self.reference_params = None  # (q_c, A, omega, phase) of the reference
        self._ref_cache = (None,)  # of _reference_flat
        # the observation reads qpos, qvel as Python floats (n <= 2 joints):
        # theta and phi are every other dof (fjr.model.theta_phi_dofs)
        if (
            not (self.theta_dofs == np.arange(0, 2 * n, 2)).all()
            or not (self.phi_dofs == self.theta_dofs + 1).all()
        ):
            raise RuntimeError("ctrlgym: the FJR model's dofs are not (theta_i, phi_i) pairs")
        self._dofs = (slice(0, 2 * n, 2), slice(1, 2 * n, 2))
        self._neg_K = (-self.K).tolist()
        # (obs, the reward's capped squared error, the uncapped one) of the last _observe
        self._err_sq = (None, 0.0, 0.0)

    PLANT = {
        "link_masses": plant.Parameter("kg", "m_i, the link masses", *options.LINK_MASS_RANGE),
        "link_lengths": plant.Parameter("m", "l_i, the link lengths", *options.LINK_LENGTH_RANGE),
        "B": plant.Parameter("kg m^2", "the motor inertias", *B_RANGE),
        "K": plant.Parameter("N m/rad", "the joint stiffnesses", *K_RANGE),
        "viscous_friction": plant.Parameter(
            "N m s/rad", "the motors' viscous friction b", 0.0, FRICTION_MAX
        ),
        "coulomb_friction": plant.Parameter(
            "N m", "the motors' Coulomb friction c", 0.0, FRICTION_MAX
        ),
    }

    def _plant_constraints(self):
        """sim_dt * omega < 2: omega^2 is the largest eigenvalue of M^-1 K_x,
        which grows with K and shrinks as M grows in the Loewner order; M
        is linear in the link masses and in B with positive semidefinite
        terms, and for one link grows with l_1 (omega^2 = K (1/(B + t) +
        1/I_link)); for two links a longer link can raise a coupled mode, so
        omega is not monotone in the lengths. sim_dt * max(b / B, c / (B v_s))
        < 2: the motor friction (:func:`friction_rate`)."""
        return (
            plant.Constraint(
                "sim_dt * omega < 2 (the fastest elastic mode)",
                {"K": 1, "B": -1, "link_masses": -1, "link_lengths": -1 if self.n == 1 else 0},
            ),
            plant.Constraint(
                "sim_dt * max(b / B, c / (B v_s)) < 2 (the motor friction)",
                {"viscous_friction": 1, "coulomb_friction": 1, "B": -1},
            ),
        )

    def _plant_nominal(self) -> dict:
        return {
            "link_masses": np.array(self.link_masses, dtype=float),
            "link_lengths": np.array(self.link_lengths, dtype=float),
            "B": self.B.copy(),
            "K": self.K.copy(),
            "viscous_friction": self.viscous_friction.copy(),
            "coulomb_friction": self.coulomb_friction.copy(),
        }

    def _plant_xml(self, values) -> str:
        v = values
        return build_fjr_xml(
            v["link_lengths"],
            v["link_masses"],
            v["B"],
            v["K"],
            self.sim_dt,
            v["viscous_friction"],
            9.81 if self.gravity else 0.0,
        )

    def _check_plant(self, values, model) -> None:
        """The plant's fastest elastic mode and Coulomb slope must be resolved
        by the env's sim_dt (the checks of the nominal plant, docs/theory.md)."""
        v, h = values, self.sim_dt
        omega = stiffness_frequency(model, v["K"])
        rate = friction_rate(
            v["B"], v["viscous_friction"], v["coulomb_friction"], self.coulomb_smoothing
        )
        if h * omega >= 2.0 or h * rate >= 2.0:
            raise ValueError(
                f"{self.env_id}: sim_dt={h!r} s does not resolve the plant K={v['K'].tolist()} "
                f"N m/rad, B={v['B'].tolist()} kg m^2, link_masses={v['link_masses'].tolist()} kg, "
                f"viscous_friction={v['viscous_friction'].tolist()} N m s/rad, "
                f"coulomb_friction={v['coulomb_friction'].tolist()} N m: sim_dt * omega = "
                f"{h * omega:.2f} (omega = {omega:.1f} rad/s, the fastest elastic mode) and "
                f"sim_dt * max(b / B, c / (B v_s)) = {h * rate:.2f} must both be < 2; narrow the "
                "plant's scales or set a smaller sim_dt"
            )

    def _use_plant(self, values) -> None:
        # the simulated plant's stiffness (tau_j = -K phi, the reset's spring
        # preload) and Coulomb friction (applied outside the model)
        self.K = np.array(values["K"], dtype=float)
        self.coulomb_friction = np.array(values["coulomb_friction"], dtype=float)
        self._neg_K = (-self.K).tolist()

    def _auto_substeps(self, action_dt) -> int:
        """The smallest k (physics steps per action) with action_dt / k <= 1 ms
        resolving the stiffness and the motor friction (sim_dt * rate < 2);
        refused beyond MAX_SUBSTEPS."""
        rates = (self.omega, self.friction_rate)
        env = self.env_id

        def bad(k):
            h = action_dt / k
            return h > 0.001 + 1e-15 or h * rates[0] >= 2.0 or h * rates[1] >= 2.0

        est = max(action_dt / 0.001, action_dt * max(rates) / 2.0)
        if not est <= MAX_SUBSTEPS:
            raise ValueError(
                f"{env}: resolving the stiffness (omega = {self.omega:.3g} rad/s, K={self.K.tolist()} "
                f"N m/rad, B={self.B.tolist()} kg m^2) and the motor friction ({self.friction_rate:.3g} "
                f"1/s, viscous_friction={self.viscous_friction.tolist()}, coulomb_friction="
                f"{self.coulomb_friction.tolist()}, coulomb_smoothing="
                f"{self.coulomb_smoothing!r}) with action_dt={action_dt!r} s needs more than "
                f"{MAX_SUBSTEPS} physics steps per action"
            )
        k = max(1, int(est) - 1)  # every smaller k is bad; step up to the first good one
        while bad(k):
            k += 1
        return k

    def _xml(self, sim_dt):
        return build_fjr_xml(
            self.link_lengths,
            self.link_masses,
            self.B,
            self.K,
            sim_dt,
            self.viscous_friction,
            9.81 if self.gravity else 0.0,
        )

    # --- model quantities ---------------------------------------------------

    def link_gravity(self, q) -> np.ndarray:
        """g(q) [N m] of the link side (from MuJoCo, at rest, theta = q; on a
        scratch ``MjData``, the env's state is untouched).

        Args:
            q: the link angles ``(n,)`` [rad].

        Returns:
            g(q) ``(n,)`` [N m].
        """
        return link_gravity(self.model, mujoco.MjData(self.model), q)

    def reference(self, t: float) -> np.ndarray:
        """q_des and its first four time derivatives at time t, shape (5, n).

        Args:
            t: the episode time [s].

        Returns:
            The rows q_des [rad], q_dot_des [rad/s], q_ddot_des [rad/s^2],
                q_dddot_des [rad/s^3], q_ddddot_des [rad/s^4], a new ``(5, n)``
                array.
        """
        return np.array(self._reference_flat(t)).reshape(5, self.n)

    def _reference_flat(self, t: float) -> list[float]:
        """The rows of :meth:`reference` one after the other, as Python floats:
        q_c + A s, A w c, -A w^2 s, -A w^3 c, A w^4 s with s, c = sin, cos
        (w t + phase) (numpy's, on the n-vector). The coefficients are
        numpy's products once per reference (``_ref``); the per-step products
        on floats are the same IEEE operations. A regulation reference (A, w,
        phase all +0: w t + phase is +0 at every t >= 0) is constant and kept
        whole (``_ref_cache``: the reference, its coefficients, the constant
        list or None)."""
        if self._ref_cache[0] is not self.reference_params:
            q_c, A, w, ph = self.reference_params
            coef = [x.tolist() for x in (q_c, A, A * w, -A * w**2, -A * w**3, A * w**4)]
            const = not any(np.any(x) or np.any(np.signbit(x)) for x in (A, w, ph))
            self._ref_cache = (self.reference_params, coef, None)
            if const:
                self._ref_cache = (self.reference_params, coef, self._reference_at(coef, 0.0))
        _, coef, const = self._ref_cache
        return const if const is not None else self._reference_at(coef, t)

    def _reference_at(self, coef, t: float) -> list[float]:
        q_c, A, Aw, Aw2, Aw3, Aw4 = coef
        _, _, w, ph = self.reference_params
        arg = w * t + ph
        s, c = np.sin(arg).tolist(), np.cos(arg).tolist()
        return (
            list(map(_add, q_c, map(_mul, A, s)))
            + list(map(_mul, Aw, c))
            + list(map(_mul, Aw2, s))
            + list(map(_mul, Aw3, c))
            + list(map(_mul, Aw4, s))
        )

    # --- hooks of the template (reset, step) -------------------------------------

    def _observe(self):
        qpos, qvel = self._qpos.tolist(), self._qvel.tolist()
        th, ph = self._dofs
        obs, err, err_sq, info = observe(
            qpos[th], qpos[ph], qvel[th], qvel[ph], self._neg_K,
            self._reference_flat(self.data.time), self.tau_m, self._energy.tolist(), self.data.time,
        )  # fmt: skip
        self._err_sq = (obs, capped_error_sq(err_sq, err, self.error_cap_sq), err_sq)
        return obs, info

    def _bind(self) -> None:
        super()._bind()
        self._energy = self.data.energy

    def _reset_state(self, options) -> None:
        rng, n = self.np_random, self.n
        lo, hi = self.q_range
        if self.task == "regulation":
            q_des = rng.uniform(lo, hi, n)
            self.reference_params = (q_des, np.zeros(n), np.zeros(n), np.zeros(n))
        else:
            a_lo, a_hi = self.tracking_amplitude
            f_lo, f_hi = self.tracking_frequency
            self.reference_params = (
                rng.uniform(lo, hi, n),
                rng.uniform(a_lo, a_hi, n),
                2 * np.pi * rng.uniform(f_lo, f_hi, n),
                rng.uniform(0, 2 * np.pi, n),
            )
        if "q_des" in options:
            if self.task != "regulation":
                raise ValueError(f"{self.env_id}: reset option q_des needs task='regulation'")
            q_des = self.vector_option("q_des", options["q_des"], n, "angles")
            self.reference_params = (q_des,) + self.reference_params[1:]
        if "q" in options:
            q0 = self.vector_option("q", options["q"], n, "angles")
            q_dot0 = np.zeros(n)
        elif self.task == "regulation":
            q0, q_dot0 = rng.uniform(lo, hi, n), np.zeros(n)
        else:
            r = self.reference(0.0)
            q0, q_dot0 = r[0], r[1]
        # springs pre-loaded so that the link starts at rest under gravity
        theta0 = q0 + self.link_gravity(q0) / self.K
        d = self.data
        d.qpos[self.theta_dofs] = theta0
        d.qpos[self.phi_dofs] = q0 - theta0
        d.qvel[self.theta_dofs] = q_dot0
        d.qvel[self.phi_dofs] = 0.0
        mujoco.mj_forward(self.model, d)
        self.tau_m[:] = 0.0

    def _simulate(self, tau_m) -> None:
        self.tau_m[:] = tau_m
        d, m = self.data, self.model
        d.ctrl[:] = tau_m
        if self.has_coulomb:
            c, v, dofs = self.coulomb_friction, self.coulomb_smoothing, self.theta_dofs
            for _ in range(self.n_substeps):
                d.qfrc_applied[dofs] = -c * np.tanh(d.qvel[dofs] / v)
                mujoco.mj_step(m, d)
        else:
            mujoco.mj_step(m, d, self.n_substeps)

    def _reward_terms(self, obs, info, tau_m) -> dict[str, float]:
        if self._err_sq[0] is obs:  # the observation just made: its error, reused
            _, capped, err_sq = self._err_sq
        else:
            s = self.obs_slices
            err = list(map(_sub, obs[s["q"]].tolist(), obs[s["q_des"]].tolist()))
            err_sq = dot(err, err)
            capped = capped_error_sq(err_sq, err, self.error_cap_sq)
        tau = tau_m.tolist()
        return reward_terms(
            self.w_error, self.w_torque, capped, dot(tau, tau), self.precision, err_sq
        )

    def _is_success(self, info) -> bool:
        return is_success(info["tracking_error"])

"""The base class of every ctrlgym env: it owns ``reset`` and ``step``.

A subclass describes its task and fills small hooks, in the spirit of
Gymnasium's MuJoCo envs (``reset_model``) and dm_control's Task:

====================================  ==========================================
hook / attribute                      what the env supplies
====================================  ==========================================
``env_id``, ``OPTIONS``               its id and keyword options
                                      (:mod:`ctrlgym.envs.options`)
``_configure(config) -> mjcf``        cross-keyword checks, parameters; the plant.
                                      ``self.sim_dt`` holds ``config["sim_dt"]``
                                      before the call; an env that chooses its
                                      own physics step (``sim_dt=None``) sets it
``_setup()``                          after the model is compiled:
                                      ``observation_space``, ``action_space``,
                                      ``obs_slices`` (name -> slice; ``{}``
                                      before), ids
``_bind()``                           the cached views of ``self.data`` (after
                                      construction, unpickling, and a new
                                      ``MjData``); extend with ``super()``
``_refresh()``                        derived quantities after a step
                                      (default ``mj_forward``)
``PLANT``, ``PLANT_SHARED``,          the plant parameters ``plant`` and
``_plant_nominal()``,                 ``randomize`` scale, their nominal values,
``_plant_xml(values)``,               the MJCF of scaled values, the checks
``_check_plant(values, model)``,      that couple them (each declared with its
``_plant_constraints()``,             worst direction), and the constants kept
``_use_plant(values)``                outside the model (:mod:`.plant`)
``RESET_OPTIONS``, ``_reset_state``   what ``reset(options=...)`` takes; the
                                      initial state (``self.np_random``)
``_simulate(action)``                 the ``n_substeps`` physics steps of one
                                      action
``_observe() -> (obs, info)``         observation and physical ``info``
``_terminated(obs, info)``            task termination (beyond divergence)
``_reward_terms(obs, info, action)``  reward terms, summed in order; each also
                                      in ``info["reward_<term>"]``
``_is_success(info)``                 success at the end of an episode, in
                                      ``info["is_success"]``
``_reset_info()``                     keys the first ``info`` adds (those a
                                      step sets besides ``_observe``)
``neutral_action()``                  the action at the nominal operating
                                      point (default: the Box's centre)
``SUCCESS``, ``METRICS``              the documented success definition and
                                      the metrics an evaluation reports
                                      (:class:`Metric`)
``VARIANTS``                          named keyword sets of the main variants
``_privileged_extra_layout()``,       the env-specific part of
``_privileged_extra()``               ``privileged_state()`` (default: none)
====================================  ==========================================

What this class does the same way for every env:

- ``action_dt`` must be an integer multiple of ``sim_dt``;
- an action of the wrong shape, of a non-real dtype (strings, complex,
  booleans, objects; a Python int beyond float64) or with NaN/inf raises
  ``ValueError`` naming the env and the value, before anything is touched;
  finite out-of-range actions are clipped to the Box and
  ``info["clipped_fraction"]`` says how many entries were;
- a step whose state becomes non-finite or faster than ``max_qvel``, or
  during which MuJoCo flags an instability (its ``mjWARN_BAD*`` warnings,
  on which it resets the state by itself), is undone and ends the episode
  with ``terminated=True`` and ``info["diverged"]=True``, so no NaN ever
  leaves the env. Undone means the state and the inputs (time, qpos, qvel,
  act, ctrl, qfrc_applied, xfrc_applied) are those before the step. The
  instability counters in ``data.warning`` are cleared at the start of every
  step (so they count that step's warnings);
- episodes are truncated after ``episode_seconds``; the last step of an
  episode (terminated or truncated) carries ``info["is_success"]`` (never
  true for a diverged step);
- ``render_mode`` ``"rgb_array"`` (``mujoco.Renderer``, headless via EGL)
  and ``"human"`` (``mujoco.viewer``, needs a display; an instance lists it
  in ``metadata["render_modes"]`` only where a display exists); rendering in
  a child forked after OpenGL was initialised, or with MuJoCo bound to GLFW
  headless, raises a ``RuntimeError`` naming the fix instead of hanging or
  failing inside MuJoCo;
- sensor noise and actuation delay, off by default: ``obs_noise={slice:
  std}`` adds Gaussian noise (each slice's units; one value or one per
  entry) to the observation returned, never to the state that rewards,
  termination, success and ``info`` are computed from. It is drawn per
  episode from a child of the env's generator (``np_random.spawn``), so the
  same seed gives the same noise and the start states and in-episode draws
  (the quadrotor's gust) are those of the noise-free env. A noisy
  observation is clipped to ``observation_space``. ``action_delay=k``
  applies the action received k agent steps earlier (the neutral action,
  :meth:`MujocoControlEnv.neutral_action`, for the first k steps of an
  episode); the reward's effort terms see the action applied. Both are
  components in :mod:`ctrlgym.envs.sensing` (``env.noise``, ``env.delay``;
  ``None`` when off);
- plants that differ from the nominal model, off by default: ``plant=
  {name: scale}`` and ``randomize={name: (low, high)}`` scale the physical
  parameters an env lists in ``PLANT`` (:mod:`ctrlgym.envs.plant`;
  docs/theory.md §5). The env simulates the scaled plant
  (``env.model``, ``env.plant``, ``info["plant_<name>"]`` at reset); the
  nominal MJCF stays ``env.mjcf``, the model every reference policy
  compiles;
- privileged state for asymmetric critics: ``privileged_state()`` is what
  the simulator knows and the observation does not show, a 1-D float64
  array of a length fixed per env instance, its parts named by
  ``privileged_slices``: the simulated plant's parameters ``plant_<name>``
  (``env.plant[name]`` flattened, in the units and order of ``PLANT``; so a
  ``plant``/``randomize`` change shows), then the env's own part
  (``_privileged_extra``; the multirotors': the external force, the
  disturbance torque and the rotors' actual thrusts);
- pickling drops the renderer and re-binds the cached views of ``MjData``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import operator
import os
import sys
import textwrap

import gymnasium as gym
import mujoco
import numpy as np

from . import options, plant, sensing

#: Most physics steps per action: more is a unit slip (action_dt in ms) or a
#: sim_dt far below what any model here needs, and one ``step`` would run for
#: minutes inside a single MuJoCo call; refused instead of hanging.
MAX_SUBSTEPS = 100_000
#: the longest episode [agent steps] (1e7: 28 h at 100 Hz; a longer run is
#: several episodes)
MAX_EPISODE_STEPS = 10_000_000


def substeps(sim_dt: float, action_dt: float, env_name: str) -> int:
    """Number of physics steps per action.

    Args:
        sim_dt: the physics step [s].
        action_dt: the time an action is held [s].
        env_name: the env id the error messages start with.

    Returns:
        action_dt / sim_dt, an integer in [1, :data:`MAX_SUBSTEPS`].

    Raises:
        ValueError: for a time step that is not a positive number, or a ratio
            that is not an integer in [1, MAX_SUBSTEPS].
    """
    for name, value in (("sim_dt", sim_dt), ("action_dt", action_dt)):
        if not (options.is_real(value) and value > 0):
            raise ValueError(
                f"{env_name}: {name} must be a positive number of seconds, got {value!r}"
            )
    ratio = action_dt / sim_dt
    if not ratio <= MAX_SUBSTEPS + 0.5:
        raise ValueError(
            f"{env_name}: action_dt={action_dt!r} s / sim_dt={sim_dt!r} s = {ratio:.3g} physics "
            f"steps per action, more than {MAX_SUBSTEPS}"
        )
    k = round(ratio)
    if k < 1 or abs(k * sim_dt - action_dt) > 1e-9 * action_dt:
        raise ValueError(
            f"{env_name}: action_dt={action_dt!r} s must be an integer multiple of "
            f"sim_dt={sim_dt!r} s (ratio {action_dt / sim_dt:.6g})"
        )
    return int(k)


class NoDisplayError(ValueError, RuntimeError):
    """``render_mode='human'`` without a display: a bad value of ``render_mode``
    (a ``ValueError``; also a ``RuntimeError``, which it was before)."""


def _require_display(env_name: str) -> None:
    """Raise a clear error if no window can be opened (MuJoCo's viewer would
    otherwise abort the whole process from C when GLFW fails):
    :class:`NoDisplayError` naming ``render_mode``."""
    import warnings

    import glfw

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ok = glfw.init()
    if not ok:
        raise NoDisplayError(
            f"{env_name}: render_mode='human' needs a display (none found: "
            f"DISPLAY={os.environ.get('DISPLAY')!r}); use render_mode='rgb_array' "
            "for headless rendering, or run under a virtual display (xvfb-run)"
        )


def has_display() -> bool:
    """Whether a window can be expected: always off Linux; on Linux when
    ``DISPLAY`` or ``WAYLAND_DISPLAY`` is set."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


# --- OpenGL across fork -------------------------------------------------------
#
# Measured (Mesa llvmpipe over EGL, MuJoCo 3): once a process has created an
# OpenGL context, a child forked from it deadlocks on its first frame, even
# with a fresh ``mujoco.Renderer`` and with MuJoCo's module-level
# ``mujoco.egl.EGL_DISPLAY`` reset (``eglTerminate`` in the child hangs too):
# the driver's rasteriser threads live in the parent's screen object, which
# the child inherits without its threads. No context made in such a child can
# work, so ``render()`` there refuses with an error that names the fix (the
# ``spawn``/``forkserver`` start methods), instead of hanging forever.

#: pid of the process in which ctrlgym created a renderer (None: never)
_GL_PID: int | None = None
#: True in a process forked after OpenGL was initialised in an ancestor
_GL_INHERITED = False
#: renderers inherited across fork: never freed (that would call into the
#: broken driver), only kept from the garbage collector
_ORPHANED_RENDERERS: list = []


def _gl_initialised() -> bool:
    """Whether this process or an ancestor it was forked from initialised
    OpenGL (a ctrlgym renderer, or MuJoCo's EGL display made by any other)."""
    egl = sys.modules.get("mujoco.egl")
    return _GL_PID is not None or getattr(egl, "EGL_DISPLAY", None) is not None


def _after_fork_in_child() -> None:
    global _GL_INHERITED
    _GL_INHERITED = _GL_INHERITED or _gl_initialised()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _check_gl_usable(env_name: str) -> None:
    """Raise a clear error where ``mujoco.Renderer`` would hang or fail
    obscurely: a child forked after OpenGL was initialised, or MuJoCo bound
    to GLFW on a headless machine (imported before ctrlgym without
    ``MUJOCO_GL``)."""
    if _GL_INHERITED:
        raise RuntimeError(
            f"{env_name}: cannot render in a process forked (pid {os.getpid()}) after its "
            "parent initialised OpenGL: the driver's state does not survive fork and the "
            "first frame would deadlock. Start the workers with 'spawn' or 'forkserver', "
            "e.g. gym.make_vec(id, n, vectorization_mode='async', "
            "vector_kwargs={'context': 'spawn'}) or SubprocVecEnv(..., start_method='spawn'), "
            "or render in the parent only after the workers have started"
        )
    from mujoco import gl_context  # the backend MuJoCo chose when first imported

    cls = getattr(gl_context, "GLContext", None)
    if cls is not None and cls.__module__.startswith("mujoco.glfw") and not has_display():
        raise RuntimeError(
            f"{env_name}: MuJoCo is bound to GLFW (it needs a display) and there is none: "
            "mujoco was imported before ctrlgym without MUJOCO_GL set, so ctrlgym could not "
            "select headless EGL. Fix: `export MUJOCO_GL=egl` before starting Python, or "
            "import ctrlgym before mujoco"
        )


@dataclasses.dataclass(frozen=True)
class Metric:
    """A metric an env reports per episode: ``series`` is the ``info`` key
    read at every step (vectors by their norm), ``reducer`` one of
    ``final``, ``mean``, ``rms``, ``max``."""

    name: str
    unit: str
    doc: str
    series: str
    reducer: str


#: Options every env has (an env may redeclare one, e.g. its own default).
COMMON_OPTIONS = (
    options.Option("sim_dt", 0.001, "s", options.positive(), "physics step (1 kHz by default)"),
    options.Option(
        "action_dt",
        0.01,
        "s",
        options.positive(),
        f"time an action is held: an integer multiple of sim_dt, at most {MAX_SUBSTEPS} of them",
    ),
    options.Option("episode_seconds", 10.0, "s", options.positive(), "episode length (truncation)"),
    options.Option(
        "max_qvel",
        1e3,
        "rad/s or m/s",
        # below 1 rad/s or m/s a plant at rest but for its first step under
        # gravity counts as diverged (1e300: no speed limit)
        options.real(1.0),
        "a generalised velocity beyond this counts as divergence",
    ),
    options.Option(
        "render_mode",
        None,
        "",
        options.optional(options.choice("human", "rgb_array")),
        "None, 'rgb_array' (headless, EGL) or 'human' (a window)",
    ),
    options.Option("width", 480, "px", options.integer(16, 4096), "rendered image width"),
    options.Option("height", 480, "px", options.integer(16, 4096), "rendered image height"),
    options.Option(
        "obs_noise",
        None,
        "slice units",
        options.optional(options.slice_table("standard deviation", options.MAX_NOISE_STD)),
        "Gaussian noise added to the returned observation, {slice: std} in each slice's "
        "units (e.g. {'q': 0.001}); seeded per episode, clipped to the observation space; "
        "rewards, termination and info use the true state. None: none",
    ),
    options.Option(
        "plant",
        None,
        "-",
        options.optional(options.scale_table()),
        "the simulated plant's physical parameters as scale factors of the nominal ones "
        "(env.plant_nominal), e.g. {'link_masses': 1.2}; the reference policies keep the "
        "nominal model (env.mjcf). None: the nominal plant",
    ),
    options.Option(
        "randomize",
        None,
        "-",
        options.optional(options.range_table()),
        "per-episode scale factors of plant parameters, each entry drawn uniformly in "
        "(low, high) at reset from a child of the env's generator, e.g. {'K': (0.7, 1.3)}; "
        "on top of plant. None: no randomisation",
    ),
    options.Option(
        "action_delay",
        0,
        "steps",
        options.integer(0, 1000),
        "the plant applies the action received this many agent steps earlier (the neutral "
        "action until then); 0: none",
    ),
)


def check_seed(env_id: str, seed):
    """``seed`` as ``reset`` takes it: None, or an integer in [0, 2**64) as a
    Python int (numpy integers too; Gymnasium's seeding refuses them and
    names no env).

    Args:
        env_id: the env id the error message starts with.
        seed: the seed given to ``reset``.

    Returns:
        None, or the seed as a Python int.

    Raises:
        ValueError: naming it, for anything else.
    """
    if seed is None:
        return None
    if not options.is_int(seed) or not 0 <= int(seed) < 2**64:
        raise ValueError(f"{env_id}: seed must be None or an integer in [0, 2**64), got {seed!r}")
    return int(seed)


def dot(x, y) -> float:
    """x . y of two sequences of Python floats, the products added in order
    from 0.0: bit for bit numpy's ``float(x @ y)`` of the float64 vectors at
    the sizes of these envs (numpy adds BLAS's ddot to 0.0; OpenBLAS's ddot
    below 32 entries adds the products in order, without FMA: checked on
    random vectors of 1 to 12 entries). An explicit loop, not ``sum()``,
    which compensates its rounding from Python 3.12 on.

    Args:
        x: a sequence of Python floats.
        y: another, of the same length.

    Returns:
        The dot product, a float.
    """
    s = 0.0
    for a, b in zip(x, y):
        s += a * b
    return s


def real_array(value, name: str) -> np.ndarray:
    """``value`` as a float64 array, if it is an array of real numbers: strings,
    complex, booleans, objects are refused; a Python int beyond int64 is a
    real number. The check of the single envs' actions and of the vector
    envs' action batches.

    Args:
        value: an array-like of numbers.
        name: what the error message calls it.

    Returns:
        A float64 array of ``value``'s shape.

    Raises:
        ValueError: naming it (``name``) if it is not an array of real numbers.
    """
    try:
        raw = np.asarray(value)
        kind = raw.dtype.kind
        if kind == "O" and all(
            isinstance(x, numbers.Real) and not isinstance(x, bool) for x in raw.flat
        ):
            kind = "f"  # e.g. a list holding a Python int too large for int64
        if kind not in "iuf":
            raise TypeError(f"dtype {raw.dtype}")
        return np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} {value!r} is not an array of real numbers ({exc})") from None


_F64 = np.dtype(np.float64)
#: term name -> "reward_<term>" (the info keys of the reward terms)
_REWARD_KEYS: dict[str, str] = {}


class MujocoControlEnv(gym.Env):
    """Template env; see the module docstring for the hooks."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    #: the Gymnasium id, used in every error message
    env_id = "ctrlgym"
    #: the env's own keyword options (merged with :data:`COMMON_OPTIONS`)
    OPTIONS: tuple[options.Option, ...] = ()
    #: keys ``reset(options=...)`` accepts
    RESET_OPTIONS: tuple[str, ...] = ()
    #: the success definition, in words (``info["is_success"]``)
    SUCCESS = ""
    #: the metrics an evaluation reports (beyond return, success, effort)
    METRICS: tuple[Metric, ...] = ()
    #: (info key, axis label) of the error drawn in rollout figures
    ERROR_SERIES: tuple[str, str] = ("", "")
    #: the tracking error e(o) as (observation slice, slice subtracted or None)
    #: pairs of ``obs_slices``: what a learner's error integral integrates
    #: (ctrlgym.baselines.rl.features); () for an env without one
    ERROR_SLICES: tuple[tuple[str, str | None], ...] = ()
    #: unit of the action entries
    ACTION_UNIT = ""
    #: named keyword sets of the env's main variants ("default" is {})
    VARIANTS: dict[str, dict] = {"default": {}}
    #: camera that frames the task
    CAMERA = ""
    #: (action space, its shape, low and high as lists) of ``_check_action``
    _box_cache: tuple = (None,)
    #: (plant dict, its flat vector) of the last ``privileged_plant``
    _plant_vec: tuple = (None, None)

    @classmethod
    def options(cls) -> tuple[options.Option, ...]:
        """Every keyword option of the env, in documentation order."""
        return options.merge(
            cls.OPTIONS, [o for o in COMMON_OPTIONS if o.name not in {p.name for p in cls.OPTIONS}]
        )

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.OPTIONS:
            declared = cls.options()
            cls.__signature__ = options.signature(declared)
            cls.__doc__ = (
                (cls.__doc__ or "").rstrip()
                + "\n\n"
                + textwrap.indent(options.docstring_table(declared), "    ")
                + "\n"
            )

    def __init__(self, **kwargs):
        self.config = options.resolve(self.env_id, self.options(), kwargs)
        cfg = self.config
        self.render_mode = cfg["render_mode"]
        self.width, self.height = cfg["width"], cfg["height"]
        self.max_qvel = cfg["max_qvel"]
        self.episode_seconds = cfg["episode_seconds"]
        self.camera = self.CAMERA
        self._renderer = None
        self._renderer_pid = None
        self._viewer = None
        self.sim_dt = cfg["sim_dt"]  # an env whose sim_dt may be None chooses it in _configure
        self.obs_slices: dict[str, slice] = {}
        xml = self._configure(cfg)
        sim_dt = self.sim_dt
        if sim_dt is None:
            raise RuntimeError(f"{self.env_id}: _configure left sim_dt unset")
        action_dt = cfg["action_dt"]
        self.n_substeps = substeps(sim_dt, action_dt, self.env_id)
        self.sim_dt, self.action_dt = float(sim_dt), float(action_dt)
        self.mjcf = xml  # the nominal model: what the reference policies compile
        self.plant_nominal = self._plant_nominal()
        self._plant_scale = plant.resolve(self.env_id, "plant", cfg["plant"], self.plant_nominal)
        self._randomize = plant.resolve(
            self.env_id, "randomize", cfg["randomize"], self.plant_nominal
        )
        self.plant = plant.scaled(self.plant_nominal, self._plant_scale)
        self._check_plant_ranges(self.plant, "plant", cfg["plant"])
        self._check_randomize_box(cfg["randomize"])
        self.model = (
            self._compile_plant(self.plant)
            if self._plant_scale
            else mujoco.MjModel.from_xml_string(xml)
        )
        if abs(self.model.opt.timestep - self.sim_dt) > 1e-15:
            raise ValueError(
                f"{self.env_id}: the MJCF's timestep "
                f"{self.model.opt.timestep} differs from sim_dt={sim_dt}"
            )
        self.data = mujoco.MjData(self.model)
        # the render modes that work here: "human" only where a window can open
        # (so gymnasium's check_env, which makes every listed mode, passes
        # headless); the class keeps both for gym.make's render_mode check
        modes = [m for m in self.metadata["render_modes"] if m != "human" or has_display()]
        self.metadata = dict(
            self.metadata, render_modes=modes, render_fps=int(round(1.0 / self.action_dt))
        )
        self._max_steps = max(1, int(round(self.episode_seconds / self.action_dt)))
        if self._max_steps > MAX_EPISODE_STEPS:
            raise ValueError(
                f"{self.env_id}: episode_seconds={self.episode_seconds!r} s at action_dt="
                f"{self.action_dt!r} s is {self._max_steps:.3g} steps; at most "
                f"{MAX_EPISODE_STEPS:.0e} (a longer run is several episodes)"
            )
        self._steps = 0
        self._setup()
        self._use_plant(self.plant)
        self._bind()
        self.privileged_slices = self._privileged_layout()
        self.noise = None
        if cfg["obs_noise"] is not None:
            self.noise = sensing.ObservationNoise(
                self.env_id,
                cfg["obs_noise"],
                self.obs_slices,
                self.observation_space.shape[0],
                self._max_steps,
                f"episode_seconds={self.episode_seconds!r} s at action_dt={self.action_dt!r} s",
            )
        self.action_delay = cfg["action_delay"]
        self.delay = (
            sensing.ActionDelay(self.action_delay, self.neutral_action())
            if self.action_delay
            else None
        )
        self._has_episode = False  # step() needs a reset() first

    def _configure(self, config: dict) -> str:
        """Check keyword combinations, set the env's parameters; return the MJCF."""
        raise NotImplementedError

    def _setup(self) -> None:
        """After the model is compiled: spaces, ids, ``obs_slices``, buffers."""
        raise NotImplementedError

    def _reset_state(self, options: dict) -> None:
        """Write the initial state into ``self.data`` (after ``mj_resetData``)
        and bring its derived quantities up to date."""
        raise NotImplementedError

    def _simulate(self, action: np.ndarray) -> None:
        """Run the ``n_substeps`` physics steps of one (clipped) action."""
        raise NotImplementedError

    def _observe(self) -> tuple[np.ndarray, dict]:
        """Observation and ``info`` at the current state."""
        raise NotImplementedError

    def _terminated(self, obs, info) -> bool:
        """Task termination beyond divergence (may add keys to ``info``)."""
        return False

    def _reward_terms(self, obs, info, action) -> dict[str, float]:
        """Reward terms (summed in this order)."""
        raise NotImplementedError

    def _is_success(self, info) -> bool:
        """Success of an episode that ends with this step (``SUCCESS``)."""
        return False

    #: the plant parameters that ``plant`` and ``randomize`` scale: name ->
    #: :class:`ctrlgym.envs.plant.Parameter` (unit, what it is, the range of
    #: the simulated value); their nominal values are ``_plant_nominal()``
    PLANT: dict[str, plant.Parameter] = {}
    #: parameters of ``PLANT`` that ``randomize`` scales by one factor for all
    #: their entries
    PLANT_SHARED: frozenset[str] = frozenset()

    def _plant_nominal(self) -> dict:
        """The nominal value of every parameter of ``PLANT`` (floats or float
        arrays, in the units of ``PLANT``), from the env's keywords."""
        return {}

    def _plant_xml(self, values: dict) -> str:
        """The MJCF of the plant with these parameter values (the builder of
        the nominal MJCF, fed the scaled values)."""
        raise NotImplementedError

    def _check_plant(self, values: dict, model: mujoco.MjModel) -> None:
        """Raise ``ValueError`` naming the values if the simulation cannot
        resolve this plant (``model``: it compiled; e.g. a stiffness too high
        for ``sim_dt``). Each check that couples parameters is declared in
        ``_plant_constraints`` with its direction in every factor."""

    def _plant_constraints(self) -> tuple[plant.Constraint, ...]:
        """The checks of ``_check_plant``, each with the direction in which
        it gets worse in every factor it depends on (what lets the
        construction prove a ``randomize`` box valid at its worst corners)."""
        return ()

    def _check_plant_ranges(self, values: dict, keyword: str, table: dict | None) -> None:
        """The values that ``keyword``'s ``table`` scales, each inside its
        :class:`~ctrlgym.envs.plant.Parameter` range (a ``ValueError`` names
        the keyword's entry and the value)."""
        source = {n: f"{keyword}[{n!r}]={v!r}" for n, v in (table or {}).items()}
        plant.check_ranges(self.env_id, self.PLANT, values, source)

    def _check_randomize_box(self, table: dict | None) -> None:
        """Prove every draw of the ``randomize`` box valid before the first
        reset: each parameter inside its range at both ends of its factor,
        and every check of ``_check_plant`` at its worst corner
        (:func:`ctrlgym.envs.plant.worst_corners`)."""
        if not self._randomize:
            return
        corners = plant.worst_corners(
            self.env_id, self._randomize, self.plant_nominal, self._plant_constraints()
        )
        for extra in corners:
            values = plant.scaled(self.plant_nominal, self._plant_scale, extra)
            self._check_plant_ranges(values, "randomize", table)
            try:
                self._compile_plant(values)
            except ValueError as e:
                corner = {n: float(v[0]) for n, v in extra.items()}
                raise ValueError(
                    f"{self.env_id}: randomize={table!r} can draw a plant that cannot be "
                    f"simulated (the factors {corner}): {str(e).removeprefix(self.env_id + ': ')}"
                ) from None

    def _compile_plant(self, values: dict) -> mujoco.MjModel:
        """The checked, compiled model of the plant ``values``."""
        model = mujoco.MjModel.from_xml_string(self._plant_xml(values))
        self._check_plant(values, model)
        return model

    def _use_plant(self, values: dict) -> None:
        """After ``self.model`` holds the plant ``values``: the constants the
        env keeps outside the model (e.g. the FJR's K for tau_j = -K phi)."""

    def _apply_plant(self, values: dict) -> None:
        """Make ``values`` the simulated plant: checked, compiled, written into
        ``self.model`` in place (:func:`ctrlgym.envs.plant.copy_parameters`)."""
        plant.copy_parameters(self.model, self._compile_plant(values))
        self.plant = values
        self._use_plant(values)

    # --- privileged state -------------------------------------------------

    def _privileged_extra_layout(self) -> tuple[tuple[str, int], ...]:
        """(name, number of entries) of each part of ``_privileged_extra``,
        in order (after ``_setup``: the sizes may depend on the keywords)."""
        return ()

    def _privileged_extra(self) -> np.ndarray:
        """The env's part of ``privileged_state()`` at the current state, 1-D
        float64 (``_privileged_extra_layout``)."""
        return np.zeros(0)

    def _privileged_plant_keys(self) -> list[str]:
        """The parameters of ``PLANT`` this env instance has, in ``PLANT``'s
        order (the quadrotor's ``motor_tau`` only with ``motor_tau`` set)."""
        return [k for k in self.PLANT if k in self.plant_nominal]

    def _privileged_layout(self) -> dict[str, slice]:
        parts = [
            (f"plant_{k}", int(np.size(self.plant_nominal[k])))
            for k in self._privileged_plant_keys()
        ]
        parts += list(self._privileged_extra_layout())
        out, i = {}, 0
        for name, n in parts:
            out[name] = slice(i, i + n)
            i += n
        return out

    def privileged_plant(self) -> np.ndarray:
        """The simulated plant's parameters, ``env.plant[k]`` flattened for
        each key of ``PLANT`` (the plant part of ``privileged_state``; the
        native vector envs share it: one plant per batch). Do not modify."""
        if self._plant_vec[0] is not self.plant:
            parts = [
                np.ravel(np.asarray(self.plant[k], dtype=float))
                for k in self._privileged_plant_keys()
            ]
            self._plant_vec = (self.plant, np.concatenate(parts) if parts else np.zeros(0))
        return self._plant_vec[1]

    def privileged_state(self) -> np.ndarray:
        """What a critic may see that the observation does not: a new 1-D
        float64 array of ``len`` fixed per env instance, its parts named by
        ``privileged_slices`` (name -> slice):

        - ``plant_<name>`` for each parameter of ``PLANT`` the env has, in
          that order: the simulated plant's ``env.plant[name]`` flattened, in
          the units of ``PLANT`` (a ``plant=`` or ``randomize=`` change shows
          here; the plant of the current episode);
        - then the env's own part (``_privileged_extra``), e.g. the
          multirotors' ``external_force`` [N] (Lee's world frame),
          ``disturbance_torque`` [N m] (Lee's body frame) and ``thrust`` [N]
          (the rotors' actual thrusts).

        Read at the current state (after ``reset`` or ``step``); never
        noisy or delayed."""
        return np.concatenate([self.privileged_plant(), self._privileged_extra()])

    # --- what the native batch reads and restores per world -----------------

    @property
    def max_steps(self) -> int:
        """The steps of an episode: ``episode_seconds`` / ``action_dt``, rounded."""
        return self._max_steps

    @property
    def steps(self) -> int:
        """The steps taken in the current episode. The native vector envs
        set it when they step a world through this env."""
        return self._steps

    @steps.setter
    def steps(self, value: int) -> None:
        """Set the steps taken in the current episode (the native vector envs do).

        Args:
            value: the number of steps, an integer.
        """
        self._steps = int(value)

    @property
    def generator(self):
        """The env's random generator, or None before the first seeded
        reset (unlike ``np_random``, reading it does not create one). The
        native vector envs keep one per world and set it here."""
        return self._np_random

    @generator.setter
    def generator(self, rng) -> None:
        """Set the env's random generator (the native vector envs do, per world).

        Args:
            rng: a numpy ``Generator``, or None.

        Raises:
            TypeError: for anything else.
        """
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise TypeError(f"{self.env_id}: generator must be a numpy Generator or None")
        self._np_random = rng

    @property
    def randomizes_plant(self) -> bool:
        """Whether ``randomize`` draws a plant per episode."""
        return bool(self._randomize)

    @property
    def renderer(self):
        """The env's open ``mujoco.Renderer`` (None until the first
        ``render()`` and after ``close()``)."""
        return self._renderer

    def bind_data(self, data: mujoco.MjData) -> None:
        """Simulate on ``data``, another ``MjData`` of this env's model (the
        native vector envs point their template env at each world's).

        Args:
            data: an ``MjData`` of ``env.model``.
        """
        self.data = data
        self._bind()

    def observe(self) -> np.ndarray:
        """The observation of the current ``data`` as ``reset`` and ``step``
        make it, but without sensor noise (``obs_noise``): a new array. For a
        state written into ``env.data`` from outside (then ``mj_forward``),
        e.g. another simulator's state, as ``train.py reproduce crazyflie``
        does."""
        return np.array(self._observe()[0])

    def neutral_action(self) -> np.ndarray:
        """The action that holds the plant at its nominal operating point, in
        the action's units: the centre of the action Box here (zero torque
        on the arms); the quadrotor's is the hover thrust. RL training can
        start its policy there (``initial_action: neutral``)."""
        space = self.action_space
        return 0.5 * (space.low + space.high)

    def _reset_info(self) -> dict:
        """Keys the first ``info`` adds (those a step sets besides ``_observe``)."""
        return {}

    # --- the Gymnasium API ----------------------------------------------------

    def reset(self, *, seed=None, options=None):
        """Start an episode (Gymnasium's ``reset``): a new plant if ``randomize``,
        the env's initial state, new noise if ``obs_noise``, an empty delay
        queue if ``action_delay``.

        Args:
            seed: None (continue the env's generator; one from entropy at the
                first reset), or an integer in [0, 2**64) that reseeds it
                (:func:`check_seed`).
            options: None, or a dict of the env's ``RESET_OPTIONS`` (e.g. the
                arm's ``{"q": q0, "q_dot": q_dot0}``).

        Returns:
            ``(obs, info)``: the first observation and its ``info`` (with
                ``clipped_fraction`` 0, ``diverged`` False and, with ``plant`` or
                ``randomize``, the ``plant_<name>`` values).

        Raises:
            ValueError: for a bad seed, an unknown reset option or a bad value of
                one.
            TypeError: for options that are not a dict.
        """
        super().reset(seed=check_seed(self.env_id, seed))
        if options is not None and not isinstance(options, dict):
            raise TypeError(
                f"{self.env_id}: reset options must be a dict (or None), got {options!r}"
            )
        options = dict(options or {})
        unknown = set(options) - set(self.RESET_OPTIONS)
        if unknown:
            raise ValueError(
                f"{self.env_id}: unknown reset options {sorted(unknown)}; "
                f"known: {', '.join(self.RESET_OPTIONS) or 'none'}"
            )
        # child generators (spawning draws nothing from the env's own stream:
        # the start states and the gusts are those of the env without noise
        # or randomisation); the noise's child first, so that its draws do
        # not depend on whether the plant is randomised
        noise_rng = self.np_random.spawn(1)[0] if self.noise is not None else None
        if self._randomize:
            draw = plant.draw(
                self.np_random.spawn(1)[0], self._randomize, self.plant_nominal, self.PLANT_SHARED
            )
            self._apply_plant(plant.scaled(self.plant_nominal, self._plant_scale, draw))
        mujoco.mj_resetData(self.model, self.data)
        self._steps = 0
        self._reset_state(options)
        obs, info = self._observe()
        info.update(self._reset_info(), clipped_fraction=0.0, diverged=False)
        if self._plant_scale or self._randomize:
            info.update(plant.info_items(self.plant))
        if self.delay is not None:
            self.delay.new_episode(self.neutral_action())
        self._has_episode = True
        if noise_rng is not None:
            self.noise.new_episode(noise_rng)
            obs = self.noise.apply(obs, self._steps, self.observation_space)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        """One agent step (Gymnasium's ``step``): the action checked and clipped to
        the action Box, held over ``n_substeps`` physics steps; a diverged step is
        undone and terminates the episode (the module docstring).

        Args:
            action: the action, an array of the action space's shape in its units
                (``ACTION_UNIT``).

        Returns:
            ``(obs, reward, terminated, truncated, info)``; ``info`` holds the
                env's physical keys, ``reward_<term>`` per reward term,
                ``clipped_fraction``, ``diverged`` and, on the last step of an
                episode, ``is_success``.

        Raises:
            gymnasium.error.ResetNeeded: before the first ``reset``.
            ValueError: for an action of the wrong shape, a non-real dtype or a
                NaN or inf entry.
        """
        if not self._has_episode:  # as Gymnasium's order check, for the unwrapped env too
            raise gym.error.ResetNeeded(f"{self.env_id}: step() before reset(); call reset() first")
        action, clipped = self._check_action(action)
        if self.delay is not None:
            action = self.delay.push(action, self._steps)
        saved = self._save_state()
        self._simulate(action)
        diverged = self._finish_physics(saved)
        obs, info = self._observe()
        terminated = self._terminated(obs, info) or diverged
        terms = self._reward_terms(obs, info, action)
        reward = 0.0
        keys = _REWARD_KEYS
        for k, v in terms.items():
            info[keys.get(k) or keys.setdefault(k, f"reward_{k}")] = v
            reward += v
        info["clipped_fraction"] = clipped
        info["diverged"] = diverged
        if self.render_mode == "human":
            self.render()
        truncated = (not terminated) and self._steps >= self._max_steps
        if terminated or truncated:
            info["is_success"] = (not diverged) and bool(self._is_success(info))
        if self.noise is not None:
            obs = self.noise.apply(obs, self._steps, self.observation_space)
        return obs, float(reward), terminated, truncated, info

    def vector_option(
        self, key, value, n: int, what: str = "numbers", limit: float = math.inf
    ) -> np.ndarray:
        """A reset option of ``n`` finite numbers with ``|x| <= limit`` (the check
        of vector keywords, :func:`ctrlgym.envs.options.vector`).

        Args:
            key: the option's name (in the error message).
            value: the value given.
            n: the number of entries it must have.
            what: what the entries are (in the error message).
            limit: the largest ``|x|`` allowed.

        Returns:
            The ``(n,)`` float array.

        Raises:
            ValueError: naming the option and the value.
        """
        return options.vector(n, what, limit)(self.env_id, f"reset option {key}", value, n)

    # --- actions --------------------------------------------------------

    def _check_action(self, action) -> tuple[np.ndarray, float]:
        """Validate and clip; returns (clipped action, fraction clipped).

        A float64 vector of the right shape (what agents and the policies
        pass) is checked on Python floats, which at a few entries is several
        numpy calls cheaper: strictly inside the box it is finite and
        ``np.clip`` returns it unchanged (a copy); otherwise
        :meth:`_clip_floats`. :meth:`_check_action_array` is the general path
        (the same results)."""
        space = self.action_space
        if type(action) is np.ndarray and action.dtype is _F64 and action.ndim == 1:
            if space is not self._box_cache[0]:
                self._box_cache = (space, space.shape, space.low.tolist(), space.high.tolist())
            _, shape, low, high = self._box_cache
            if action.shape == shape:
                values = action.tolist()
                if all(map(operator.lt, low, values)) and all(map(operator.lt, values, high)):
                    return action.copy(), 0.0
                if not all(map(math.isfinite, values)):
                    raise ValueError(f"{self.env_id}: action must be finite, got {values!r}")
                return self._clip_floats(values, low, high)
        return self._check_action_array(action)

    @staticmethod
    def _clip_floats(values, low, high) -> tuple[np.ndarray, float]:
        """``np.clip`` of finite floats, entry by entry as numpy's clip does it
        (max(x, low) = x if x > low else low, then min(., high) = . if . <
        high else high: the same signed zeros), and the fraction of entries
        changed."""
        out, changed = [], 0
        for x, lo, hi in zip(values, low, high):
            y = x if x > lo else lo
            y = y if y < hi else hi
            out.append(y)
            changed += y != x
        return np.array(out), (changed / len(out) if out else 0.0)

    def _check_action_array(self, action) -> tuple[np.ndarray, float]:
        """The general validation and clipping of any array-like action."""
        space = self.action_space
        a = real_array(action, f"{self.env_id}: action")
        if a.shape != space.shape:
            raise ValueError(
                f"{self.env_id}: action must have shape {space.shape}, got shape "
                f"{a.shape}: {action!r}"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"{self.env_id}: action must be finite, got {a.tolist()!r}")
        clipped = np.clip(a, space.low, space.high)
        frac = float(np.count_nonzero(clipped != a)) / a.size if a.size else 0.0
        return clipped, frac

    # --- divergence -----------------------------------------------------

    #: indices of MuJoCo's instability warnings in ``data.warning.number``
    _UNSTABLE = np.array(
        [
            int(w)
            for w in (
                mujoco.mjtWarning.mjWARN_BADQPOS,
                mujoco.mjtWarning.mjWARN_BADQVEL,
                mujoco.mjtWarning.mjWARN_BADQACC,
                mujoco.mjtWarning.mjWARN_BADCTRL,
            )
        ]
    )

    #: what a step saves and an undo restores, in one ``mj_getState`` call
    _SAVED = int(
        mujoco.mjtState.mjSTATE_TIME
        | mujoco.mjtState.mjSTATE_QPOS
        | mujoco.mjtState.mjSTATE_QVEL
        | mujoco.mjtState.mjSTATE_ACT
        | mujoco.mjtState.mjSTATE_CTRL
        | mujoco.mjtState.mjSTATE_QFRC_APPLIED
        | mujoco.mjtState.mjSTATE_XFRC_APPLIED
    )

    def _warnings(self) -> int:
        """MuJoCo's count of instability warnings (it auto-resets on them);
        ``self._unstable`` is a live view of the counters (:meth:`_bind`)."""
        return sum(self._unstable.tolist())

    def _state_ok(self) -> bool:
        # on Python floats (a few numpy reductions cost more at this size):
        # a finite sum means every entry is finite, then max |qvel| decides;
        # a non-finite sum (NaN, inf, or an overflow of large finite entries)
        # takes the exact numpy check
        qvel, qpos = self._qvel.tolist(), self._qpos.tolist()
        if math.isfinite(sum(qvel) + sum(qpos)):
            fast = max(map(abs, qvel)) if qvel else 0.0
            return fast <= self.max_qvel and not any(self._unstable.tolist())
        d = self.data
        # NaN fails the comparison, so this also catches non-finite velocities
        fast = float(np.abs(d.qvel).max()) if d.qvel.size else 0.0
        return fast <= self.max_qvel and bool(np.isfinite(d.qpos).all()) and self._warnings() == 0

    def _save_state(self) -> np.ndarray:
        """Clear the instability counters; the state and inputs of ``_SAVED``
        (time, qpos, qvel, act, ctrl, qfrc_applied, xfrc_applied) in a buffer
        that every step reuses."""
        self._unstable.fill(0)
        mujoco.mj_getState(self.model, self.data, self._saved, self._SAVED)
        return self._saved

    def _finish_physics(self, saved) -> bool:
        """After an action's substeps: undo a diverged step (back to ``saved``),
        otherwise bring the derived quantities to the final state; count the
        step. Returns whether it diverged."""
        diverged = not self._state_ok()
        if diverged:
            self._restore_state(saved)
        else:
            self._refresh()
        self._steps += 1
        return diverged

    def _refresh(self) -> None:
        """Derived quantities at the current state (for obs, contacts, render)."""
        mujoco.mj_forward(self.model, self.data)

    def _restore_state(self, saved) -> None:
        d = self.data
        mujoco.mj_setState(self.model, d, saved, self._SAVED)
        d.qacc[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(self.model, d)

    # --- rendering ------------------------------------------------------

    def render(self):
        global _GL_PID
        if self.render_mode is None:
            gym.logger.warn(
                f"{self.env_id}: render() called without a render_mode; pass "
                "render_mode='rgb_array' or 'human' to gym.make"
            )
            return None
        if self.render_mode == "rgb_array":
            if self._renderer is not None and self._renderer_pid != os.getpid():
                self._drop_inherited_renderer()
            if self._renderer is None:
                _check_gl_usable(self.env_id)
                self._renderer = mujoco.Renderer(self.model, self.height, self.width)
                self._renderer_pid = _GL_PID = os.getpid()
            self._renderer.update_scene(self.data, camera=self.camera)
            return self._renderer.render()
        if self._viewer is None:
            _require_display(self.env_id)
            from mujoco import viewer as mj_viewer

            self._viewer = mj_viewer.launch_passive(
                self.model, self.data, show_left_ui=False, show_right_ui=False
            )
            self._viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._viewer.cam.fixedcamid = self.model.camera(self.camera).id
        self._viewer.sync()
        return None

    def _drop_inherited_renderer(self) -> None:
        """Forget a renderer this process inherited by fork, without touching
        its GL context (freeing it would call into the parent's driver state)."""
        _ORPHANED_RENDERERS.append(self._renderer)
        self._renderer = None
        self._renderer_pid = None

    def close(self):
        if self._renderer is not None and self._renderer_pid != os.getpid():
            self._drop_inherited_renderer()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # --- pickling -------------------------------------------------------

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_renderer_pid"] = None
        state["_viewer"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind()

    def _bind(self) -> None:
        """Re-create the cached views of ``self.data``: after construction,
        after unpickling (views come back as copies) and whenever ``data`` is
        replaced by another ``MjData`` of the model (the native vector envs
        do). A subclass that caches more extends it (``super()._bind()``)."""
        d = self.data
        self._qpos, self._qvel = d.qpos, d.qvel
        lo, hi = int(self._UNSTABLE.min()), int(self._UNSTABLE.max()) + 1
        if hi - lo != len(self._UNSTABLE):
            raise RuntimeError("ctrlgym: MuJoCo's instability warnings are no longer contiguous")
        self._unstable = d.warning.number[lo:hi]
        self._saved = np.zeros(mujoco.mj_stateSize(self.model, self._SAVED))

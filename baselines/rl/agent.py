"""The learner's action map, and a trained run directory as a policy.

This is the one place where a learner's action becomes an env action.

An RL agent acts in [-1, 1]^k; the env's action is in its own units (τ_null
or τ_m [N·m], rotor thrusts [N]) inside the Box [low, high]. ``ActionMap``
holds the affine map and, in residual mode, the analytic controller whose
action the agent's is added to:

    plain:     u = c + h ⊙ a                          c = (high + low)/2, h = (high - low)/2
    residual:  u = clip(u_ctrl(obs) + s h ⊙ a, low, high)    s = residual_scale

or, for the multirotors, through a learner-side interface (``interface``:
``"wrench"`` collective thrust and body moments, ``"rates"`` collective
thrust and body rates, each also ``"-priority"``, allocated as ``se3``'s
thrusts are, and ``"-yaw-last"``; :mod:`.interfaces`) that ends in the same
thrusts.

``LearnerAction`` applies it inside a training env; ``AgentPolicy`` applies
the same map around a trained model at evaluation time, so an agent and an
analytic controller are evaluated on the very same, unwrapped env;
``load_agent(run_dir, env=None)`` builds that policy from a run directory.
The learner-side observation features of :mod:`.features` (action and
observation history, error integral, privileged state) are applied the same
two ways: ``LearnerFeatures`` around ``LearnerAction`` in training, and
``AgentPolicy`` (whose ``state`` then carries their memories) in evaluation.

``LearnerAction`` is importable by its entry point with JSON keywords, so a
run directory records its training env as a Gymnasium ``EnvSpec``
(``env_spec.json``, :func:`train_env_spec`): ``gym.make(EnvSpec.from_json(text))``
rebuilds the env the model acts on, for SB3's own ``PPO.load`` +
``VecNormalize.load`` + ``evaluate_policy``. ``gym.make`` imports and calls
the entry points such a file names, so :func:`read_env_spec` and
:func:`load_agent` accept by default only the entry points a registered env
id is registered with and ctrlgym's own wrappers (:func:`check_env_spec`);
``trust=True`` lifts that for a run directory one trusts.

Why not ``gymnasium.wrappers.RescaleAction`` for the plain map: it computes
u = (a - b) / g with g = 2 / (high - low), which rounds differently from
c + h a (35 % of uniform actions on the quadrotor's box differ in the last
bit), so agents trained before would no longer act bit-identically; it also
does not clip a to [-1, 1]. The residual map is no rescale at all.

Importing this module loads neither torch nor SB3 (loading an agent does).
"""

from __future__ import annotations

import dataclasses
import json
import numbers
import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec

from ... import controllers
from ...envs.registration import MOVED_ENTRY_POINTS
from . import config as C
from .features import FeatureMap, FeatureSpec, LearnerFeatures
from .interfaces import INTERFACES, check_interface, interface_map
from .rundir import ENV_SPEC, model_files, read_record, read_text, run_path

#: the wrappers of a training env that are part of the agent (applied by AgentPolicy)
AGENT_WRAPPERS = ("LearnerAction", "LearnerFeatures")

#: the only wrapper entry points a run's ``env_spec.json`` may name without
#: ``trust=True``: ctrlgym's own agent wrappers, the only ones a run records
TRUSTED_WRAPPERS = (
    "ctrlgym.baselines.rl.agent:LearnerAction",
    "ctrlgym.baselines.rl.features:LearnerFeatures",
)


class UntrustedEnvSpec(ValueError):
    """A run's env description names code that ctrlgym does not vouch for.

    ``refused``: ``[(field, value, reason), ...]``, e.g. ``("entry_point",
    "os:system", "...")``; ``path``: the file it was read from.
    """

    def __init__(self, path, refused: list[tuple[str, object, str]]):
        self.path = str(path)
        self.refused = list(refused)
        items = "; ".join(f"{field} {value!r} ({why})" for field, value, why in self.refused)
        super().__init__(
            f"{self.path}: refused {items}. Nothing was imported from it; building the env "
            "would import and call what it names. If you trust this run directory, pass "
            "trust=True (load_agent(run_dir, trust=True), read_env_spec(run_dir, trust=True)); "
            "or give load_agent the env (env=gym.make(ENV_ID, ...)), then it builds none "
            "from the run"
        )


class ActionMap:
    """[-1, 1]^k -> env action, optionally residual on an analytic controller."""

    def __init__(
        self,
        env,
        residual: str | None = None,
        residual_scale: float = 0.2,
        residual_gains: dict | None = None,
        bounds=None,
        interface: str = "direct",
    ):
        """``bounds=(low, high)``: the map of a trained agent, as recorded at
        training time (its env may have had other action bounds than ``env``);
        default: ``env``'s action Box. ``interface``: ``"direct"`` (the
        affine map above), ``"wrench"``, ``"rates"``, their ``"-priority"``
        and ``"-yaw-last"`` forms, ``"wrench6"``, ``"rates6"`` (multirotors)
        or ``"pd-target"`` (the flexible-joint arm); plain mode only
        (:mod:`.interfaces`)."""
        space = env.unwrapped.action_space
        if (
            not isinstance(space, gym.spaces.Box)
            or not np.all(np.isfinite(space.low))
            or not np.all(np.isfinite(space.high))
        ):
            raise ValueError(f"the learner needs a bounded Box action space, got {space}")
        if bounds is None:
            bounds = (space.low, space.high)
        low, high = _bounds_pair(bounds, space.shape)
        self.low, self.high = low.reshape(space.shape), high.reshape(space.shape)
        self.center = 0.5 * (self.high + self.low)
        self.half = 0.5 * (self.high - self.low)
        self.residual = residual
        self.residual_scale = float(residual_scale)
        self.controller = None
        self.interface = check_interface(interface)
        #: the interface's map (None: ``direct``): ``n_actions``, ``env_action(obs, a)``
        #: and ``learner_action(u)``
        self.interface_map = None
        if interface != "direct":
            if residual is not None:
                raise ValueError(
                    f"action_interface={interface!r} is for plain agents; a residual agent "
                    f"(on {residual!r}) corrects the controller's action directly"
                )
            self.interface_map = interface_map(env, interface, self.low, self.high)
        if residual is not None:
            self.controller = controllers.make(residual, env, **dict(residual_gains or {}))

    def __call__(self, obs, a, ctrl_state=None, episode_start=None):
        """(env action, new controller state) for observation(s) ``obs`` and
        learner action(s) ``a`` in [-1, 1] (clipped there first)."""
        a = np.clip(np.asarray(a, dtype=float), -1.0, 1.0)
        if self.interface_map is not None:
            return self.interface_map.env_action(obs, a), None
        if self.controller is None:
            return self.center + self.half * a, None
        u, ctrl_state = self.controller.predict(
            obs, state=ctrl_state, episode_start=episode_start, deterministic=True
        )
        return np.clip(u + self.residual_scale * self.half * a, self.low, self.high), ctrl_state

    @property
    def n_actions(self) -> int:
        """The size of the learner's action: the env's, or the interface's."""
        m = self.interface_map
        return m.n_actions if m is not None else self.low.shape[0]

    def learner_action(self, u) -> np.ndarray:
        """The plain learner action (unclipped) whose env action is ``u`` (at
        rest for ``rates``): the inverse of the map, for ``initial_action``.

        Args:
            u: env action(s) ``(n,)`` or ``(k, n)`` in the env's units (``[N m]``
                or rotor thrusts ``[N]``).

        Returns:
            The learner action(s), ``(n_actions,)`` or ``(k, n_actions)``, not
                clipped to [-1, 1].
        """
        if self.interface_map is not None:
            return self.interface_map.learner_action(u)
        return (np.asarray(u, dtype=float) - self.center) / self.half


def _bounds_pair(bounds, shape) -> tuple[np.ndarray, np.ndarray]:
    """``bounds`` as two float arrays (low, high) of ``shape``'s size, or a
    ``ValueError`` naming the shapes."""
    try:
        low, high = (np.asarray(b, dtype=float) for b in bounds)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"bounds must be a pair (low, high) of arrays, got {bounds!r} ({exc})"
        ) from None
    size = int(np.prod(shape))
    if low.size != size or high.size != size:
        raise ValueError(
            f"bounds (low, high) must each have the action shape {tuple(shape)}, got shapes "
            f"{low.shape} and {high.shape}"
        )
    return low, high


class LearnerAction(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The training env of an agent: action space [-1, 1]^k through ``ActionMap``.

    Observations, rewards and ``info`` are the env's own. Its keywords are
    recorded (``RecordConstructorArgs``), so ``env.spec`` of a wrapped env lists
    it in ``additional_wrappers`` and ``gym.make(spec)`` rebuilds it.
    """

    def __init__(
        self,
        env,
        residual: str | None = None,
        residual_scale: float = 0.2,
        residual_gains: dict | None = None,
        interface: str = "direct",
    ):
        gym.utils.RecordConstructorArgs.__init__(
            self,
            residual=residual,
            residual_scale=float(residual_scale),
            residual_gains=dict(residual_gains or {}),
            interface=interface,
        )
        gym.Wrapper.__init__(self, env)
        self.map = ActionMap(env, residual, residual_scale, residual_gains, interface=interface)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.map.n_actions,), dtype=np.float32)
        self._obs = None
        self._ctrl_state = None
        self._start = True

    def reset(self, **kwargs):
        """Reset the env and the residual controller's state.

        Args:
            **kwargs: ``seed``, ``options``: passed to the env's ``reset``.

        Returns:
            ``(obs, info)`` of the env.
        """
        obs, info = self.env.reset(**kwargs)
        self._obs, self._ctrl_state, self._start = obs, None, True
        return obs, info

    def step(self, action):
        """One env step with the learner's action mapped to the env's.

        Args:
            action: the learner's action in [-1, 1]^k (clipped there).

        Returns:
            ``(obs, reward, terminated, truncated, info)`` of the env.
        """
        u, self._ctrl_state = self.map(self._obs, action, self._ctrl_state, np.array([self._start]))
        self._start = False
        obs, reward, terminated, truncated, info = self.env.step(u)
        self._obs = obs
        return obs, reward, terminated, truncated, info


class AgentPolicy:
    """A trained SB3 (or SBX) model behind ctrlgym's ``predict`` protocol.

    ``obs`` (env units) -> the learner's observation features (``features``,
    :mod:`.features`; none by default) -> observation normalisation with the
    saved ``VecNormalize`` statistics (frozen) -> ``model.predict`` -> the
    ``ActionMap`` of training -> env action, clipped to the evaluation env's
    Box (``env_bounds``). ``state`` is the residual controller's state (None
    without one); with features, the tuple (controller state, feature
    memories, last learner action), all per row.
    """

    def __init__(
        self,
        model,
        action_map: ActionMap,
        obs_normalizer=None,
        name: str = "agent",
        env_bounds=None,
        features: FeatureMap | None = None,
    ):
        self.model = model
        self.map = action_map
        self.env_low, self.env_high = (
            env_bounds if env_bounds is not None else (action_map.low, action_map.high)
        )
        # the saved VecNormalize itself: its normalize_obs is SB3's (frozen on load)
        self.normalizer = obs_normalizer
        self.name = name
        self.features = features
        self.env = None  # load_agent: the env it was built for

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """ctrlgym's ``predict`` protocol for the trained agent (class docstring).

        Args:
            observation: one observation ``(obs_dim,)`` or a batch
                ``(n_envs, obs_dim)``, in env units.
            state: None (episode start), or the state this method returned: the
                residual controller's state, or with features the tuple
                (controller state, feature memories, last learner action). The
                feature memories are advanced in place.
            episode_start: one bool per observation; None: all true when ``state``
                is None, else all false.
            deterministic: passed to ``model.predict``.

        Returns:
            ``(action, state)``: the env action(s), clipped to the evaluation
                env's Box, and the new state.
        """
        obs = np.asarray(observation, dtype=float)
        n = 1 if obs.ndim == 1 else obs.shape[0]
        if episode_start is None:
            episode_start = np.full(n, state is None, dtype=bool)
        episode_start = np.asarray(episode_start, dtype=bool).reshape(n)
        ctrl_state, x = state, obs
        if self.features is not None:
            ctrl_state, memory, last = state if state is not None else (None, None, None)
            if memory is None:
                memory = self.features.initial_state(n)
                last = np.zeros((n, self.model.action_space.shape[0]))
            x = self.features.observe(memory, obs.reshape(n, -1), episode_start, last)
            x = x.astype(self.model.observation_space.dtype, copy=False)
            if obs.ndim == 1:
                x = x[0]
        if self.normalizer is not None:
            x = self.normalizer.normalize_obs(x)
        a, _ = self.model.predict(x, deterministic=deterministic)
        u, ctrl_state = self.map(obs, a, ctrl_state, episode_start)
        if self.features is not None:
            last = np.clip(np.asarray(a, dtype=np.float64).reshape(n, -1), -1.0, 1.0)
            ctrl_state = (ctrl_state, memory, last)
        return np.clip(u, self.env_low, self.env_high), ctrl_state


def learner_env(
    env,
    residual=None,
    residual_scale=0.2,
    residual_gains=None,
    interface="direct",
    features: dict | None = None,
):
    """One env as the learner sees it: ``LearnerAction`` (the action map), then
    ``LearnerFeatures`` when ``features`` (:class:`~.features.FeatureSpec`
    keywords) turns any on.

    Args:
        env: the Gymnasium env.
        residual: None, or the analytic controller the agent corrects.
        residual_scale: the residual's scale s (fraction of the action
            half-range).
        residual_gains: the residual controller's gains, or None.
        interface: the action interface (:data:`~.interfaces.INTERFACES`).
        features: :class:`~.features.FeatureSpec` keywords, or None (none).

    Returns:
        The wrapped env.
    """
    env = LearnerAction(env, residual, residual_scale, residual_gains, interface)
    spec = FeatureSpec(**(features or {}))
    return LearnerFeatures(env, **spec.kwargs()) if spec.any else env


def train_env_spec(
    env_id: str,
    env_kwargs: dict,
    residual,
    residual_scale,
    residual_gains,
    interface="direct",
    features: dict | None = None,
):
    """The ``EnvSpec`` of one training env of a run: ``env_id`` with the
    training ``env_kwargs``, wrapped in ``LearnerAction`` (the action map) and,
    with ``features``, ``LearnerFeatures``.

    The training envs' ``Monitor`` (logging only; it rounds episode returns
    to 1e-6) and the ``VecNormalize`` around them (``vecnormalize.pkl``) are
    not part of it. Raises ``ValueError`` if a keyword is not JSON-serialisable.

    Args:
        env_id: the registered env id.
        env_kwargs: the training env's keywords.
        residual: None, or the residual controller's name.
        residual_scale: the residual's scale s.
        residual_gains: the residual controller's gains, or None.
        interface: the action interface.
        features: :class:`~.features.FeatureSpec` keywords, or None.

    Returns:
        The ``EnvSpec`` (entry point as a ``module:qualname`` string).

    Raises:
        ValueError: if a keyword is not JSON-serialisable, or the env is
            registered with a callable that has no importable name.
    """
    env = learner_env(
        gym.make(env_id, **env_kwargs),
        residual,
        residual_scale,
        residual_gains,
        interface,
        features,
    )
    try:
        spec = env.spec
    finally:
        env.close()
    entry = spec.entry_point
    if callable(entry):  # an env registered with its class: name it by its import path
        path = _entry_name(entry)
        if "<" in path:  # a lambda or a local class: no importable name
            raise ValueError(
                f"{env_id} is registered with the callable {entry!r}, which an EnvSpec "
                "cannot name; register it with a 'module:Class' string"
            )
        spec = dataclasses.replace(spec, entry_point=path)
    spec.to_json()  # fails early on keywords JSON cannot hold
    return spec


def _entry_name(entry):
    """An entry point as ``env_spec.json`` records it: a string as it is, a
    callable by its import path ``module:qualname``."""
    if callable(entry):
        return f"{entry.__module__}:{entry.__qualname__}"
    return entry


def _untrusted_env_id(env_id) -> str | None:
    """Why ``env_id`` is not one whose registered entry points are trusted
    (None if it is): it must be registered with Gymnasium in this process
    (ctrlgym's envs, Gymnasium's, a plugin's that is imported)."""
    if not isinstance(env_id, str) or env_id not in gym.registry:
        return f"the env id {env_id!r} is not registered with Gymnasium in this process"
    return None


def check_env_spec(spec: EnvSpec, path: str | Path = ENV_SPEC) -> None:
    """Raise ``UntrustedEnvSpec`` (a ``ValueError``) naming ``path``, the
    fields and their entry points, unless every entry point of ``spec`` is
    one ctrlgym vouches for; imports nothing. Accepted:

    - ``entry_point``: exactly the entry point that ``spec.id``, an env id
      registered with Gymnasium in this process, is registered with (a
      callable one by its
      ``module:qualname``), or the one it had before the envs moved into one
      folder per plant (``MOVED_ENTRY_POINTS`` of
      :mod:`ctrlgym.envs.registration` maps it to the registered one);
    - ``vector_entry_point``: None, or exactly that id's registered one (or
      its old one, likewise);
    - ``additional_wrappers[i].entry_point``: one of ``TRUSTED_WRAPPERS``
      (``LearnerAction``, ``LearnerFeatures``: the wrappers a run records).

    Keywords are not checked here: they go to these constructors, which
    validate their own; ``max_episode_steps``, ``order_enforce`` and
    ``disable_env_checker`` name no code.

    Args:
        spec: the ``EnvSpec`` read from a run directory.
        path: the file it was read from, for the message.

    Raises:
        UntrustedEnvSpec: naming every refused field and its entry point.
    """
    refused = []
    why = _untrusted_env_id(spec.id)
    for field in ("entry_point", "vector_entry_point"):
        value = getattr(spec, field)
        if field == "vector_entry_point" and value is None:
            continue  # imports nothing
        if why is not None:
            refused.append((field, value, why))
            continue
        own = _entry_name(getattr(gym.registry[spec.id], field))
        if MOVED_ENTRY_POINTS.get(value, value) != own:
            refused.append((field, value, f"{spec.id} is registered with {own!r}"))
    for i, w in enumerate(spec.additional_wrappers):
        if w.entry_point not in TRUSTED_WRAPPERS:
            refused.append(
                (
                    f"additional_wrappers[{i}].entry_point",
                    w.entry_point,
                    f"not one of ctrlgym's wrappers {list(TRUSTED_WRAPPERS)}",
                )
            )
    if refused:
        raise UntrustedEnvSpec(path, refused)


def read_env_spec(run_dir: str | Path, trust: bool = False) -> EnvSpec | None:
    """The training env's ``EnvSpec`` of a run (None for runs made before it was saved).

    The file is JSON: parsing it imports nothing, but ``gym.make`` of the
    spec imports and calls its entry points. Unless ``trust=True``, they are
    checked first (:func:`check_env_spec`: a registered env's
    own entry points and ctrlgym's agent wrappers only), and anything else
    raises ``UntrustedEnvSpec`` naming the file, the field and the entry
    point. Raises ``ConfigError`` naming the file if it is not an ``EnvSpec``
    (also: not UTF-8, a directory).

    An entry point recorded before the envs moved into one folder per plant
    (a key of ``MOVED_ENTRY_POINTS``) is returned as its present one, so that
    ``gym.make`` of the spec builds the same env.

    Args:
        run_dir: the run directory.
        trust: skip the entry-point check (a run directory one trusts).

    Returns:
        The ``EnvSpec``, or None without ``env_spec.json``.

    Raises:
        UntrustedEnvSpec: for an entry point ctrlgym does not vouch for.
        ConfigError: if the file is not an ``EnvSpec``.
    """
    path = run_path(run_dir) / ENV_SPEC
    if not path.exists():
        return None
    text = read_text(path)
    try:
        spec = EnvSpec.from_json(text)
    except (
        json.JSONDecodeError,
        TypeError,
        KeyError,
        ValueError,
        AttributeError,
        gym.error.Error,
    ) as exc:
        raise C.ConfigError(f"{path} is not a Gymnasium EnvSpec ({exc})") from None
    if not trust:
        check_env_spec(spec, path)
    return _moved(spec)


def _moved(spec: EnvSpec) -> EnvSpec:
    """``spec`` with an old entry point or vector entry point (a key of
    ``MOVED_ENTRY_POINTS``) replaced by its present one."""
    moved = {
        field: MOVED_ENTRY_POINTS[value]
        for field in ("entry_point", "vector_entry_point")
        if isinstance(value := getattr(spec, field), str) and value in MOVED_ENTRY_POINTS
    }
    return dataclasses.replace(spec, **moved) if moved else spec


def _plain_env(run_dir: Path, record: dict, trust: bool = False):
    """The env an agent of ``run_dir`` acts on, without the agent's own
    wrappers (the action map and the features, which the policy applies): the
    saved spec's env (training keywords), else ``env_id`` with the record's
    ``env_kwargs``. Unless ``trust``, the spec's entry points are checked
    (:func:`read_env_spec`), and without a spec the record's ``env_id`` must
    be a registered env (``gym.make`` would import the module of
    a ``module:ID`` id)."""
    spec = read_env_spec(run_dir, trust=trust)
    if spec is None:
        env_id = record["env_id"]
        why = None if trust else _untrusted_env_id(env_id)
        if why is not None:
            raise UntrustedEnvSpec(run_dir / "config.yaml", [("env_id", env_id, why)])
        kwargs = record["hyperparams"].get("env_kwargs", {})
        return _make(run_dir / "config.yaml", "env_id and hyperparams.env_kwargs", env_id, kwargs)
    if spec.id != record["env_id"]:
        raise ValueError(
            f"{run_dir / ENV_SPEC} describes {spec.id!r}, but the run was trained on "
            f"{record['env_id']!r} (config.yaml)"
        )
    spec.additional_wrappers = tuple(
        w for w in spec.additional_wrappers if w.entry_point.split(":")[-1] not in AGENT_WRAPPERS
    )
    return _make(run_dir / ENV_SPEC, "id and kwargs", spec, {})


def _make(path: Path, fields: str, env_id, kwargs: dict):
    """``gym.make(env_id, **kwargs)``; an env that refuses what ``path``
    records (``fields``) is a ``ConfigError`` naming the file."""
    try:
        return gym.make(env_id, **kwargs)
    except (ValueError, TypeError, gym.error.Error) as exc:
        if isinstance(exc, UntrustedEnvSpec):
            raise
        raise C.ConfigError(
            f"{path}: the env its {fields} describe cannot be built ({type(exc).__name__}: {exc})"
        ) from None


def _field(path: Path, name: str, must: str, value) -> C.ConfigError:
    return C.ConfigError(f"{path}: field {name} must be {must}, got {value!r}")


def check_agent_record(path: Path, record: dict) -> None:
    """Raise ``ConfigError`` naming ``path`` and the field unless ``record``
    (a :func:`~.rundir.read_record` result) holds what :func:`load_agent`
    needs, each of the type and range training writes: ``algo`` one of
    :data:`~.config.ALGOS`; ``residual`` null or a controller's name;
    ``hyperparams`` a mapping with ``residual_scale`` in (0, 1] and the
    mapping ``residual_gains``, and optionally ``action_interface``,
    ``env_kwargs`` and the features' keys (:class:`~.features.FeatureSpec`);
    ``action_bounds``, if present, two equally long lists of finite numbers
    [low, high] with low <= high (their length is checked against the env's
    action shape by :func:`load_agent`).

    Args:
        path: the record's file (``config.yaml``), for the messages.
        record: the run record.

    Raises:
        ConfigError: naming ``path`` and the first bad field.
    """
    if record["algo"] not in C.ALGOS:
        raise _field(path, "algo", f"one of {sorted(C.ALGOS)}", record["algo"])
    if "hyperparams" not in record:
        raise C.ConfigError(f"{path}: no field hyperparams (the run's resolved hyperparameters)")
    if "residual" not in record:
        raise C.ConfigError(f"{path}: no field residual (null, or the residual controller)")
    residual = record["residual"]
    if residual is not None and (not isinstance(residual, str) or not residual):
        raise _field(path, "residual", "null or a controller's name", residual)
    cfg = record["hyperparams"]
    for key in ("residual_scale", "residual_gains"):
        if key not in cfg:
            raise C.ConfigError(f"{path}: no field hyperparams.{key}")
    rs = cfg["residual_scale"]
    if isinstance(rs, bool) or not isinstance(rs, numbers.Real) or not 0 < rs <= 1:
        raise _field(path, "hyperparams.residual_scale", "a number in (0, 1]", rs)
    for key in ("residual_gains", "env_kwargs"):
        v = cfg.get(key, {})
        if not isinstance(v, dict) or not all(isinstance(k, str) for k in v):
            raise _field(path, f"hyperparams.{key}", "a mapping of names", v)
    interface = cfg.get("action_interface", "direct")
    if interface not in INTERFACES:
        raise _field(path, "hyperparams.action_interface", f"one of {INTERFACES}", interface)
    for key in ("action_history", "obs_history"):
        if key in cfg:
            C.nonneg_int(f"{path}: field hyperparams.{key}", cfg[key], C.MAX_HISTORY)
    for key in ("error_integral", "asymmetric_critic"):
        if key in cfg and not isinstance(cfg[key], bool):
            raise _field(path, f"hyperparams.{key}", "true or false", cfg[key])
    if "integral_limit" in cfg:
        lim, (lo, hi) = cfg["integral_limit"], C.INTEGRAL_LIMIT_RANGE
        if isinstance(lim, bool) or not isinstance(lim, numbers.Real) or not lo <= lim <= hi:
            raise _field(path, "hyperparams.integral_limit", f"a number in [{lo:g}, {hi:g}]", lim)
    bounds = record.get("action_bounds")
    if bounds is not None:
        must = "[low, high]: two equally long lists of finite numbers, low <= high"
        try:
            arr = np.asarray(bounds, dtype=float)
        except (TypeError, ValueError):
            raise _field(path, "action_bounds", must, bounds) from None
        if (
            arr.ndim != 2
            or arr.shape[0] != 2
            or not np.all(np.isfinite(arr))
            or not np.all(arr[0] <= arr[1])
        ):
            raise _field(path, "action_bounds", must, bounds)


def _check_bounds(path: Path, record: dict, space) -> None:
    """``action_bounds`` (if recorded) must fit ``space``, the env's action Box."""
    bounds = record.get("action_bounds")
    if bounds is None or not isinstance(space, gym.spaces.Box):
        return  # ActionMap refuses a space that is no Box
    shape, expected = np.shape(bounds), (2, int(np.prod(space.shape)))
    if shape != expected:
        raise C.ConfigError(
            f"{path}: field action_bounds has shape {shape}, but the env's actions "
            f"{space.shape} need {expected} ([low, high])"
        )


def load_agent(
    run_dir: str | Path, env=None, device: str = "cpu", trust: bool = False
) -> AgentPolicy:
    """The agent of ``run_dir`` as a ``predict`` policy acting on the plain ``env``.

    Uses ``model.zip`` (or the newest checkpoint if the run never finished)
    and the saved normalisation statistics with training off. Without
    ``env``, the env of training is built from the run's ``env_spec.json``
    (without the action map, which the policy applies); it is the policy's
    ``env`` attribute.

    Building that env imports and calls the entry points ``env_spec.json``
    names. Unless ``trust=True``, they are checked before anything is
    imported from them: the env's must be those a registered env id is
    registered with, the wrappers' ctrlgym's own (``LearnerAction``,
    ``LearnerFeatures``); anything else (e.g. ``"os:system"``) raises
    ``UntrustedEnvSpec``, a ``ValueError`` naming the file, the field and the
    entry point. With ``env`` given the file is not read. ``trust`` concerns
    ``env_spec.json`` only: ``model.zip`` and ``vecnormalize.pkl`` are pickles,
    which can run code when loaded, so load only run directories you trust.

    A damaged run directory is one ``ConfigError`` (a ``ValueError``) naming
    the file and the field or the failure, before anything is built from the
    bad part: ``config.yaml`` not UTF-8, not YAML, with a Python tag (read
    with ``yaml.safe_load``: refused, never constructed), or missing or
    mistyping a field the agent needs (:func:`check_agent_record`;
    ``action_bounds`` not of the env's action shape); ``env_spec.json`` not
    UTF-8 or no ``EnvSpec``; a directory in the place of a file; a model or
    statistics file that does not load. ``run_dir`` that is no path is a
    ``TypeError`` naming it.

    Args:
        run_dir: the run directory (or a shipped agent's directory).
        env: the env to act on (wrapped or not); None: built from the run.
        device: the torch device of the model (``"cpu"``, ``"cuda"``, ...).
        trust: accept any entry point of ``env_spec.json``.

    Returns:
        The ``AgentPolicy`` (its ``env``: the env it was built for).

    Raises:
        ConfigError: for a damaged run directory (above).
        UntrustedEnvSpec: for an entry point ctrlgym does not vouch for.
        ValueError: if the env is not the one the run trained on, or its
            observation or action shape does not fit the agent.
        TypeError: if ``run_dir`` is no path.
    """
    run_dir = run_path(run_dir)
    record = read_record(run_dir)
    record_path = run_dir / "config.yaml"
    check_agent_record(record_path, record)
    if env is None:
        env = _plain_env(run_dir, record, trust=trust)
    env_id = getattr(env.unwrapped, "env_id", None) or (env.spec.id if env.spec else None)
    if env_id != record["env_id"]:
        raise ValueError(f"{run_dir} was trained on {record['env_id']}, not {env_id}")
    space = env.unwrapped.action_space
    _check_bounds(record_path, record, space)
    cfg = record["hyperparams"]
    try:
        amap = ActionMap(
            env,
            record["residual"],
            cfg["residual_scale"],
            cfg["residual_gains"],
            bounds=record.get("action_bounds"),
            interface=cfg.get("action_interface", "direct"),  # runs before it: direct
        )
    except (ValueError, TypeError) as exc:
        raise C.ConfigError(
            f"{record_path}: the agent's action map (residual, hyperparams.residual_scale, "
            f"residual_gains, action_interface, action_bounds) does not fit this env: {exc}"
        ) from None
    model_path, norm_path = model_files(run_dir)
    algo_cls = C.algo_class(record["algo"])
    try:
        model = algo_cls.load(model_path, device=device)
    except Exception as exc:  # any failure to read the file: it is no model of this algo
        raise C.ConfigError(
            f"{model_path}: cannot load it as a {record['algo']} model ({_why(exc)})"
        ) from None
    if model.action_space.shape != (amap.n_actions,):
        raise ValueError(
            f"{model_path}: the agent acts with shape {model.action_space.shape}, but its "
            f"action map ({record_path}) takes ({amap.n_actions},)"
        )
    spec = FeatureSpec.from_config(cfg)
    features = None
    if spec.any:
        try:
            features = FeatureMap(env, spec, model.action_space.shape[0])
        except (ValueError, TypeError) as exc:
            raise C.ConfigError(
                f"{record_path}: the agent's features (hyperparams.action_history, "
                f"obs_history, error_integral, integral_limit, asymmetric_critic) do not fit "
                f"this env: {exc}"
            ) from None
    expected = (features.dim,) if features is not None else env.observation_space.shape
    if model.observation_space.shape != expected:
        raise ValueError(
            f"{run_dir}: the agent observes shape {model.observation_space.shape}, "
            f"this env (with the agent's features) gives {expected} (other env keywords?)"
        )
    normalizer = None
    if norm_path.exists():
        normalizer = _load_normalizer(norm_path, model.observation_space.shape)
    policy = AgentPolicy(
        model,
        amap,
        normalizer,
        name=f"sb3:{run_dir}",
        env_bounds=(space.low.astype(float), space.high.astype(float)),
        features=features,
    )
    policy.env = env
    return policy


def _why(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _load_normalizer(path: Path, obs_shape):
    """The frozen ``VecNormalize`` statistics saved at ``path`` for an agent
    observing ``obs_shape``; a file that is none is a ``ConfigError`` naming it.

    Like ``model.zip`` it is a pickle, trusted input: loading one can run
    code, so load only run directories you trust (see :func:`load_agent`)."""
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        with open(path, "rb") as fh:
            # VecNormalize.load is this pickle.load plus set_venv(venv); a policy
            # has no venv, and normalize_obs (SB3's, in AgentPolicy) needs none
            normalizer = pickle.load(fh)
    except Exception as exc:  # a pickle can fail in any way: it is not the statistics
        raise C.ConfigError(
            f"{path}: not a saved VecNormalize (the observation normalisation statistics): "
            f"{_why(exc)}"
        ) from None
    if not isinstance(normalizer, VecNormalize):
        raise C.ConfigError(
            f"{path}: not a saved VecNormalize (the observation normalisation statistics), "
            f"but a {type(normalizer).__module__}.{type(normalizer).__qualname__}"
        )
    shape = getattr(getattr(normalizer, "observation_space", None), "shape", None)
    if shape != obs_shape:
        raise C.ConfigError(
            f"{path}: normalises observations of shape {shape}, the agent observes {obs_shape}"
        )
    normalizer.training = False
    normalizer.norm_reward = False
    return normalizer

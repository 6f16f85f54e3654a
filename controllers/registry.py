"""Name -> policy registry: ``ctrlgym.controllers.make(name, env, **gains)``."""

from __future__ import annotations

import dataclasses
import sys

import gymnasium as gym

from ..envs.registration import ARM_ID, FJR_ID, HEXA_ID, QUAD_ID
from .base import ModelBasedPolicy, ZeroPolicy, make_gains
from .fjr_model_based import CascadeTorque, RigidComputedTorque, SingularPerturbation
from .fjr_pd import InertiaShaping, LinkPD, MotorPD, OnlineGravityPD
from .fully_actuated import FullyActuatedSE3, FullyActuatedSE3Integral
from .geometric import SE3, SE3Integral, SE3Simple
from .hierarchical import Hierarchical
from .nullspace import Gradient, JointDamping, NullspacePI

#: env id -> {policy name -> class}
POLICIES: dict[str, dict[str, type]] = {}
#: env id -> name of its default analytic policy
DEFAULT_POLICY: dict[str, str] = {}


def register(env_id: str, *policy_classes, default: str | None = None) -> None:
    """Make ``policy_classes`` (subclasses of :class:`~ctrlgym.controllers.base.Policy`,
    each with a unique ``name``) available for ``env_id``; ``default`` names
    the env's default analytic policy. Any env registered with Gymnasium can
    get reference policies this way; the evaluation, soak and RL tools then
    find them by the env id.

    Args:
        env_id: the Gymnasium env id.
        *policy_classes: the policy classes (a class with the name of one
            already registered replaces it).
        default: the name of the env's default policy, or None (unchanged).

    Raises:
        ValueError: if ``default`` is not a policy registered for ``env_id``.
    """
    table = POLICIES.setdefault(env_id, {})
    for cls in policy_classes:
        table[cls.name] = cls
    if default is not None:
        if default not in table:
            raise ValueError(
                f"default policy {default!r} is not registered for {env_id}; known: {sorted(table)}"
            )
        DEFAULT_POLICY[env_id] = default


register(
    ARM_ID, ZeroPolicy, JointDamping, NullspacePI, Gradient, Hierarchical, default="joint-damping"
)
register(
    FJR_ID,
    ZeroPolicy,
    LinkPD,
    MotorPD,
    InertiaShaping,
    OnlineGravityPD,
    SingularPerturbation,
    CascadeTorque,
    RigidComputedTorque,
    default="motor-pd",
)
register(QUAD_ID, ZeroPolicy, SE3, SE3Simple, SE3Integral, default="se3")
register(
    HEXA_ID,
    ZeroPolicy,
    FullyActuatedSE3,
    FullyActuatedSE3Integral,
    SE3,
    SE3Simple,
    default="fully-actuated-se3",
)


def _is_sb3_vec_env(env) -> bool:
    """An SB3 ``VecEnv`` (checked without importing SB3: an instance exists
    only if SB3 was imported)."""
    vec_env = sys.modules.get("stable_baselines3.common.vec_env")
    return vec_env is not None and isinstance(env, vec_env.VecEnv)


def resolve_env(env) -> gym.Env:
    """The single Gymnasium env a policy is built for, from what ``make`` accepts:

    - a Gymnasium env, wrapped or not: itself;
    - an env id string: ``gym.make(env)`` with its default keywords;
    - an SB3 ``VecEnv`` (``DummyVecEnv``, ``SubprocVecEnv``, wrapped in
      ``VecNormalize`` & co.) or a Gymnasium ``VectorEnv``: its first
      sub-env's unwrapped env (for the subprocess kinds, which have no local
      env, a copy of it fetched from the worker, pickled); for ctrlgym's native
      vector envs, their single env (``single_env``).

    Anything else raises ``ValueError`` naming the type.

    Args:
        env: a Gymnasium env, an env id, an SB3 ``VecEnv`` or a Gymnasium
            ``VectorEnv``.

    Returns:
        A single Gymnasium env.

    Raises:
        ValueError: for an unknown env id, an unsupported type, or a vector
            env whose sub-env cannot be fetched or is not a Gymnasium env.
    """
    if isinstance(env, str):
        if env not in gym.registry:
            raise ValueError(f"unknown env id {env!r}; ctrlgym's: {sorted(POLICIES)}")
        return gym.make(env)
    if isinstance(env, gym.Env):
        return env
    if _is_sb3_vec_env(env) or isinstance(env, gym.vector.VectorEnv):
        base = env.unwrapped if isinstance(env, gym.vector.VectorEnv) else env
        native = getattr(base, "single_env", None)  # ctrlgym's native vector envs
        if isinstance(native, gym.Env):
            return native
        local = getattr(base, "envs", None)  # DummyVecEnv, SyncVectorEnv
        if local:
            return local[0].unwrapped
        try:
            if _is_sb3_vec_env(env):
                first = env.get_attr("unwrapped", indices=[0])[0]
            else:
                first = base.get_attr("unwrapped")[0]
        except Exception as exc:  # any failure of the worker round trip
            raise ValueError(
                f"cannot get a sub-env of {type(env).__name__} to build a policy for "
                f"({type(exc).__name__}: {exc}); pass the env id or a single env instead, "
                "e.g. controllers.make(name, 'ctrlgym/...', **gains)"
            ) from exc
        if not isinstance(first, gym.Env):
            raise ValueError(
                f"the sub-envs of {type(env).__name__} are {type(first).__name__}, not "
                "Gymnasium envs; pass the env id or a single env instead"
            )
        return first
    raise ValueError(
        f"controllers.make: env must be a Gymnasium env, an env id string, an SB3 VecEnv "
        f"or a Gymnasium VectorEnv, got {type(env).__module__}.{type(env).__qualname__}"
    )


def _env_id(env) -> str:
    base = env.unwrapped
    return getattr(base, "env_id", None) or (env.spec.id if env.spec else type(base).__name__)


def names(env_id: str) -> list[str]:
    """Names of the policies available for ``env_id``.

    Args:
        env_id: the env id.

    Returns:
        The policy names, in registration order.

    Raises:
        ValueError: if no policy is registered for ``env_id``.
    """
    if env_id not in POLICIES:
        raise ValueError(f"no analytic policies for env {env_id!r}; known envs: {sorted(POLICIES)}")
    return list(POLICIES[env_id])


def default_name(env_id: str) -> str:
    """Name of the default analytic policy of ``env_id``.

    Args:
        env_id: the env id.

    Returns:
        The policy name.

    Raises:
        ValueError: if ``env_id`` has no registered policies or no default.
    """
    names(env_id)
    if env_id not in DEFAULT_POLICY:
        raise ValueError(f"env {env_id!r} has no default analytic policy; known: {names(env_id)}")
    return DEFAULT_POLICY[env_id]


def gain_table(env_id: str) -> dict[str, list[tuple[str, object, str, str]]]:
    """policy -> [(gain, default, unit, doc)], for listings and docs.

    Args:
        env_id: the env id (unknown: an empty table).

    Returns:
        Policy name -> one ``(gain, default, unit, doc)`` per gain (empty for
            a gain-free policy).
    """
    out = {}
    for name, cls in POLICIES.get(env_id, {}).items():
        rows = []
        if cls.Gains is not None:
            for f in dataclasses.fields(cls.Gains):
                rows.append(
                    (f.name, f.default, f.metadata.get("unit", ""), f.metadata.get("doc", ""))
                )
        out[name] = rows
    return out


def make(name: str, env, perturb=None, **gains):
    """Build policy ``name`` for ``env``: a Gymnasium env (wrapped or not), an
    env id string, an SB3 ``VecEnv`` or a Gymnasium ``VectorEnv`` (the
    policy is built for its first sub-env and acts on the batched
    observations of all of them); see :func:`resolve_env`.

    ``gains`` are the fields of the policy's frozen ``Gains`` dataclass
    (units in :func:`gain_table`); ``perturb`` scales fields of a model-based
    policy's nominal model, e.g. ``{"body_mass": 1.1}``.

    Args:
        name: the policy's name (:func:`names`).
        env: the env, env id or vector env (:func:`resolve_env`).
        perturb: None, or MjModel field name -> positive scale (model-based
            policies only).
        **gains: the policy's gains.

    Returns:
        The policy (a :class:`~ctrlgym.controllers.base.Policy`).

    Raises:
        ValueError: for an env without policies, an unknown policy name, an
            unknown or invalid gain, or ``perturb`` of a policy with no model
            or of a field that is not a float field of MjModel.
    """
    env = resolve_env(env)
    env_id = _env_id(env)
    table = POLICIES.get(env_id)
    if table is None:
        raise ValueError(f"no analytic policies for env {env_id!r}; known envs: {sorted(POLICIES)}")
    if name not in table:
        raise ValueError(f"unknown policy {name!r} for {env_id}; known: {sorted(table)}")
    cls = table[name]
    g = make_gains(cls, name, gains)
    if perturb is not None:
        if not issubclass(cls, ModelBasedPolicy):
            raise ValueError(f"policy {name!r} has no model to perturb")
        return cls(env, g, perturb=perturb)
    return cls(env, g)

"""Gymnasium registration of the ctrlgym environments.

This module is the one place that spells the env ids. Entry points are
strings, so registering imports neither MuJoCo nor the env modules. Episode
length is each env's own keyword (``episode_seconds``), so no
``max_episode_steps`` is set here. Each id also has a native vector env
(Gymnasium's ``vector_entry_point``: the ``*_batch`` module beside the env's,
on :mod:`ctrlgym.envs.vector.base`), which ``gym.make_vec(ID, N)`` uses
unless ``vectorization_mode="sync"`` or ``"async"`` is asked for.

The env modules once lived directly in ``ctrlgym.envs`` (and the batches in
``ctrlgym.envs.vector``); run directories written then record those entry
points in their ``env_spec.json``. :data:`MOVED_ENTRY_POINTS` maps each of
them to its present one, which is what loading such a run uses.
"""

from __future__ import annotations

import importlib

import gymnasium

ARM_ID = "ctrlgym/RedundantArm-v0"
FJR_ID = "ctrlgym/FlexibleJointArm-v0"
QUAD_ID = "ctrlgym/Quadrotor-v0"
HEXA_ID = "ctrlgym/Hexarotor-v0"

#: env id -> entry point
ENV_IDS: dict[str, str] = {
    ARM_ID: "ctrlgym.envs.arm.redundant_arm:RedundantArmEnv",
    FJR_ID: "ctrlgym.envs.fjr.flexible_joint:FlexibleJointArmEnv",
    QUAD_ID: "ctrlgym.envs.multirotor.quadrotor:QuadrotorEnv",
    HEXA_ID: "ctrlgym.envs.multirotor.hexarotor:HexarotorEnv",
}


#: env id -> entry point of its native vector env
VECTOR_ENTRY_POINTS: dict[str, str] = {
    ARM_ID: "ctrlgym.envs.arm.redundant_arm_batch:RedundantArmVectorEnv",
    FJR_ID: "ctrlgym.envs.fjr.flexible_joint_batch:FlexibleJointArmVectorEnv",
    QUAD_ID: "ctrlgym.envs.multirotor.quadrotor_batch:QuadrotorVectorEnv",
    HEXA_ID: "ctrlgym.envs.multirotor.hexarotor_batch:HexarotorVectorEnv",
}

#: entry point before the envs moved into one folder per plant -> its
#: present one (``ENV_IDS``, ``VECTOR_ENTRY_POINTS``): the old strings are in
#: the ``env_spec.json`` of the run directories written before (e.g.
#: ``results/agents/``), which load through this table
MOVED_ENTRY_POINTS: dict[str, str] = {
    "ctrlgym.envs.redundant_arm:RedundantArmEnv": ENV_IDS[ARM_ID],
    "ctrlgym.envs.flexible_joint:FlexibleJointArmEnv": ENV_IDS[FJR_ID],
    "ctrlgym.envs.quadrotor:QuadrotorEnv": ENV_IDS[QUAD_ID],
    "ctrlgym.envs.hexarotor:HexarotorEnv": ENV_IDS[HEXA_ID],
    "ctrlgym.envs.vector.redundant_arm:RedundantArmVectorEnv": VECTOR_ENTRY_POINTS[ARM_ID],
    "ctrlgym.envs.vector.flexible_joint:FlexibleJointArmVectorEnv": VECTOR_ENTRY_POINTS[FJR_ID],
    "ctrlgym.envs.vector.quadrotor:QuadrotorVectorEnv": VECTOR_ENTRY_POINTS[QUAD_ID],
    "ctrlgym.envs.vector.hexarotor:HexarotorVectorEnv": VECTOR_ENTRY_POINTS[HEXA_ID],
}


def register_envs() -> None:
    """Register every ctrlgym env with Gymnasium (idempotent)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=entry_point,
                vector_entry_point=VECTOR_ENTRY_POINTS[env_id],
            )


def env_class(env_id: str):
    """The env class registered under ``env_id`` (ctrlgym's or any other
    registered env built on :class:`ctrlgym.envs.base.MujocoControlEnv`).

    Args:
        env_id: a registered env id.

    Returns:
        The class (or the callable entry point).

    Raises:
        ValueError: for an id that is not registered.
    """
    if env_id not in gymnasium.registry:
        raise ValueError(f"unknown env {env_id!r}; registered ctrlgym envs: {list(ENV_IDS)}")
    entry = gymnasium.registry[env_id].entry_point
    if callable(entry):
        return entry
    module, _, attr = entry.partition(":")
    import importlib

    return getattr(importlib.import_module(module), attr)


def import_gym_packages(modules) -> list[str]:
    """Import ``modules`` (the commands' ``--gym-packages``: modules that
    register envs of their own on import).

    Args:
        modules: module names (None: none).

    Returns:
        The env ids they registered, in registration order.

    Raises:
        ValueError: naming a module that cannot be imported.
    """
    before = set(gymnasium.registry)
    for name in modules or []:
        try:
            importlib.import_module(name)
        except (ImportError, ValueError, TypeError) as exc:
            # ValueError: '' (empty module name) or a relative name ('.x')
            raise ValueError(f"--gym-packages: cannot import {name!r}: {exc}") from None
    return [k for k in gymnasium.registry if k not in before]

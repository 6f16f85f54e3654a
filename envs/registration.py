"""Gymnasium registration of the ctrlgym environments.

This module is the one place that spells the env ids. Entry points are
strings, so registering imports neither MuJoCo nor the env modules. Episode
length is each env's own keyword (``episode_seconds``), so no
``max_episode_steps`` is set here. Each id also has a native vector env
(Gymnasium's ``vector_entry_point``, :mod:`ctrlgym.envs.vector`), which
``gym.make_vec(ID, N)`` uses unless ``vectorization_mode="sync"`` or
``"async"`` is asked for.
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
    ARM_ID: "ctrlgym.envs.redundant_arm:RedundantArmEnv",
    FJR_ID: "ctrlgym.envs.flexible_joint:FlexibleJointArmEnv",
    QUAD_ID: "ctrlgym.envs.quadrotor:QuadrotorEnv",
    HEXA_ID: "ctrlgym.envs.hexarotor:HexarotorEnv",
}


#: env id -> entry point of its native vector env
VECTOR_ENTRY_POINTS: dict[str, str] = {
    ARM_ID: "ctrlgym.envs.vector.redundant_arm:RedundantArmVectorEnv",
    FJR_ID: "ctrlgym.envs.vector.flexible_joint:FlexibleJointArmVectorEnv",
    QUAD_ID: "ctrlgym.envs.vector.quadrotor:QuadrotorVectorEnv",
    HEXA_ID: "ctrlgym.envs.vector.hexarotor:HexarotorVectorEnv",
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
    registered env built on :class:`ctrlgym.envs.base.MujocoControlEnv`)."""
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
    register envs of their own on import); returns the env ids they
    registered. ``ValueError`` names a module that cannot be imported."""
    before = set(gymnasium.registry)
    for name in modules or []:
        try:
            importlib.import_module(name)
        except (ImportError, ValueError, TypeError) as exc:
            # ValueError: '' (empty module name) or a relative name ('.x')
            raise ValueError(f"--gym-packages: cannot import {name!r}: {exc}") from None
    return [k for k in gymnasium.registry if k not in before]

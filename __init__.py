"""ctrlgym: Gymnasium/MuJoCo environments for classic robot-control problems.

``import ctrlgym`` registers the environments with Gymnasium:

- ``ctrlgym/RedundantArm-v0``: planar redundant arm, action = null-space
  torque tau_null [N m] on top of a built-in task-space inverse-dynamics
  controller;
- ``ctrlgym/FlexibleJointArm-v0``: arm with elastic joints, action = motor
  torque tau_m [N m];
- ``ctrlgym/Quadrotor-v0``: quadrotor on SE(3), action = the four rotor
  thrusts [N];
- ``ctrlgym/Hexarotor-v0``: fully actuated hexarotor, action = the six
  rotor thrusts [N].

Subpackages: ``ctrlgym.envs`` (environments and rigid-body helpers),
``ctrlgym.controllers`` (analytic reference policies), ``ctrlgym.baselines``
(evaluation, reproductions, benchmarks, the ``train.py`` commands).
"""

import os as _os

# This file is the package ``ctrlgym`` only when installed under that name
# (pip install -e .). pytest also imports it, as the package of the repository
# folder, when it collects tests/; under any other name it does nothing, so
# no second copy of the envs is ever loaded or registered.
if __name__ == "ctrlgym":
    # Headless rendering: MuJoCo picks its OpenGL backend when it is first
    # imported. Without a display, EGL (GPU-less, via Mesa) is the one that
    # works; an explicit MUJOCO_GL from the user always wins.
    # MuJoCo reads MUJOCO_GL once, when it is imported: if it already was
    # (without MUJOCO_GL), it is bound to GLFW and setting the variable now
    # changes nothing; render() then raises an error naming this cause and
    # the fix (ctrlgym.envs.base._check_gl_usable) instead of MuJoCo's
    # obscure FatalError.
    if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
        _os.environ["MUJOCO_GL"] = "egl"

    from .envs.registration import ENV_IDS, register_envs

    register_envs()

    __version__ = "0.1.0"
    __all__ = ["ENV_IDS", "register_envs", "load_agent", "__version__"]

    def __getattr__(name):  # ctrlgym.load_agent, imported on first use: import ctrlgym stays light
        if name == "load_agent":
            from .baselines.rl.agent import load_agent

            return load_agent
        raise AttributeError(f"module 'ctrlgym' has no attribute {name!r}")

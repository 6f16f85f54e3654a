"""ctrlgym.envs: the environments and the rigid-body helpers they share.

Import as ``ctrlgym.envs`` (after ``pip install -e .``). Importing this folder
under its bare name (``import envs`` from the repository root) is refused: it
would load a second copy of the package and register the environments twice.
"""

if __name__ != "ctrlgym.envs":
    raise ImportError(
        f"'{__name__}' is the folder of the package 'ctrlgym.envs': "
        "use 'import ctrlgym.envs' (install with 'pip install -e .')"
    )


def __getattr__(name: str):
    # Lazy: ``import ctrlgym`` registers the envs without importing MuJoCo.
    if name == "RedundantArmEnv":
        from .arm.redundant_arm import RedundantArmEnv

        return RedundantArmEnv
    if name == "FlexibleJointArmEnv":
        from .fjr.flexible_joint import FlexibleJointArmEnv

        return FlexibleJointArmEnv
    if name == "QuadrotorEnv":
        from .multirotor.quadrotor import QuadrotorEnv

        return QuadrotorEnv
    if name == "HexarotorEnv":
        from .multirotor.hexarotor import HexarotorEnv

        return HexarotorEnv
    raise AttributeError(f"module 'ctrlgym.envs' has no attribute {name!r}")


__all__ = ["RedundantArmEnv", "FlexibleJointArmEnv", "QuadrotorEnv", "HexarotorEnv"]

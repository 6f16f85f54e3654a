"""The shared base of the native vector envs (:mod:`.base`): N MuJoCo worlds
of one model stepped in one C call. Each plant's batch (Gymnasium's
``vector_entry_point`` of its env id) is the ``*_batch`` module beside its
env: :mod:`ctrlgym.envs.arm.redundant_arm_batch`,
:mod:`ctrlgym.envs.fjr.flexible_joint_batch`,
:mod:`ctrlgym.envs.multirotor.quadrotor_batch` and
:mod:`ctrlgym.envs.multirotor.hexarotor_batch`."""

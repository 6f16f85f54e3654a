"""ctrlgym.envs.fjr: the flexible-joint arm (``ctrlgym/FlexibleJointArm-v0``).

The env (:mod:`.flexible_joint`, with its regulation and tracking references),
its native batch (:mod:`.flexible_joint_batch`) and its MJCF builder
(:mod:`.model`, on ``assets/flexible_joint_arm.xml``).
"""

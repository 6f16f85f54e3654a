"""ctrlgym.envs.arm: the redundant planar arm (``ctrlgym/RedundantArm-v0``).

The env (:mod:`.redundant_arm`), its native batch (:mod:`.redundant_arm_batch`),
its MJCF builder (:mod:`.model`, on ``assets/planar_arm.xml``), and the
arm's rigid-body and control helpers: the dynamics readers and null-space
quantities (:mod:`.dynamics`), the task-space controller (:mod:`.task_space`),
prioritised task stacks (:mod:`.hierarchy`), joint limits (:mod:`.joint_limits`)
and torque saturation (:mod:`.saturation`).
"""

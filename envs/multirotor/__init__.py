"""ctrlgym.envs.multirotor: the multirotors (``ctrlgym/Quadrotor-v0``,
``ctrlgym/Hexarotor-v0``).

The envs (:mod:`.quadrotor`; :mod:`.hexarotor` on the quadrotor's class), their
native batches (:mod:`.quadrotor_batch`, :mod:`.hexarotor_batch`), the vehicle
model (:mod:`.model`: parameters, allocation and wrench matrices, frames; the
MJCF template ``assets/quadrotor.xml``), and the references: position
(:mod:`.quad_reference`), minimum-snap (:mod:`.minsnap`) and attitude
(:mod:`.attitude_reference`).
"""

"""Reproductions of classic control experiments, through the envs and the
registered policies (``python train.py reproduce
arm|fjr|quad|hierarchy|crazyflie|hexarotor``).

- :mod:`.arm`: the 2-link null-space damping experiment (Figs. 1-6);
- :mod:`.hierarchy`: a prioritised 3-task stack on a 4-link arm;
- :mod:`.fjr`: the flexible-joint claims, as figures; its scenarios are
  :mod:`.fjr_pd` (regulation) and :mod:`.fjr_tracking` (tracking);
- :mod:`.quad`: Lee, Leok & McClamroch 2010's two cases and a minimum-snap
  flight.
- :mod:`.hexarotor`: a fully actuated hexarotor's tilted hover (beside the
  quadrotor, which hovers level) and its position tracking under a level and
  a swaying attitude reference.

Each experiment is about one env (the hexarotor's also flies the quadrotor
for comparison) and imports its id or class; every episode
runs through :func:`ctrlgym.baselines.rollout.rollout`. The theory is in
``docs/theory.md``.
"""

"""The ``hierarchical`` reference policy for ``ctrlgym/RedundantArm-v0``
(docs/theory.md §2.6-2.7, (39)-(48); Khatib 1987, Sentis & Khatib 2005).

Lower-priority tasks 2..r below the env's built-in task(s). With the env's
own task(s) as tasks 1..p (the single built-in task of the plain env, i.e.
the end-effector x or xy with the env's target and PD gains; or the env's
whole ``task_stack``) and this policy's tasks appended as p+1..r, the
policy computes, from the observation and its own nominal model, the
prioritised inverse dynamics of :mod:`ctrlgym.envs.arm.hierarchy`
(docs/theory.md (43)-(44))

    tau_i = J_{i|p}^T F_i = N_{i-1}^T J_i^T F_i,
    F_i   = Lambda_{i|p} (u_i - J_dot,i q_dot + J_i M^-1 (h - sum_{k<i} tau_k)),

with N_{i-1} the dynamically consistent projector of the augmented Jacobian
of tasks 1..i-1 and u_i the PD law of task i, and returns

    tau_null = sum_{i>p} tau_i.

Each tau_i (i > p) lies in the range of N_p^T, so the env's projector leaves
it unchanged (N_p^T tau_null = tau_null, tested) and the total torque is
exactly the stack's tau = sum_i tau_i (46): strict priority (the env's tasks are
never disturbed, whatever these gains), and each lower task follows its PD
law in its null-space-restricted coordinates. The torque is held over the
env's ``action_dt`` (zero-order hold), so on the default 10 ms action step
the lower tasks follow their law only approximately; ``action_dt = 0.001``
is the 1 kHz loop. Strict priority does not depend on that.

Conflicts and algorithmic singularities: where a lower task asks for motion
the higher tasks fix, Phi_i = J_{i|p} M^-1 J_{i|p}^T loses rank; its
eigenvalues below ``sigma_min`` are damped ((48): g(s) = s / sigma_min^2, so the
force stays below |rhs| / sigma_min and vanishes with s) and those below the
rank tolerance dropped (see :mod:`ctrlgym.envs.arm.hierarchy`): the lower task
settles with a bounded error at the nearest compatible configuration and
nothing blows up.

Gains: ``task_stack`` None means one posture task (J = I) towards the env's
``posture`` with ``kp``, ``kd``; otherwise a sequence of task dicts in the
format of :func:`ctrlgym.envs.arm.hierarchy.parse_stack` (``kp``/``kd`` are then
only the defaults of entries without them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..envs.arm import dynamics, hierarchy
from .base import ModelBasedPolicy, gain, positive, validate_gains


def _stack_spec(v):
    ok = v is None or (
        isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)
    )
    return ok, "None or a non-empty sequence of task dicts"


@dataclass(frozen=True)
class HierarchicalGains:
    task_stack: object = gain(
        None,
        "-",
        "lower-priority tasks as plain data (None: one posture task towards the env's posture)",
        _stack_spec,
    )
    kp: float = gain(25.0, "1/s^2", "stiffness of the default posture task", positive)
    kd: float = gain(10.0, "1/s", "damping of the default posture task", positive)
    sigma_min: float = gain(
        hierarchy.SIGMA_MIN, "1/kg", "eigenvalue of Phi_i below which it is damped", positive
    )

    def __post_init__(self):
        validate_gains(self)


def env_tasks(env) -> tuple:
    """The env's own task(s), as task dataclasses (priority order).

    Args:
        env: a ``ctrlgym/RedundantArm-v0`` env (wrapped or not).

    Returns:
        The env's ``task_stack``, or one ``hierarchy.PositionTask`` of the end
            effector (axes ``"x"`` or ``"xy"``, the env's target and PD gains).
    """
    base = env.unwrapped
    if getattr(base, "task_stack", None) is not None:
        return tuple(base.task_stack)
    n = base.n
    axes = "x" if base.task == "x" else "xy"
    target = tuple(float(v) for v in base.target[: len(axes)])
    return (
        hierarchy.PositionTask(
            f"link{n}",
            float(base.link_lengths[-1]),
            axes,
            target,
            float(base.gains.kp),
            float(base.gains.kd),
        ),
    )


class Hierarchical(ModelBasedPolicy):
    """Lower-priority tasks through tau_null (module docstring)."""

    name = "hierarchical"
    Gains = HierarchicalGains

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, gains if gains is not None else HierarchicalGains(), perturb)
        base = env.unwrapped
        g = self.gains
        self.higher = env_tasks(env)
        if g.task_stack is None:
            spec = [{"kind": "posture", "target": tuple(base.posture), "kp": g.kp, "kd": g.kd}]
        else:
            spec = [
                dict({"kp": g.kp, "kd": g.kd} if d.get("kind") == "posture" else {}, **d)
                for d in g.task_stack
            ]
        self.lower = hierarchy.parse_stack(
            spec, base.link_lengths, base.posture, "hierarchical: task_stack"
        )
        self.tasks = self.higher + self.lower

    def torques(self, q, q_dot) -> dict:
        """The full prioritised solution at (q, q_dot) on the nominal model.

        Args:
            q: joint positions ``(n,)`` [rad].
            q_dot: joint velocities ``(n,)`` [rad/s].

        Returns:
            The dict of ``hierarchy.stack_torque`` (``tau``,
                ``taus`` per task [N m], ``forces``, ...), for the env's tasks then
                this policy's.
        """
        dynamics.set_state(self.model, self.data, q, q_dot)
        return hierarchy.stack_torque(
            self.model, self.data, self.tasks, sigma_min=self.gains.sigma_min
        )

    def _act(self, obs, state):
        s = self.obs_slices
        q, q_dot = obs[:, s["q"]], obs[:, s["q_dot"]]
        p = len(self.higher)
        out = np.zeros((obs.shape[0], self.model.nv))
        for i in range(obs.shape[0]):
            r = self.torques(q[i], q_dot[i])
            out[i] = np.sum(r["taus"][p:], axis=0)
        return out, state

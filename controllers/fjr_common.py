"""Shared base of the flexible-joint policies: observation fields and the
nominal model's reduced-model terms (M(q), C q_dot + g, g(q), B, K)."""

from __future__ import annotations

import numpy as np

from ..envs.fjr import model as fjr_model
from .base import ModelBasedPolicy


class FJRPolicy(ModelBasedPolicy):
    """A policy for ``ctrlgym/FlexibleJointArm-v0`` with a nominal model.

    ``self.B`` and ``self.K`` are read from the nominal model (so ``perturb``
    of ``dof_armature`` / ``jnt_stiffness`` changes what the controller
    believes); ``self.n`` is the number of joints.
    """

    def __init__(self, env, gains=None, perturb=None):
        super().__init__(env, gains, perturb)
        self.n = self.model.nv // 2
        self.B = fjr_model.motor_inertia(self.model)
        self.K = fjr_model.joint_stiffness(self.model)

    def fields(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """An observation row ``(obs_dim,)`` or batch ``(k, obs_dim)`` split
        into its named fields (views, ``(n,)`` or ``(k, n)`` each).

        Args:
            obs: an observation row ``(obs_dim,)`` or batch ``(k, obs_dim)``.

        Returns:
            Field name -> view of ``obs`` (``(n,)`` or ``(k, n)``).
        """
        return {k: obs[..., s] for k, s in self.obs_slices.items()}

    def link_terms(self, q, q_dot):
        """(M(q), C(q, q_dot) q_dot + g(q)) of the nominal link side.

        Args:
            q: link positions ``(n,)`` [rad].
            q_dot: link velocities ``(n,)`` [rad/s].

        Returns:
            ``(M, h)``: M(q) ``(n, n)`` [kg m^2] and h = C q_dot + g ``(n,)``
                [N m] (docs/theory.md (53)).
        """
        return fjr_model.link_terms(self.model, self.data, q, q_dot)

    def gravity(self, q) -> np.ndarray:
        """g(q) [N m] of the nominal link side.

        Args:
            q: link positions ``(n,)`` [rad].

        Returns:
            g(q) ``(n,)`` [N m].
        """
        return fjr_model.link_gravity(self.model, self.data, q)

    def gravity_jacobian(self, q, step: float = 1e-6) -> np.ndarray:
        """dg/dq(q) [N m/rad] of the nominal link side, by central differences
        (error ~1e-12 relative at the default step).

        Args:
            q: link positions ``(n,)`` [rad].
            step: the difference step [rad].

        Returns:
            The Jacobian ``(n, n)``: column j is dg/dq_j.
        """
        return fjr_model.gravity_jacobian(self.model, self.data, q, step)

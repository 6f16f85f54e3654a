"""Asymmetric actor-critic policies: the critic sees privileged state, the actor does not.

With ``asymmetric_critic: true`` the learner's observation ends in the env's
privileged state (:mod:`.features`: the plant's parameters, the disturbance,
the rotor states; entries ``actor_dim`` onwards). A critic that sees them
can value a state under the disturbance actually acting, which a policy
must infer from history (Pinto et al., "Asymmetric Actor Critic for
Image-Based Robot Learning", RSS 2018; Eschmann, Albani & Loianno 2024).

The actor reads the same observation vector with the privileged entries
multiplied by zero (:class:`ActorMask`), so its first layer receives exactly
0 there, its output does not depend on them (bit for bit: the zeros add
nothing) and its gradient never flows into them; the critic reads the whole
vector. The policies are SB3's (and SBX's) with only that change, so
``PPO.load`` / ``TD3.load`` / ``SAC.load`` (and SBX's) load them like any
other, given ctrlgym importable:

- SB3 (torch): :class:`AsymmetricActorCriticPolicy` (PPO),
  :class:`AsymmetricSACPolicy`, :class:`AsymmetricTD3Policy`;
- SBX (JAX): :func:`sbx_policy` builds the subclass of SBX's policy of an
  algorithm whose actor module is wrapped in :class:`MaskedActor`.

``policy_class(algo)`` picks the one of an algorithm.
"""

from __future__ import annotations

import numpy as np


def _mask(n: int, actor_dim: int) -> np.ndarray:
    if not 0 < actor_dim <= n:
        raise ValueError(f"actor_dim must be in (0, {n}], got {actor_dim}")
    m = np.zeros(n, dtype=np.float32)
    m[:actor_dim] = 1.0
    return m


# --------------------------------------------------------------------------- SB3 (torch)


def _torch_classes():
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    class ActorMask(BaseFeaturesExtractor):
        """Flatten, then zero the entries from ``actor_dim`` on (the privileged ones)."""

        def __init__(self, observation_space, actor_dim: int):
            n = int(np.prod(observation_space.shape))
            super().__init__(observation_space, n)
            self.register_buffer("mask", torch.as_tensor(_mask(n, actor_dim)))

        def forward(self, observations):
            return torch.flatten(observations, start_dim=1) * self.mask

    class AsymmetricActorCriticPolicy(ActorCriticPolicy):
        """PPO's policy with the actor's features masked (module docstring);
        the value net reads everything (separate feature extractors)."""

        def __init__(self, *args, actor_dim: int, **kwargs):
            kwargs["share_features_extractor"] = False
            self.actor_dim = int(actor_dim)
            super().__init__(*args, **kwargs)
            # the masking extractor has no parameters: the optimizer built by
            # the parent over self.parameters() is unchanged
            self.pi_features_extractor = ActorMask(self.observation_space, self.actor_dim)
            self.features_extractor = self.pi_features_extractor

        def _get_constructor_parameters(self):
            return dict(super()._get_constructor_parameters(), actor_dim=self.actor_dim)

    class _OffPolicyMixin:
        def make_actor(self, features_extractor=None):
            return super().make_actor(ActorMask(self.observation_space, self.actor_dim))

        def _get_constructor_parameters(self):
            return dict(super()._get_constructor_parameters(), actor_dim=self.actor_dim)

    class AsymmetricSACPolicy(_OffPolicyMixin, SACPolicy):
        """SAC's policy with the actor's features masked (module docstring)."""

        def __init__(self, *args, actor_dim: int, **kwargs):
            self.actor_dim = int(actor_dim)
            kwargs["share_features_extractor"] = False
            super().__init__(*args, **kwargs)

    class AsymmetricTD3Policy(_OffPolicyMixin, TD3Policy):
        """TD3's policy with the actor's (and its target's) features masked."""

        def __init__(self, *args, actor_dim: int, **kwargs):
            self.actor_dim = int(actor_dim)
            kwargs["share_features_extractor"] = False
            super().__init__(*args, **kwargs)

    return ActorMask, AsymmetricActorCriticPolicy, AsymmetricSACPolicy, AsymmetricTD3Policy


def __getattr__(name):
    # the torch classes are built on first use, so that importing this module
    # (e.g. for the SBX policies) loads no torch; SB3's load finds them here
    torch_names = (
        "ActorMask",
        "AsymmetricActorCriticPolicy",
        "AsymmetricSACPolicy",
        "AsymmetricTD3Policy",
    )
    if name in torch_names:
        classes = dict(zip(torch_names, _torch_classes()))
        globals().update(classes)
        return classes[name]
    if name == "MaskedActor":
        return _masked_actor_class()
    if name in _SBX_NAMES:
        cls = sbx_policy(_SBX_NAMES[name])
        globals()[name] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --------------------------------------------------------------------------- SBX (JAX)

#: class name in this module -> the SBX algorithm whose policy it masks
_SBX_NAMES = {
    "AsymmetricSBXTD3Policy": "TD3",
    "AsymmetricSBXSACPolicy": "SAC",
    "AsymmetricSBXTQCPolicy": "TQC",
    "AsymmetricSBXPPOPolicy": "PPO",
}
#: SBX algorithms without an asymmetric policy here (CrossQ's actor carries
#: batch-normalisation statistics in its train state)
SBX_UNSUPPORTED = ("CrossQ",)


def _masked_actor_class():
    """The flax module ``MaskedActor``, built on first use (flax is imported
    only with SBX) and registered in this module under its name, so that
    pickling a policy (SBX saves the whole policy object) refers to it by
    name: a class pickled by value comes back as a different class, and the
    jitted ``apply`` bound to it then constructs the module instead of
    applying it."""
    if "MaskedActor" in globals():
        return globals()["MaskedActor"]
    import flax.linen as nn
    import jax.numpy as jnp

    class MaskedActor(nn.Module):
        """An SBX actor module reading its input with the entries from
        ``actor_dim`` on multiplied by zero."""

        inner: nn.Module
        actor_dim: int

        @nn.compact
        def __call__(self, x, *args, **kwargs):
            mask = (jnp.arange(x.shape[-1]) < self.actor_dim).astype(x.dtype)
            return self.inner(x * mask, *args, **kwargs)

    MaskedActor.__module__, MaskedActor.__qualname__ = __name__, "MaskedActor"
    globals()["MaskedActor"] = MaskedActor
    return MaskedActor


def sbx_policy(algo: str):
    """The asymmetric subclass of SBX's ``MlpPolicy`` of ``algo`` (TD3, SAC,
    TQC, PPO): after SBX builds its networks, the actor module is
    wrapped in a masking module and the actor's train state is built anew
    on it (same initialisation scheme, same optimizer).

    Args:
        algo: the SBX class name: ``"TD3"``, ``"SAC"``, ``"TQC"`` or
            ``"PPO"`` (not a name of :data:`~.config.ALGOS`).

    Returns:
        The new policy class (``AsymmetricSBX<algo>Policy``; its constructor
            takes ``actor_dim``, the entries the actor reads).
    """
    import jax
    import sbx
    from flax.training.train_state import TrainState
    from sbx.common.type_aliases import RLTrainState

    base = getattr(sbx, algo).policy_aliases["MlpPolicy"]
    MaskedActor = _masked_actor_class()

    def __init__(self, *args, actor_dim: int, **kwargs):
        self.actor_dim = int(actor_dim)
        base.__init__(self, *args, **kwargs)

    def build(self, key, *args, **kwargs):
        out = base.build(self, key, *args, **kwargs)
        _mask(int(np.prod(self.observation_space.shape)), self.actor_dim)  # checks actor_dim
        old = self.actor_state
        actor = MaskedActor(inner=self.actor, actor_dim=self.actor_dim)
        obs = jax.numpy.asarray(np.zeros((1, *self.observation_space.shape), np.float32))
        params = actor.init(jax.random.PRNGKey(self.actor_dim), obs)
        if isinstance(old, RLTrainState):
            state = RLTrainState.create(
                apply_fn=actor.apply, params=params, target_params=params, tx=old.tx
            )
        else:
            state = TrainState.create(apply_fn=actor.apply, params=params, tx=old.tx)
        self.actor = actor
        self.actor.apply = jax.jit(self.actor.apply)
        self.actor_state = state.replace(apply_fn=self.actor.apply)
        return out

    name = f"AsymmetricSBX{algo}Policy"
    return type(
        name,
        (base,),
        {"__init__": __init__, "build": build, "__module__": __name__, "__qualname__": name},
    )


def policy_class(algo: str):
    """The asymmetric policy class of ``algo`` (a name of config.ALGOS).

    Args:
        algo: a name of :data:`~.config.ALGOS`.

    Returns:
        The policy class (built on first use).

    Raises:
        ConfigError: for an SBX algorithm without an asymmetric policy
            (``sbx-crossq``).
    """
    from .config import ALGOS, ConfigError, backend

    _, cls = ALGOS[algo]
    if backend(algo) == "sbx":
        if cls in SBX_UNSUPPORTED:
            raise ConfigError(f"asymmetric_critic is not available for {algo}")
        name = f"AsymmetricSBX{cls}Policy"
    else:
        name = {
            "PPO": "AsymmetricActorCriticPolicy",
            "SAC": "AsymmetricSACPolicy",
            "TD3": "AsymmetricTD3Policy",
        }[cls]
    return __getattr__(name) if name not in globals() else globals()[name]

"""SB3 ``VecEnv`` over ctrlgym's native vector envs (N worlds, one C call a step).

``NativeVecEnv`` adapts a native batch (``gym.make_vec(ID, N,
vectorization_mode="vector_entry_point", autoreset_mode="SameStep")``,
:mod:`ctrlgym.envs.vector.base`) to stable-baselines3's ``VecEnv`` API, so
that it stands where ``DummyVecEnv`` of N single envs stood, world i being
env i: ``seed(s)`` then ``reset()`` seeds world i with ``s + i`` (the batch's
own rule, and ``DummyVecEnv``'s), and the same actions then give the same
observations, rewards, dones, terminal observations and episode ends
(``tests/test_sb3_vec.py``). ``VecNormalize``, ``evaluate_policy`` and the
analytic controllers' batched ``predict`` work on it unchanged.

``step_wait`` returns what ``DummyVecEnv`` returns, with its dtypes: the
observations (the observation space's dtype, a fresh array), rewards
``float32``, dones ``bool`` (terminated | truncated), and one ``info`` dict
per world. The info policy (a dict per world per step is a Python loop over
the worlds, so it is kept to what SB3 reads):

- a world whose episode ended in this step gets the ended episode's whole
  ``info`` (the single env's: ``is_success``, ``diverged``, reward terms,
  ...) plus ``"TimeLimit.truncated"`` (truncated and not terminated) and
  ``"terminal_observation"``, as ``DummyVecEnv`` gives; its new episode's
  reset info goes to ``reset_infos[i]``;
- every other world gets an empty dict, or only the keys named by
  ``info_keys`` (e.g. ``info_keys=("tracking_error",)`` for a callback that
  logs it every step). ``DummyVecEnv`` would give the whole step info and
  ``"TimeLimit.truncated": False``; SB3's algorithms, ``VecNormalize``,
  ``VecMonitor`` and ``evaluate_policy`` read those entries only at episode
  ends (``info.get("TimeLimit.truncated", False)`` elsewhere).

``env_rewards`` holds the last step's rewards in float64 (the env's own), for
``BatchMonitor``.

The per-world attribute calls (``get_attr``, ``env_method``) answer with the
template single env (``single_env``: the single env of the worlds' keywords,
which resets them), pointed at world i's ``MjData`` first: so ``data`` and
what is computed from it are world i's; the template's Python-side episode
state (references, held inputs) is that of the world it reset last.
``env_method("reset" | "step")`` and every ``set_attr`` are refused (all
worlds share one model and one template env; build the batch again with the
keyword instead). ``env_is_wrapped`` is False for every wrapper class: the
worlds are bare envs (not ``gym.make``'s ``OrderEnforcing`` and
``PassiveEnvChecker`` either). ``render``/``get_images``: one frame per world
(``render_mode="rgb_array"``), tiled by SB3's ``render``.

Two wrappers complete the training env of ``train.py`` (``make_train_env``
for ``n_envs > 1``), in the order of the old path's per-env wrappers
(``LearnerAction(Monitor(env))``):

- ``BatchMonitor``: SB3's ``VecMonitor`` writing one ``<i>.monitor.csv`` per
  world into a directory (the layout ``make_vec_env``'s ``Monitor``\\ s
  wrote) and summing episode returns in float64 from the env's own rewards,
  rounded to 1e-6, so its episode returns are ``Monitor``'s (SB3's
  ``VecMonitor`` sums the float32 rewards in float32);
- ``BatchLearnerAction``: the learner's action map (:class:`.agent.ActionMap`,
  plain or residual) on the batch, with the residual controller's state and
  ``episode_start`` per world as ``LearnerAction`` keeps them per env.

Importing this module imports SB3 (not torch).
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from ...envs.vector.base import BatchedEnv
from .agent import ActionMap, LearnerAction
from .features import FeatureMap, FeatureSpec, FeatureState, LearnerFeatures

#: ``env_method`` names refused: they would change a world behind the batch's back
REFUSED_METHODS = ("reset", "step")


def has_native_batch(env_id: str) -> bool:
    """Whether ``env_id``'s vector entry point is a ctrlgym native batch.

    Args:
        env_id: a registered env id.

    Returns:
        True if it is (False also when the entry point does not load).
    """
    spec = gym.spec(env_id)
    entry = spec.vector_entry_point
    if entry is None:
        return False
    try:
        creator = load_env_creator(entry) if isinstance(entry, str) else entry
    except (ImportError, AttributeError, ValueError, gym.error.Error):
        return False
    return isinstance(creator, type) and issubclass(creator, BatchedEnv)


def make_native_vec_env(
    env_id: str,
    n_envs: int,
    seed: int | None = None,
    env_kwargs: dict | None = None,
    num_threads: int = 1,
    info_keys: Sequence[str] = (),
) -> NativeVecEnv:
    """``NativeVecEnv`` of ``n_envs`` worlds of ``env_id`` with ``env_kwargs``;
    ``seed``: as ``make_vec_env``'s (``seed(seed)``, applied by the first reset).

    Args:
        env_id: the registered env id.
        n_envs: the number of worlds.
        seed: world i's first reset seed is ``seed + i``; None: unseeded.
        env_kwargs: the env's keywords, or None.
        num_threads: the batch's physics threads.
        info_keys: step info keys given for every world (module docstring).

    Returns:
        The ``NativeVecEnv``.
    """
    vec = gym.make_vec(
        env_id,
        n_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
        num_threads=num_threads,
        **dict(env_kwargs or {}),
    )
    venv = NativeVecEnv(vec, info_keys=info_keys)
    if seed is not None:
        venv.seed(seed)
    return venv


def _item(x):
    if isinstance(x, np.ndarray):
        return x.copy() if x.ndim else x.item()
    return x.item() if isinstance(x, np.generic) else x


def _world_info(info: dict, i: int, skip=()) -> dict:
    """World i's entries of a Gymnasium vector info dict (masked keys)."""
    out = {}
    for k, v in info.items():
        if k.startswith("_") or k in skip:
            continue
        mask = info.get("_" + k)
        if mask is None or mask[i]:
            out[k] = _item(v[i])
    return out


class NativeVecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a native batch in ``"SameStep"`` autoreset mode
    (see the module docstring for what it returns and its info policy)."""

    def __init__(self, vec_env: gym.vector.VectorEnv, info_keys: Sequence[str] = ()):
        base = vec_env.unwrapped
        if not isinstance(base, BatchedEnv):
            raise TypeError(
                f"NativeVecEnv needs a ctrlgym native vector env, got {type(base).__name__}; "
                "for other envs use DummyVecEnv"
            )
        if base.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"NativeVecEnv needs autoreset_mode='SameStep' (SB3's VecEnv resets a world in "
                f"the step its episode ends), got {base.autoreset_mode.value!r}"
            )
        self.vec = vec_env
        self.batch = base
        self.info_keys = tuple(info_keys)
        self.env_rewards = np.zeros(base.num_envs)
        self._actions = None
        super().__init__(base.num_envs, base.single_observation_space, base.single_action_space)
        self.metadata = dict(self.single_env.metadata)  # as DummyVecEnv: the env's own
        self._obs_dtype = self.observation_space.dtype

    @property
    def single_env(self) -> gym.Env:
        """The template single env of the worlds (what a policy is built for)."""
        return self.batch.single_env

    # --- stepping ------------------------------------------------------------

    def reset(self):
        N = self.num_envs
        seeds = list(self._seeds)
        options = list(self._options)
        groups: list[tuple[dict, list[int]]] = []
        for i, opt in enumerate(options):
            for o, idx in groups:
                if o == opt:
                    idx.append(i)
                    break
            else:
                groups.append((opt, [i]))
        if len(groups) == 1:
            obs, info = self.vec.reset(
                seed=None if all(s is None for s in seeds) else seeds,
                options=groups[0][0] or None,
            )
            infos = [(i, info) for i in range(N)]
        else:  # per-world options: one masked reset per distinct options dict
            infos = []
            for opt, idx in groups:
                mask = np.zeros(N, bool)
                mask[idx] = True
                obs, info = self.vec.reset(seed=seeds, options={**opt, "reset_mask": mask})
                infos += [(i, info) for i in idx]
        for i, info in infos:
            self.reset_infos[i] = _world_info(info, i)
        self._reset_seeds()
        self._reset_options()
        return np.asarray(obs, dtype=self._obs_dtype)

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions of the next :meth:`step_wait`.

        Args:
            actions: one action per world ``(N, act_dim)``.
        """
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.vec.step(self._actions)
        self.env_rewards = np.asarray(reward, dtype=np.float64)
        self._last_info = info
        dones = np.logical_or(terminated, truncated)
        self._last_dones = dones
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for k in self.info_keys:
            if k in info:
                mask = info.get("_" + k)
                for i in range(self.num_envs):
                    if not dones[i] and (mask is None or mask[i]):
                        infos[i][k] = _item(info[k][i])
        if dones.any():
            final_obs, final_info = info["final_obs"], info["final_info"]
            for i in np.flatnonzero(dones):
                d = dict(final_info[i])
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                d["terminal_observation"] = np.asarray(final_obs[i], dtype=self._obs_dtype)
                infos[i] = d
                self.reset_infos[i] = _world_info(info, i, skip=("final_obs", "final_info"))
        return (
            np.asarray(obs, dtype=self._obs_dtype),
            self.env_rewards.astype(np.float32),
            dones,
            infos,
        )

    def reward_terms(self) -> dict[str, np.ndarray]:
        """The last step's reward terms of every world, {term: (N,) float64}
        (``info["reward_<term>"]`` of the batch; a world whose episode ended
        in that step gives its final step's, from ``final_info``), without
        a per-world dict on the steps where no episode ends."""
        info = getattr(self, "_last_info", None)
        if info is None:
            raise RuntimeError("NativeVecEnv.reward_terms: no step yet")
        out = {}
        for k, v in info.items():
            if k.startswith("reward_"):
                out[k[len("reward_") :]] = np.array(v, dtype=np.float64)
        if self._last_dones.any():
            final = info["final_info"]
            for i in np.flatnonzero(self._last_dones):
                for t in out:
                    out[t][i] = final[i]["reward_" + t]
        return out

    def close(self) -> None:
        self.vec.close()

    # --- rendering -----------------------------------------------------------

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(
                f"The render mode is {self.render_mode}, but this method assumes it is "
                "`rgb_array` to obtain images.",
                stacklevel=2,
            )
            return [None] * self.num_envs
        return list(self.batch.render())

    def render(self, mode: str | None = None):
        """SB3's ``VecEnv.render`` (the worlds' frames tiled).

        Args:
            mode: the render mode, or None (the env's).

        Returns:
            The tiled image for ``"rgb_array"``, else what SB3 returns.
        """
        return super().render(mode=mode)

    # --- per-world attributes ------------------------------------------------

    def _world_env(self, i: int) -> gym.Env:
        return self.batch.world_env(int(i))

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """``attr_name`` of the template single env pointed at each world (its
        ``data`` is world i's; see the module docstring).

        Args:
            attr_name: the attribute's name (also a wrapper attribute's).
            indices: the worlds, or None (all).

        Returns:
            One value per world.
        """
        return [self._world_env(i).get_wrapper_attr(attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Refused: the worlds share one model and one template env.

        Args:
            attr_name: the attribute's name.
            value: the value.
            indices: the worlds.

        Raises:
            AttributeError: always.
        """
        raise AttributeError(
            f"NativeVecEnv: cannot set {attr_name!r} per world: the worlds of a native batch "
            "share one model and one template env; build the batch again with the env "
            "keyword instead (make_native_vec_env(..., env_kwargs={...}))"
        )

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        """``method_name`` of the template single env pointed at each world;
        ``reset`` and ``step`` are refused (use the VecEnv's own).

        Args:
            method_name: the method's name.
            *method_args: its positional arguments.
            indices: the worlds, or None (all).
            **method_kwargs: its keyword arguments.

        Returns:
            One result per world.

        Raises:
            AttributeError: for ``reset`` and ``step``.
        """
        if method_name in REFUSED_METHODS:
            raise AttributeError(
                f"NativeVecEnv: env_method({method_name!r}) would change a world behind the "
                f"batch; call the VecEnv's {method_name}() instead"
            )
        return [
            self._world_env(i).get_wrapper_attr(method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """False for every index: the worlds are bare envs, with no Gymnasium wrapper.

        Args:
            wrapper_class: the wrapper class.
            indices: the worlds, or None (all).

        Returns:
            ``[False, ...]``, one per world.
        """
        return [False for _ in self._get_indices(indices)]


class BatchMonitor(VecMonitor):
    """SB3's ``VecMonitor``, writing ``<monitor_dir>/<i>.monitor.csv`` for world i.

    The files are those of ``make_vec_env(..., monitor_dir=...)``'s per-env
    ``Monitor`` (header ``{"t_start", "env_id"}``, rows ``r, l, t``),
    ``override_existing=False`` appends (a resumed run). Episode returns are
    summed in float64 from the env's own rewards (``NativeVecEnv.env_rewards``
    when it wraps one directly, else the float32 rewards it is given) and
    rounded to 1e-6, as ``Monitor`` does; ``info["episode"]`` of an ended
    episode is ``{"r": float, "l": int, "t": float}``, also as ``Monitor``'s.
    """

    def __init__(
        self,
        venv: VecEnv,
        monitor_dir: str | os.PathLike | None = None,
        override_existing: bool = True,
        info_keywords: tuple[str, ...] = (),
    ):
        VecEnvWrapper.__init__(self, venv)
        self.episode_count = 0
        self.t_start = time.time()
        self.info_keywords = tuple(info_keywords)
        self.results_writer = None  # VecMonitor's single file: not used
        self.env_id = getattr(getattr(venv.unwrapped, "single_env", None), "env_id", None)
        if self.env_id is None:
            spec = venv.get_attr("spec", [0])[0]
            self.env_id = spec.id if spec is not None else None
        self.writers: list[ResultsWriter] | None = None
        if monitor_dir is not None:
            header = {"t_start": self.t_start, "env_id": str(self.env_id)}
            self.writers = [
                ResultsWriter(
                    os.path.join(os.fspath(monitor_dir), str(i)),
                    header=header,
                    extra_keys=self.info_keywords,
                    override_existing=override_existing,
                )
                for i in range(self.num_envs)
            ]
        self.episode_returns = np.zeros(self.num_envs)
        self.episode_lengths = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self):
        obs = self.venv.reset()
        self.episode_returns = np.zeros(self.num_envs)
        self.episode_lengths = np.zeros(self.num_envs, dtype=np.int64)
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        own = self.venv.env_rewards if isinstance(self.venv, NativeVecEnv) else rewards
        self.episode_returns += own
        self.episode_lengths += 1
        if not dones.any():
            return obs, rewards, dones, infos
        infos = list(infos)
        now = time.time()
        for i in np.flatnonzero(dones):
            info = dict(infos[i])
            ep = {
                "r": round(float(self.episode_returns[i]), 6),
                "l": int(self.episode_lengths[i]),
                "t": round(now - self.t_start, 6),
            }
            for key in self.info_keywords:
                ep[key] = info[key]
            info["episode"] = ep
            infos[i] = info
            self.episode_count += 1
            self.episode_returns[i] = 0.0
            self.episode_lengths[i] = 0
            if self.writers is not None:
                self.writers[i].write_row(ep)
        return obs, rewards, dones, infos

    def close(self) -> None:
        if self.writers is not None:
            for w in self.writers:
                w.close()
            self.writers = None
        return self.venv.close()


class BatchLearnerAction(VecEnvWrapper):
    """The learner's action space [-1, 1]^k on a batch, through ``ActionMap``.

    What ``LearnerAction`` is to one env: the map (plain or ``residual=NAME``)
    is built for the batch's single env and applied to all worlds at once;
    the residual controller gets the batch of the worlds' last observations,
    its state ``(N, state_dim)`` and ``episode_start`` true for the worlds
    whose episode starts (after ``reset()`` all, after a step those that were
    done), so each world's controller is reset exactly when its
    ``LearnerAction`` would be. Observations, rewards and infos pass through.
    ``get_attr("map" | "action_space")`` answer with this wrapper's (as
    ``LearnerAction``'s do in ``DummyVecEnv``), ``env_is_wrapped(LearnerAction)``
    is True.
    """

    OWN_ATTRS = ("map", "action_space")

    def __init__(
        self,
        venv: VecEnv,
        residual: str | None = None,
        residual_scale: float = 0.2,
        residual_gains: dict | None = None,
        interface: str = "direct",
    ):
        env = getattr(venv.unwrapped, "single_env", None)
        if env is None:
            env = venv.get_attr("unwrapped", [0])[0]
        self.map = ActionMap(env, residual, residual_scale, residual_gains, interface=interface)
        self.residual = residual
        space = gym.spaces.Box(-1.0, 1.0, (self.map.n_actions,), dtype=np.float32)
        self.action_space = space
        super().__init__(venv, action_space=space)
        self._obs = None
        self._ctrl_state = None
        self._start = np.ones(self.num_envs, bool)

    def reset(self):
        obs = self.venv.reset()
        self._obs, self._ctrl_state = obs, None
        self._start = np.ones(self.num_envs, bool)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Map the learner's actions to env actions and pass them on.

        Args:
            actions: the learner's actions ``(N, k)`` in [-1, 1].

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        if self._obs is None:
            raise RuntimeError("BatchLearnerAction: reset() before step()")
        u, self._ctrl_state = self.map(self._obs, actions, self._ctrl_state, self._start)
        self._start = np.zeros(self.num_envs, bool)
        self.venv.step_async(u)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs
        self._start = np.asarray(dones, dtype=bool).copy()
        return obs, rewards, dones, infos

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """``map`` and ``action_space`` from this wrapper, the rest from the
        wrapped VecEnv.

        Args:
            attr_name: the attribute's name.
            indices: the worlds, or None (all).

        Returns:
            One value per world.
        """
        if attr_name in self.OWN_ATTRS:
            return [getattr(self, attr_name) for _ in self._get_indices(indices)]
        return self.venv.get_attr(attr_name, indices)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """True for :class:`~.agent.LearnerAction` (and its bases), else the
        wrapped VecEnv's answer.

        Args:
            wrapper_class: the wrapper class.
            indices: the worlds, or None (all).

        Returns:
            One bool per world.
        """
        if issubclass(LearnerAction, wrapper_class):
            return [True for _ in self._get_indices(indices)]
        return self.venv.env_is_wrapped(wrapper_class, indices)


class BatchLearnerFeatures(VecEnvWrapper):
    """The features on a vectorised env (world i as :class:`LearnerFeatures`
    on env i): episode starts come from the dones, the terminal observation
    of an ended episode is augmented with that episode's memories (what
    ``LearnerFeatures`` returned from its last step), and the new episode
    starts afresh. ``privileged``: taken from the batch's
    ``privileged_state()`` (N, n_p)."""

    def __init__(self, venv, spec: FeatureSpec, env=None):
        env = env if env is not None else venv.unwrapped.single_env
        self.features = FeatureMap(env, spec, venv.action_space.shape[0])
        space = self.features.observation_space(venv.observation_space)
        super().__init__(venv, observation_space=space)
        self._state = self.features.initial_state(self.num_envs)
        self._actions = np.zeros((self.num_envs, venv.action_space.shape[0]))
        self._dtype = venv.observation_space.dtype

    def _privileged(self):
        if not self.features.n_privileged:
            return None
        return self.venv.unwrapped.batch.privileged_state()

    def reset(self):
        obs = self.venv.reset()
        self._state = self.features.initial_state(self.num_envs)
        x = self.features.observe(
            self._state, obs, np.ones(self.num_envs, bool), None, self._privileged()
        )
        return x.astype(self._dtype, copy=False)

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the learner's actions for the action history and pass them on.

        Args:
            actions: the learner's actions ``(N, k)``.
        """
        self._actions = np.array(actions, dtype=np.float64).reshape(self.num_envs, -1)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        priv = self._privileged()
        dones = np.asarray(dones, dtype=bool)
        if dones.any():
            # the ended episodes' last observations, with their own memories
            idx = np.flatnonzero(dones)
            last = np.array([infos[i]["terminal_observation"] for i in idx], dtype=np.float64)
            sub = FeatureState(
                *(
                    getattr(self._state, f.name)[idx].copy()
                    for f in dataclasses.fields(FeatureState)
                )
            )
            # (the privileged part of a terminal observation: the new episode's
            # state is all the batch has left; a critic bootstraps from it only
            # on truncation, and the actor never reads it)
            xs = self.features.observe(
                sub,
                last,
                np.zeros(len(idx), bool),
                self._actions[idx],
                None if priv is None else priv[idx],
            )
            for j, i in enumerate(idx):
                infos[i] = dict(infos[i])
                infos[i]["terminal_observation"] = xs[j].astype(self._dtype, copy=False)
        x = self.features.observe(self._state, obs, dones, self._actions, priv)
        return x.astype(self._dtype, copy=False), rewards, dones, infos

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """``features`` (the :class:`~.features.FeatureMap`) from this wrapper,
        the rest from the wrapped VecEnv.

        Args:
            attr_name: the attribute's name.
            indices: the worlds, or None (all).

        Returns:
            One value per world.
        """
        if attr_name == "features":
            return [self.features for _ in self._get_indices(indices)]
        return self.venv.get_attr(attr_name, indices)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """True for :class:`~.features.LearnerFeatures` (and its bases), else the
        wrapped VecEnv's answer.

        Args:
            wrapper_class: the wrapper class.
            indices: the worlds, or None (all).

        Returns:
            One bool per world.
        """
        if issubclass(LearnerFeatures, wrapper_class):
            return [True for _ in self._get_indices(indices)]
        return self.venv.env_is_wrapped(wrapper_class, indices)

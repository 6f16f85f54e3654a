"""The base class of ctrlgym's native vector envs: N worlds of one model.

``gym.make_vec(ID, num_envs=N, vectorization_mode="vector_entry_point",
**env_kwargs)`` builds, for a ctrlgym env id, a :class:`BatchedEnv`: one
compiled ``MjModel`` and N ``MjData``, stepped by one C call per action
(``csrc/batch.c``: the substeps of every world, the undo on divergence and
the gathering of the state into one array), after which observations,
rewards, termination, truncation and ``info`` are computed as arrays over
the batch. There is no Python loop over worlds or physics substeps in a step
(the exceptions are named by the env's class: the prioritised task stack of
the arm, the Ornstein-Uhlenbeck gust of the quadrotor, which
draws from each world's own generator, and the minimum-snap reference).

What a world is: world i of ``reset(seed=s)`` is the single env
``gym.make(ID, **env_kwargs)`` after ``reset(seed=s + i)`` (a list of seeds
gives one per world), driven by the same actions: the same observations,
rewards, ``terminated``/``truncated`` and ``info`` values, bit-identical
(each env module's observation, reward and success functions serve both,
:mod:`ctrlgym.envs.columns`), through clipping, divergence (only that world is
undone, and it ends its episode) and every keyword of the single env. An
action batch that the single env would refuse (wrong shape, non-real dtype,
NaN/inf in any world) raises ``ValueError`` naming the worlds, and no world
is touched.

Resets go through the single env's own ``reset`` (one world at a time, once
per episode): a template single env is pointed at the world's ``MjData`` and
generator, so the start states are the single env's by construction.

Autoreset (Gymnasium 1.x, ``metadata["autoreset_mode"]``; keyword
``autoreset_mode``):

- ``"NextStep"`` (default, as ``SyncVectorEnv``): the step after an episode
  ended resets that world (its action is ignored; reward 0, not done);
- ``"SameStep"``: a world that ends is reset in the same step; the returned
  observation is the new episode's first, and ``info["final_obs"]``,
  ``info["final_info"]`` (object arrays, masked by ``info["_final_obs"]``)
  hold the last observation and ``info`` of the ended episode (what SB3's
  ``VecEnv`` needs: :mod:`ctrlgym.baselines.rl.vec`);
- ``"Disabled"``: no autoreset; reset ended worlds with
  ``reset(options={"reset_mask": mask})``.

``info`` is Gymnasium's vector layout: ``info[key]`` an array over the
worlds, ``info["_" + key]`` the mask of worlds that have it.

``privileged_state()`` is the single env's (:meth:`ctrlgym.envs.base.
MujocoControlEnv.privileged_state`) over the batch, shape (N, dim), row i
bit for bit world i's, with the single env's ``privileged_slices``. Its
plant part is the same in every row: a batch steps one compiled model (it
refuses ``randomize``); the rest is the env's batch hook
(``_privileged_extra_batch``; none for the arm and the flexible-joint arm,
whose privileged state is their plant).

``num_threads`` (default 1) splits the worlds' physics over that many
OpenMP threads. GNU OpenMP's thread pool does not survive ``fork``: in a
child forked after its parent stepped a threaded batch, the first parallel
region would hang forever, so a threaded batch there raises a
``RuntimeError`` naming the fix (``num_threads=1``, or the ``spawn`` /
``forkserver`` start methods); one thread is safe.
"""

from __future__ import annotations

import ctypes
import numbers
import os

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .. import compiled
from ..base import real_array

KIND_PLAIN, KIND_COULOMB, KIND_ARM = 0, 1, 2

#: pid of the process whose batches used OpenMP threads (None: never)
_OMP_PID: int | None = None
#: True in a process forked after an ancestor used OpenMP threads
_OMP_INHERITED = False


def _after_fork_in_child() -> None:
    global _OMP_INHERITED
    _OMP_INHERITED = _OMP_INHERITED or _OMP_PID is not None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _check_threads_usable(name: str, num_threads: int) -> None:
    """Refuse OpenMP threads where they would deadlock (see the module doc)."""
    global _OMP_PID
    if num_threads == 1:
        return
    if _OMP_INHERITED:
        raise RuntimeError(
            f"{name}: num_threads={num_threads} in a process (pid {os.getpid()}) forked after "
            "its parent used OpenMP threads: the inherited thread pool would hang. Use "
            "num_threads=1 here, or start the workers with 'spawn' or 'forkserver'"
        )
    _OMP_PID = os.getpid()


MODES = {m.value: m for m in AutoresetMode}


class OutLayout:
    """Column slices of one gathered row (``ctrlgym_out_size`` in batch.c)."""

    def __init__(self, model: mujoco.MjModel):
        nq, nv, na, nu = model.nq, model.nv, model.na, model.nu
        sizes = (
            ("time", 1),
            ("qpos", nq),
            ("qvel", nv),
            ("act", na),
            ("actuator_force", nu),
            ("qfrc_applied", nv),
            ("energy", 2),
            ("contact", 1),
            ("rmat", 9),
            ("xfrc_active", 1),
            ("site_xpos", 3),
            ("jac", 3 * nv),
            ("M", nv * nv),
        )
        i = 0
        for name, n in sizes:
            setattr(self, name, slice(i, i + n))
            i += n
        self.size = i


#: the most worlds (and threads) of one batch: far beyond what a machine
#: steps at once, yet small enough that the batch's arrays fit in memory
MAX_WORLDS = 1 << 16


def _count(name: str, value, low: int = 1, high: int = MAX_WORLDS) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Integral)
        or not low <= value <= high
    ):
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


class BatchedEnv(gym.vector.VectorEnv):
    """N worlds of one single ctrlgym env class; see the module docstring.

    A subclass names ``SINGLE`` (the single env class) and ``KIND`` (the C
    substep kind) and fills:

    - ``_world_setup()``: per-world arrays, after the template env exists;
    - ``_import_world(i)``: copy the template env's per-episode Python state
      (references, held inputs) into the arrays after it reset world i;
    - ``_controls(actions)``: (u, xfrc or None) for the C call;
    - ``_observe_batch()``: (obs (N, d), info dict of arrays) from the
      gathered rows (``self._rows(name)``) and the per-world arrays;
    - ``_terminated_batch(obs, info)``, ``_reward_terms_batch(obs, info,
      actions)``, ``_is_success_batch(info)``: as the single env's hooks,
      calling the same module-level functions of the env's module (its
      ``reward_terms`` and ``is_success``, written once for floats and arrays:
      tests/test_one_definition.py);
    - ``_privileged_extra_batch()``: (N, k), the single env's
      ``_privileged_extra`` per world (needed only if it has one).
    """

    SINGLE: type = gym.Env
    KIND = KIND_PLAIN
    #: the model site / geom the C gather needs (-1: none)
    _site = -1
    _geom = -1
    _xfrc_body = 0
    _params = np.zeros(1)
    _mdim = 0

    def __init__(
        self,
        num_envs: int = 1,
        *,
        autoreset_mode="NextStep",
        num_threads: int = 1,
        max_episode_steps=None,
        **kwargs,
    ):
        name = f"{self.SINGLE.env_id} (vector)"
        self.num_envs = _count(f"{name}: num_envs", num_envs)
        self.num_threads = _count(f"{name}: num_threads", num_threads)
        _check_threads_usable(name, self.num_threads)
        if max_episode_steps is not None:
            raise ValueError(
                f"{name}: episodes end after episode_seconds (an env keyword); "
                f"max_episode_steps={max_episode_steps!r} is not supported"
            )
        mode = autoreset_mode.value if isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if mode not in MODES:
            raise ValueError(
                f"{name}: autoreset_mode must be one of {sorted(MODES)}, got {autoreset_mode!r}"
            )
        self.autoreset_mode = MODES[mode]
        if kwargs.get("render_mode") == "human":
            raise ValueError(
                f"{name}: render_mode='human' opens one window per world; use 'rgb_array' "
                "(render() returns one frame per world)"
            )
        self._env = env = self.SINGLE(**kwargs)
        if env.randomizes_plant:
            raise ValueError(
                f"{name}: randomize={kwargs['randomize']!r} draws a plant per world and episode, "
                "and the native batch steps one model for all its worlds (a fixed plant= works); "
                "use gym.make_vec(..., vectorization_mode='sync') or, in training, the per-env "
                "path (the default when randomize is set)"
            )
        self.env_id = env.env_id
        self.config = env.config
        self.render_mode = env.render_mode
        self.model = env.model
        N = self.num_envs
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = batch_space(env.observation_space, N)
        self.action_space = batch_space(env.action_space, N)
        self.metadata = dict(env.metadata, autoreset_mode=self.autoreset_mode)
        self.obs_slices = getattr(env, "obs_slices", None)
        self.privileged_slices = env.privileged_slices
        # entries of privileged_state beyond the plant's (sizes fixed per instance)
        self._extra_privileged = (
            sum(sl.stop - sl.start for sl in env.privileged_slices.values())
            - env.privileged_plant().size
        )
        self.action_dt, self.sim_dt, self.n_substeps = env.action_dt, env.sim_dt, env.n_substeps

        step, gather, save_size, out_size = compiled.load_batch()
        self._c_step, self._c_gather = step, gather
        m = self.model
        self._datas = [mujoco.MjData(m) for _ in range(N)]
        self._ptrs = (ctypes.c_void_p * N)(*[d._address for d in self._datas])
        self.layout = OutLayout(m)
        if out_size(m._address) != self.layout.size:
            raise RuntimeError("ctrlgym: batch.c and OutLayout disagree on the row size")
        self._out = np.zeros((N, self.layout.size))
        self._save = np.zeros((N, save_size(m._address)))
        self._work = np.zeros((N, compiled.arm_work_size(m.nv)))
        self._diverged = np.zeros(N, np.uint8)
        self._active = np.ones(N, np.uint8)
        self._obs = np.zeros((N,) + env.observation_space.shape)
        self._action_shape = (N,) + env.action_space.shape
        self._rngs: list = [None] * N
        self._steps = np.zeros(N, np.int64)
        self._max_steps = env.max_steps
        self._needs_reset = np.zeros(N, bool)
        self._never_reset = np.ones(N, bool)  # worlds step() refuses: no reset() yet
        self._unseeded = True  # any of them (a Python bool: checked every step)
        self._all = np.ones(N, bool)
        self._all.flags.writeable = False  # shared by the masks of a step
        self._world_setup()
        # observation noise and action delay: each world's episode noise table
        # and action queue come from the template env's reset (so they are the
        # single env's), then are indexed by the step count
        self._arange = np.arange(N)
        self._noise = None
        if env.noise is not None:
            self._noise = np.zeros((N, env.noise.rows) + env.observation_space.shape)
        self._delay = env.action_delay
        self._delay_buf = None
        if self._delay:
            self._delay_buf = np.zeros((N, self._delay) + env.action_space.shape)
        # the C call's arguments: every buffer is persistent, so they are fixed
        self._u = np.zeros((N, self._n_input()))
        self._xfrc_in = np.zeros((N, 6))
        self._params = np.ascontiguousarray(self._params, dtype=np.float64)
        self._c_args = (
            m._address,
            self._ptrs,
            N,
            self.num_threads,
            self.n_substeps,
            self.KIND,
            self._u.ctypes.data,
            self._u.shape[1],
            self._xfrc_in.ctypes.data if self._uses_xfrc else None,
            self._xfrc_body,
            self._params.ctypes.data,
            self._site,
            self._mdim,
            self._geom,
            float(env.max_qvel),
            self._active.ctypes.data,
            self._save.ctypes.data,
            self._work.ctypes.data,
            self._diverged.ctypes.data,
            self._out.ctypes.data,
        )

    # --- hooks ---------------------------------------------------------------

    #: whether ``_controls`` returns an ``xfrc_applied`` row per world
    _uses_xfrc = False

    def _world_setup(self) -> None:
        pass

    def _n_input(self) -> int:
        """Entries of one world's input row (ctrl, or tau_null for the arm)."""
        return self.model.nu

    def _import_world(self, i: int) -> None:
        pass

    def _controls(self, actions):
        raise NotImplementedError

    def _observe_batch(self):
        raise NotImplementedError

    def _terminated_batch(self, obs, info) -> np.ndarray:
        return np.zeros(self.num_envs, bool)

    def _reward_terms_batch(self, obs, info, actions) -> dict:
        raise NotImplementedError

    def _is_success_batch(self, info) -> np.ndarray:
        return np.zeros(self.num_envs, bool)

    def _privileged_extra_batch(self) -> np.ndarray:
        """(N, k): world i's row is the single env's ``_privileged_extra()``."""
        if self._extra_privileged:
            raise NotImplementedError(
                f"{self.env_id}: the single env has a privileged part beyond its plant; its "
                "vector env must give it (_privileged_extra_batch)"
            )
        return np.zeros((self.num_envs, 0))

    def privileged_state(self) -> np.ndarray:
        """(N, dim) float64: row i is world i's single-env
        ``privileged_state()`` (bit for bit), parts named by
        ``privileged_slices``. The plant part is the batch's one plant in
        every row (one compiled model for all worlds)."""
        plant = self._env.privileged_plant()
        rows = np.broadcast_to(plant, (self.num_envs, plant.size))
        return np.concatenate([rows, self._privileged_extra_batch()], axis=1)

    def _rows(self, name: str) -> np.ndarray:
        """The gathered column block ``name`` of every world (a view)."""
        return self._out[:, getattr(self.layout, name)]

    # --- worlds --------------------------------------------------------------

    @property
    def single_env(self) -> gym.Env:
        """The single env of the worlds' keywords (the template that resets
        them; its ``data`` is one world's): what a policy is built for."""
        return self._env

    def world_data(self, i: int) -> mujoco.MjData:
        """World i's ``MjData`` (read it; writing it bypasses the env).

        Args:
            i: the world's index in [0, num_envs).

        Returns:
            The world's ``MjData``.
        """
        return self._datas[i]

    def world_env(self, i: int) -> gym.Env:
        """The template single env pointed at world i's ``MjData`` (one
        object for every world: valid until the next call). Its ``render()``
        draws world i.

        Args:
            i: the world's index in [0, num_envs).

        Returns:
            The template single env, bound to world i.
        """
        env = self._env
        if env.data is not self._datas[i]:
            env.bind_data(self._datas[i])
        return env

    def _reset_worlds(self, idx, seeds, options):
        """Reset the worlds ``idx`` through the template env; returns their
        (index, info) pairs and writes their observations into ``self._obs``."""
        infos = []
        for i in idx:
            env = self.world_env(i)
            if seeds[i] is not None:
                obs, info = env.reset(seed=seeds[i], options=options)
            else:
                env.generator = self._rngs[i]  # None: seeded from entropy, as gym.Env
                obs, info = env.reset(options=options)
            self._rngs[i] = env.generator
            self._obs[i] = obs
            self._steps[i] = 0
            if self._noise is not None:
                self._noise[i] = env.noise.table
            if self._delay:
                self._delay_buf[i] = env.delay.buffer
            self._import_world(i)
            infos.append((i, info))
        return infos

    # --- the Gymnasium VectorEnv API --------------------------------------------

    def reset(self, *, seed=None, options=None):
        """Reset the worlds (all, or those of ``options["reset_mask"]``) through
        the template single env's own ``reset`` (Gymnasium's ``VectorEnv.reset``).

        Args:
            seed: None, an int s (world i is seeded with s + i) or one int (or
                None) per world.
            options: None, or a dict of the single env's reset options, plus
                ``"reset_mask"``: a boolean array ``(num_envs,)`` of the worlds to
                reset (the others keep their episodes).

        Returns:
            ``(obs (num_envs, d), info)``, ``info`` in Gymnasium's vector layout
                (the reset worlds' entries, masked).

        Raises:
            ValueError: for a bad seed or ``reset_mask`` (or a reset option the
                single env refuses).
        """
        N = self.num_envs
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed) if isinstance(seed, (list, tuple, np.ndarray)) else []
            if len(seeds) != N or not all(
                s is None or (isinstance(s, numbers.Integral) and not isinstance(s, bool))
                for s in seeds
            ):
                raise ValueError(
                    f"{self.env_id}: seed must be an int or {N} ints (or None), got {seed!r}"
                )
            seeds = [None if s is None else int(s) for s in seeds]  # numpy ints too
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            idx = range(N)
        else:
            mask = np.asarray(mask)
            if mask.shape != (N,) or mask.dtype != bool:
                raise ValueError(
                    f"{self.env_id}: reset_mask must be a boolean array of shape ({N},), "
                    f"got {options.get('reset_mask', mask)!r}"
                )
            idx = np.flatnonzero(mask)
        pairs = self._reset_worlds(idx, seeds, options)
        self._needs_reset[list(idx)] = False
        self._never_reset[list(idx)] = False
        self._unseeded = bool(self._never_reset.any())
        info, masks = {}, {}
        for i, inf in pairs:
            _put_info(info, masks, inf, i, N)
        return self._obs.copy(), _with_masks(info, masks)

    def _require_reset(self) -> None:
        """Refuse a step of a world that has had no ``reset()`` (as the single
        env's ``ResetNeeded``, Gymnasium's order check)."""
        if self._unseeded:
            raise gym.error.ResetNeeded(
                f"{self.env_id}: step() before reset(): worlds "
                f"{np.flatnonzero(self._never_reset).tolist()} have no episode yet; call "
                "reset(seed=...) first"
            )

    def step(self, actions):
        """One step of every world (Gymnasium's ``VectorEnv.step``), with the
        autoreset of ``autoreset_mode`` (the module docstring).

        Args:
            actions: the action batch ``(num_envs, *single_action_space.shape)``.

        Returns:
            ``(obs (num_envs, d), reward (num_envs,), terminated, truncated,
                info)``: bool arrays ``(num_envs,)`` and ``info`` in Gymnasium's
                vector layout.

        Raises:
            gymnasium.error.ResetNeeded: if a world has had no ``reset()``.
            ValueError: for an action batch of the wrong shape, a non-real dtype or
                a non-finite entry (naming the worlds; none is stepped).
            RuntimeError: with ``autoreset_mode="Disabled"`` and a world whose
                episode ended, or OpenMP threads in a process forked after its
                parent used them.
        """
        N = self.num_envs
        self._require_reset()
        a, frac = self._check_actions(actions)
        mode = self.autoreset_mode
        resetting = (
            self._needs_reset
            if mode == AutoresetMode.NEXT_STEP and self._needs_reset.any()
            else None
        )
        if mode == AutoresetMode.DISABLED and self._needs_reset.any():
            raise RuntimeError(
                f"{self.env_id}: worlds {np.flatnonzero(self._needs_reset).tolist()} ended their "
                "episodes; with autoreset_mode='Disabled' reset them first "
                "(reset(options={'reset_mask': mask}))"
            )
        stepped = self._all if resetting is None else ~resetting
        self._active[:] = stepped
        if self._delay:  # the single env's queue, one row per world
            slot = self._steps % self._delay
            applied = self._delay_buf[self._arange, slot]
            rows = np.flatnonzero(stepped)
            self._delay_buf[rows, slot[rows]] = a[rows]
            a = applied
        if _OMP_INHERITED and self.num_threads > 1:  # built before a fork
            _check_threads_usable(self.env_id, self.num_threads)
        u, xfrc = self._controls(a)
        np.copyto(self._u, u)
        if xfrc is not None:
            np.copyto(self._xfrc_in, xfrc)
        self._c_step(*self._c_args)
        diverged = self._diverged.view(bool).copy()
        obs, info = self._observe_batch()
        terminated = self._terminated_batch(obs, info) | diverged
        terms = self._reward_terms_batch(obs, info, a)
        reward = np.zeros(N)
        for k, v in terms.items():
            info[f"reward_{k}"] = v
            reward = reward + v
        info["clipped_fraction"] = frac
        info["diverged"] = diverged
        self._steps += stepped
        truncated = ~terminated & (self._steps >= self._max_steps)
        done = (terminated | truncated) & stepped
        terminated &= stepped
        truncated &= stepped
        masks = {k: stepped for k in info}
        if done.any():
            info["is_success"] = ~diverged & self._is_success_batch(info) & done
            masks["is_success"] = done
        if self._noise is not None:
            space = self.single_observation_space
            noisy = obs + self._noise[self._arange, self._steps % self._noise.shape[1]]
            obs = np.minimum(np.maximum(noisy, space.low), space.high)
        if stepped is self._all:
            self._obs[:] = obs
        else:
            self._obs[stepped] = obs[stepped]
        if resetting is not None:
            idx = np.flatnonzero(resetting)
            reward[idx] = 0.0
            self._merge_reset(info, masks, self._reset_worlds(idx, [None] * N, {}))
        if mode == AutoresetMode.SAME_STEP and done.any():
            idx = np.flatnonzero(done)
            final_obs = np.empty(N, object)
            final_info = np.empty(N, object)
            for i in idx:
                final_obs[i] = self._obs[i].copy()
                final_info[i] = {k: _row(v, i) for k, v in info.items() if masks[k][i]}
            self._merge_reset(info, masks, self._reset_worlds(idx, [None] * N, {}))
            info["final_obs"], info["final_info"] = final_obs, final_info
            masks["final_obs"] = masks["final_info"] = done
        _with_masks(info, masks)
        if mode != AutoresetMode.SAME_STEP:
            self._needs_reset = done
        return self._obs.copy(), reward, terminated, truncated, info

    def _merge_reset(self, info, masks, pairs) -> None:
        """Put the reset worlds' info in place of their step info."""
        for k in list(masks):
            masks[k] = masks[k].copy()
        for i, inf in pairs:
            for k in masks:
                masks[k][i] = False
            _put_info(info, masks, inf, i, self.num_envs)

    def _check_actions(self, actions):
        """(clipped actions (N, k), fraction clipped per world); refuses the
        whole batch before anything is touched."""
        space = self.single_action_space
        N = self.num_envs
        if (
            type(actions) is np.ndarray
            and actions.dtype == np.float64
            and actions.shape == self._action_shape
        ):
            a = actions  # the common case: no conversion
        else:
            a = real_array(actions, f"{self.env_id}: actions")
            if a.shape != self._action_shape:
                raise ValueError(
                    f"{self.env_id}: actions must have shape {self._action_shape}, got {a.shape}"
                )
        if not np.isfinite(a).all():
            finite = np.isfinite(a).reshape(N, -1).all(axis=1)
            bad = np.flatnonzero(~finite)
            raise ValueError(
                f"{self.env_id}: actions must be finite; worlds {bad.tolist()} have "
                f"{a[bad].tolist()!r} (no world was stepped)"
            )
        clipped = np.minimum(np.maximum(a, space.low), space.high)
        changed = clipped != a
        if not changed.any():
            return clipped, np.zeros(N)
        size = int(np.prod(space.shape))
        return clipped, np.count_nonzero(changed.reshape(N, -1), axis=1) / size

    # --- rendering, closing ----------------------------------------------------

    def render(self):
        """One frame per world (``render_mode="rgb_array"``), else None."""
        if self.render_mode is None:
            return self._env.render()
        frames = []
        for i in range(self.num_envs):
            frames.append(self.world_env(i).render())
        return tuple(frames)

    def close_extras(self, **kwargs):
        """Close the template single env (its renderer); Gymnasium's
        ``VectorEnv.close`` calls this.

        Args:
            **kwargs: ``VectorEnv.close``'s keywords (unused).
        """
        self._env.close()

    def __getstate__(self):
        raise TypeError(
            f"{self.env_id}: a native vector env holds C pointers and cannot be pickled; "
            "build it again with gym.make_vec"
        )


def _row(v, i):
    x = v[i]
    return x.copy() if isinstance(x, np.ndarray) else x.item() if hasattr(x, "item") else x


def _empty_like(v, n: int) -> np.ndarray:
    if isinstance(v, (bool, np.bool_)):
        return np.zeros(n, bool)
    if isinstance(v, (numbers.Real, np.number)):
        return np.zeros(n, np.asarray(v).dtype)
    if isinstance(v, np.ndarray) and v.dtype != object:
        return np.zeros((n,) + v.shape, v.dtype)
    return np.empty(n, object)


def _as_object(a: np.ndarray) -> np.ndarray:
    out = np.empty(a.shape[0], object)
    for i in range(a.shape[0]):
        out[i] = a[i]
    return out


def _put_info(info: dict, masks: dict, values: dict, i: int, n: int) -> None:
    """World i's ``values`` into Gymnasium's vector-info layout: ``info[k]``
    an array over the ``n`` worlds (made on first use; an object array when
    shapes differ), ``masks[k]`` the worlds that have it."""
    for k, v in values.items():
        if k not in info:
            info[k] = _empty_like(v, n)
            masks[k] = np.zeros(n, bool)
        elif info[k].dtype != object and np.shape(v) != info[k].shape[1:]:
            info[k] = _as_object(info[k])
        info[k][i] = v
        masks[k][i] = True


def _with_masks(info: dict, masks: dict) -> dict:
    """``info`` with each mask under ``"_" + key``."""
    for k, m in masks.items():
        info["_" + k] = m
    return info

"""Robustness soak of every env and reference policy: ``python train.py soak``.

``soak(steps, env_ids)`` drives each env id for ``steps`` calls of
``env.step`` in total, shared equally by its configurations (across
resets). The configurations come from the env class: each of its
``VARIANTS``, plus a deliberately diverging one (:func:`configurations`),
so an env added to the registry is soaked without a change here:

- **random** actions, uniform in the action box;
- **extreme** actions that must be clipped, not refused: at the bounds (a
  random corner), beyond them by 1e-3 .. 1e3 times the box's width, huge
  (+-1e300, +-max float64), and other accepted encodings (float32, ints,
  lists, tuples); ``info["clipped_fraction"]`` must equal the fraction this
  module computes itself;
- **invalid** actions that must be refused with a ``ValueError`` naming the
  env (and, for NaN/inf, the value): NaN, +-inf, one entry too many or too
  few, a 2-D or scalar action, strings, complex, booleans, None, a Python
  int beyond float64, arbitrary objects. After each refusal the simulation
  state (time, qpos, qvel, act, ctrl, the step counter and the env's random
  generator) must be bit-identical to before;
- **every registered reference policy** of the env (``controllers.names``)
  for ``POLICY_SHARE`` of each configuration's steps, in segments of random
  length that start mid-episode too, each segment a
  :func:`~ctrlgym.baselines.rollout.rollout` continued from the current
  state; a policy that refuses a configuration with a ``ValueError`` at
  construction (e.g. ``nullspace-pi`` on a ``task_stack`` arm) is skipped
  and its message recorded. Its actions must be finite and inside the
  action box;
- **extreme starts**: ``EXTREME_RESET_SHARE`` of the resets use reset
  options at the edge of validity, for the reset options the env has among
  :data:`EXTREME_RESETS` (joints stretched, folded or upside down, fast
  joints, an upside-down spinning or fast-flying body).

The diverging configuration (:data:`DIVERGING`) makes the divergence path
run many times.

Checked at every step (any failure is a violation): the observation is
float64, finite and inside ``observation_space``; the reward is a finite
float; every float in ``info`` is finite; a step with ``info["diverged"]``
is ``terminated`` and returns exactly the previous observation (the step was
undone); no exception other than the expected ``ValueError`` of a refused
action. MuJoCo's own warnings (its "simulation is unstable" messages) are
counted instead of printed while the soak runs.

Memory: resident set size (psutil's ``memory_info().rss``, measured after
``gc.collect()`` and glibc's ``malloc_trim(0)``, so that freed heap pages the
allocator merely caches do not count while leaked memory does) and open file
descriptors (psutil's ``num_fds()``) at the start of each env, after its warm-up
(the first ``WARMUP_SHARE`` of every configuration, in a first pass over all
of them, so every model, policy and the compiled loop has been built once),
and at its end; growth after warm-up must stay below ``RSS_GROWTH_LIMIT_MB``
and the descriptor count must not grow.

Rendering under load: ``render_frames`` (default 1000) ``rgb_array`` frames
from each env's default configuration, stepping between frames, after
``RENDER_WARMUP`` frames of warm-up; RSS and descriptors before and after
(same limits); then ``render_cycles`` (20) envs made, rendered once and
closed, after one warm-up cycle, with RSS and descriptors before and after:
``close()`` releases the renderer (its GL context is freed), so neither
grows.
"""

from __future__ import annotations

import ctypes
import gc
import math
import platform
import time

import gymnasium as gym
import mujoco
import numpy as np
import psutil

from ... import controllers
from ...envs.registration import ENV_IDS, env_class
from ..rollout import rollout

#: growth of resident memory after warm-up that counts as a violation [MB]
RSS_GROWTH_LIMIT_MB = 10.0
#: growth of the number of open file descriptors that counts as a violation
FD_GROWTH_LIMIT = 0
#: share of every configuration's steps driven by the reference policies
POLICY_SHARE = 0.2
#: share of the random driver's step calls with an invalid (refused) action
INVALID_SHARE = 0.05
#: share of the random driver's step calls with an extreme (clipped) action
EXTREME_SHARE = 0.05
#: share of resets that use extreme (edge-of-validity) reset options
EXTREME_RESET_SHARE = 0.1
#: share of every configuration's steps run in the warm-up pass
WARMUP_SHARE = 0.05
#: warm-up steps per configuration at least (capped by its budget)
WARMUP_MIN = 100
#: frames rendered per env under load, and warm-up frames before measuring
RENDER_FRAMES = 1000
RENDER_WARMUP = 50
#: envs made, rendered once and closed to show close() releases the renderer
RENDER_CYCLES = 20
#: at most this many messages kept per kind of problem
MAX_SAMPLES = 10

#: the diverging configuration: the env's default keywords with these, for
#: the options the env has (action bounds far beyond what the physics
#: survives, and a box that does not end the flight first)
DIVERGING = {"tau_max": 1e6, "thrust_limits": (-1e5, 1e5), "box": 1e6}
#: ... and for an env with none of them: a speed limit below any motion, so
#: that (nearly) every step counts as diverged and is undone
DIVERGING_FALLBACK = {"max_qvel": 1e-6}

#: reset options at the edge of validity, by reset-option name:
#: (rng, n) -> value, n the size of the observation slice of the same name
#: (None if the env has none); used for the options the env's RESET_OPTIONS has
EXTREME_RESETS = {
    "q": lambda rng, n: rng.choice([0.0, np.pi, -np.pi], n),  # stretched, folded, upside down
    "q_dot": lambda rng, n: rng.uniform(-3.0, 3.0, n),
    "R": lambda rng, n: np.diag([1.0, -1.0, -1.0]),  # upside down
    "omega": lambda rng, n: rng.uniform(-20.0, 20.0, n or 3),  # spinning
    "v": lambda rng, n: rng.uniform(-30.0, 30.0, n or 3),  # e.g. diving into the floor
}


def configurations(env_id) -> list[tuple[str, dict]]:
    """(name, keyword arguments) of every soaked configuration of ``env_id``:
    the env's ``VARIANTS`` and ``"diverging"`` (:data:`DIVERGING`).

    Args:
        env_id: the env id.

    Returns:
        The configurations, ``"diverging"`` last (:data:`DIVERGING_FALLBACK`
            when the env has none of :data:`DIVERGING`'s options).
    """
    cls = env_class(env_id)
    out = [(name, dict(kw)) for name, kw in cls.VARIANTS.items()]
    declared = {o.name for o in cls.options()}
    diverging = {k: v for k, v in DIVERGING.items() if k in declared}
    out.append(("diverging", diverging or dict(DIVERGING_FALLBACK)))
    return out


INVALID_KINDS = (
    "nan",
    "inf",
    "-inf",
    "too-long",
    "too-short",
    "2-d",
    "scalar",
    "str",
    "complex",
    "bool",
    "none",
    "bigint",
    "object",
)
EXTREME_KINDS = ("corner", "beyond", "huge", "max-float", "float32", "int", "list", "tuple")


# --- process measurements ----------------------------------------------------


def rss_mb() -> float:
    """Resident set size of this process [MB = 2**20 bytes] (psutil)."""
    return psutil.Process().memory_info().rss / 2**20


def open_fds() -> int:
    """Number of open file descriptors of this process (psutil; handles on
    Windows)."""
    proc = psutil.Process()
    return proc.num_fds() if hasattr(proc, "num_fds") else proc.num_handles()


def _malloc_trim() -> None:
    """Give glibc's cached free heap pages back to the OS (no-op elsewhere)."""
    global _LIBC
    if _LIBC is None:
        try:
            _LIBC = ctypes.CDLL("libc.so.6")
            _LIBC.malloc_trim  # noqa: B018 - glibc only
        except (OSError, AttributeError):
            _LIBC = False
    if _LIBC:
        _LIBC.malloc_trim(0)


_LIBC = None


def _measure() -> tuple[float, int]:
    """(RSS [MB], open fds) after a garbage collection and ``malloc_trim``:
    freed memory that glibc keeps cached (it made RSS swing by +-10 MB
    between identical make/close cycles) does not count, leaked memory
    still does."""
    gc.collect()
    _malloc_trim()
    return rss_mb(), open_fds()


# --- action generators ---------------------------------------------------------


def _invalid_action(kind, low, high, rng):
    n = low.size
    a = rng.uniform(low, high)
    if kind in ("nan", "inf", "-inf"):
        a[rng.integers(n)] = float(kind)
        return a
    if kind == "too-long":
        return rng.uniform(low.min(), high.max(), n + 1)
    if kind == "too-short":
        return a[:-1]
    if kind == "2-d":
        return a.reshape(1, n)
    if kind == "scalar":
        return float(a[0])
    if kind == "str":
        return np.array([repr(float(x)) for x in a])
    if kind == "complex":
        return a + 1j
    if kind == "bool":
        return a > 0.5 * (low + high)
    if kind == "none":
        return None
    if kind == "bigint":
        return [10**400] + [float(x) for x in a[1:]]
    return [object() for _ in range(n)]


def _extreme_action(kind, low, high, rng):
    n = low.size
    span = high - low
    a = rng.uniform(low, high)
    if kind == "corner":
        return np.where(rng.random(n) < 0.5, low, high)
    if kind == "beyond":
        k = rng.integers(1, n + 1)
        idx = rng.choice(n, k, replace=False)
        out = 10.0 ** rng.uniform(-3, 3, k) * span[idx]
        a[idx] = np.where(rng.random(k) < 0.5, low[idx] - out, high[idx] + out)
        return a
    if kind == "huge":
        return rng.choice([-1.0, 1.0], n) * 1e300
    if kind == "max-float":
        return rng.choice([-1.0, 1.0], n) * np.finfo(np.float64).max
    if kind == "float32":
        return a.astype(np.float32)
    if kind == "int":
        return np.round(a * rng.choice([1.0, 10.0])).astype(np.int64)
    if kind == "list":
        return a.tolist()
    return tuple(a.tolist())


def _expected_clip(action, low, high) -> float:
    a = np.asarray(action, dtype=np.float64)
    return float(np.count_nonzero(np.clip(a, low, high) != a)) / a.size


def _extreme_reset(base, rng) -> dict:
    """Reset options at the edge of validity (:data:`EXTREME_RESETS`), each
    option the env takes with probability 1/2, at least one; {} if the env
    takes none of them."""
    keys = [k for k in base.RESET_OPTIONS if k in EXTREME_RESETS]
    if not keys:
        return {}
    chosen = [k for k in keys if rng.random() < 0.5] or [keys[rng.integers(len(keys))]]
    slices = getattr(base, "obs_slices", {})
    out = {}
    for k in chosen:
        sl = slices.get(k)
        out[k] = EXTREME_RESETS[k](rng, None if sl is None else sl.stop - sl.start)
    return out


# --- checks ------------------------------------------------------------------------


def _snapshot(base):
    d = base.data
    return (
        d.time,
        d.qpos.tobytes(),
        d.qvel.tobytes(),
        d.act.tobytes(),
        d.ctrl.tobytes(),
        base.steps,
        repr(base.np_random.bit_generator.state),
    )


def _obs_problem(obs, space) -> str | None:
    if not isinstance(obs, np.ndarray) or obs.dtype != np.float64 or obs.shape != space.shape:
        return (
            f"observation of type {type(obs).__name__} {getattr(obs, 'dtype', '')} "
            f"{getattr(obs, 'shape', '')}, expected float64 {space.shape}"
        )
    if not np.isfinite(obs).all():
        return f"non-finite observation {obs.tolist()}"
    if not ((obs >= space.low).all() and (obs <= space.high).all()):
        return f"observation outside observation_space: {obs.tolist()}"
    return None


def _info_problem(info) -> str | None:
    for k, v in info.items():
        if isinstance(v, float):
            if not math.isfinite(v):
                return f"info[{k!r}] = {v!r}"
        elif isinstance(v, np.ndarray) and v.dtype.kind == "f":
            if not np.isfinite(v).all():
                return f"info[{k!r}] = {v.tolist()!r}"
    return None


class _Stats:
    """Counters of one env id (plain ints and short lists: JSON-ready)."""

    def __init__(self):
        self.c = dict(
            steps=0,
            accepted=0,
            refused=0,
            clipped_steps=0,
            resets=0,
            extreme_resets=0,
            divergences=0,
            terminations=0,
            truncations=0,
            nonfinite=0,
            outside_space=0,
            info_nonfinite=0,
            exceptions=0,
            not_refused=0,
            wrong_refusal=0,
            refusal_changed_state=0,
            clip_mismatch=0,
            divergence_not_undone=0,
            policy_bad_actions=0,
        )
        self.invalid = {k: 0 for k in INVALID_KINDS}
        self.extreme = {k: 0 for k in EXTREME_KINDS}
        #: boolean info entries that were true on terminating steps (their causes)
        self.termination_flags: dict[str, int] = {}
        self.samples: dict[str, list[str]] = {}

    def problem(self, kind: str, msg: str) -> None:
        self.c[kind] += 1
        lst = self.samples.setdefault(kind, [])
        if len(lst) < MAX_SAMPLES:
            lst.append(msg[:400])


# --- the drivers: predict policies -----------------------------------------------------


class _RandomDriver:
    """Uniform random actions, ``EXTREME_SHARE`` of them extreme (clipped);
    ``expected`` is the clipped fraction the env must report for the last one."""

    def __init__(self, low, high, rng, st: _Stats):
        self.low, self.high, self.rng, self.st = low, high, rng, st
        self.expected, self.last = 0.0, None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        rng = self.rng
        if rng.random() < EXTREME_SHARE / (1.0 - INVALID_SHARE):
            kind = EXTREME_KINDS[rng.integers(len(EXTREME_KINDS))]
            self.st.extreme[kind] += 1
            action = _extreme_action(kind, self.low, self.high, rng)
            self.expected = _expected_clip(action, self.low, self.high)
        else:
            action, self.expected = rng.uniform(self.low, self.high), 0.0
        self.last = action
        return action, None


class _Guarded:
    """A reference policy whose exceptions and bad actions (non-finite or
    outside the box) are findings; a bad action is replaced by a valid one."""

    expected = 0.0  # policies clip to the box themselves

    def __init__(self, name, policy, low, high, st: _Stats, where: str):
        self.name, self.policy, self.low, self.high = name, policy, low, high
        self.st, self.where = st, where
        self.last = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        low, high = self.low, self.high
        try:
            action, state = self.policy.predict(observation, state, episode_start)
        except Exception as exc:  # noqa: BLE001 - any exception is a finding
            self.st.problem(
                "exceptions",
                f"{self.where}: {self.name}.predict raised {type(exc).__name__}: {exc}",
            )
            action = np.zeros_like(low)
        a = np.asarray(action)
        if a.shape != low.shape or not np.isfinite(a).all() or (a < low).any() or (a > high).any():
            self.st.problem(
                "policy_bad_actions", f"{self.where}: {self.name} returned {a.tolist()!r}"
            )
            action = np.clip(np.nan_to_num(a.astype(float).reshape(low.shape)), low, high)
        self.last = action
        return action, state


# --- one configuration ---------------------------------------------------------------


class _ConfigRun:
    """One configuration driven for ``budget`` step calls (module docstring):
    segments of one driver (random or a policy) at a time, invalid actions
    interleaved, every step checked."""

    def __init__(self, env_id, name, kwargs, budget, rng, st: _Stats, progress=None):
        self.t0 = time.perf_counter()
        self.env = gym.make(env_id, disable_env_checker=True, **kwargs)
        self.base = base = self.env.unwrapped
        self.space_o = base.observation_space
        space_a = base.action_space
        self.low, self.high = space_a.low.astype(np.float64), space_a.high.astype(np.float64)
        self.rng, self.st, self.progress, self.budget = rng, st, progress, budget
        self.where = f"{env_id} [{name}]"
        self.short = base.env_id.split("/")[-1]
        self.drivers, skipped = {"random": _RandomDriver(self.low, self.high, rng, st)}, {}
        for pname in controllers.names(env_id):
            try:
                policy = controllers.make(pname, self.env)
            except ValueError as exc:
                skipped[pname] = str(exc)
                continue
            self.drivers[pname] = _Guarded(pname, policy, self.low, self.high, st, self.where)
        policies = [p for p in self.drivers if p != "random"]
        self.remaining = {
            "random": budget - int(round(POLICY_SHARE * budget)) if policies else budget
        }
        share = budget - self.remaining["random"]
        for i, pname in enumerate(policies):
            self.remaining[pname] = share // len(policies) + (1 if i < share % len(policies) else 0)
        self.rec = {
            "name": name,
            "kwargs": repr(kwargs),
            "steps": 0,
            "resets": 0,
            "divergences": 0,
            "policies": {p: 0 for p in policies},
            "skipped_policies": skipped,
        }
        self.obs = self.info = None

    # --- resets and refused actions

    def reset(self) -> None:
        st, rng = self.st, self.rng
        for _ in range(3):
            opts = _extreme_reset(self.base, rng) if rng.random() < EXTREME_RESET_SHARE else None
            try:
                obs, info = self.env.reset(seed=int(rng.integers(2**31)), options=opts)
            except Exception as exc:  # noqa: BLE001 - any exception is a finding
                st.problem(
                    "exceptions",
                    f"{self.where}: reset(options={opts!r}) raised {type(exc).__name__}: {exc}",
                )
                continue
            st.c["resets"] += 1
            self.rec["resets"] += 1
            st.c["extreme_resets"] += bool(opts)
            p = _obs_problem(obs, self.space_o)
            if p:
                st.problem(
                    "nonfinite" if "non-finite" in p else "outside_space",
                    f"{self.where}: reset: {p}",
                )
            p = _info_problem(info)
            if p:
                st.problem("info_nonfinite", f"{self.where}: reset: {p}")
            self.obs, self.info = obs, info
            return
        raise RuntimeError(f"{self.where}: reset failed three times")

    def try_invalid(self) -> bool:
        """One invalid action; False if it was (wrongly) accepted: the state moved on."""
        st, where = self.st, self.where
        kind = INVALID_KINDS[self.rng.integers(len(INVALID_KINDS))]
        st.invalid[kind] += 1
        bad = _invalid_action(kind, self.low, self.high, self.rng)
        before = _snapshot(self.base)
        st.c["steps"] += 1
        try:
            self.env.step(bad)
        except ValueError as exc:
            st.c["refused"] += 1
            msg = str(exc)
            if self.short not in msg or (
                kind in ("nan", "inf", "-inf") and "nan" not in msg and "inf" not in msg
            ):
                st.problem("wrong_refusal", f"{where}: {kind}: message {msg[:200]!r}")
        except Exception as exc:  # noqa: BLE001
            st.problem("wrong_refusal", f"{where}: {kind}: {type(exc).__name__}: {exc}")
        else:
            st.problem("not_refused", f"{where}: {kind} action {bad!r} was accepted")
            return False  # no comparison
        if _snapshot(self.base) != before:
            st.problem("refusal_changed_state", f"{where}: {kind}: state changed")
        return True

    # --- steps

    def count(self, driver: str) -> None:
        """One unit of ``driver``'s budget used (a step or an invalid attempt)."""
        self.remaining[driver] -= 1
        self.rec["steps"] += 1

    def check_step(self, name, driver, step) -> None:
        st, where = self.st, self.where
        st.c["steps"] += 1
        st.c["accepted"] += 1
        self.count(name)
        if name != "random":
            self.rec["policies"][name] += 1
        obs, info = step.obs, step.info
        p = _obs_problem(obs, self.space_o)
        if p:
            st.problem("nonfinite" if "non-finite" in p else "outside_space", f"{where}: {p}")
        if not (isinstance(step.reward, float) and math.isfinite(step.reward)):
            st.problem("nonfinite", f"{where}: reward {step.reward!r}")
        p = _info_problem(info)
        if p:
            st.problem("info_nonfinite", f"{where}: {p}")
        clipped = info.get("clipped_fraction")
        if clipped != driver.expected:
            st.problem(
                "clip_mismatch",
                f"{where}: action {driver.last!r}: clipped_fraction "
                f"{clipped!r}, expected {driver.expected!r}",
            )
        st.c["clipped_steps"] += bool(clipped)
        if info.get("diverged"):
            st.c["divergences"] += 1
            self.rec["divergences"] += 1
            if not step.terminated or not np.array_equal(obs, self.obs):
                st.problem(
                    "divergence_not_undone",
                    f"{where}: diverged step returned "
                    f"terminated={step.terminated} and a new "
                    "observation",
                )
        if step.terminated:
            st.c["terminations"] += 1
            for k, v in info.items():
                if isinstance(v, (bool, np.bool_)) and v:
                    st.termination_flags[k] = st.termination_flags.get(k, 0) + 1
        elif step.truncated:
            st.c["truncations"] += 1
        self.obs, self.info = obs, info

    def segment(self, name: str, length: int) -> None:
        """``length`` units of ``name``'s budget: rollouts of that driver from
        the current state (a new one after every episode end)."""
        driver = self.drivers[name]
        p_invalid = INVALID_SHARE if name == "random" else 0.5 * INVALID_SHARE
        left = [length]
        moved = [False]  # an invalid action was accepted: the state moved on

        def on_step(step):
            if step.index:
                self.check_step(name, driver, step)
                left[0] -= 1
            if step.terminated or step.truncated:
                return True
            # invalid attempts interleave with every driver (half as often
            # under a policy); the policy's state is unaffected by them
            while left[0] > 0 and self.rng.random() < p_invalid:
                self.count(name)
                left[0] -= 1
                if not self.try_invalid():
                    moved[0] = True
                    return True
            return left[0] <= 0

        while left[0] > 0:
            moved[0] = False
            try:
                trace = rollout(self.env, driver, start=(self.obs, self.info), on_step=on_step)
            except Exception as exc:  # noqa: BLE001 - from env.step: a finding
                self.st.c["steps"] += 1
                self.count(name)
                left[0] -= 1
                self.st.problem(
                    "exceptions",
                    f"{self.where}: step({driver.last!r}) raised {type(exc).__name__}: {exc}",
                )
                self.reset()
                continue
            if trace.done or moved[0]:
                self.reset()

    def run(self) -> dict:
        self.reset()
        rng, last_report = self.rng, time.perf_counter()
        while sum(self.remaining.values()) > 0:
            names = [k for k, v in self.remaining.items() if v > 0]
            w = np.array([self.remaining[k] for k in names], dtype=float)
            name = names[rng.choice(len(names), p=w / w.sum())]
            self.segment(name, min(self.remaining[name], int(10 ** rng.uniform(1.0, 3.3))))
            if self.progress is not None and time.perf_counter() - last_report > 30.0:
                last_report = time.perf_counter()
                self.progress(
                    f"{self.where}: {self.rec['steps']}/{self.budget} steps, "
                    f"{self.rec['steps'] / (last_report - self.t0):.0f}/s, "
                    f"RSS {rss_mb():.1f} MB"
                )
        self.env.close()
        rec = self.rec
        rec["seconds"] = time.perf_counter() - self.t0
        rec["steps_per_s"] = rec["steps"] / rec["seconds"] if rec["seconds"] > 0 else 0.0
        return rec


def _run_config(env_id, name, kwargs, budget, rng, st: _Stats, progress=None) -> dict:
    """Drive one configuration for ``budget`` step calls; returns its record."""
    return _ConfigRun(env_id, name, kwargs, budget, rng, st, progress).run()


def _merge(into: dict, rec: dict) -> None:
    for k in ("steps", "resets", "divergences", "seconds"):
        into[k] += rec[k]
    for p, n in rec["policies"].items():
        into["policies"][p] = into["policies"].get(p, 0) + n
    into["skipped_policies"].update(rec["skipped_policies"])


# --- rendering -------------------------------------------------------------------------


def soak_render(
    env_id, frames=RENDER_FRAMES, cycles=RENDER_CYCLES, width=480, height=480, seed=0, warmup=None
) -> dict:
    """``frames`` rgb_array frames under load (after ``warmup`` frames, None:
    RENDER_WARMUP), then ``cycles`` make/render/close (after one more).

    Args:
        env_id: the env id.
        frames: frames rendered under load (random actions between them).
        cycles: make/render/close cycles.
        width: the frame width [px].
        height: the frame height [px].
        seed: the seed of the resets and the random actions.
        warmup: frames rendered before measuring (None: ``RENDER_WARMUP``).

    Returns:
        The frame counts and rate, RSS [MB] and open descriptors before and after
            the frames and the cycles, and ``close_releases_renderer``.
    """
    warmup = RENDER_WARMUP if warmup is None else int(warmup)
    env = gym.make(
        env_id, render_mode="rgb_array", width=width, height=height, disable_env_checker=True
    )
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    space = env.action_space

    def frame():
        _, _, term, trunc, _ = env.step(rng.uniform(space.low, space.high))
        if term or trunc:
            env.reset(seed=int(rng.integers(2**31)))
        return env.render()

    for _ in range(warmup):
        frame()
    rss0, fd0 = _measure()
    t0 = time.perf_counter()
    shapes_ok = 0
    for _ in range(frames):
        img = frame()
        shapes_ok += img is not None and img.shape == (height, width, 3) and img.dtype == np.uint8
    seconds = time.perf_counter() - t0
    rss1, fd1 = _measure()
    renderer = env.unwrapped.renderer
    env.close()
    released = (
        env.unwrapped.renderer is None
        and renderer is not None
        and renderer._gl_context is None
        and renderer._mjr_context is None
    )

    def cycle(i):
        e = gym.make(
            env_id, render_mode="rgb_array", width=width, height=height, disable_env_checker=True
        )
        e.reset(seed=i)
        e.render()
        e.close()

    cycle(cycles)  # warm-up cycle
    rss2, fd2 = _measure()
    for i in range(cycles):
        cycle(i)
    rss3, fd3 = _measure()
    return {
        "frames": frames,
        "frames_ok": int(shapes_ok),
        "width": width,
        "height": height,
        "seconds": seconds,
        "fps": frames / seconds if seconds > 0 else 0.0,
        "rss_before_mb": rss0,
        "rss_after_mb": rss1,
        "rss_growth_mb": rss1 - rss0,
        "fds_before": fd0,
        "fds_after": fd1,
        "close_releases_renderer": bool(released),
        "cycles": cycles,
        "cycle_rss_before_mb": rss2,
        "cycle_rss_after_mb": rss3,
        "cycle_rss_growth_mb": rss3 - rss2,
        "cycle_fds_before": fd2,
        "cycle_fds_after": fd3,
    }


# --- the soak ----------------------------------------------------------------------------


def soak(
    steps,
    env_ids,
    seed=0,
    progress=None,
    *,
    render_frames=None,
    render_cycles=None,
    render_size=(480, 480),
) -> dict:
    """Run the soak (module docstring); returns a JSON-serialisable report.

    Args:
        steps: step calls per env id, shared equally by its configurations
            (:func:`configurations`).
        env_ids: ids to soak (None: ctrlgym's).
        seed: the seed of every random choice.
        progress: a callable taking one message (None: silent).
        render_frames: frames of the rendering part (None: ``RENDER_FRAMES``;
            0 skips the rendering part).
        render_cycles: make/render/close cycles (None: ``RENDER_CYCLES``).
        render_size: (width, height) [px] of the rendered frames.

    Returns:
        The report: the settings, per env the counts, checks, memory and
            rendering (``envs``), and the MuJoCo warnings.

    Raises:
        ValueError: ``steps`` below 1 or an env id not registered.
    """
    render_frames = RENDER_FRAMES if render_frames is None else int(render_frames)
    render_cycles = RENDER_CYCLES if render_cycles is None else int(render_cycles)
    steps = int(steps)
    if steps < 1:
        raise ValueError(f"soak: steps must be >= 1, got {steps!r}")
    env_ids = list(ENV_IDS) if env_ids is None else list(env_ids)
    for env_id in env_ids:
        if env_id not in gym.registry:
            raise ValueError(f"soak: unknown env {env_id!r}; known: {list(ENV_IDS)}")
    say = progress or (lambda msg: None)
    mj_warnings = {"count": 0, "samples": []}

    def on_warning(msg):
        mj_warnings["count"] += 1
        if len(mj_warnings["samples"]) < MAX_SAMPLES:
            mj_warnings["samples"].append(str(msg))

    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(on_warning)
    report = {
        "steps_per_env": steps,
        "seed": int(seed),
        "env_ids": env_ids,
        "limits": {"rss_growth_mb": RSS_GROWTH_LIMIT_MB, "fd_growth": FD_GROWTH_LIMIT},
        "render": {"frames": render_frames, "cycles": render_cycles, "size": list(render_size)},
        "shares": {
            "policies": POLICY_SHARE,
            "invalid": INVALID_SHARE,
            "extreme": EXTREME_SHARE,
            "extreme_resets": EXTREME_RESET_SHARE,
            "warmup": WARMUP_SHARE,
        },
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "rss_process_start_mb": rss_mb(),
        "envs": [],
    }
    t_all = time.perf_counter()
    try:
        for e_index, env_id in enumerate(env_ids):
            report["envs"].append(
                _soak_env(
                    env_id,
                    e_index,
                    steps,
                    seed,
                    say,
                    mj_warnings,
                    render_frames,
                    render_cycles,
                    render_size,
                )
            )
    finally:
        mujoco.set_mju_user_warning(previous_handler)
    report["seconds"] = time.perf_counter() - t_all
    report["rss_process_end_mb"] = rss_mb()
    report["mujoco_warnings"] = mj_warnings["count"]
    report["mujoco_warning_samples"] = mj_warnings["samples"]
    return report


def _budgets(n: int, steps: int) -> list[int]:
    """``steps`` split into ``n`` near-equal integer budgets."""
    return [steps // n + (1 if i < steps % n else 0) for i in range(n)]


def _soak_env(
    env_id, e_index, steps, seed, say, mj_warnings, render_frames, render_cycles, render_size
) -> dict:
    configs = configurations(env_id)
    budgets = _budgets(len(configs), steps)
    st = _Stats()
    warn0 = mj_warnings["count"]
    rss_start, fds_start = _measure()
    t0 = time.perf_counter()
    say(
        f"{env_id}: {steps} steps over {len(configs)} configurations "
        f"({', '.join(f'{c[0]} {b}' for c, b in zip(configs, budgets))})"
    )
    # pass 1: warm-up, every configuration once
    warm = [min(b, max(WARMUP_MIN, int(round(WARMUP_SHARE * b)))) for b in budgets]
    totals = {}
    for c_index, ((name, kwargs), w) in enumerate(zip(configs, warm)):
        rng = np.random.default_rng([seed, e_index, c_index, 0])
        totals[name] = _run_config(env_id, name, kwargs, w, rng, st, say)
    rss_warm, fds_warm = _measure()
    say(f"{env_id}: warm-up {sum(warm)} steps done, RSS {rss_warm:.1f} MB, {fds_warm} fds")
    rss_trace = [rss_warm]
    # pass 2: the rest of every configuration's budget, on fresh instances
    for c_index, ((name, kwargs), b, w) in enumerate(zip(configs, budgets, warm)):
        if b - w <= 0:
            continue
        say(f"{env_id} [{name}]: {b - w} steps")
        rng = np.random.default_rng([seed, e_index, c_index, 1])
        _merge(totals[name], _run_config(env_id, name, kwargs, b - w, rng, st, say))
        rss_trace.append(_measure()[0])
    seconds = time.perf_counter() - t0
    rss_end, fds_end = _measure()
    configs_out = []
    for (name, _), b in zip(configs, budgets):
        r = totals[name]
        r.update(
            share=b / steps,
            budget=b,
            steps_per_s=r["steps"] / r["seconds"] if r["seconds"] > 0 else 0.0,
        )
        configs_out.append(r)
    out = {
        "env_id": env_id,
        **st.c,
        "seconds": seconds,
        "steps_per_s": st.c["steps"] / seconds if seconds > 0 else 0.0,
        "invalid_kinds": st.invalid,
        "extreme_kinds": st.extreme,
        "termination_flags": st.termination_flags,
        "policy_steps": _policy_steps(configs_out),
        "skipped_policies": {
            f"{r['name']}:{p}": m for r in configs_out for p, m in r["skipped_policies"].items()
        },
        "configs": configs_out,
        "samples": st.samples,
        "mujoco_warnings": mj_warnings["count"] - warn0,
        "rss_start_mb": rss_start,
        "rss_warm_mb": rss_warm,
        "rss_end_mb": rss_end,
        "rss_max_after_warm_mb": max(rss_trace + [rss_end]),
        "rss_growth_mb": rss_end - rss_warm,
        "fds_start": fds_start,
        "fds_warm": fds_warm,
        "fds_end": fds_end,
    }
    say(
        f"{env_id}: {st.c['steps']} steps in {seconds:.0f} s ({out['steps_per_s']:.0f}/s), "
        f"RSS {rss_warm:.1f} -> {rss_end:.1f} MB"
    )
    if render_frames:
        say(f"{env_id}: rendering {render_frames} frames at {render_size[0]}x{render_size[1]}")
        out["render"] = soak_render(env_id, render_frames, render_cycles, *render_size, seed=seed)
    return out


def _policy_steps(configs_out) -> dict:
    policies = {}
    for r in configs_out:
        for p, n in r["policies"].items():
            policies[p] = policies.get(p, 0) + n
    return policies


# --- report -----------------------------------------------------------------------------


def violations(report) -> list[str]:
    """One line per violated requirement of the soak (empty: passed).

    Args:
        report: the report of :func:`soak`.

    Returns:
        The violations, one line each.
    """
    bad = []
    lim = report.get("limits", {})
    rss_lim = lim.get("rss_growth_mb", RSS_GROWTH_LIMIT_MB)
    fd_lim = lim.get("fd_growth", FD_GROWTH_LIMIT)
    labels = {
        "nonfinite": "non-finite observations or rewards",
        "outside_space": "observations outside observation_space",
        "info_nonfinite": "non-finite info values",
        "exceptions": "unexpected exceptions",
        "not_refused": "invalid actions accepted",
        "wrong_refusal": "invalid actions refused wrongly (type or message)",
        "refusal_changed_state": "refused actions that changed the state",
        "clip_mismatch": "clipped_fraction different from the clipped entries",
        "divergence_not_undone": "diverged steps not undone",
        "policy_bad_actions": "policy actions non-finite or outside the action box",
    }
    for e in report["envs"]:
        eid = e["env_id"]
        for key, label in labels.items():
            if e.get(key, 0):
                sample = (e.get("samples", {}).get(key) or [""])[0]
                bad.append(f"{eid}: {e[key]} {label}" + (f" (e.g. {sample})" if sample else ""))
        if e["steps"] < report["steps_per_env"]:
            bad.append(f"{eid}: ran {e['steps']} of {report['steps_per_env']} steps")
        if e["rss_growth_mb"] > rss_lim:
            bad.append(
                f"{eid}: resident memory grew {e['rss_growth_mb']:.1f} MB after warm-up "
                f"(limit {rss_lim} MB)"
            )
        if e["fds_end"] - e["fds_warm"] > fd_lim:
            bad.append(f"{eid}: open file descriptors grew from {e['fds_warm']} to {e['fds_end']}")
        r = e.get("render")
        if r:
            if r["frames_ok"] != r["frames"]:
                bad.append(
                    f"{eid}: {r['frames'] - r['frames_ok']} of {r['frames']} frames "
                    "were not (height, width, 3) uint8"
                )
            if r["rss_growth_mb"] > rss_lim:
                bad.append(
                    f"{eid}: rendering {r['frames']} frames grew RSS by "
                    f"{r['rss_growth_mb']:.1f} MB (limit {rss_lim} MB)"
                )
            if r["fds_after"] - r["fds_before"] > fd_lim:
                bad.append(
                    f"{eid}: rendering opened file descriptors ({r['fds_before']} -> "
                    f"{r['fds_after']})"
                )
            if not r["close_releases_renderer"]:
                bad.append(f"{eid}: close() did not release the renderer")
            if r["cycle_rss_growth_mb"] > rss_lim:
                bad.append(
                    f"{eid}: {r['cycles']} make/render/close cycles grew RSS by "
                    f"{r['cycle_rss_growth_mb']:.1f} MB (limit {rss_lim} MB)"
                )
            if r["cycle_fds_after"] - r["cycle_fds_before"] > fd_lim:
                bad.append(
                    f"{eid}: {r['cycles']} make/render/close cycles leaked file "
                    f"descriptors ({r['cycle_fds_before']} -> {r['cycle_fds_after']})"
                )
    return bad


def _n(x) -> str:
    return f"{x:,}"


def _format_render(r) -> str:
    """The rendering line of one env."""
    return (
        f"render: {r['frames']} frames {r['width']}x{r['height']} in {r['seconds']:.1f} s "
        f"({r['fps']:.0f} frames/s), RSS {r['rss_before_mb']:.1f} -> {r['rss_after_mb']:.1f} MB "
        f"({r['rss_growth_mb']:+.2f}), fds {r['fds_before']} -> {r['fds_after']}; "
        f"close() releases the renderer: {r['close_releases_renderer']}; {r['cycles']} "
        f"make/render/close: RSS {r['cycle_rss_before_mb']:.1f} -> "
        f"{r['cycle_rss_after_mb']:.1f} MB ({r['cycle_rss_growth_mb']:+.2f}), fds "
        f"{r['cycle_fds_before']} -> {r['cycle_fds_after']}"
    )


def _format_env(e) -> list[str]:
    """The section of one env: counts, checks, memory, configurations."""
    lines = []
    lines += [
        "",
        f"## {e['env_id']}: {_n(e['steps'])} steps in {e['seconds']:.0f} s "
        f"({e['steps_per_s']:.0f} steps/s)",
        "",
        "| accepted | refused | clipped | resets (extreme) | divergences | terminations "
        "| truncations | non-finite | outside space | exceptions | MuJoCo warnings |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        f"| {_n(e['accepted'])} | {_n(e['refused'])} | {_n(e['clipped_steps'])} "
        f"| {_n(e['resets'])} ({_n(e['extreme_resets'])}) | {_n(e['divergences'])} "
        f"| {_n(e['terminations'])} | {_n(e['truncations'])} "
        f"| {e['nonfinite'] + e['info_nonfinite']} | {e['outside_space']} "
        f"| {e['exceptions']} | {_n(e['mujoco_warnings'])} |",
    ]
    other = {
        k: e[k]
        for k in (
            "not_refused",
            "wrong_refusal",
            "refusal_changed_state",
            "clip_mismatch",
            "divergence_not_undone",
            "policy_bad_actions",
        )
    }
    lines.append("checks: " + ", ".join(f"{k} {v}" for k, v in other.items()))
    if e.get("termination_flags"):
        lines.append(
            "true at terminations: "
            + ", ".join(f"{k} {_n(v)}" for k, v in sorted(e["termination_flags"].items()))
        )
    lines.append("refused by kind: " + ", ".join(f"{k} {v}" for k, v in e["invalid_kinds"].items()))
    lines.append(
        "extreme (clipped) by kind: " + ", ".join(f"{k} {v}" for k, v in e["extreme_kinds"].items())
    )
    lines.append(
        f"memory: RSS {e['rss_start_mb']:.1f} MB at start, {e['rss_warm_mb']:.1f} MB "
        f"after warm-up, {e['rss_end_mb']:.1f} MB at end (growth "
        f"{e['rss_growth_mb']:+.1f} MB, max after warm-up "
        f"{e['rss_max_after_warm_mb']:.1f} MB); open fds {e['fds_start']} / "
        f"{e['fds_warm']} / {e['fds_end']}"
    )
    lines += [
        "",
        "| configuration | share | steps | steps/s | resets | divergences |",
        "|---|---|---|---|---|---|",
    ]
    for c in e["configs"]:
        lines.append(
            f"| {c['name']} | {c['share']:.0%} | {_n(c['steps'])} "
            f"| {c['steps_per_s']:.0f} | {_n(c['resets'])} | {_n(c['divergences'])} |"
        )
    lines.append("policy steps: " + ", ".join(f"{p} {_n(n)}" for p, n in e["policy_steps"].items()))
    for k, m in e["skipped_policies"].items():
        lines.append(f"skipped {k}: {m}")
    r = e.get("render")
    if r:
        lines.append(_format_render(r))
    for key, msgs in e["samples"].items():
        for m in msgs[:3]:
            lines.append(f"  {key}: {m}")
    return lines


def format_soak(report) -> str:
    """The report as text: per env the counts, rates, memory and rendering.

    Args:
        report: the report of :func:`soak`.

    Returns:
        The text, Markdown tables per env.
    """
    lines = [
        f"soak: {_n(report['steps_per_env'])} steps per env, seed {report['seed']} "
        f"(MuJoCo {report['mujoco']}, Python {report['python']}); "
        f"{report['seconds']:.0f} s in total",
        f"limits: RSS growth after warm-up <= {report['limits']['rss_growth_mb']} MB, "
        f"open file descriptors must not grow; policies drive "
        f"{report['shares']['policies']:.0%} of every configuration, "
        f"{report['shares']['invalid']:.0%}/{report['shares']['extreme']:.0%} of the random "
        f"steps are invalid/extreme actions, {report['shares']['extreme_resets']:.0%} of the "
        "resets start at the edge of validity",
    ]
    for e in report["envs"]:
        lines += _format_env(e)
    lines.append("")
    lines.append(
        f"MuJoCo warnings during the soak: {_n(report['mujoco_warnings'])} (captured, not "
        "printed; each is a provoked blow-up that the env undid)"
    )
    return "\n".join(lines)

"""A training-only reward curriculum, with the replay rewards recomputed.

Every ctrlgym env sums its reward from named terms and reports each one in
``info["reward_<term>"]`` (the arm's ``objective`` and ``torque``, the FJR's
``error`` and ``torque``, the multirotors' ``pos``, ``vel``, ``att``,
``rate``, ``thrust`` and ``crash``). A curriculum scales those terms during
training, in stages:

    curriculum: [[0, {thrust: 0.1}], [100000, {thrust: 0.5}], [200000, {}]]

means: from step 0 the ``thrust`` term counts 0.1 times, from step 100 000
half, from step 200 000 fully (a term not named in a stage counts once).
A stage may also name ``bonus``: a constant added to every step's training
reward (an "alive" reward, as Eschmann et al.'s +2 per step, with which an
early termination costs the bonus of the steps it forgoes). The training
reward of step t in stage s is r'_t = sum_k c_{s,k} r_{t,k} + b_s
(docs/theory.md (140)). This is what Eschmann, Albani & Loianno (2024) do
when they raise the action and velocity weights every 10^5 steps; as they
do, an off-policy learner's replay buffer keeps every transition's terms
(:class:`TermReplayBuffer`) and its rewards are recomputed with the new
multipliers when a stage begins, so that old and new transitions are
valued by one reward.

The curriculum is training-only: the env and its reward are unchanged (the
monitor files and every evaluation see the env's own reward); a run records
the schedule in ``config.yaml``.

- :func:`parse_schedule`: the one check of a schedule;
- :class:`RewardCurriculum`: an SB3 ``VecEnvWrapper`` returning r' (and each
  transition's term vector in ``info["reward_terms"]``);
- :class:`TermReplayBuffer`: SB3's ``ReplayBuffer`` that stores the term
  vectors and can ``relabel`` its rewards;
- :class:`CurriculumCallback`: moves the wrapper (and the buffer) to the
  stage of the current step.
"""

from __future__ import annotations

import numbers

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper

PREFIX = "reward_"
#: the stage key of the constant per-step bonus b_s (not an env term)
BONUS = "bonus"
#: the largest reward multiplier of a curriculum stage
MAX_MULTIPLIER = 1e6


def parse_schedule(value) -> list[tuple[int, dict[str, float]]]:
    """``[[step, {term: multiplier}], ...]`` -> sorted (step, {term: float})
    stages; the first must start at step 0, steps strictly increase,
    multipliers are finite and >= 0. ``ValueError`` names what is wrong.

    Args:
        value: the schedule, a list of ``[step, {term: multiplier}]``.

    Returns:
        The stages ``[(step, {term: multiplier}), ...]`` in the given
            (increasing) order.

    Raises:
        ValueError: naming the bad stage, step or multiplier.
    """
    what = "curriculum must be a list of [step, {term: multiplier}] stages from step 0"
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{what}, got {value!r}")
    stages = []
    for entry in value:
        if not isinstance(entry, (list, tuple)) or len(entry) != 2:
            raise ValueError(f"{what}; bad stage {entry!r}")
        step, mult = entry
        if isinstance(step, bool) or not isinstance(step, numbers.Integral) or step < 0:
            raise ValueError(f"curriculum: a stage's step must be an integer >= 0, got {step!r}")
        if not isinstance(mult, dict):
            raise ValueError(
                f"curriculum: stage {step}: multipliers must be a mapping, got {mult!r}"
            )
        out = {}
        for term, c in mult.items():
            if (
                not isinstance(term, str)
                or isinstance(c, bool)
                or not isinstance(c, numbers.Real)
                or not (0 <= float(c) <= MAX_MULTIPLIER)
            ):
                raise ValueError(
                    f"curriculum: stage {step}: {term!r}: a multiplier must be a finite "
                    f"number >= 0 and <= {MAX_MULTIPLIER:g}, got {c!r}"
                )
            out[term] = float(c)
        stages.append((int(step), out))
    steps = [s for s, _ in stages]
    if steps[0] != 0 or any(b <= a for a, b in zip(steps, steps[1:])):
        raise ValueError(f"curriculum: stage steps must start at 0 and increase, got {steps}")
    return stages


def stage_index(stages, step: int) -> int:
    """The stage in force at training step ``step``.

    Args:
        stages: the stages of :func:`parse_schedule`.
        step: the training step [env steps].

    Returns:
        The index of the last stage starting at or before ``step``.
    """
    i = 0
    for j, (start, _) in enumerate(stages):
        if step >= start:
            i = j
    return i


def check_terms(stages, terms) -> None:
    """Every term a schedule names must be one of the env's ``terms`` (or ``bonus``).

    Args:
        stages: the stages of :func:`parse_schedule`.
        terms: the env's reward term names.

    Raises:
        ValueError: for a term the env does not have, or an env with a term
            named ``bonus``.
    """
    if BONUS in terms:
        raise ValueError(f"curriculum: the env has a reward term named {BONUS!r}")
    named = sorted({t for _, m in stages for t in m if t != BONUS})
    bad = [t for t in named if t not in terms]
    if bad:
        raise ValueError(f"curriculum: unknown reward term(s) {bad}; the env's: {list(terms)}")


def multipliers(stages, index: int, terms) -> np.ndarray:
    """(c_1 .. c_K, b) of stage ``index``: the terms' multipliers, then the bonus.

    Args:
        stages: the stages of :func:`parse_schedule`.
        index: the stage index.
        terms: the env's reward term names, in its order.

    Returns:
        ``(K + 1,)``: each term's multiplier (1 if the stage does not name
            it), then the bonus b (0 if not named).
    """
    m = stages[index][1]
    return np.array([m.get(t, 1.0) for t in terms] + [m.get(BONUS, 0.0)])


class RewardCurriculum(VecEnvWrapper):
    """The curriculum's reward r' = T c on a vectorised env (module docstring).

    ``terms``: the env's reward terms in its order; the term vectors come
    from each world's ``info`` (``reward_<term>``; the native batch's
    :meth:`~.vec.NativeVecEnv.reward_terms` when it is the wrapped env).
    ``info["reward_terms"]`` carries each world's vector (float64, with a
    last entry 1 for the bonus) to the replay buffer. ``stage`` is moved by
    :class:`CurriculumCallback`.
    """

    def __init__(self, venv, stages, terms):
        super().__init__(venv)
        self.stages = stages
        self.terms = tuple(terms)
        check_terms(stages, self.terms)
        self.stage = -1
        self.c = np.ones(len(self.terms) + 1)
        self.set_stage(0)

    def set_stage(self, index: int) -> bool:
        """Enter stage ``index``; True if the multipliers changed.

        Args:
            index: the stage index.

        Returns:
            Whether the multipliers changed (False when ``index`` is the current
                stage).
        """
        if index == self.stage:
            return False
        self.stage = index
        c = multipliers(self.stages, index, self.terms)
        changed = not np.array_equal(c, self.c)
        self.c = c
        return changed

    def _term_matrix(self, infos) -> np.ndarray:
        """(N, K + 1): each world's reward terms, then 1 (the bonus's)."""
        native = getattr(self.venv.unwrapped, "reward_terms", None)
        if native is not None and callable(native):
            terms = native()
            cols = [terms[t] for t in self.terms]
        else:
            cols = [[info[PREFIX + t] for info in infos] for t in self.terms]
        return np.stack([*map(np.asarray, cols), np.ones(self.num_envs)], axis=1)

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, _, dones, infos = self.venv.step_wait()
        T = self._term_matrix(infos)
        infos = list(infos)
        for i in range(self.num_envs):
            infos[i] = dict(infos[i], reward_terms=T[i])
        return obs, (T @ self.c).astype(np.float32), dones, infos


class TermReplayBuffer(ReplayBuffer):
    """SB3's ``ReplayBuffer`` that also stores each transition's reward terms
    (``info["reward_terms"]`` of :class:`RewardCurriculum`, float32) and
    values every transition by its own multipliers ``c``: a stored reward is
    always float32(terms . c) with the c of the stage in force, whether it
    was added before or after :meth:`relabel` moved to a new stage (SB3
    stores the transition of the step that crosses a stage boundary after
    the callbacks ran)."""

    def __init__(self, *args, n_terms: int, **kwargs):
        super().__init__(*args, **kwargs)
        self.n_terms = int(n_terms)
        self.terms = np.zeros((self.buffer_size, self.n_envs, self.n_terms), dtype=np.float32)
        self.c = None  # None: the rewards as given (until the first relabel)

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        """SB3's ``add``, also storing the transitions' term vectors; once
        :meth:`relabel` has set ``c``, the reward stored is float32(terms . c).

        Args:
            obs: the observations, one row per env.
            next_obs: the next observations.
            action: the actions.
            reward: the rewards (used as given until the first relabel).
            done: the dones.
            infos: one info dict per env, each with ``"reward_terms"``.
        """
        terms = np.array([info["reward_terms"] for info in infos], dtype=np.float32)
        self.terms[self.pos] = terms
        if self.c is not None:
            reward = (terms.astype(np.float64) @ self.c).astype(np.float32)
        super().add(obs, next_obs, action, reward, done, infos)

    def relabel(self, c: np.ndarray) -> None:
        """From now on value transitions by ``c``: every stored reward
        becomes terms . c, and so does every one added later.

        Args:
            c: the multipliers ``(K + 1,)`` of :func:`multipliers`.
        """
        self.c = np.asarray(c, dtype=np.float64)
        n = self.buffer_size if self.full else self.pos
        self.rewards[:n] = (self.terms[:n].astype(np.float64) @ self.c).astype(np.float32)


class CurriculumCallback(BaseCallback):
    """At each step, the stage of ``num_timesteps``; on a change of
    multipliers the replay buffer (a :class:`TermReplayBuffer`) is relabelled.
    Logs ``curriculum/stage``."""

    def __init__(self, wrapper: RewardCurriculum):
        super().__init__()
        self.wrapper = wrapper

    def _update(self) -> None:
        i = stage_index(self.wrapper.stages, int(self.model.num_timesteps))
        changed = self.wrapper.set_stage(i)
        buf = getattr(self.model, "replay_buffer", None)
        if isinstance(buf, TermReplayBuffer) and (changed or buf.c is None):
            buf.relabel(self.wrapper.c)
        self.logger.record("curriculum/stage", self.wrapper.stage)

    def _on_training_start(self) -> None:
        self._update()

    def _on_step(self) -> bool:
        self._update()
        return True

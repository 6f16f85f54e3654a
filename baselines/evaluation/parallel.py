"""Evaluations in parallel processes, and the episode bootstrap interval:
shared by ``train.py report`` and ``train.py robustness``.

Each evaluation is :func:`.evaluate.evaluate` of one policy spec on seeded
episodes, so running them in separate processes (spawned, one torch thread
each) gives the same numbers as running them one after the other: the
initial states come from the seeds, not from the process.
"""

from __future__ import annotations

import numpy as np

#: the level of every interval the package reports
CONFIDENCE = 0.95


def evaluate_one(
    env_id: str,
    spec: str,
    episodes: int,
    seed: int,
    env_kwargs: dict,
    gains: dict | None = None,
) -> dict:
    """One policy's evaluation: ``{"episodes", "mean", "std",
    "initial_obs_sha256"}`` (see :func:`.evaluate.evaluate`).

    Args:
        env_id: the registered env id.
        spec: the policy spec.
        episodes: the number of episodes.
        seed: the first reset seed.
        env_kwargs: the env's keywords.
        gains: the controller's gains, or None.

    Returns:
        The policy's entry of the evaluation, with its initial-state hashes.
    """
    from .evaluate import evaluate

    name = spec[5:] if spec.startswith("ctrl:") else spec
    result = evaluate(
        env_id,
        [spec],
        episodes,
        seed,
        env_kwargs=env_kwargs,
        gains={name: gains} if gains else None,
    )
    return {**result["policies"][spec], "initial_obs_sha256": result["initial_obs_sha256"][spec]}


def _worker_init(gym_packages) -> None:
    import torch

    from ...envs.registration import import_gym_packages

    torch.set_num_threads(1)
    import_gym_packages(gym_packages)


def process_pool(jobs: int, gym_packages=()):
    """The pool every parallel evaluation of the package runs in: ``jobs``
    spawned processes (no forked JAX or MuJoCo state), each with one torch
    thread and the ``--gym-packages`` modules imported.

    Args:
        jobs: the number of processes.
        gym_packages: modules each process imports first.

    Returns:
        A :class:`concurrent.futures.ProcessPoolExecutor` (use it in ``with``).
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(
        max_workers=int(jobs),
        mp_context=mp.get_context("spawn"),
        initializer=_worker_init,
        initargs=(list(gym_packages),),
    )


def evaluate_all(work, jobs: int, gym_packages=(), progress=None, errors: bool = False) -> list:
    """:func:`evaluate_one` for each argument tuple ``(env_id, spec,
    episodes, seed, env_kwargs[, gains])`` of ``work``, results in order;
    ``jobs`` processes at a time (``--gym-packages`` modules imported in
    each). ``errors=True``: an evaluation that raises gives its exception
    as its result (the others still run); else the first one raises.

    Args:
        work: the argument tuples of :func:`evaluate_one`.
        jobs: the number of processes (1: in this process).
        gym_packages: modules each process imports first.
        progress: called with a line per evaluation done, or None.
        errors: return exceptions as results instead of raising them.

    Returns:
        One result (or exception) per tuple, in order.

    Raises:
        ValueError: if ``jobs`` is not a positive integer.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    done = []

    def note(i, failed=None):
        done.append(i)
        if progress:
            env_id, spec = work[i][:2]
            how = f"FAILED ({type(failed).__name__})" if failed is not None else "evaluated"
            progress(f"  {how} {spec} on {env_id} ({len(done)}/{len(work)})")

    if jobs == 1 or len(work) <= 1:
        results = []
        for i, w in enumerate(work):
            try:
                results.append(evaluate_one(*w))
            except Exception as exc:
                if not errors:
                    raise
                results.append(exc)
                note(i, exc)
                continue
            note(i)
        return results
    from concurrent.futures import as_completed

    with process_pool(min(int(jobs), len(work)), gym_packages) as pool:
        futures = {pool.submit(evaluate_one, *w): i for i, w in enumerate(work)}
        results = [None] * len(work)
        for f in as_completed(futures):
            i = futures[f]
            exc = f.exception()
            if exc is not None and not errors:
                for other in futures:
                    other.cancel()
                raise exc
            results[i] = exc if exc is not None else f.result()
            note(i, exc)
    return results


def episode_interval(scores, reps: int, seed: int = 0) -> list[float]:
    """[lo, mean, hi]: the mean of ``scores`` with its 95 % percentile
    bootstrap interval (resampling the episodes, ``reps`` times).

    Args:
        scores: the per-episode scores.
        reps: the number of bootstrap resamples.
        seed: the resampling seed.

    Returns:
        ``[lo, mean, hi]``.
    """
    x = np.asarray(scores, dtype=float)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, (reps, x.size))].mean(axis=1)
    a = (1 - CONFIDENCE) / 2
    return [float(np.quantile(means, a)), float(x.mean()), float(np.quantile(means, 1 - a))]

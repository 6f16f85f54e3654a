"""``eval``: policies and trained agents on the same seeded episodes."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ...envs.registration import ARM_ID
from ..evaluation.evaluate import evaluate
from ..evaluation.tables import format_table
from ..rl.rundir import remove_empty
from .common import (
    add_env_kw_and_gains,
    add_episode_seed,
    check_env,
    check_episodes,
    check_seed,
    prepare_dir,
    print_progress,
)


def add_eval(e) -> None:
    """Add the flags of ``eval``: ``--env``, ``--policy`` (required, repeatable),
    ``--episodes``, ``--seed``, ``--env-kw``, ``--set``, ``--out`` and ``--video``.

    Args:
        e: the ``eval`` subparser (:class:`argparse.ArgumentParser`).
    """
    e.add_argument("--env", default=ARM_ID, help=f"env id (default {ARM_ID})")
    e.add_argument(
        "--policy",
        action="append",
        required=True,
        help="policy spec: NAME, ctrl:NAME, sb3:RUN_DIR, zero or random (repeat for several)",
    )
    e.add_argument("--episodes", type=int, default=10)
    add_episode_seed(e, 0)
    add_env_kw_and_gains(e, "joint-damping.D=2.0")
    e.add_argument("--out", default=None, help="output directory (default runs/eval-<time>)")
    e.add_argument(
        "--video",
        action="store_true",
        help="also record the first episode of each policy as an MP4",
    )


def cmd_eval(env_id, policies, episodes, seed, env_kwargs, gains, out, video=False) -> int:
    """``eval``: the policies on the same seeded episodes; prints the table and the
    files written.

    Args:
        env_id: the env id (``--env``).
        policies: the policy specs (``--policy``: NAME, ctrl:NAME, sb3:RUN_DIR, zero
            or random).
        episodes: the number of episodes; episode i is reset with seed ``seed + i``.
        seed: the first episode's seed.
        env_kwargs: the env keywords {key: value} (``--env-kw``, parsed).
        gains: the gains {policy: {key: value}} (``--set``, parsed).
        out: the output directory (None: ``runs/eval-<time>``).
        video: also record the first episode of each policy as an MP4.

    Returns:
        The exit code: 0, or 1 if the results could not be written (the table
            is printed first when the episodes ran).

    Raises:
        UsageError: a bad env id, episode count, seed or output directory, before
            any episode runs.
    """
    check_env(env_id)
    check_episodes(episodes)
    check_seed(seed, episodes=episodes)
    out = Path(out or f"runs/eval-{time.strftime('%Y%m%d-%H%M%S')}")
    created = prepare_dir(out, "--out")  # before any episode runs
    t0 = time.perf_counter()
    try:
        result = evaluate(
            env_id,
            policies,
            episodes,
            seed,
            env_kwargs,
            gains,
            out,
            progress=print_progress,
            video=video,
        )
    except OSError as exc:
        # the episodes ran but their files could not be written: keep the table
        finished = getattr(exc, "result", None)
        if finished is None:
            remove_empty(created)
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print_eval_table(finished)
        print(
            f"error: could not write the results to {out} ({exc}); the table above is "
            "what the episodes gave",
            file=sys.stderr,
        )
        return 1
    except BaseException:
        remove_empty(created)
        raise
    print_eval_table(result)
    print(f"\nwrote {', '.join(result['files'])} ({time.perf_counter() - t0:.1f} s)")
    return 0


def print_eval_table(result: dict) -> None:
    """Print an evaluation's header line (env, episodes, seeds, same initial states)
    and its table.

    Args:
        result: the dict of :func:`ctrlgym.baselines.evaluation.evaluate.evaluate`.
    """
    seed, episodes = result["seed"], result["episodes"]
    print(
        f"\n{result['env_id']}, {episodes} episodes (seeds {seed}..{seed + episodes - 1}), "
        f"same initial states for all policies: {result.get('same_initial_states')}\n"
    )
    print(format_table(result))

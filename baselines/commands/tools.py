"""``bench``, ``soak`` and ``ship``."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym

from ...envs.registration import ENV_IDS
from ..rl.rundir import remove_empty
from ..tools import bench, bench_rl, bench_vec, soak
from .common import (
    MAX_SEED,
    UsageError,
    add_episode_seed,
    check_env,
    check_episodes,
    check_seed,
    prepare_dir,
    print_progress,
)


def add_bench(b) -> None:
    """Add the arguments of ``bench``: the target (all, step, rl, vec or an env),
    ``--steps`` and ``--env`` (repeatable, ``rl`` only).

    Args:
        b: the ``bench`` subparser (:class:`argparse.ArgumentParser`).
    """
    b.add_argument(
        "target",
        nargs="?",
        default="all",
        metavar="all|step|rl|vec|ENV",
        help="all (default): every env; ENV: one env id (or a unique part of one, "
        "e.g. Quadrotor); step: env.step of each env's main case against its raw physics, "
        "medians of interleaved rounds; rl: SB3 PPO training throughput on each env and on "
        f"{bench_rl.YARDSTICK}; vec: the native vector envs (N = 16, 64; 1 and 2 "
        "threads) against one world's raw physics",
    )
    b.add_argument(
        "--steps",
        type=int,
        default=None,
        help="physics steps per measurement (default 20000; rl: env steps, 20480)",
    )
    b.add_argument(
        "--env",
        action="append",
        default=None,
        metavar="ID",
        help=f"rl: measure only this env (repeatable; an id or a unique part of one; "
        f"{bench_rl.YARDSTICK} is always measured first); default: every env",
    )


def add_soak(s) -> None:
    """Add the flags of ``soak``: ``--steps``, ``--env`` (repeatable), ``--seed`` and
    ``--render-frames``.

    Args:
        s: the ``soak`` subparser (:class:`argparse.ArgumentParser`).
    """
    s.add_argument(
        "--steps",
        type=int,
        default=1_000_000,
        help="steps per env id in total across resets (default 1000000)",
    )
    s.add_argument(
        "--env",
        action="append",
        default=None,
        metavar="ID",
        help="env id (repeat; default: ctrlgym's envs and those that --gym-packages registers)",
    )
    s.add_argument("--seed", type=int, default=0, help=f"in [0, {MAX_SEED}] (default 0)")
    s.add_argument(
        "--render-frames",
        type=int,
        default=None,
        metavar="N",
        help=f"frames rendered per env under load (default {soak.RENDER_FRAMES}; "
        "0: no rendering part)",
    )


def add_ship(s) -> None:
    """Add the arguments of ``ship``: the run directory, ``--name``, ``--results``,
    ``--episodes`` and ``--seed``.

    Args:
        s: the ``ship`` subparser (:class:`argparse.ArgumentParser`).
    """
    s.add_argument("run_dir", help="a finished run directory")
    s.add_argument("--name", required=True, help="results/agents/NAME (lower case, digits, . _ -)")
    s.add_argument("--results", default="results", help="the results folder (default results)")
    s.add_argument(
        "--episodes", type=int, default=5, help="episodes of the recorded evaluation (default 5)"
    )
    add_episode_seed(s, 1000)


def cmd_ship(args) -> int:
    """``ship``: copy a finished run's agent into ``RESULTS/agents/NAME`` with a
    recorded evaluation; prints its size, mean return and success rate.

    Args:
        args: the parsed command line; reads ``run_dir``, ``name``, ``results``,
            ``episodes`` and ``seed``.

    Returns:
        The exit code, 0.

    Raises:
        UsageError: a bad episode count or seed, or a results folder that cannot be
            written.
    """
    from ..rl.ship import ship

    check_episodes(args.episodes)
    check_seed(args.seed, episodes=args.episodes)
    created = prepare_dir(Path(args.results) / "agents", "--results")
    try:
        dest = ship(args.run_dir, args.name, args.results, args.episodes, args.seed)
    except BaseException:
        remove_empty(created)
        raise
    rec = json.loads((dest / "evaluation.json").read_text())
    size = sum(f.stat().st_size for f in dest.iterdir())
    print(
        f"shipped {args.run_dir} to {dest} ({size:,} bytes): mean return "
        f"{rec['mean_return']:.6g}, success {100 * rec['success']:.0f} % on "
        f"{len(rec['episodes'])} episodes from seed {args.seed}"
    )
    return 0


def bench_targets(target: str, extra_ids=()) -> list[str]:
    """The env ids of ``bench TARGET``: all, an env id, or a unique part of one.

    Args:
        target: ``all``, a registered env id, or a part (any case) of exactly one
            known env id.
        extra_ids: env ids registered by ``--gym-packages``, known besides
            ctrlgym's.

    Returns:
        The env ids to measure.

    Raises:
        UsageError: a part that matches no known env id, or several.
    """
    known = list(dict.fromkeys([*ENV_IDS, *extra_ids]))
    if target == "all":
        return known
    if target in gym.registry:
        return [target]
    hits = [k for k in known if target.lower() in k.lower()]
    if len(hits) != 1:
        raise UsageError(
            f"bench {target!r} matches {hits or 'no env'}; give all, step, rl, vec or one of {known}"
        )
    return hits


def cmd_bench(target: str, steps, extra_ids=(), envs=None) -> int:
    """``bench``: measure the target's rates and print them as tables.

    Args:
        target: ``all``, ``step``, ``rl``, ``vec``, an env id or a unique part of one.
        steps: physics steps per measurement (``rl``: env steps); None: 20000
            (``rl``: 20480); must be >= 100; refused for ``step`` and ``vec``,
            which time their own rounds.
        extra_ids: env ids registered by ``--gym-packages`` (``all`` and ``rl``
            measure them too).
        envs: ``rl`` only: the envs to measure, ids or unique parts (None: every
            env).

    Returns:
        The exit code, 0.

    Raises:
        UsageError: ``envs`` with a target other than ``rl``, ``steps`` below 100
            or with ``step``/``vec``, or a target that names no single env.
    """
    if envs and target != "rl":
        raise UsageError(f"--env is an option of bench rl, not of bench {target}")
    if steps is not None and target in ("step", "vec"):
        raise UsageError(
            f"--steps is not an option of bench {target}: it times its own rounds "
            "(bench step: 2000 actions per case and round; bench vec: 0.3 s per batch)"
        )
    if steps is None:
        steps = 20480 if target == "rl" else 20000
    if steps < 100:
        raise UsageError(f"--steps must be >= 100, got {steps}")
    if target == "vec":
        print(bench_vec.format_bench_vec(bench_vec.bench_vec()))
        return 0
    if target == "step":
        print(bench.format_bench_step(bench.bench_step()))
        return 0
    if target == "rl":
        env_ids = list(dict.fromkeys([*ENV_IDS, *extra_ids]))
        if envs:
            env_ids = list(dict.fromkeys(i for e in envs for i in bench_targets(e, extra_ids)))
        print(bench_rl.format_bench_rl(bench_rl.bench_rl(steps=steps, env_ids=env_ids)))
        return 0
    print(
        "\n\n".join(
            bench.format_bench(bench.bench_env(env_id, steps=steps))
            for env_id in bench_targets(target, extra_ids)
        )
    )
    return 0


def cmd_soak(steps: int, env_ids, seed: int, extra_ids=(), render_frames=None) -> int:
    """``soak``: run :func:`ctrlgym.baselines.tools.soak.soak`, print its report and
    every violation.

    Args:
        steps: step calls per env id (>= 100).
        env_ids: the env ids to soak (``--env``; None or empty: ctrlgym's and
            ``extra_ids``).
        seed: the soak's seed, in [0, ``MAX_SEED``].
        extra_ids: env ids registered by ``--gym-packages``.
        render_frames: frames rendered per env (None: ``soak.RENDER_FRAMES``; 0: no
            rendering part).

    Returns:
        The exit code: 1 if the soak found a violation, else 0.

    Raises:
        UsageError: ``steps`` below 100, a bad seed, an unknown env id or a negative
            ``render_frames``.
    """
    if steps < 100:
        raise UsageError(f"--steps must be >= 100, got {steps}")
    check_seed(seed)
    env_ids = list(env_ids or dict.fromkeys([*ENV_IDS, *extra_ids]))
    for env_id in env_ids:
        check_env(env_id)
    if render_frames is not None and render_frames < 0:
        raise UsageError(f"--render-frames must be >= 0, got {render_frames}")
    report = soak.soak(
        steps=steps,
        env_ids=env_ids,
        seed=seed,
        progress=print_progress,
        render_frames=render_frames,
    )
    print(soak.format_soak(report))
    bad = soak.violations(report)
    for line in bad:
        print(f"VIOLATION: {line}")
    print("soak: " + ("FAILED" if bad else "passed"))
    return 1 if bad else 0

"""``sweep``, ``tune`` and ``report``: trials on Ray Tune, the hyperparameter search, the
rliable report of sweeps (the ``sweep`` extra).
"""

from __future__ import annotations

import time
from pathlib import Path

from ...envs.registration import ARM_ID
from ..rl.config import parse_overrides
from ..rl.rundir import remove_empty
from .common import (
    DEFAULT_ALGO,
    MAX_SEED,
    UsageError,
    add_episode_seed,
    check_algo,
    check_env,
    check_episodes,
    check_seed,
    prepare_dir,
    print_progress,
    say,
)


def add_sweep(w) -> None:
    """Add the flags of ``sweep``: ``--env`` and ``--algo`` (repeatable), ``--seeds``,
    ``--timesteps``, ``--set``, ``--residual``, ``--name``, ``--address`` and
    ``--resume``.

    Args:
        w: the ``sweep`` subparser (:class:`argparse.ArgumentParser`).
    """
    w.add_argument("--env", action="append", default=None, metavar="ID", help="env id (repeatable)")
    w.add_argument(
        "--algo",
        action="append",
        default=None,
        type=str.lower,
        metavar="ALGO",
        help=f"a learner of train --algo (repeatable; default {DEFAULT_ALGO}, as train's)",
    )
    w.add_argument(
        "--seeds",
        default="0-4",
        help="training seeds: 0-4, 0,3,7 or 2 (default 0-4), each in [0, 2**32), "
        "at most 100000 of them",
    )
    w.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="budget per trial [env steps] (default: each table entry's n_timesteps)",
    )
    w.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        dest="sets",
        help="override a hyperparameter of every trial (as train's --set)",
    )
    w.add_argument(
        "--residual", default=None, metavar="CONTROLLER", help="residual agents on this controller"
    )
    w.add_argument(
        "--name", default=None, help="the sweep's directory runs/sweeps/NAME (default: a timestamp)"
    )
    w.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster (auto, HOST:6379, ray://HOST:10001); "
        "default: start Ray locally with this machine's cores",
    )
    w.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep --name: rerun only the trials that are not done",
    )


def add_tune(u) -> None:
    """Add the flags of ``tune``: ``--env``, ``--algo``, ``--trials``, ``--timesteps``,
    ``--seed``, ``--name``, ``--address`` and ``--resume``.

    Args:
        u: the ``tune`` subparser (:class:`argparse.ArgumentParser`).
    """
    u.add_argument("--env", default=ARM_ID, help=f"env id (default {ARM_ID})")
    u.add_argument(
        "--algo",
        default="ppo",
        type=str.lower,
        help="ppo, sac or td3 (rl_zoo3's search spaces; default ppo)",
    )
    u.add_argument("--trials", type=int, default=20, help="trials to sample (default 20)")
    u.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="budget per trial [env steps] (default: the table entry's n_timesteps)",
    )
    u.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"training seed and TPE seed, in [0, {MAX_SEED}] (default 0)",
    )
    u.add_argument("--name", default=None, help="runs/tune/NAME (default: algo-env-timestamp)")
    u.add_argument("--address", default=None, help="join this Ray cluster (default: local)")
    u.add_argument("--resume", action="store_true", help="continue the search --name")


def add_report(r) -> None:
    """Add the arguments of ``report``: the sweep directories, ``--episodes``,
    ``--seed``, ``--out``, ``--reps``, ``--jobs`` and ``--no-reuse``.

    Args:
        r: the ``report`` subparser (:class:`argparse.ArgumentParser`).
    """
    r.add_argument("sweep_dirs", nargs="+", metavar="SWEEP_DIR", help="sweep or run directories")
    r.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="evaluation episodes per policy (default: the runs' eval_episodes)",
    )
    add_episode_seed(r, 1000)
    r.add_argument("--out", default=None, help="output directory (default SWEEP_DIR/report)")
    r.add_argument("--reps", type=int, default=10_000, help="bootstrap resamples (default 10000)")
    r.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="policies evaluated at once, one process each (default 1; the report does not "
        "depend on it)",
    )
    r.add_argument(
        "--no-reuse",
        action="store_true",
        help="evaluate every agent afresh (default: take a run's own end-of-training "
        "evaluation when it covers the same episodes and the policies recorded with it "
        "still score the same)",
    )


def cmd_sweep(args) -> int:
    """``sweep``: train every (env, algo, seed) as a Ray Tune trial into
    ``runs/sweeps/NAME``, or continue such a sweep with ``--resume``.

    Args:
        args: the parsed command line; reads ``env``, ``algo``, ``seeds``,
            ``timesteps``, ``sets``, ``residual``, ``name``, ``address``,
            ``resume`` and ``gym_packages``.

    Returns:
        The exit code: 0 if every trial is done, else 1.

    Raises:
        UsageError: ``--resume`` without ``--name``, or with a setting that the
            sweep's ``sweep.json`` holds.
    """
    from ..rl import sweep as S

    if args.resume:
        if args.name is None:
            raise UsageError("--resume needs the --name of the sweep to continue")
        for flag, value in (
            ("--env", args.env),
            ("--algo", args.algo),
            ("--timesteps", args.timesteps is not None),
            ("--set", args.sets),
            ("--residual", args.residual),
        ):
            if value:
                raise UsageError(f"{flag} cannot be changed on --resume (sweep.json holds it)")
    if args.name is not None:
        S.sweep_dir_for(args.name)  # a plain directory name ('' is none)
    if args.resume:
        plan = None
    else:
        plan = S.plan(
            args.env,
            args.algo or [DEFAULT_ALGO],
            S.parse_seeds(args.seeds),
            timesteps=args.timesteps,
            residual=args.residual,
            overrides=parse_overrides(args.sets),
            gym_packages=args.gym_packages,
        )
    name = time.strftime("sweep-%Y%m%d-%H%M%S") if args.name is None else args.name
    status = S.run_sweep(
        plan, S.sweep_dir_for(name), resume=args.resume, address=args.address, out=say
    )
    return 0 if status["done"] == len(status["trials"]) else 1


def cmd_tune(args) -> int:
    """``tune``: the hyperparameter search (rl_zoo3's search space, Optuna TPE) on Ray
    Tune.

    Args:
        args: the parsed command line; reads ``env``, ``algo``, ``trials``,
            ``timesteps``, ``seed``, ``name``, ``address``, ``resume`` and
            ``gym_packages``.

    Returns:
        The exit code, 0.

    Raises:
        UsageError: ``--resume`` without ``--name``, or a bad env id, learner or
            seed.
    """
    from ..rl import hpo
    from ..rl import sweep as S

    if args.resume and args.name is None:
        raise UsageError("--resume needs the --name of the search to continue")
    check_env(args.env)
    check_algo(args.algo)
    check_seed(args.seed)
    if args.name is not None:
        S.sweep_dir_for(args.name)  # a plain directory name
    hpo.tune_hyperparams(
        args.env,
        args.algo,
        args.trials,
        timesteps=args.timesteps,
        name=args.name,
        address=args.address,
        resume=args.resume,
        seed=args.seed,
        gym_packages=args.gym_packages,
        out=say,
    )
    return 0


def cmd_report(args) -> int:
    """``report``: evaluate the agents of sweeps against the analytic controllers and
    print the rliable summary (its tables and figures go to the output directory).

    Args:
        args: the parsed command line; reads ``sweep_dirs``, ``episodes``,
            ``seed``, ``out``, ``reps``, ``jobs``, ``no_reuse`` and
            ``gym_packages``.

    Returns:
        The exit code, 0.

    Raises:
        UsageError: a bad episode count or seed, ``--reps`` below 100, ``--jobs``
            below 1, or an output directory that cannot be written.
    """
    from ..evaluation import report as R

    R.require_rliable()
    if args.episodes is not None:
        check_episodes(args.episodes)
    if args.reps < 100:
        raise UsageError(f"--reps must be at least 100, got {args.reps!r}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be a positive integer, got {args.jobs!r}")
    check_seed(args.seed, episodes=args.episodes)
    created = prepare_dir(Path(args.out), "--out") if args.out is not None else []
    try:
        summary = R.report(
            args.sweep_dirs,
            episodes=args.episodes,
            seed=args.seed,
            out=args.out,
            reps=args.reps,
            progress=print_progress,
            jobs=args.jobs,
            gym_packages=args.gym_packages,
            reuse=not args.no_reuse,
        )
    except BaseException:
        remove_empty(created)  # a failed report leaves no empty folder
        raise
    print(R.format_summary(summary), end="")
    return 0

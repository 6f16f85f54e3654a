"""The ``train.py`` commands (also the ``ctrlgym`` console script and
``python -m ctrlgym.baselines``: the same commands under another name).

This module parses the command line and dispatches; each command lives in
:mod:`ctrlgym.baselines.commands` (``training``: train, list, the default
job; ``evaluation``: eval; ``sweeps``: sweep, tune, report;
``experiments``: reproduce, robustness, starts; ``tools``: bench, soak,
ship; ``common``: the checks and parsing they share).

Every command and its flags: ``python train.py --help``, ``python train.py
COMMAND --help``, and the project's ``docs/commands.md``.

Every command but ``reproduce`` takes ``--gym-packages MODULE [MODULE ...]``
(as rl-baselines3-zoo's flag): the modules are imported before the env id is
resolved, so an env (and its reference policies) registered by a module of
one's own works with every command; ``list``, ``bench all`` and ``soak``
include the envs those modules register.

Values of ``eval``'s ``--env-kw``/``--set`` are parsed as Python literals
(numbers, tuples, True/False, strings) with ``ast.literal_eval``; ``train``'s
``--set`` hyperparameters with ``yaml.safe_load`` (as in the YAML tables).
Nothing is ever passed to ``eval``. Bad input ends with one ``error: ...``
line and exit code 2, before any work starts: env ids, algorithms (any case),
seeds (integers in [0, 2**32), the last episode's too), hyperparameters
(``train``: the env keywords on a built env, the ``policy_kwargs`` keys
against the policy class) and the output or run directory (created and
written to as a probe) are checked first, and nothing is left behind.
Should writing an evaluation's results still fail at the end, its table is
printed first, then one ``error:`` line, exit code 1. An interrupted training run saves itself
and exits 130; one that fails once started (an env raising at a reset, a
full disk) records the failure in its ``config.yaml`` (status failed, the
exception's type and message) and exits 1 with the traceback and the
``train --resume`` that continues it.

Only ``train``, the default job, ``sweep``, ``tune``, ``report`` and ``bench rl``
load torch and SB3; ``sweep``, ``tune`` and ``report`` need the ``sweep``
extra (Ray Tune, Optuna, rliable).
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback

from .commands.common import (
    MAX_SEED,
    UsageError,
    import_gym_packages,
    parse_assignments,
    parse_gains,
)
from .commands.evaluation import add_eval, cmd_eval
from .commands.experiments import (
    add_reproduce,
    add_robustness,
    add_starts,
    cmd_reproduce,
    cmd_robustness,
    cmd_starts,
)
from .commands.sweeps import add_report, add_sweep, add_tune, cmd_report, cmd_sweep, cmd_tune
from .commands.tools import add_bench, add_ship, add_soak, cmd_bench, cmd_ship, cmd_soak
from .commands.training import add_train, cmd_default, cmd_list, cmd_train
from .rl.rundir import TrainingInterrupted


def _run_eval(args, extra):
    return cmd_eval(
        args.env,
        args.policy,
        args.episodes,
        args.seed,
        parse_assignments(args.env_kw, "--env-kw"),
        parse_gains(args.gain),
        args.out,
        args.video,
    )


#: every command, in the order of ``--help``: (name, whether it takes
#: ``--gym-packages``, its help line, the function that adds its arguments
#: (None: it has none), and how it runs from the parsed arguments and the
#: envs that the plugin modules registered)
COMMANDS = (
    ("list", True, "list envs, policies and gains", None, lambda a, extra: cmd_list(extra)),
    (
        "train",
        True,
        "train an SB3 agent into a run directory",
        add_train,
        lambda a, extra: cmd_train(a),
    ),
    ("eval", True, "evaluate policies on the same seeded episodes", add_eval, _run_eval),
    (
        "reproduce",
        False,
        "reproduce a classic control experiment as figures",
        add_reproduce,
        lambda a, extra: cmd_reproduce(a.experiment, a.out, a.seconds, a.agent, a.group, a.jobs),
    ),
    (
        "bench",
        True,
        "env.step's physics rate vs raw mj_step, per env and variant",
        add_bench,
        lambda a, extra: cmd_bench(a.target, a.steps, extra, a.env),
    ),
    (
        "sweep",
        True,
        "train every (env, algo, seed) as a Ray Tune trial (pip install -e '.[sweep]')",
        add_sweep,
        lambda a, extra: cmd_sweep(a),
    ),
    (
        "tune",
        True,
        "hyperparameter search (rl_zoo3's space, Optuna TPE, ASHA) on Ray Tune",
        add_tune,
        lambda a, extra: cmd_tune(a),
    ),
    (
        "report",
        True,
        "evaluate the agents of sweeps against the analytic controllers; "
        "rliable statistics, tables and figures",
        add_report,
        lambda a, extra: cmd_report(a),
    ),
    (
        "ship",
        True,
        "copy a trained agent into the repository's results/agents (<= 1 MB) "
        "with its recorded evaluation",
        add_ship,
        lambda a, extra: cmd_ship(a),
    ),
    (
        "soak",
        True,
        "random and adversarial actions for many steps; "
        "exit 1 on any violation (non-finite value, memory growth)",
        add_soak,
        lambda a, extra: cmd_soak(a.steps, a.env, a.seed, extra, a.render_frames),
    ),
    (
        "robustness",
        True,
        "every policy on the same seeded episodes along a sweep of env keywords "
        "(noise, delay, wind, ...): curves with 95 %% bootstrap bands",
        add_robustness,
        lambda a, extra: cmd_robustness(a),
    ),
    (
        "starts",
        True,
        "fly analytic policies from many seeded starts at once; exit 1 if any "
        "episode fails (each failure listed with its cause)",
        add_starts,
        lambda a, extra: cmd_starts(a),
    ),
)
_RUN = {name: run for name, _, _, _, run in COMMANDS}


def _build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog or "train.py",
        description="ctrlgym: envs, analytic controllers and RL baselines. "
        "Without a command: train the default PPO agent on the redundant arm "
        "(a few minutes on 2 CPU cores) and compare it with the analytic policy.",
    )
    job = p.add_argument_group(
        "the default job (no command)", "these options go before any command"
    )
    job.add_argument(
        "--timesteps",
        type=int,
        default=None,
        dest="job_timesteps",
        metavar="N",
        help="training budget [env steps] (default: the YAML table's n_timesteps; "
        "PPO rounds it up to whole rollouts)",
    )
    job.add_argument(
        "--seed",
        type=int,
        default=None,
        dest="job_seed",
        metavar="S",
        help=f"default 0; in [0, {MAX_SEED}]",
    )
    job.add_argument(
        "--no-progress",
        action="store_true",
        dest="job_no_progress",
        help="no progress bar or lines",
    )
    plugins = argparse.ArgumentParser(add_help=False)
    plugins.add_argument(
        "--gym-packages",
        nargs="+",
        action="extend",
        default=[],
        metavar="MODULE",
        help="import these modules first (they may register envs with "
        "Gymnasium and policies with ctrlgym.controllers.register)",
    )
    sub = p.add_subparsers(dest="command")
    for name, takes_plugins, help_line, add, _ in COMMANDS:
        parser = sub.add_parser(name, parents=[plugins] if takes_plugins else [], help=help_line)
        if add is not None:
            add(parser)
    return p


def main(argv=None, prog: str | None = None) -> int:
    """Run one command; returns the exit code. ``prog``: the name shown in
    usage and help (``train.py``, ``ctrlgym``, ``python -m ctrlgym.baselines``).

    Args:
        argv: the arguments (None: ``sys.argv[1:]``).
        prog: the program name (None: ``train.py``).

    Returns:
        The exit code: 0, 1 (a command or training run that failed), 2 (bad
            input: a ``UsageError``, ``ValueError`` or ``TypeError``), 130
            (interrupted) or 141 (stdout's reader went away).

    Raises:
        SystemExit: from argparse, for ``--help`` and unparsable arguments.
    """
    args = _build_parser(prog).parse_args(argv)
    try:
        if args.command is None:
            return cmd_default(args.job_timesteps, args.job_seed, progress=not args.job_no_progress)
        for flag, value in (
            ("--timesteps", args.job_timesteps is not None),
            ("--seed", args.job_seed is not None),
            ("--no-progress", args.job_no_progress),
        ):
            if value:
                raise UsageError(
                    f"{flag} before the command {args.command!r} is the default job's; "
                    f"give it after the command"
                )
        extra = import_gym_packages(getattr(args, "gym_packages", []))
        return _RUN[args.command](args, extra)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except TrainingInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (``ctrlgym list | head``): no traceback, and
        # none either when Python flushes stdout at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports it
    except Exception as exc:
        run_dir = getattr(exc, "failed_run", None)
        if run_dir is not None:
            # a training run that started and failed (not bad input): where it
            # failed, then one line on what its record says and how to go on
            traceback.print_exception(exc, file=sys.stderr)
            where = getattr(exc, "failure", {})
            print(
                f"error: training failed during {where.get('during')} at step "
                f"{where.get('step')} ({type(exc).__name__}: {exc}); {run_dir}/config.yaml "
                f"records it (status failed); continue with: python train.py train --resume "
                f"{run_dir}",
                file=sys.stderr,
            )
            return 1
        if isinstance(exc, (UsageError, ValueError, TypeError)):
            print(f"error: {exc}", file=sys.stderr)
            return 2
        raise


def main_entry() -> None:
    """The ``ctrlgym`` console script (``[project.scripts]`` in pyproject.toml)."""
    sys.exit(main(prog="ctrlgym"))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""``train``, ``list`` and the default job (``python train.py`` without a command)."""

from __future__ import annotations

from pathlib import Path

from ... import controllers
from ...envs.registration import ARM_ID, ENV_IDS
from ..evaluation.tables import format_table
from ..rl.config import ALGOS, HYPERPARAMS_DIR, parse_overrides, resolve
from ..rl.rundir import default_run_dir, remove_empty
from .common import (
    DEFAULT_ALGO,
    MAX_SEED,
    UsageError,
    budget_text,
    check_algo,
    check_env,
    check_seed,
    prepare_dir,
    with_timesteps,
)

#: What ``python train.py`` with no arguments does: train this agent with the
#: budget of its YAML entry (``baselines/rl/hyperparams/ppo.yml``), then
#: compare it with the env's default analytic policy and ``zero`` on the
#: same ``eval_episodes`` seeded episodes.
DEFAULT_JOB = {"env": ARM_ID, "algo": "ppo", "seed": 0, "overrides": {}}


def add_train(t) -> None:
    """Add the flags of ``train``: ``--env``, ``--algo``, ``--timesteps``, ``--seed``,
    ``--set``, ``--run-dir``, ``--resume``, ``--residual``, ``--device``,
    ``--threads`` and ``--no-progress``.

    Args:
        t: the ``train`` subparser (:class:`argparse.ArgumentParser`).
    """
    t.add_argument("--env", default=ARM_ID, help=f"env id (default {ARM_ID})")
    t.add_argument(
        "--algo",
        default=DEFAULT_ALGO,
        type=str.lower,
        help="ppo, sac, td3 (SB3) or sbx-ppo, sbx-sac, sbx-td3, sbx-tqc, sbx-crossq (SBX), "
        f"any case (default {DEFAULT_ALGO})",
    )
    t.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="training budget [env steps] (default: the YAML table's n_timesteps)",
    )
    t.add_argument("--seed", type=int, default=0, help=f"an integer in [0, {MAX_SEED}]")
    t.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        dest="sets",
        help="override a hyperparameter (YAML value; dotted keys reach into "
        "policy_kwargs, env_kwargs, normalize, residual_gains)",
    )
    t.add_argument("--run-dir", default=None, help="default runs/<algo>-<env>-s<seed>-<time>")
    t.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run in DIR from its newest checkpoint",
    )
    t.add_argument(
        "--residual",
        default=None,
        metavar="CONTROLLER",
        help="residual mode: the agent's action is added to this controller's",
    )
    t.add_argument("--device", default=None, help="torch device (default cpu)")
    t.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch CPU threads (default 1: on 2 cores, 2 threads make SB3 much slower)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar or lines")


def cmd_list(extra_ids=()) -> int:
    """``list``: print every env (ctrlgym's, ``extra_ids`` and any env with registered
    policies) with its policies and their gains [units], the default marked, then
    the RL learners.

    Args:
        extra_ids: env ids registered by ``--gym-packages``.

    Returns:
        The exit code, 0.
    """
    env_ids = list(dict.fromkeys([*ENV_IDS, *extra_ids, *controllers.POLICIES]))
    for env_id in env_ids:
        print(env_id)
        table = controllers.gain_table(env_id)
        if not table:
            print("  no registered policies")
        default = controllers.DEFAULT_POLICY.get(env_id)
        for name, rows in table.items():
            gains = ", ".join(f"{g}={d!r} [{u}]" for g, d, u, _ in rows) or "no gains"
            mark = " (default)" if name == default else ""
            print(f"  {name}{mark}: {gains}")
    print(f"RL algorithms (train --algo): {', '.join(ALGOS)}; hyperparameters in {HYPERPARAMS_DIR}")
    return 0


def cmd_train(args) -> int:
    """``train``: train an SB3 or SBX agent into a run directory, or continue a run
    with ``--resume``; prints the run's end-of-training evaluation.

    Args:
        args: the parsed command line; reads ``env``, ``algo``, ``timesteps``,
            ``seed``, ``sets``, ``run_dir``, ``resume``, ``residual``, ``device``,
            ``threads`` and ``no_progress``.

    Returns:
        The exit code, 0.

    Raises:
        UsageError: with ``--resume``, a setting other than the defaults that the
            run's ``config.yaml`` holds; else a bad env id, learner, seed or
            residual controller, or a run directory that cannot be written (all
            before any work).
    """
    log = print
    if args.resume:
        from ..rl import train as T  # torch and SB3

        for flag, value in (
            ("--env", args.env != ARM_ID),
            ("--algo", args.algo != DEFAULT_ALGO),
            ("--set", args.sets),
            ("--run-dir", args.run_dir),
            ("--residual", args.residual),
            ("--seed", args.seed != 0),
        ):
            if value:
                raise UsageError(
                    f"{flag} cannot be changed on --resume (the run's config.yaml "
                    "holds it); only --timesteps, --device, --threads"
                )
        record = T.resume(
            args.resume,
            timesteps=args.timesteps,
            device=args.device,
            threads=args.threads,
            progress=not args.no_progress,
            log=log,
        )
    else:
        # everything that can be refused is refused before the header and any work
        check_env(args.env)
        check_algo(args.algo)
        check_seed(args.seed)
        overrides = parse_overrides(args.sets)
        cfg = resolve(args.algo, args.env, with_timesteps(overrides, args.timesteps))
        if args.residual is not None and args.residual not in controllers.POLICIES.get(
            args.env, {}
        ):
            raise UsageError(
                f"--residual {args.residual!r} is not a controller of {args.env}; "
                f"known: {list(controllers.POLICIES.get(args.env, {}))}"
            )
        threads = 1 if args.threads is None else args.threads
        device = "cpu" if args.device is None else args.device
        run_dir = Path(args.run_dir or default_run_dir(args.env, args.algo, args.seed))
        created = prepare_dir(run_dir, "--run-dir")
        try:
            from ..rl import train as T  # torch and SB3

            T.set_threads(threads)
            T.check_device(device)
            T.check_run(args.env, args.algo, cfg, args.residual)  # env and policy keywords
            log(
                f"training {args.algo} on {args.env} (seed {args.seed}, torch threads "
                f"{threads}, device {device})"
            )
            record = T.train(
                args.env,
                args.algo,
                timesteps=args.timesteps,
                seed=args.seed,
                overrides=overrides,
                run_dir=run_dir,
                residual=args.residual,
                device=device,
                threads=threads,
                progress=not args.no_progress,
                log=log,
            )
        except BaseException:
            remove_empty(created)  # only if nothing was written
            raise
    print_run_eval(record)
    return 0


def print_run_eval(record) -> None:
    """Print a run's end-of-training evaluation (header, table, files), if it has one.

    Args:
        record: the run's record from training (``env_id`` and, if evaluated,
            ``eval``).
    """
    result = record.get("eval")
    if result:
        print(
            f"\n{record['env_id']}, {result['episodes']} episodes (seeds {result['seed']}.."
            f"{result['seed'] + result['episodes'] - 1}), same initial states for all "
            f"policies: {result['same_initial_states']}\n"
        )
        print(format_table(result))
        print(f"\nwrote {', '.join(result['files'])}")


def cmd_default(timesteps=None, seed=None, progress: bool = True) -> int:
    """The default job, with ``--timesteps``/``--seed`` given before any command.

    Args:
        timesteps: the training budget [env steps] (None: the YAML entry's
            ``n_timesteps``).
        seed: the training seed (None: ``DEFAULT_JOB``'s, 0).
        progress: show the progress bar and lines.

    Returns:
        The exit code, 0.

    Raises:
        UsageError: a bad seed, or a run directory that cannot be written.
    """
    job = DEFAULT_JOB
    seed = job["seed"] if seed is None else seed
    check_env(job["env"])
    check_seed(seed)
    overrides = with_timesteps(dict(job["overrides"]), timesteps)
    cfg = resolve(job["algo"], job["env"], overrides)
    run_dir = default_run_dir(job["env"], job["algo"], seed)
    created = prepare_dir(run_dir, "the run directory")

    from ..rl import train as T  # torch and SB3

    print(
        f"ctrlgym default job: train {job['algo']} on {job['env']} for "
        f"{budget_text(job['algo'], cfg)} (seed {seed}, one torch thread), then compare it "
        f"with the analytic policy and zero on {cfg['eval_episodes']} seeded episodes."
    )
    try:
        record = T.train(
            job["env"],
            job["algo"],
            seed=seed,
            overrides=overrides,
            run_dir=run_dir,
            progress=progress,
            say_budget=False,  # the header above states it
        )
    except BaseException:
        remove_empty(created)
        raise
    print_run_eval(record)
    run_dir = Path(record["eval"]["files"][0]).parent.parent
    print(
        f"\nrun directory: {run_dir.resolve()}\n"
        f"(model, normalisation statistics, config.yaml, monitor and TensorBoard logs, "
        f"checkpoints, eval/)"
    )
    return 0

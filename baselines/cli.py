"""The ``train.py`` commands (also ``python -m ctrlgym.baselines``).

    python train.py                      the default job (see DEFAULT_JOB)
    python train.py list                 envs, policies and their gains
    python train.py train --env ID --algo {ppo,sac,td3} [--timesteps N] [--seed S]
                          [--set key=value ...] [--run-dir DIR] [--residual CONTROLLER]
                          [--device cpu] [--threads 1] [--no-progress]
    python train.py train --resume DIR [--timesteps N]
    python train.py eval --env ID --policy SPEC [--policy SPEC ...]
                         [--episodes N] [--seed S] [--env-kw k=v ...]
                         [--set POLICY.k=v ...] [--out DIR] [--video]
                         SPEC: NAME | ctrl:NAME | sb3:RUN_DIR | zero | random
    python train.py reproduce arm [--out DIR] [--seconds T]
    python train.py reproduce fjr [--out DIR]
    python train.py reproduce quad [--out DIR]
    python train.py reproduce hierarchy [--out DIR]
    python train.py bench [all|arm|fjr|quad|rl] [--steps N]
    python train.py soak [--steps N] [--env ID ...] [--seed S]

Values of ``eval``'s ``--env-kw``/``--set`` are parsed as Python literals
(numbers, tuples, True/False, strings) with ``ast.literal_eval``; ``train``'s
``--set`` hyperparameters with ``yaml.safe_load`` (as in the YAML tables).
Nothing is ever passed to ``eval``. Bad input ends with one ``error: ...``
line and exit code 2; an interrupted training run saves itself and exits 130.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
import time
from pathlib import Path

ARM = "ctrlgym/RedundantArm-v0"

#: What ``python train.py`` with no arguments does: train this agent with the
#: budget of its YAML entry (``baselines/hyperparams/ppo.yml``), then compare
#: it with the env's default analytic policy and ``zero`` on the same
#: ``eval_episodes`` seeded episodes.
DEFAULT_JOB = {"env": ARM, "algo": "ppo", "seed": 0, "overrides": {}}


class UsageError(Exception):
    """Bad command-line input: printed as one line, exit code 2."""


def parse_value(text: str):
    """A ``k=v`` value: a Python literal if it parses as one, else the string."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_assignments(items, what: str) -> dict:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"{what} must look like key=value, got {item!r}")
        out[key.strip()] = parse_value(value.strip())
    return out


def parse_gains(items) -> dict:
    """``POLICY.key=value`` items -> {policy: {key: value}}."""
    out: dict = {}
    for item in items or []:
        lhs, sep, value = item.partition("=")
        policy, dot, key = lhs.rpartition(".")
        if not sep or not dot or not policy or not key:
            raise UsageError(f"--set must look like POLICY.key=value, got {item!r}")
        out.setdefault(policy, {})[key] = parse_value(value)
    return out


def _build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="train.py",
        description="ctrlgym: envs, analytic controllers and RL baselines. "
        "Without a command: train the default PPO agent on the redundant arm "
        "(a few minutes on 2 CPU cores) and compare it with the analytic policy.",
    )
    sub = p.add_subparsers(dest="command")
    sub.add_parser("list", help="list envs, policies and gains")

    t = sub.add_parser("train", help="train an SB3 agent into a run directory")
    t.add_argument("--env", default=ARM, help=f"env id (default {ARM})")
    t.add_argument("--algo", default="ppo", help="ppo, sac or td3 (default ppo)")
    t.add_argument("--timesteps", type=int, default=None,
                   help="training budget [env steps] (default: the YAML table's n_timesteps)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--set", action="append", metavar="KEY=VALUE", dest="sets",
                   help="override a hyperparameter (YAML value; dotted keys reach into "
                        "policy_kwargs, env_kwargs, normalize, residual_gains)")
    t.add_argument("--run-dir", default=None, help="default runs/<algo>-<env>-s<seed>-<time>")
    t.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR from its newest checkpoint")
    t.add_argument("--residual", default=None, metavar="CONTROLLER",
                   help="residual mode: the agent's action is added to this controller's")
    t.add_argument("--device", default=None, help="torch device (default cpu)")
    t.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads (default 1: on 2 cores, 2 threads make SB3 much slower)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar or lines")

    e = sub.add_parser("eval", help="evaluate policies on the same seeded episodes")
    e.add_argument("--env", default=ARM, help=f"env id (default {ARM})")
    e.add_argument("--policy", action="append", required=True,
                   help="policy spec: NAME, ctrl:NAME, sb3:RUN_DIR, zero or random "
                        "(repeat for several)")
    e.add_argument("--episodes", type=int, default=10)
    e.add_argument("--seed", type=int, default=0, help="episode i is reset with seed S+i")
    e.add_argument("--env-kw", action="append", metavar="KEY=VALUE", help="env keyword argument")
    e.add_argument("--set", "--gain", action="append", metavar="POLICY.KEY=VALUE", dest="gain",
                   help="a gain of an analytic policy, e.g. --set joint-damping.D=2.0")
    e.add_argument("--out", default=None, help="output directory (default runs/eval-<time>)")
    e.add_argument("--video", action="store_true",
                   help="also record the first episode of each policy as an MP4")

    r = sub.add_parser("reproduce", help="reproduce an experiment of the notes as figures")
    r.add_argument("experiment", choices=["arm", "fjr", "quad", "hierarchy"],
                   help="arm: §VII, Figs. 1-6; fjr: the flexible-joint claims of §IV-V; "
                        "quad: Lee et al. 2010's two cases and a minimum-snap flight; "
                        "hierarchy: §III, a 3-task stack with and without conflict and a push")
    r.add_argument("--out", default=None, help="output directory (default runs/reproduce-<exp>)")
    r.add_argument("--seconds", type=float, default=60.0,
                   help="arm: simulated time per run [s] (default 60, as in the notes)")

    b = sub.add_parser("bench", help="physics rate with controller vs raw mj_step")
    b.add_argument("target", nargs="?", default="all", choices=["all", "arm", "fjr", "quad", "rl"],
                   help="rl: SB3 PPO training throughput on each env and on Pendulum-v1")
    b.add_argument("--steps", type=int, default=None,
                   help="steps per measurement (default 20000; rl: 20480)")

    s = sub.add_parser("soak", help="random and adversarial actions for many steps; "
                                    "exit 1 on any violation (non-finite value, memory growth)")
    s.add_argument("--steps", type=int, default=1_000_000,
                   help="steps per env id in total across resets (default 1000000)")
    s.add_argument("--env", action="append", default=None, metavar="ID",
                   help="env id (repeat; default: every registered env)")
    s.add_argument("--seed", type=int, default=0)
    return p


def _progress(msg: str) -> None:
    print(f"  {msg}", file=sys.stderr, flush=True)


def cmd_list() -> int:
    from .. import ENV_IDS, controllers

    for env_id in ENV_IDS:
        print(env_id)
        default = controllers.default_name(env_id)
        for name, rows in controllers.gain_table(env_id).items():
            gains = ", ".join(f"{g}={d!r} [{u}]" for g, d, u, _ in rows) or "no gains"
            mark = " (default)" if name == default else ""
            print(f"  {name}{mark}: {gains}")
    from .config import ALGOS, HYPERPARAMS_DIR

    print(f"RL algorithms (train --algo): {', '.join(ALGOS)}; hyperparameters in {HYPERPARAMS_DIR}")
    return 0


def cmd_train(args) -> int:
    from . import rl
    from .config import ALGOS, parse_overrides

    log = print
    if args.resume:
        for flag, value in (("--env", args.env != ARM), ("--algo", args.algo != "ppo"),
                            ("--set", args.sets), ("--run-dir", args.run_dir),
                            ("--residual", args.residual), ("--seed", args.seed != 0)):
            if value:
                raise UsageError(f"{flag} cannot be changed on --resume (the run's config.yaml "
                                 "holds it); only --timesteps, --device, --threads")
        record = rl.resume(args.resume, timesteps=args.timesteps, device=args.device,
                           threads=args.threads, progress=not args.no_progress, log=log)
    else:
        if args.algo not in ALGOS:
            raise UsageError(f"unknown algo {args.algo!r}; known: {sorted(ALGOS)}")
        threads = 1 if args.threads is None else args.threads
        device = "cpu" if args.device is None else args.device
        log(f"training {args.algo} on {args.env} (seed {args.seed}, torch threads "
            f"{threads}, device {device})")
        record = rl.train(args.env, args.algo, timesteps=args.timesteps, seed=args.seed,
                          overrides=parse_overrides(args.sets), run_dir=args.run_dir,
                          residual=args.residual, device=device, threads=threads,
                          progress=not args.no_progress, log=log)
    _print_run_eval(record)
    return 0


def _print_run_eval(record) -> None:
    from .evaluate import format_table

    result = record.get("eval")
    if result:
        print(f"\n{record['env_id']}, {result['episodes']} episodes (seeds {result['seed']}.."
              f"{result['seed'] + result['episodes'] - 1}), same initial states for all "
              f"policies: {result['same_initial_states']}\n")
        print(format_table(result))
        print(f"\nwrote {', '.join(result['files'])}")


def cmd_eval(env_id, policies, episodes, seed, env_kwargs, gains, out, video=False) -> int:
    from .. import ENV_IDS
    from .evaluate import evaluate, format_table

    if env_id not in ENV_IDS:
        raise UsageError(f"unknown env {env_id!r}; known: {list(ENV_IDS)}")
    out = Path(out or f"runs/eval-{time.strftime('%Y%m%d-%H%M%S')}")
    t0 = time.perf_counter()
    result = evaluate(env_id, policies, episodes, seed, env_kwargs, gains, out, progress=_progress,
                      video=video)
    print(f"\n{env_id}, {episodes} episodes (seeds {seed}..{seed + episodes - 1}), "
          f"same initial states for all policies: {result['same_initial_states']}\n")
    print(format_table(result))
    print(f"\nwrote {', '.join(result['files'])} ({time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_reproduce(experiment: str, out, seconds: float = 60.0) -> int:
    if not (seconds > 0 and seconds <= 3600):
        raise UsageError(f"--seconds must be in (0, 3600], got {seconds}")
    out = Path(out or f"runs/reproduce-{experiment}")
    t0 = time.perf_counter()
    if experiment == "arm":
        from .reproduce_arm import format_summary, reproduce

        summary = reproduce(out, seconds=seconds, verbose=False)
    elif experiment == "fjr":
        from .reproduce_fjr import format_summary, reproduce

        summary = reproduce(out)
    elif experiment == "hierarchy":
        from .reproduce_hierarchy import format_summary, reproduce

        summary = reproduce(out)
    else:
        from .reproduce_quad import format_summary, reproduce

        summary = reproduce(out)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_jsonable))
    summary["files"] = list(summary.get("files", [])) + [str(out / "summary.json")]
    print(format_summary(summary))
    print(f"\nwrote {len(summary.get('files', []))} files to {out} ({time.perf_counter() - t0:.1f} s)")
    return 0


def _jsonable(x):
    """numpy scalars/arrays and inf for json.dumps."""
    import numpy as np

    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def cmd_bench(target: str, steps) -> int:
    from . import bench

    if steps is None:
        steps = 20480 if target == "rl" else 20000
    if steps < 100:
        raise UsageError(f"--steps must be >= 100, got {steps}")
    runs = {"arm": lambda: bench.format_bench(bench.bench_arm(steps=steps)),
            "fjr": lambda: bench.format_bench_fjr(bench.bench_fjr(steps=steps)),
            "quad": lambda: bench.format_bench_quad(bench.bench_quad(steps=steps)),
            "rl": lambda: bench.format_bench_rl(bench.bench_rl(steps=steps))}
    chosen = ["arm", "fjr", "quad"] if target == "all" else [target]
    print("\n\n".join(runs[k]() for k in chosen))
    return 0


def cmd_soak(steps: int, env_ids, seed: int) -> int:
    from .. import ENV_IDS
    from . import soak

    if steps < 100:
        raise UsageError(f"--steps must be >= 100, got {steps}")
    env_ids = list(env_ids or ENV_IDS)
    for env_id in env_ids:
        if env_id not in ENV_IDS:
            raise UsageError(f"unknown env {env_id!r}; known: {list(ENV_IDS)}")
    report = soak.soak(steps=steps, env_ids=env_ids, seed=seed, progress=_progress)
    print(soak.format_soak(report))
    bad = soak.violations(report)
    for line in bad:
        print(f"VIOLATION: {line}")
    print("soak: " + ("FAILED" if bad else "passed"))
    return 1 if bad else 0


def cmd_default() -> int:
    from . import rl
    from .config import resolve

    job = DEFAULT_JOB
    cfg = resolve(job["algo"], job["env"], job["overrides"])
    print(f"ctrlgym default job: train {job['algo']} on {job['env']} for {cfg['n_timesteps']} "
          f"steps (seed {job['seed']}, one torch thread), then compare it with the analytic "
          f"policy and zero on {cfg['eval_episodes']} seeded episodes.")
    record = rl.train(job["env"], job["algo"], seed=job["seed"], overrides=job["overrides"],
                      progress=True)
    _print_run_eval(record)
    run_dir = Path(record["eval"]["files"][0]).parent.parent
    print(f"\nrun directory: {run_dir.resolve()}\n"
          f"(model, normalisation statistics, config.yaml, monitor and TensorBoard logs, "
          f"checkpoints, eval/)")
    return 0


def main(argv=None) -> int:
    from .rl import TrainingInterrupted

    args = _build_parser().parse_args(argv)
    try:
        if args.command is None:
            return cmd_default()
        if args.command == "list":
            return cmd_list()
        if args.command == "train":
            return cmd_train(args)
        if args.command == "eval":
            return cmd_eval(args.env, args.policy, args.episodes, args.seed,
                            parse_assignments(args.env_kw, "--env-kw"),
                            parse_gains(args.gain), args.out, args.video)
        if args.command == "reproduce":
            return cmd_reproduce(args.experiment, args.out, args.seconds)
        if args.command == "bench":
            return cmd_bench(args.target, args.steps)
        if args.command == "soak":
            return cmd_soak(args.steps, args.env, args.seed)
    except (UsageError, ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except TrainingInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return 130
    raise AssertionError(args.command)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

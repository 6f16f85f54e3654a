"""The ``train.py`` commands (also ``python -m ctrlgym.baselines``).

    python train.py                      the default job (see DEFAULT_JOB)
    python train.py list                 envs, policies and their gains
    python train.py eval --env ID --policy NAME [--policy NAME ...]
                         [--episodes N] [--seed S] [--env-kw k=v ...]
                         [--gain POLICY.k=v ...] [--out DIR]
    python train.py reproduce arm [--out DIR] [--seconds T]
    python train.py reproduce fjr [--out DIR]
    python train.py reproduce quad [--out DIR]
    python train.py reproduce hierarchy [--out DIR]
    python train.py bench [all|arm|fjr|quad] [--steps N]
    python train.py soak [--steps N] [--env ID ...] [--seed S]

Values in ``k=v`` are parsed as Python literals (numbers, tuples, True/False,
strings) with ``ast.literal_eval``; nothing is ever passed to ``eval``. Bad
input ends with one ``error: ...`` line and exit code 2.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
import time
from pathlib import Path

ARM = "ctrlgym/RedundantArm-v0"

#: What ``python train.py`` with no arguments does, on built-in defaults.
DEFAULT_JOB = {
    "env": ARM,
    "policies": ["zero", "joint-damping", "nullspace-pi", "gradient"],
    "episodes": 10,
    "seed": 0,
    "out": "runs/default",
}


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
            raise UsageError(f"--gain must look like POLICY.key=value, got {item!r}")
        out.setdefault(policy, {})[key] = parse_value(value)
    return out


def _build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="train.py",
        description="ctrlgym: envs, analytic controllers and RL baselines. "
        "Without a command: evaluate the arm's reference policies and reproduce "
        "the notes' §VII figures into runs/default.",
    )
    sub = p.add_subparsers(dest="command")
    sub.add_parser("list", help="list envs, policies and gains")

    e = sub.add_parser("eval", help="evaluate policies on the same seeded episodes")
    e.add_argument("--env", default=ARM, help=f"env id (default {ARM})")
    e.add_argument("--policy", action="append", required=True,
                   help="policy spec: NAME, ctrl:NAME or random (repeat for several)")
    e.add_argument("--episodes", type=int, default=10)
    e.add_argument("--seed", type=int, default=0, help="episode i is reset with seed S+i")
    e.add_argument("--env-kw", action="append", metavar="KEY=VALUE", help="env keyword argument")
    e.add_argument("--gain", action="append", metavar="POLICY.KEY=VALUE", help="a policy gain")
    e.add_argument("--out", default=None, help="output directory (default runs/eval-<time>)")

    r = sub.add_parser("reproduce", help="reproduce an experiment of the notes as figures")
    r.add_argument("experiment", choices=["arm", "fjr", "quad", "hierarchy"],
                   help="arm: §VII, Figs. 1-6; fjr: the flexible-joint claims of §IV-V; "
                        "quad: Lee et al. 2010's two cases and a minimum-snap flight; "
                        "hierarchy: §III, a 3-task stack with and without conflict and a push")
    r.add_argument("--out", default=None, help="output directory (default runs/reproduce-<exp>)")
    r.add_argument("--seconds", type=float, default=60.0,
                   help="arm: simulated time per run [s] (default 60, as in the notes)")

    b = sub.add_parser("bench", help="physics rate with controller vs raw mj_step")
    b.add_argument("target", nargs="?", default="all", choices=["all", "arm", "fjr", "quad"])
    b.add_argument("--steps", type=int, default=20000)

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
    return 0


def cmd_eval(env_id, policies, episodes, seed, env_kwargs, gains, out) -> int:
    from .. import ENV_IDS
    from .evaluate import evaluate, format_table

    if env_id not in ENV_IDS:
        raise UsageError(f"unknown env {env_id!r}; known: {list(ENV_IDS)}")
    out = Path(out or f"runs/eval-{time.strftime('%Y%m%d-%H%M%S')}")
    t0 = time.perf_counter()
    result = evaluate(env_id, policies, episodes, seed, env_kwargs, gains, out, progress=_progress)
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


def cmd_bench(target: str, steps: int) -> int:
    from . import bench

    if steps < 100:
        raise UsageError(f"--steps must be >= 100, got {steps}")
    runs = {"arm": lambda: bench.format_bench(bench.bench_arm(steps=steps)),
            "fjr": lambda: bench.format_bench_fjr(bench.bench_fjr(steps=steps)),
            "quad": lambda: bench.format_bench_quad(bench.bench_quad(steps=steps))}
    chosen = list(runs) if target == "all" else [target]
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
    job = DEFAULT_JOB
    print(f"ctrlgym default job: evaluate {', '.join(job['policies'])} on {job['env']} "
          f"({job['episodes']} episodes), then reproduce the notes' §VII figures.\n")
    cmd_eval(job["env"], job["policies"], job["episodes"], job["seed"], {}, {},
             Path(job["out"]) / "eval")
    print()
    cmd_reproduce("arm", Path(job["out"]) / "reproduce-arm")
    print(f"\nall output in {Path(job['out']).resolve()}")
    return 0


def main(argv=None) -> int:
    args = _build_parser().parse_args(argv)
    try:
        if args.command is None:
            return cmd_default()
        if args.command == "list":
            return cmd_list()
        if args.command == "eval":
            return cmd_eval(args.env, args.policy, args.episodes, args.seed,
                            parse_assignments(args.env_kw, "--env-kw"),
                            parse_gains(args.gain), args.out)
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
    raise AssertionError(args.command)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

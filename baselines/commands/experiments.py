"""``reproduce``, ``robustness`` and ``starts``: the reproductions, the sweeps of env
keywords, every seeded start.
"""

from __future__ import annotations

import importlib
import json
import time
from pathlib import Path

import numpy as np

from ... import controllers
from ...envs.registration import ARM_ID, env_class
from ..evaluation.evaluate import check_duplicates
from ..rl.rundir import remove_empty
from ..tools import starts
from .common import (
    UsageError,
    add_env_kw_and_gains,
    add_episode_seed,
    check_env,
    check_episodes,
    check_seed,
    jsonable,
    parse_assignments,
    parse_gains,
    prepare_dir,
    print_progress,
)

#: the experiments of ``reproduce``: name -> module of ``ctrlgym.baselines.experiments``
#: (its ``reproduce`` and ``format_summary``), imported when the experiment runs: the
#: command line does not pay for SciPy and RotorPy it does not use
EXPERIMENTS = {
    "arm": "arm",
    "fjr": "fjr",
    "quad": "quad",
    "hierarchy": "hierarchy",
    "crazyflie": "crazyflie",
    "crazyflie-transfer": "crazyflie_transfer",
    "hexarotor": "hexarotor",
}


def add_group(r, member: str, help: str) -> None:
    """Add the repeatable ``--group NAME MEMBER...`` flag (``reproduce`` and
    ``robustness``; read back by :func:`parse_groups`).

    Args:
        r: the subparser.
        member: what a member is, for the usage line (``DIR``, ``SPEC``).
        help: the flag's help text.
    """
    r.add_argument(
        "--group", nargs="+", action="append", default=[], metavar=("NAME", member), help=help
    )


def parse_groups(groups, member: str) -> dict:
    """``{name: [member, ...]}`` of the ``--group`` lists, in their order.

    Args:
        groups: the parsed ``--group`` lists (``[NAME, MEMBER, ...]`` each).
        member: what a member is, for the error (``DIR``, ``SPEC``).

    Returns:
        The groups by name.

    Raises:
        UsageError: a group without a member, or a name given twice.
    """
    out = {}
    for g in groups:
        if len(g) < 2:
            raise UsageError(f"--group needs a NAME and at least one {member}, got {list(g)!r}")
        if g[0] in out:
            raise UsageError(f"--group {g[0]!r} is given twice")
        out[g[0]] = list(g[1:])
    return out


def add_reproduce(r) -> None:
    """Add the arguments of ``reproduce``: the experiment (a key of
    :data:`EXPERIMENTS`), ``--out``, ``--seconds`` and ``--agent`` (repeatable).

    Args:
        r: the ``reproduce`` subparser (:class:`argparse.ArgumentParser`).
    """
    r.add_argument(
        "experiment",
        choices=list(EXPERIMENTS),
        help="arm: 2-link null-space damping (Figs. 1-6); fjr: flexible-joint "
        "regulation and tracking; quad: Lee et al. 2010's two cases and a "
        "minimum-snap flight; hierarchy: a prioritised 3-task stack with and "
        "without conflict and a push; crazyflie: the Crazyflie against RotorPy; "
        "crazyflie-transfer: hover policies (and --agent agents) in ctrlgym and in "
        "RotorPy with its aerodynamics",
    )
    r.add_argument("--out", default=None, help="output directory (default runs/reproduce-<exp>)")
    r.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="arm: simulated time per run [s] (default 60, the classic experiment's); "
        "crazyflie-transfer: episode length (default 10)",
    )
    r.add_argument(
        "--agent",
        action="append",
        default=[],
        metavar="DIR",
        help="crazyflie-transfer: also fly this trained Crazyflie agent (a run directory or "
        "a shipped agent; repeat)",
    )
    add_group(
        r,
        "DIR",
        "crazyflie-transfer: fly these agents (e.g. the training seeds of one recipe) "
        "and pool them in one row per simulator, with a 95 %% interval on the success "
        "(repeat for several)",
    )
    r.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="crazyflie-transfer: flights run at once, one process each (default 1)",
    )


def add_robustness(r) -> None:
    """Add the flags of ``robustness``: ``--env``, ``--policy`` and ``--group``
    (repeatable), ``--vary`` (required, repeatable), ``--episodes``, ``--seed``,
    ``--env-kw``, ``--set``, ``--out`` and ``--jobs``.

    Args:
        r: the ``robustness`` subparser (:class:`argparse.ArgumentParser`).
    """
    r.add_argument("--env", default=ARM_ID, help=f"env id (default {ARM_ID})")
    r.add_argument(
        "--policy",
        action="append",
        default=[],
        help="policy spec: NAME, ctrl:NAME, sb3:RUN_DIR, zero or random (repeat for several)",
    )
    add_group(
        r,
        "SPEC",
        "one curve for several policies, e.g. the training seeds of one recipe: "
        "--group ppo-rand sb3:runs/a sb3:runs/b; drawn as the IQM of their episodes "
        "pooled (the success rate: their pooled rate) with a 95 %% stratified "
        "bootstrap interval (repeat for several)",
    )
    r.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="PARAM=LO:HI:N",
        help="sweep one env keyword over N values from LO to HI (NAME, NAME.KEY of a dict "
        "keyword as obs_noise.omega, NAME[I] of a vector keyword as wind[0]); repeat for "
        "several one-dimensional sweeps",
    )
    r.add_argument("--episodes", type=int, default=20, help="episodes per point (default 20)")
    add_episode_seed(r, 1000)
    add_env_kw_and_gains(r, "se3.k_x=50")
    r.add_argument("--out", default=None, help="output directory (default runs/robustness-<time>)")
    r.add_argument(
        "--jobs", type=int, default=1, help="evaluations run at once, one process each (default 1)"
    )


def add_starts(s) -> None:
    """Add the flags of ``starts``: ``--env``, ``--policy`` and ``--variant``
    (repeatable), ``--episodes``, ``--seed``, ``--env-kw``, ``--set``,
    ``--vectorization`` and ``--out``.

    Args:
        s: the ``starts`` subparser (:class:`argparse.ArgumentParser`).
    """
    s.add_argument("--env", default=ARM_ID, help=f"env id (default {ARM_ID})")
    s.add_argument(
        "--policy",
        action="append",
        default=None,
        metavar="NAME",
        help="an analytic policy of the env, or zero (repeat; default the env's default policy)",
    )
    s.add_argument("--episodes", type=int, default=1000, help="seeded starts (default 1000)")
    add_episode_seed(s, 0)
    s.add_argument(
        "--variant",
        action="append",
        default=None,
        metavar="NAME",
        help="one of the env's named variants (train.py bench lists them) or 'all' "
        "(repeat; default: the env keywords alone)",
    )
    add_env_kw_and_gains(s, "se3.tilt_max=0.5")
    s.add_argument(
        "--vectorization",
        choices=starts.VECTORIZATIONS,
        default=None,
        help="native: the env's batched vector env (the default where it has one); sync: one "
        "env per start, stepped in turn (what --env-kw randomize=... needs; the same episodes)",
    )
    s.add_argument("--out", default=None, help="also write starts.json into this directory")


def cmd_reproduce(
    experiment: str,
    out,
    seconds: float | None = None,
    agents=(),
    groups=(),
    jobs: int = 1,
) -> int:
    """``reproduce``: run one experiment, write its files and ``summary.json`` into
    the output directory and print its summary.

    Args:
        experiment: a key of :data:`EXPERIMENTS`.
        out: the output directory (None: ``runs/reproduce-<experiment>``).
        seconds: the simulated time per run [s], in (0, 3600]; ``arm`` (None: 60)
            and ``crazyflie-transfer`` (None: 10) only.
        agents: run directories of trained Crazyflie agents flown too
            (``crazyflie-transfer`` only).
        groups: ``[NAME, DIR, ...]`` lists: agents pooled in one row each
            (``crazyflie-transfer`` only).
        jobs: the flights run at once (``crazyflie-transfer`` only).

    Returns:
        The exit code, 0.

    Raises:
        UsageError: ``seconds``, ``agents``, ``groups`` or ``jobs`` for another
            experiment, ``seconds`` out of range, ``jobs`` below 1, a group
            without members or given twice, an agent directory that does not
            exist, or an output directory that cannot be written.
    """
    transfer = experiment == "crazyflie-transfer"
    if seconds is not None and experiment not in ("arm", "crazyflie-transfer"):
        raise UsageError(f"--seconds is for arm and crazyflie-transfer, not {experiment}")
    for flag, given in (("--agent", agents), ("--group", groups), ("--jobs", jobs != 1)):
        if given and not transfer:
            raise UsageError(f"{flag} is for crazyflie-transfer, not {experiment}")
    if seconds is not None and not (seconds > 0 and seconds <= 3600):
        raise UsageError(f"--seconds must be in (0, 3600], got {seconds}")
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or not 1 <= jobs <= 64:
        raise UsageError(f"--jobs must be an integer in [1, 64], got {jobs!r}")
    module = importlib.import_module(f"..experiments.{EXPERIMENTS[experiment]}", __package__)
    by_group = parse_groups(groups, "DIR")
    for g in by_group:
        if g in module.POLICIES:
            raise UsageError(f"--group {g!r}: the name is one of the table's policies")
    for flag, dirs in [("--agent", agents), *((f"--group {g}", ms) for g, ms in by_group.items())]:
        missing = [a for a in dirs if not Path(a).is_dir()]
        if missing:
            raise UsageError(f"{flag}: no run directory {missing[0]!r}")
    out = Path(out or f"runs/reproduce-{experiment}")
    prepare_dir(out, "--out")
    t0 = time.perf_counter()
    if experiment == "arm":
        summary = module.reproduce(out, seconds=seconds or 60.0, verbose=False)
    elif experiment == "crazyflie-transfer":
        summary = module.reproduce(
            out,
            agents=agents,
            seconds=seconds or 10.0,
            groups=by_group,
            jobs=jobs,
            progress=print_progress,
        )
    else:
        summary = module.reproduce(out)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=jsonable))
    summary["files"] = list(summary.get("files", [])) + [str(out / "summary.json")]
    print(module.format_summary(summary))
    print(
        f"\nwrote {len(summary.get('files', []))} files to {out} ({time.perf_counter() - t0:.1f} s)"
    )
    return 0


def cmd_robustness(args, extra_modules=()) -> int:
    """``robustness``: every policy and group on the same seeded episodes along each
    sweep of an env keyword; writes the curves into the output directory and
    prints the result.

    Args:
        args: the parsed command line; reads ``env``, ``policy``, ``group``,
            ``vary``, ``episodes``, ``seed``, ``env_kw``, ``gain``, ``out``,
            ``jobs`` and ``gym_packages``.
        extra_modules: not read (the evaluations import ``args.gym_packages``).

    Returns:
        The exit code, 0.

    Raises:
        UsageError: a bad env id, episode count, seed or ``--jobs``, a malformed or
            repeated ``--group``, no policy at all, a ``--set`` for a policy not
            given, or an output directory that cannot be written.
    """
    from ..evaluation import robustness as RB

    env_id = check_env(args.env)
    check_episodes(args.episodes)
    check_seed(args.seed, episodes=args.episodes)
    if isinstance(args.jobs, bool) or args.jobs < 1:
        raise UsageError(f"--jobs must be a positive integer, got {args.jobs!r}")
    groups = parse_groups(args.group, "SPEC")
    if not args.policy and not groups:
        raise UsageError("give at least one --policy or --group")
    check_duplicates(args.policy + [m for ms in groups.values() for m in ms])
    varies = [RB.parse_vary(v) for v in args.vary]
    gains = parse_gains(args.gain)
    names = [p[5:] if p.startswith("ctrl:") else p for p in args.policy]
    for name in gains:
        if name not in names and name not in args.policy:
            raise UsageError(f"--set {name}.*: {name!r} is not among the policies {args.policy}")
    out = Path(args.out or f"runs/robustness-{time.strftime('%Y%m%d-%H%M%S')}")
    created = prepare_dir(out, "--out")
    t0 = time.perf_counter()
    try:
        result = RB.robustness(
            env_id,
            args.policy,
            varies,
            args.episodes,
            args.seed,
            parse_assignments(args.env_kw, "--env-kw"),
            gains,
            args.jobs,
            args.gym_packages,
            progress=print_progress,
            groups=groups,
        )
        files = RB.write(result, out)
    except BaseException:
        remove_empty(created)
        raise
    print(RB.format_result(result))
    print(f"\nwrote {len(files)} files to {out} ({time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_starts(args) -> int:
    """``starts``: fly analytic policies from many seeded starts (per variant, if
    any is given), print each result and, with ``--out``, write ``starts.json``.

    Args:
        args: the parsed command line; reads ``env``, ``policy``, ``episodes``,
            ``seed``, ``variant``, ``env_kw``, ``gain``, ``vectorization`` and
            ``out``.

    Returns:
        The exit code: 0 if every episode succeeded, else 1.

    Raises:
        UsageError: a bad env id, episode count or seed, a policy or variant the env
            does not have, a ``--set`` for a policy not flown, env keywords the
            native batch refuses, or an output directory that cannot be written.
    """
    env_id = check_env(args.env)
    check_episodes(args.episodes)
    check_seed(args.seed, episodes=args.episodes)
    policies = args.policy or [controllers.default_name(env_id)]
    known = list(dict.fromkeys(["zero", *controllers.names(env_id)]))
    for name in policies:
        if name not in known:
            raise UsageError(f"--policy {name!r} is not a policy of {env_id}; known: {known}")
    gains = parse_gains(args.gain)
    for name in gains:
        if name not in policies:
            raise UsageError(f"--set {name}.*: {name!r} is not among the policies {policies}")
    env_kw = parse_assignments(args.env_kw, "--env-kw")
    variants = dict(getattr(env_class(env_id), "VARIANTS", {"default": {}}))
    names = args.variant or []
    if "all" in names:
        names = list(variants)
    for name in names:
        if name not in variants:
            raise UsageError(f"--variant {name!r} of {env_id} is unknown; known: {list(variants)}")
    configs = [(n, {**variants[n], **env_kw}) for n in names] or [(None, env_kw)]
    for variant, kw in configs:
        try:
            starts.vector_mode(env_id, kw, args.vectorization)
        except starts.NativeBatchRefused as exc:
            where = f" (variant {variant})" if variant else ""
            raise UsageError(
                f"{exc.reason}{where}; fly these starts one env each with --vectorization sync"
            ) from None
    created = prepare_dir(Path(args.out), "--out") if args.out else []
    results = []
    try:
        for variant, kw in configs:
            for name in policies:
                r = starts.starts(
                    env_id,
                    name,
                    args.episodes,
                    args.seed,
                    kw,
                    gains.get(name),
                    vectorization=args.vectorization,
                )
                r["variant"] = variant
                print(starts.format_starts(r), flush=True)
                results.append(r)
    except BaseException:
        remove_empty(created)
        raise
    failed = sum(r["episodes"] - r["success"] for r in results)
    total = sum(r["episodes"] for r in results)
    if args.out:
        path = Path(args.out) / "starts.json"
        path.write_text(json.dumps(results, indent=1))
        print(f"wrote {path}")
    print(f"starts: {total - failed}/{total} episodes succeed" + (" (FAILED)" if failed else ""))
    return 1 if failed else 0

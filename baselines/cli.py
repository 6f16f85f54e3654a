"""The ``train.py`` commands (also the ``ctrlgym`` console script and
``python -m ctrlgym.baselines``: the same commands under another name).

    python train.py [--timesteps N] [--seed S] [--no-progress]
                                         the default job (see DEFAULT_JOB)
    python train.py list                 envs, policies and their gains
    python train.py train --env ID --algo ALGO [--timesteps N] [--seed S]
                          (ALGO: ppo, sac, td3; sbx-ppo, sbx-sac, sbx-td3, sbx-tqc,
                          sbx-crossq with the sbx extra)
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
    python train.py reproduce crazyflie [--out DIR]   (needs rotorpy)
    python train.py reproduce hexarotor [--out DIR]
    python train.py bench [all|step|rl|vec|ENV] [--steps N]
    python train.py sweep --env ID [--env ID ...] [--algo ALGO ...] (default ppo)
                          [--seeds 0-4] [--timesteps N] [--set key=value ...]
                          [--residual CONTROLLER] [--name NAME] [--address ADDRESS]
    python train.py sweep --resume --name NAME
    python train.py tune --env ID --algo ALGO --trials N [--timesteps N] [--seed S]
                         [--name NAME] [--address ADDRESS] [--resume]
    python train.py report SWEEP_DIR [SWEEP_DIR ...] [--episodes N] [--seed S] [--out DIR]
                           [--jobs N] [--no-reuse]
    python train.py ship RUN_DIR --name NAME [--results DIR] [--episodes N] [--seed S]
    python train.py soak [--steps N] [--env ID ...] [--seed S] [--render-frames N]
    python train.py robustness --env ID --policy SPEC [--policy SPEC ...] [--group NAME SPEC ...]
                               --vary PARAM=LO:HI:N [--vary ...] [--episodes N] [--seed S]
                               [--env-kw k=v ...] [--set POLICY.k=v ...] [--out DIR] [--jobs N]
    python train.py starts --env ID [--policy NAME ...] [--episodes 1000] [--seed 0]
                           [--variant NAME ...] [--env-kw k=v ...] [--set POLICY.k=v ...]
                           [--vectorization native|sync] [--out DIR]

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
import ast
import json
import os
import sys
import time
import traceback
from pathlib import Path

import gymnasium as gym
import numpy as np

from .. import controllers
from ..envs import registration
from ..envs.registration import ARM_ID, ENV_IDS, env_class
from .evaluation.evaluate import check_duplicates, evaluate
from .evaluation.evaluate import check_episodes as E_check_episodes
from .evaluation.tables import format_table
from .experiments import arm, crazyflie, fjr, hexarotor, hierarchy, quad
from .rl.config import ALGOS, HYPERPARAMS_DIR, parse_overrides, resolve, rounded_budget
from .rl.rundir import TrainingInterrupted, default_run_dir, missing_dirs, remove_empty
from .tools import bench, bench_rl, bench_vec, soak, starts

#: What ``python train.py`` with no arguments does: train this agent with the
#: budget of its YAML entry (``baselines/rl/hyperparams/ppo.yml``), then
#: compare it with the env's default analytic policy and ``zero`` on the
#: same ``eval_episodes`` seeded episodes.
DEFAULT_JOB = {"env": ARM_ID, "algo": "ppo", "seed": 0, "overrides": {}}
#: the learner of ``train`` and ``sweep`` without ``--algo``
DEFAULT_ALGO = "ppo"
#: the largest seed: SB3 seeds numpy's legacy generator, which takes [0, 2**32 - 1]
MAX_SEED = 2**32 - 1
#: the experiments of ``reproduce``: name -> module (``reproduce``, ``format_summary``)
EXPERIMENTS = {
    "arm": arm,
    "fjr": fjr,
    "quad": quad,
    "hierarchy": hierarchy,
    "crazyflie": crazyflie,
    "hexarotor": hexarotor,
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
            raise UsageError(f"--set must look like POLICY.key=value, got {item!r}")
        out.setdefault(policy, {})[key] = parse_value(value)
    return out


def import_gym_packages(modules) -> list[str]:
    """:func:`ctrlgym.envs.registration.import_gym_packages` for the
    command line (a :class:`UsageError`)."""
    try:
        return registration.import_gym_packages(modules)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def check_episodes(episodes, flag: str = "--episodes") -> int:
    """:func:`ctrlgym.baselines.evaluation.evaluate.check_episodes` for a
    command-line flag (a :class:`UsageError`, refused before any work)."""
    try:
        return E_check_episodes(episodes, flag)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def check_env(env_id: str) -> str:
    if env_id not in gym.registry:
        raise UsageError(
            f"unknown env {env_id!r}; known: {list(ENV_IDS)} (an env of your own: "
            "--gym-packages MODULE)"
        )
    return env_id


def check_seed(seed, flag: str = "--seed", episodes: int | None = None) -> int:
    """A seed: an integer in [0, MAX_SEED], the same range for every command
    (SB3 seeds numpy's legacy generator, which takes no other). With
    ``episodes`` (episode i reset with seed ``seed + i``), the last episode's
    seed must be in that range too."""
    ok = not isinstance(seed, bool) and isinstance(seed, int) and 0 <= seed <= MAX_SEED
    if not ok:
        raise UsageError(f"{flag} must be an integer in [0, {MAX_SEED}], got {seed!r}")
    if episodes is not None and seed + episodes - 1 > MAX_SEED:
        raise UsageError(
            f"{flag} {seed} with {episodes} episodes reaches seed {seed + episodes - 1}, "
            f"past {MAX_SEED} (episode i is reset with seed S+i)"
        )
    return seed


def prepare_dir(path, flag: str) -> list[Path]:
    """Create directory ``path`` (and its parents) and write a probe file in it,
    before any work starts; returns the directories it created (outermost
    first), for :func:`remove_empty`. A failure is a :class:`UsageError`."""
    path = Path(path)
    created = missing_dirs(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".ctrlgym-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        remove_empty(created)
        where = f": {exc.filename}" if exc.filename and str(exc.filename) != str(path) else ""
        reason = exc.strerror or type(exc).__name__
        raise UsageError(f"{flag} {path}: cannot create or write this directory ({reason}{where})")
    return created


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
    sub.add_parser("list", parents=[plugins], help="list envs, policies and gains")
    _add_train(
        sub.add_parser("train", parents=[plugins], help="train an SB3 agent into a run directory")
    )
    _add_eval(
        sub.add_parser(
            "eval", parents=[plugins], help="evaluate policies on the same seeded episodes"
        )
    )
    _add_reproduce(
        sub.add_parser("reproduce", help="reproduce a classic control experiment as figures")
    )
    _add_bench(
        sub.add_parser(
            "bench",
            parents=[plugins],
            help="env.step's physics rate vs raw mj_step, per env and variant",
        )
    )
    _add_sweep(
        sub.add_parser(
            "sweep",
            parents=[plugins],
            help="train every (env, algo, seed) as a Ray Tune trial (pip install -e '.[sweep]')",
        )
    )
    _add_tune(
        sub.add_parser(
            "tune",
            parents=[plugins],
            help="hyperparameter search (rl_zoo3's space, Optuna TPE, ASHA) on Ray Tune",
        )
    )
    _add_report(
        sub.add_parser(
            "report",
            parents=[plugins],
            help="evaluate the agents of sweeps against the analytic controllers; "
            "rliable statistics, tables and figures",
        )
    )
    _add_ship(
        sub.add_parser(
            "ship",
            parents=[plugins],
            help="copy a trained agent into the repository's results/agents (<= 1 MB) "
            "with its recorded evaluation",
        )
    )
    _add_soak(
        sub.add_parser(
            "soak",
            parents=[plugins],
            help="random and adversarial actions for many steps; "
            "exit 1 on any violation (non-finite value, memory growth)",
        )
    )
    _add_robustness(
        sub.add_parser(
            "robustness",
            parents=[plugins],
            help="every policy on the same seeded episodes along a sweep of env keywords "
            "(noise, delay, wind, ...): curves with 95 %% bootstrap bands",
        )
    )
    _add_starts(
        sub.add_parser(
            "starts",
            parents=[plugins],
            help="fly analytic policies from many seeded starts at once; exit 1 if any "
            "episode fails (each failure listed with its cause)",
        )
    )
    return p


def _add_train(t) -> None:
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


def _add_sweep(w) -> None:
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


def _add_tune(u) -> None:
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


def _add_report(r) -> None:
    r.add_argument("sweep_dirs", nargs="+", metavar="SWEEP_DIR", help="sweep or run directories")
    r.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="evaluation episodes per policy (default: the runs' eval_episodes)",
    )
    r.add_argument(
        "--seed",
        type=int,
        default=1000,
        help=f"first episode seed (default 1000; seeds in [0, {MAX_SEED}])",
    )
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


def _add_eval(e) -> None:
    e.add_argument("--env", default=ARM_ID, help=f"env id (default {ARM_ID})")
    e.add_argument(
        "--policy",
        action="append",
        required=True,
        help="policy spec: NAME, ctrl:NAME, sb3:RUN_DIR, zero or random (repeat for several)",
    )
    e.add_argument("--episodes", type=int, default=10)
    e.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"episode i is reset with seed S+i (default 0; seeds in [0, {MAX_SEED}])",
    )
    _add_env_kw_and_gains(e, "joint-damping.D=2.0")
    e.add_argument("--out", default=None, help="output directory (default runs/eval-<time>)")
    e.add_argument(
        "--video",
        action="store_true",
        help="also record the first episode of each policy as an MP4",
    )


def _add_env_kw_and_gains(p, example: str) -> None:
    """``--env-kw KEY=VALUE`` and ``--set/--gain POLICY.KEY=VALUE`` (both
    Python literals, repeatable) of the commands that run policies."""
    p.add_argument("--env-kw", action="append", metavar="KEY=VALUE", help="env keyword argument")
    p.add_argument(
        "--set",
        "--gain",
        action="append",
        metavar="POLICY.KEY=VALUE",
        dest="gain",
        help=f"a gain of an analytic policy, e.g. --set {example}",
    )


def _add_reproduce(r) -> None:
    r.add_argument(
        "experiment",
        choices=list(EXPERIMENTS),
        help="arm: 2-link null-space damping (Figs. 1-6); fjr: flexible-joint "
        "regulation and tracking; quad: Lee et al. 2010's two cases and a "
        "minimum-snap flight; hierarchy: a prioritised 3-task stack with and "
        "without conflict and a push",
    )
    r.add_argument("--out", default=None, help="output directory (default runs/reproduce-<exp>)")
    r.add_argument(
        "--seconds",
        type=float,
        default=60.0,
        help="arm: simulated time per run [s] (default 60, the classic experiment's)",
    )


def _add_bench(b) -> None:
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


def _add_soak(s) -> None:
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


def _add_robustness(r) -> None:
    r.add_argument("--env", default=ARM_ID, help=f"env id (default {ARM_ID})")
    r.add_argument(
        "--policy",
        action="append",
        default=[],
        help="policy spec: NAME, ctrl:NAME, sb3:RUN_DIR, zero or random (repeat for several)",
    )
    r.add_argument(
        "--group",
        nargs="+",
        action="append",
        default=[],
        metavar=("NAME", "SPEC"),
        help="one curve for several policies, e.g. the training seeds of one recipe: "
        "--group ppo-rand sb3:runs/a sb3:runs/b; drawn as the IQM of their episodes "
        "pooled with a 95 %% stratified bootstrap interval (repeat for several)",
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
    r.add_argument(
        "--seed",
        type=int,
        default=1000,
        help=f"episode i is reset with seed S+i (default 1000; seeds in [0, {MAX_SEED}])",
    )
    _add_env_kw_and_gains(r, "se3.k_x=50")
    r.add_argument("--out", default=None, help="output directory (default runs/robustness-<time>)")
    r.add_argument(
        "--jobs", type=int, default=1, help="evaluations run at once, one process each (default 1)"
    )


def _add_ship(s) -> None:
    s.add_argument("run_dir", help="a finished run directory")
    s.add_argument("--name", required=True, help="results/agents/NAME (lower case, digits, . _ -)")
    s.add_argument("--results", default="results", help="the results folder (default results)")
    s.add_argument(
        "--episodes", type=int, default=5, help="episodes of the recorded evaluation (default 5)"
    )
    s.add_argument(
        "--seed",
        type=int,
        default=1000,
        help=f"first episode seed (default 1000; seeds in [0, {MAX_SEED}])",
    )


def cmd_ship(args) -> int:
    from .rl.ship import ship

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


def _add_starts(s) -> None:
    s.add_argument("--env", default=ARM_ID, help=f"env id (default {ARM_ID})")
    s.add_argument(
        "--policy",
        action="append",
        default=None,
        metavar="NAME",
        help="an analytic policy of the env, or zero (repeat; default the env's default policy)",
    )
    s.add_argument("--episodes", type=int, default=1000, help="seeded starts (default 1000)")
    s.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"episode i is reset with seed S+i (default 0; seeds in [0, {MAX_SEED}])",
    )
    s.add_argument(
        "--variant",
        action="append",
        default=None,
        metavar="NAME",
        help="one of the env's named variants (train.py bench lists them) or 'all' "
        "(repeat; default: the env keywords alone)",
    )
    _add_env_kw_and_gains(s, "se3.tilt_max=0.5")
    s.add_argument(
        "--vectorization",
        choices=starts.VECTORIZATIONS,
        default=None,
        help="native: the env's batched vector env (the default where it has one); sync: one "
        "env per start, stepped in turn (what --env-kw randomize=... needs; the same episodes)",
    )
    s.add_argument("--out", default=None, help="also write starts.json into this directory")


def _progress(msg: str) -> None:
    print(f"  {msg}", file=sys.stderr, flush=True)


def cmd_list(extra_ids=()) -> int:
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
    log = print
    if args.resume:
        from .rl import train as T  # torch and SB3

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
        cfg = resolve(args.algo, args.env, _with_timesteps(overrides, args.timesteps))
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
            from .rl import train as T  # torch and SB3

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
    _print_run_eval(record)
    return 0


def cmd_sweep(args) -> int:
    from .rl import sweep as S

    S.require_ray()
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
        plan, S.sweep_dir_for(name), resume=args.resume, address=args.address, out=_say
    )
    return 0 if status["done"] == len(status["trials"]) else 1


def cmd_tune(args) -> int:
    from .rl import hpo
    from .rl import sweep as S

    S.require_ray()
    hpo.require_optuna()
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
        out=_say,
    )
    return 0


def cmd_report(args) -> int:
    from .evaluation import report as R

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
            progress=_progress,
            jobs=args.jobs,
            gym_packages=args.gym_packages,
            reuse=not args.no_reuse,
        )
    except BaseException:
        remove_empty(created)  # a failed report leaves no empty folder
        raise
    print(R.format_summary(summary), end="")
    return 0


def _say(message: str) -> None:
    print(message, flush=True)


def check_algo(algo: str) -> str:
    if algo not in ALGOS:
        raise UsageError(f"unknown algo {algo!r}; known: {sorted(ALGOS)} (any case)")
    return algo


def _with_timesteps(overrides: dict, timesteps) -> dict:
    return overrides if timesteps is None else {**overrides, "n_timesteps": timesteps}


def _print_run_eval(record) -> None:
    result = record.get("eval")
    if result:
        print(
            f"\n{record['env_id']}, {result['episodes']} episodes (seeds {result['seed']}.."
            f"{result['seed'] + result['episodes'] - 1}), same initial states for all "
            f"policies: {result['same_initial_states']}\n"
        )
        print(format_table(result))
        print(f"\nwrote {', '.join(result['files'])}")


def cmd_eval(env_id, policies, episodes, seed, env_kwargs, gains, out, video=False) -> int:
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
            progress=_progress,
            video=video,
        )
    except OSError as exc:
        # the episodes ran but their files could not be written: keep the table
        finished = getattr(exc, "result", None)
        if finished is None:
            remove_empty(created)
            print(f"error: {exc}", file=sys.stderr)
            return 1
        _print_eval_table(finished)
        print(
            f"error: could not write the results to {out} ({exc}); the table above is "
            "what the episodes gave",
            file=sys.stderr,
        )
        return 1
    except BaseException:
        remove_empty(created)
        raise
    _print_eval_table(result)
    print(f"\nwrote {', '.join(result['files'])} ({time.perf_counter() - t0:.1f} s)")
    return 0


def _print_eval_table(result: dict) -> None:
    seed, episodes = result["seed"], result["episodes"]
    print(
        f"\n{result['env_id']}, {episodes} episodes (seeds {seed}..{seed + episodes - 1}), "
        f"same initial states for all policies: {result.get('same_initial_states')}\n"
    )
    print(format_table(result))


def cmd_reproduce(experiment: str, out, seconds: float = 60.0) -> int:
    if not (seconds > 0 and seconds <= 3600):
        raise UsageError(f"--seconds must be in (0, 3600], got {seconds}")
    out = Path(out or f"runs/reproduce-{experiment}")
    prepare_dir(out, "--out")
    t0 = time.perf_counter()
    module = EXPERIMENTS[experiment]
    if experiment == "arm":
        summary = module.reproduce(out, seconds=seconds, verbose=False)
    else:
        summary = module.reproduce(out)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_jsonable))
    summary["files"] = list(summary.get("files", [])) + [str(out / "summary.json")]
    print(module.format_summary(summary))
    print(
        f"\nwrote {len(summary.get('files', []))} files to {out} ({time.perf_counter() - t0:.1f} s)"
    )
    return 0


def _jsonable(x):
    """numpy scalars/arrays and inf for json.dumps."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def bench_targets(target: str, extra_ids=()) -> list[str]:
    """The env ids of ``bench TARGET``: all, an env id, or a unique part of one."""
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
    if envs and target != "rl":
        raise UsageError(f"--env is an option of bench rl, not of bench {target}")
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
    if steps < 100:
        raise UsageError(f"--steps must be >= 100, got {steps}")
    check_seed(seed)
    env_ids = list(env_ids or dict.fromkeys([*ENV_IDS, *extra_ids]))
    for env_id in env_ids:
        check_env(env_id)
    if render_frames is not None and render_frames < 0:
        raise UsageError(f"--render-frames must be >= 0, got {render_frames}")
    report = soak.soak(
        steps=steps, env_ids=env_ids, seed=seed, progress=_progress, render_frames=render_frames
    )
    print(soak.format_soak(report))
    bad = soak.violations(report)
    for line in bad:
        print(f"VIOLATION: {line}")
    print("soak: " + ("FAILED" if bad else "passed"))
    return 1 if bad else 0


def cmd_robustness(args, extra_modules=()) -> int:
    from .evaluation import robustness as RB

    env_id = check_env(args.env)
    check_episodes(args.episodes)
    check_seed(args.seed, episodes=args.episodes)
    if isinstance(args.jobs, bool) or args.jobs < 1:
        raise UsageError(f"--jobs must be a positive integer, got {args.jobs!r}")
    groups = {}
    for g in args.group:
        if len(g) < 2:
            raise UsageError(f"--group needs a NAME and at least one SPEC, got {g!r}")
        if g[0] in groups:
            raise UsageError(f"--group {g[0]!r} is given twice")
        groups[g[0]] = g[1:]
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
            progress=_progress,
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


def cmd_default(timesteps=None, seed=None, progress: bool = True) -> int:
    """The default job, with ``--timesteps``/``--seed`` given before any command."""
    job = DEFAULT_JOB
    seed = job["seed"] if seed is None else seed
    check_env(job["env"])
    check_seed(seed)
    overrides = _with_timesteps(dict(job["overrides"]), timesteps)
    cfg = resolve(job["algo"], job["env"], overrides)
    run_dir = default_run_dir(job["env"], job["algo"], seed)
    created = prepare_dir(run_dir, "the run directory")

    from .rl import train as T  # torch and SB3

    print(
        f"ctrlgym default job: train {job['algo']} on {job['env']} for "
        f"{_budget(job['algo'], cfg)} (seed {seed}, one torch thread), then compare it "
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
    _print_run_eval(record)
    run_dir = Path(record["eval"]["files"][0]).parent.parent
    print(
        f"\nrun directory: {run_dir.resolve()}\n"
        f"(model, normalisation statistics, config.yaml, monitor and TensorBoard logs, "
        f"checkpoints, eval/)"
    )
    return 0


def _budget(algo: str, cfg: dict) -> str:
    """The step budget as training will run it (as ``rl.callbacks.step_budget``
    counts it): SB3 collects whole rollouts of ``n_envs`` x ``n_steps`` steps
    (PPO) or rounds of ``n_envs`` x ``train_freq`` steps (SAC, TD3), so it rounds
    ``n_timesteps`` up to a multiple of one."""
    n, n_envs = cfg["n_timesteps"], int(cfg.get("n_envs") or 1)
    if algo == "ppo":
        k = int(cfg.get("n_steps") or 2048)  # SB3's default
        how = f"whole rollouts of {n_envs} x {k}"
    else:
        k = cfg.get("train_freq", 1)
        if isinstance(k, bool) or not isinstance(k, int):  # [n, "episode"]: not predictable
            return f"{n} steps requested"
        how = f"whole collection rounds of {n_envs} envs x {k} steps"
    rounded = rounded_budget(n, n_envs * k)
    return f"{n} steps" if rounded == n else f"{rounded} steps ({n} requested, rounded up to {how})"


def main(argv=None, prog: str | None = None) -> int:
    """Run one command; returns the exit code. ``prog``: the name shown in
    usage and help (``train.py``, ``ctrlgym``, ``python -m ctrlgym.baselines``)."""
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
        if args.command == "list":
            return cmd_list(extra)
        if args.command == "train":
            return cmd_train(args)
        if args.command == "eval":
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
        if args.command == "reproduce":
            return cmd_reproduce(args.experiment, args.out, args.seconds)
        if args.command == "bench":
            return cmd_bench(args.target, args.steps, extra, args.env)
        if args.command == "tune":
            return cmd_tune(args)
        if args.command == "report":
            return cmd_report(args)
        if args.command == "sweep":
            return cmd_sweep(args)
        if args.command == "ship":
            return cmd_ship(args)
        if args.command == "soak":
            return cmd_soak(args.steps, args.env, args.seed, extra, args.render_frames)
        if args.command == "robustness":
            return cmd_robustness(args)
        if args.command == "starts":
            return cmd_starts(args)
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
    raise AssertionError(args.command)


def main_entry() -> None:
    """The ``ctrlgym`` console script (``[project.scripts]`` in pyproject.toml)."""
    sys.exit(main(prog="ctrlgym"))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

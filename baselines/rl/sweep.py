"""Multi-seed sweeps on Ray Tune: every (env, algo, seed) one trial that
trains into the standard run directory of ``train.py train``.

    python train.py sweep --env ID [--env ID ...] --algo ppo [--algo sac ...]
                          --seeds 0-4 [--timesteps N] [--residual NAME]
                          [--name NAME] [--address ADDRESS] [--resume]

Without ``--address`` Ray starts inside the command with the machine's cores
(``ray.init(num_cpus=os.cpu_count())``: nothing to set up, and it ends with
the command); with one (``auto``, ``ray://HOST:10001``, ``HOST:6379``) the
sweep joins that running Ray cluster and its trials fan out over every
node. On a cluster each node needs ctrlgym installed and the sweep directory
on a file system they share; the ``--gym-packages`` modules are shipped to
the workers. Each trial takes one CPU and one torch thread.

The sweep directory ``runs/sweeps/NAME/``::

    sweep.json                      what was asked: envs, algos, seeds, budget,
                                    residual, overrides, --gym-packages
    status.json                     per trial: status, steps, seconds, error
                                    (rewritten at the end of every invocation)
    <env>__<algo>__seed<S>/         the trial's run directory (:mod:`.rundir`):
                                    config.yaml, model.zip, vecnormalize.pkl,
                                    checkpoints/, monitor/, logs/, eval/, trial.log
    ray/attempt<K>/                 Ray Tune's own records of invocation K

What makes a sweep resumable is the run directories, not Ray's state:
``--resume`` (with ``--name``) reads ``sweep.json`` and reruns every trial
whose run directory is not ``done``: a run with a checkpoint continues from
it (:func:`.train.resume`), a run that finished training but not its
evaluation is only evaluated, a run without a checkpoint starts again.
Finished trials are not touched. A failed trial (an exception in its
process) is reported with its error and the others go on; the command exits
1 when any trial failed, 0 when all are done.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
import traceback
from pathlib import Path

from . import config as C
from .rundir import atomic_write_text, missing_dirs, read_record

#: where ``--name NAME`` sweeps live, relative to the working directory
SWEEPS_DIR = Path("runs") / "sweeps"
INSTALL_HINT = 'ray[tune] is not installed; install it with: pip install -e ".[sweep]"'


class SweepError(ValueError):
    """A sweep that cannot start (printed as one ``error:`` line, exit code 2)."""


def require_ray():
    """``ray`` and ``ray.tune``, or a :class:`SweepError` saying how to install
    them. Ray Tune's per-result tables are turned off (``RAY_AIR_NEW_OUTPUT=0``
    unless set): the sweep prints its own progress lines."""
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    try:
        import ray
        from ray import tune  # noqa: F401
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in ("ray", "pyarrow", "pandas"):
            raise SweepError(INSTALL_HINT) from None
        raise
    return ray


def start_ray(address: str | None, modules=()) -> str:
    """Connect to Ray: a local instance with this machine's cores when
    ``address`` is None, else the cluster at ``address``, to whose workers
    the (already imported) ``--gym-packages`` ``modules`` are shipped
    (Ray's ``runtime_env`` ``py_modules``: a node need not have them; local
    workers import them as the command does). Returns a line saying which.

    Args:
        address: None (a local instance), or a Ray cluster's address
            (``auto``, ``ray://HOST:10001``, ``HOST:6379``).
        modules: the ``--gym-packages`` module names.

    Returns:
        The line (``ray: ...``).

    Raises:
        SweepError: if Ray is not installed or the cluster cannot be joined.
    """
    ray = require_ray()
    if ray.is_initialized():
        return "ray: already initialised in this process"
    if address is None:
        ray.init(
            # "local": always a new instance, even where `ray start` left a
            # cluster address behind (ray.init would try to join it)
            address="local",
            num_cpus=os.cpu_count(),
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=True,
            logging_level="warning",
        )
        return f"ray: local instance with {os.cpu_count()} CPUs"
    ship = sorted({m.split(".")[0] for m in modules} - {"ctrlgym"})
    runtime_env = {"py_modules": [sys.modules[m] for m in ship]} if ship else None
    try:
        ray.init(
            address=address,
            log_to_driver=False,
            logging_level="warning",
            runtime_env=runtime_env,
        )
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise SweepError(f"--address {address!r}: cannot join the Ray cluster: {exc}") from None
    cpus = ray.cluster_resources().get("CPU", 0)
    return f"ray: cluster at {address} with {cpus:g} CPUs"


# --------------------------------------------------------------------------- the trials


#: seeds are integers in [0, SEED_BOUND) (SB3 seeds numpy's legacy generator)
SEED_BOUND = 2**32
#: the most seeds one sweep takes (each is a trial per env and algo)
MAX_SEEDS = 100_000


def parse_seeds(text) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,3,7"``; ``"2"``; mixtures ``"0-2,9"``
    (each seed once, in order). Seeds outside [0, 2**32) and more than
    :data:`MAX_SEEDS` seeds are refused before any list is built; the rest
    costs time linear in the number of seeds.

    Args:
        text: the ``--seeds`` text (an int is taken as its digits).

    Returns:
        The seeds, each once, in order of appearance.

    Raises:
        SweepError: for a malformed text, a bad range or too many seeds.
    """
    if isinstance(text, int) and not isinstance(text, bool):
        text = str(text)
    if not isinstance(text, str) or not text.strip():
        raise SweepError(f"--seeds must look like 0-4, 0,3,7 or 2, got {text!r}")
    spans = []
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            a = int(lo)
            b = int(hi) if dash else a
        except ValueError:
            raise SweepError(f"--seeds must look like 0-4, 0,3,7 or 2, got {text!r}") from None
        if a < 0 or b < a:
            raise SweepError(f"--seeds {text!r}: {part.strip()!r} is not a range of seeds >= 0")
        if b >= SEED_BOUND:
            raise SweepError(
                f"--seeds {text!r}: seed {b} is outside [0, {SEED_BOUND - 1}] (a seed of "
                "numpy's generator, which SB3 seeds)"
            )
        spans.append((a, b))
    distinct = _distinct_count(spans)
    if distinct > MAX_SEEDS:
        raise SweepError(
            f"--seeds {text!r} gives {distinct} seeds; a sweep takes at most {MAX_SEEDS}"
        )
    seeds: dict[int, None] = {}
    for a, b in spans:
        seeds.update(dict.fromkeys(range(a, b + 1)))
    return list(seeds)


def _distinct_count(spans) -> int:
    """How many integers the ranges [a, b] cover together (overlaps once)."""
    total, end = 0, -1
    for a, b in sorted(spans):
        if b > end:
            total += b - max(a, end + 1) + 1
            end = b
    return total


def trial_name(env_id: str, algo: str, seed: int, residual: str | None) -> str:
    """The run directory name of a trial, e.g. ``RedundantArm-v0__ppo__seed0``
    (``ppo-residual-motor-pd`` for a residual agent; a plugin's namespace kept
    as ``ns-Env-v0``).

    Args:
        env_id: the env id.
        algo: the algorithm.
        seed: the seed.
        residual: None, or the residual controller's name.

    Returns:
        The name.
    """
    ns, _, name = env_id.rpartition("/")
    env = name if ns in ("", "ctrlgym") else f"{ns}-{name}"
    a = f"{algo}-residual-{residual}" if residual else algo
    return f"{env}__{a}__seed{seed}"


def plan(
    envs,
    algos,
    seeds,
    *,
    timesteps: int | None = None,
    residual: str | None = None,
    overrides: dict | None = None,
    gym_packages=(),
) -> dict:
    """The sweep's description (``sweep.json``), every input checked first:
    env ids, algorithms, seeds, the residual controller and the resolved
    hyperparameters of each (env, algo).

    Args:
        envs: the env ids (duplicates dropped).
        algos: the algorithms (duplicates dropped).
        seeds: the seeds, integers in [0, 2**32).
        timesteps: each trial's budget [env steps]; None: the tables'.
        residual: None, or the residual controller of every trial.
        overrides: hyperparameter overrides for every trial, or None.
        gym_packages: modules to import (a plugin's envs), recorded.

    Returns:
        ``{"envs", "algos", "seeds", "timesteps", "residual", "overrides",
            "gym_packages", "trials": [{"name", "env", "algo", "seed"}, ...]}``.

    Raises:
        SweepError: for no env, algo or seed, an unknown algo, a bad seed or
            a residual that is not a controller of an env.
        ConfigError: for an unknown env id, a bad ``timesteps`` or a config
            that :func:`.train.check_run` refuses.
    """
    from ... import controllers
    from .train import check_env_id

    envs, algos = list(dict.fromkeys(envs or [])), list(dict.fromkeys(algos or []))
    if not envs:
        raise SweepError("a sweep needs at least one --env")
    if not algos:
        raise SweepError("a sweep needs at least one --algo")
    for env_id in envs:
        check_env_id(env_id)
        if residual is not None and residual not in controllers.POLICIES.get(env_id, {}):
            raise SweepError(
                f"--residual {residual!r} is not a controller of {env_id}; "
                f"known: {list(controllers.POLICIES.get(env_id, {}))}"
            )
    for algo in algos:
        if algo not in C.ALGOS:
            raise SweepError(f"unknown algo {algo!r}; known: {sorted(C.ALGOS)}")
    seeds = list(seeds)
    if not seeds:
        raise SweepError("a sweep needs at least one seed")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**32:
            raise SweepError(f"seeds must be integers in [0, 2**32), got {s!r}")
    if timesteps is not None:
        timesteps = C.positive_int("--timesteps", timesteps)
    overrides = dict(overrides or {})
    from .train import check_run

    for env_id in envs:
        for algo in algos:
            cfg = C.resolve(
                algo, env_id, {**overrides, **({"n_timesteps": timesteps} if timesteps else {})}
            )
            # what only the env or the learner refuses (env_kwargs, policy_kwargs, ...):
            # refused here, not by every trial after Ray has started
            check_run(env_id, algo, cfg, residual)
    trials = [
        {
            "name": trial_name(env_id, algo, seed, residual),
            "env": env_id,
            "algo": algo,
            "seed": seed,
        }
        for env_id in envs
        for algo in algos
        for seed in seeds
    ]
    return {
        "envs": envs,
        "algos": algos,
        "seeds": seeds,
        "timesteps": timesteps,
        "residual": residual,
        "overrides": overrides,
        "gym_packages": list(gym_packages),
        "trials": trials,
    }


def trial_state(run_dir: Path) -> str:
    """What a trial's run directory holds: ``new`` (nothing), ``done``
    (trained and evaluated), ``trained`` (trained, evaluation missing),
    ``checkpointed`` (stopped with a checkpoint: resumable) or ``stale``
    (started, no checkpoint: start again).

    Args:
        run_dir: the trial's run directory.

    Returns:
        ``"new"``, ``"done"``, ``"trained"``, ``"checkpointed"`` or ``"stale"``
            (also for a record that does not load).
    """
    if not (run_dir / "config.yaml").exists():
        return "new"
    try:
        status = read_record(run_dir).get("status")
    except Exception:  # a damaged record: the run cannot be trusted
        return "stale"
    if status == "done":
        return "done"
    if status == "trained" and (run_dir / "model.zip").exists():
        return "trained"
    if (run_dir / "checkpoints" / "latest.json").exists():
        return "checkpointed"
    return "stale"


def run_trial(spec: dict, sweep: dict, run_dir: Path, report=None) -> dict:
    """Train (or finish) one trial into ``run_dir``; ``report(metrics)`` is
    called every ~2 % of the budget and at the end. Returns the run record.
    Runs in a Ray worker (it is also callable without Ray).

    A ``stale`` run directory is removed first.

    Args:
        spec: the trial (``name``, ``env``, ``algo``, ``seed``).
        sweep: the sweep's description (:func:`plan`).
        run_dir: the trial's run directory.
        report: called with a metrics dict (``timesteps``, ``steps_per_s``,
            ``status``, ...), or None.

    Returns:
        The run record.
    """
    from ...envs.registration import import_gym_packages
    from . import train as T

    import_gym_packages(sweep["gym_packages"])
    report = report or (lambda metrics: None)
    state = trial_state(run_dir)
    if state == "stale":
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)

    def log(message: str) -> None:
        with open(run_dir / "trial.log", "a") as f:
            f.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {message}\n")

    common = dict(progress=False, log=log, extra_callbacks=[_ReportCallback(report)])
    if state == "done":
        record = read_record(run_dir)
    elif state == "trained":
        record = _evaluate_trained(run_dir, log)
    elif state == "checkpointed":
        try:
            record = T.resume(run_dir, **common)
        except C.ConfigError as exc:
            if "already at step" not in str(exc):
                raise
            record = _evaluate_trained(run_dir, log)  # killed after its last checkpoint
    else:
        log(f"training {spec['algo']} on {spec['env']}, seed {spec['seed']}")
        record = T.train(
            spec["env"],
            spec["algo"],
            timesteps=sweep["timesteps"],
            seed=spec["seed"],
            overrides=sweep["overrides"],
            run_dir=run_dir,
            residual=sweep["residual"],
            threads=1,
            **common,
        )
    if record.get("status") == "trained":  # train() evaluates only against reference policies
        record = _evaluate_trained(run_dir, log)
    report(
        {
            "timesteps": int(record.get("num_timesteps", 0)),
            "status": read_record(run_dir).get("status"),
            "skipped": state == "done",
        }
    )
    return record


def _evaluate_trained(run_dir: Path, log) -> dict:
    """The evaluation at the end of a run whose training finished."""
    from ... import controllers
    from .rundir import write_record
    from .train import evaluate_run

    record = read_record(run_dir)
    cfg = record["hyperparams"]
    if record["env_id"] not in controllers.DEFAULT_POLICY:
        log("no reference policy registered for the env: nothing to evaluate against")
        record.update(status="done", eval_file=None)
        write_record(run_dir, record)
        return record
    log("training finished; evaluating")
    evaluate_run(run_dir, cfg["eval_episodes"], env_kwargs=cfg["eval_env_kwargs"])
    record.update(status="done", eval_file="eval/eval.json")
    write_record(run_dir, record)
    return record


def _ReportCallback(report):
    """An SB3 callback calling ``report`` with the step count and rate every
    ~2 % of the budget (built lazily: SB3 imports only in the worker)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class ReportCallback(BaseCallback):
        def _on_training_start(self):
            self.t0, self.n0 = time.perf_counter(), self.num_timesteps
            total = self.model._total_timesteps
            self.every = max(total // 50, self.training_env.num_envs)
            self.next = self.num_timesteps + self.every

        def _on_step(self):
            if self.num_timesteps >= self.next:
                self.next += self.every
                dt = max(time.perf_counter() - self.t0, 1e-9)
                report(
                    {
                        "timesteps": int(self.num_timesteps),
                        "steps_per_s": (self.num_timesteps - self.n0) / dt,
                        "status": "running",
                    }
                )
            return True

    return ReportCallback()


def _trainable(config):
    """The Ray Tune function trainable of a sweep trial."""
    from ray import tune

    spec, sweep = config["trial"], config["sweep"]
    run_dir = Path(config["sweep_dir"]) / spec["name"]
    run_trial(spec, sweep, run_dir, report=tune.report)


# --------------------------------------------------------------------------- the driver


def progress_callback(out, name_of=None):
    """A Ray Tune callback printing one line per trial event and, at most
    every 15 s, the totals: trials done/running/failed/pending, the summed
    steps/s of the running trials (and the best score so far, for a search
    whose trials report one). ``name_of(trial)``: a trial's name (default:
    the sweep trial's run directory name).

    Args:
        out: the function that prints a line.
        name_of: ``name_of(trial)`` -> the trial's name, or None.

    Returns:
        The Ray Tune ``Callback``.
    """
    from ray.tune import Callback

    class SweepProgress(Callback):
        def __init__(self):
            self.rates, self.steps, self.last = {}, {}, 0.0
            self.failed, self.done = set(), set()
            self.best = None

        @staticmethod
        def _name(trial):
            return name_of(trial) if name_of else trial.config["trial"]["name"]

        def _totals(self, trials):
            ended = self.done | self.failed
            running = sum(t.status == "RUNNING" and self._name(t) not in ended for t in trials)
            pending = sum(t.status == "PENDING" for t in trials)
            rate = sum(r for n, r in self.rates.items() if n not in ended)
            best = "" if self.best is None else f"; best evaluation so far {self.best:.6g}"
            return (
                f"{len(self.done)}/{len(trials)} done, {running} running, "
                f"{len(self.failed)} failed, {pending} pending; {rate:,.0f} steps/s{best}"
            )

        def on_trial_start(self, iteration, trials, trial, **info):
            out(f"  start {self._name(trial)}")

        def on_trial_result(self, iteration, trials, trial, result, **info):
            name = self._name(trial)
            if "steps_per_s" in result:
                self.rates[name] = result["steps_per_s"]
            self.steps[name] = result.get("timesteps", 0)
            if result.get("score") is not None:
                score = float(result["score"])
                self.best = score if self.best is None else max(self.best, score)
            now = time.monotonic()
            if now - self.last >= 15.0:
                self.last = now
                out(f"  [{time.strftime('%H:%M:%S')}] {self._totals(trials)}")

        def on_trial_complete(self, iteration, trials, trial, **info):
            name = self._name(trial)
            self.done.add(name)
            res = trial.last_result or {}
            if "score" in res:  # a search trial (ended or stopped early by the scheduler)
                how = f"score {res['score']:.6g}"
            else:
                how = "already done" if res.get("skipped") else f"{res.get('status', 'done')}"
            out(f"  done  {name} ({how}, {res.get('timesteps', 0)} steps) | {self._totals(trials)}")

        def on_trial_error(self, iteration, trials, trial, **info):
            name = self._name(trial)
            self.failed.add(name)
            out(f"  FAILED {name}: {_error_line(trial)} | {self._totals(trials)}")

    return SweepProgress()


def _error_line(trial) -> str:
    """The last line of a failed trial's error (Ray keeps the traceback in a file)."""
    path = getattr(trial, "error_file", None) or getattr(trial, "pickled_error_file", None)
    try:
        text = Path(path).read_text().strip().splitlines()
        return text[-1] if text else "error (no message)"
    except (OSError, TypeError):
        return "error (see Ray's trial records)"


def sweep_dir_for(name: str, root: Path | None = None) -> Path:
    """The directory of the sweep ``name``.

    Args:
        name: a plain directory name.
        root: the parent directory; None: ``runs/sweeps``.

    Returns:
        ``root / name``.

    Raises:
        SweepError: for an empty name, one with ``/``, ``.`` or ``..``.
    """
    if not name or "/" in name or name in (".", ".."):
        raise SweepError(f"--name must be a plain directory name, got {name!r}")
    return Path(root or SWEEPS_DIR) / name


#: the fields of sweep.json that a resumed sweep reads, and the types they take
SWEEP_FIELDS = {
    "trials": (list,),
    "gym_packages": (list,),
    "overrides": (dict,),
    "timesteps": (int, type(None)),
    "residual": (str, type(None)),
}


def read_sweep(spec_file: Path) -> dict:
    """The sweep description of ``spec_file`` (``sweep.json``); a file that is
    none (not UTF-8 JSON, not a mapping, trials that are no list of
    mappings with name, env, algo and seed) is a ``SweepError`` naming it.

    Args:
        spec_file: the ``sweep.json`` file.

    Returns:
        The description.

    Raises:
        SweepError: naming the file and what is wrong.
    """
    try:
        sweep = json.loads(Path(spec_file).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise SweepError(f"{spec_file} is not a sweep description (JSON): {why}") from None
    if not isinstance(sweep, dict):
        raise SweepError(
            f"{spec_file} is not a sweep description (a JSON object with trials), "
            f"got {type(sweep).__name__}"
        )
    for field, kinds in SWEEP_FIELDS.items():
        if field not in sweep or not isinstance(sweep[field], kinds):
            names = " or ".join("null" if k is type(None) else k.__name__ for k in kinds)
            raise SweepError(
                f"{spec_file}: field {field} must be {names}, got {sweep.get(field, 'nothing')!r}"
            )
    for i, t in enumerate(sweep["trials"]):
        if not isinstance(t, dict) or not {"name", "env", "algo", "seed"} <= set(t):
            raise SweepError(
                f"{spec_file}: trials[{i}] must be a mapping with name, env, algo and seed, "
                f"got {t!r}"
            )
        if (
            not isinstance(t["name"], str)
            or not t["name"]
            or "/" in t["name"]
            or t["name"]
            in (
                ".",
                "..",
            )
        ):
            raise SweepError(
                f"{spec_file}: trials[{i}].name must be a plain name, got {t['name']!r}"
            )
    return sweep


def run_sweep(
    sweep: dict | None,
    sweep_dir: Path,
    *,
    resume: bool = False,
    address: str | None = None,
    out=print,
) -> dict:
    """Run (or, with ``resume``, continue) a sweep; returns ``status.json``'s
    content: ``{"trials": {name: {...}}, "done": n, "failed": n, "seconds": s}``.

    ``sweep``: :func:`plan`'s description (ignored on ``resume``, which reads
    ``sweep.json``).

    Args:
        sweep: the description (:func:`plan`); ignored with ``resume``.
        sweep_dir: the sweep directory.
        resume: continue the sweep of ``sweep_dir``.
        address: a Ray cluster's address; None: a local Ray instance.
        out: the function that prints the progress lines.

    Returns:
        The status (also ``"finished"``, the end time).

    Raises:
        SweepError: for a missing or damaged ``sweep.json`` (``resume``), a
            sweep directory that already holds one (without it), an
            unwritable ``sweep.json`` or Ray's absence.
    """
    sweep_dir = Path(sweep_dir).resolve()
    spec_file = sweep_dir / "sweep.json"
    if resume:
        if not spec_file.exists():
            raise SweepError(f"{sweep_dir} holds no sweep to resume (no sweep.json)")
        sweep = read_sweep(spec_file)
    elif spec_file.exists():
        raise SweepError(
            f"{sweep_dir} already holds a sweep; continue it with --resume or choose another --name"
        )
    ray = require_ray()  # after the checks: a damaged sweep.json is named without Ray
    from ray import tune

    if address is not None and not resume:
        # join the cluster before sweep.json is written: a bad --address leaves nothing
        out(start_ray(address, sweep["gym_packages"]))
    if not resume:
        created = missing_dirs(sweep_dir)
        try:
            sweep_dir.mkdir(parents=True, exist_ok=True)
            atomic_write_text(spec_file, json.dumps(sweep, indent=1))
        except OSError as exc:
            for d in reversed(created):
                try:
                    d.rmdir()
                except OSError:
                    break
            raise SweepError(f"{sweep_dir}: cannot write sweep.json ({exc.strerror or exc})")

    states = {t["name"]: trial_state(sweep_dir / t["name"]) for t in sweep["trials"]}
    todo = [t for t in sweep["trials"] if states[t["name"]] != "done"]
    out(
        f"sweep {sweep_dir.name}: {len(sweep['trials'])} trials "
        f"({len(sweep['trials']) - len(todo)} already done, {len(todo)} to run) in {sweep_dir}"
    )
    t0 = time.perf_counter()
    failed: dict[str, str] = {}
    if todo:
        if address is None or resume:
            out(start_ray(address, sweep["gym_packages"]))
        attempt = (
            len(list((sweep_dir / "ray").glob("attempt*"))) if (sweep_dir / "ray").exists() else 0
        )
        tuner = tune.Tuner(
            tune.with_resources(_trainable, {"cpu": 1}),
            param_space={
                "trial": tune.grid_search(todo),
                "sweep": sweep,
                "sweep_dir": str(sweep_dir),
            },
            run_config=tune.RunConfig(
                storage_path=str(sweep_dir / "ray"),
                name=f"attempt{attempt}",
                verbose=0,
                callbacks=[progress_callback(out)],
                failure_config=tune.FailureConfig(max_failures=0, fail_fast=False),
            ),
        )
        grid = tuner.fit()
        for result in grid:
            if result.error is not None:
                name = result.config["trial"]["name"]
                failed[name] = _exception_line(result.error)
    seconds = time.perf_counter() - t0
    status = _write_status(sweep, sweep_dir, failed, seconds)
    out(
        f"sweep {sweep_dir.name}: {status['done']}/{len(sweep['trials'])} done, "
        f"{status['failed']} failed ({seconds / 60:.1f} min); status: {sweep_dir / 'status.json'}"
    )
    for name, why in failed.items():
        out(f"  failed: {name}: {why}")
    if status["done"] < len(sweep["trials"]):
        out(f"  continue with: python train.py sweep --resume --name {sweep_dir.name}")
    if ray.is_initialized() and address is None:
        ray.shutdown()
    return status


def _exception_line(exc) -> str:
    """One line for a trial's exception (Ray wraps it in a RayTaskError)."""
    cause = getattr(exc, "cause", None) or exc
    lines = traceback.format_exception_only(type(cause), cause)
    text = lines[-1].strip() if lines else repr(cause)
    return text.splitlines()[-1] if text else type(cause).__name__


def _write_status(sweep: dict, sweep_dir: Path, failed: dict, seconds: float) -> dict:
    trials = {}
    for t in sweep["trials"]:
        run_dir = sweep_dir / t["name"]
        entry = {"env": t["env"], "algo": t["algo"], "seed": t["seed"]}
        entry["state"] = trial_state(run_dir)
        if entry["state"] != "new" and entry["state"] != "stale":
            rec = read_record(run_dir)
            entry.update(steps=rec.get("num_timesteps"), train_seconds=rec.get("train_seconds"))
        if t["name"] in failed:
            entry["error"] = failed[t["name"]]
        trials[t["name"]] = entry
    status = {
        "trials": trials,
        "done": sum(e["state"] == "done" for e in trials.values()),
        "failed": len(failed),
        "seconds": seconds,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    atomic_write_text(sweep_dir / "status.json", json.dumps(status, indent=1))
    return status

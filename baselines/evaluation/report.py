"""Statistics of trained agents against the analytic controllers (``train.py report``).

    python train.py report SWEEP_DIR [SWEEP_DIR ...] [--episodes N] [--seed S] [--out DIR]
                           [--jobs N] [--no-reuse]

Every finished run directory found in the sweep directories (a directory
holding a run directory counts too; one whose ``config.yaml`` or
``model.zip`` is unreadable, or whose agent fails to evaluate, is skipped
with a note) is evaluated with every analytic
controller of its env and ``zero`` on the same seeded episodes, as
``train.py eval`` does (:func:`.evaluate.evaluate`: identical initial states,
checked). Runs are grouped into *tasks* (env id and the keywords of the
env they are evaluated on: ``eval_env_kwargs``, none by default, i.e. the
env's defaults, as ``train.py``'s own evaluation; the keywords they trained
on are recorded per run) and *agents* (algorithm, plus ``-rates``/``-wrench``
for a multirotor action interface and ``-residual-NAME`` for residual
agents, plus the learner's features and shaping in brackets, e.g.
``sbx-td3-rates [h8 I asym cur]`` (:func:`recipe_tag`), plus the budget
when one task has runs of the same algorithm with different budgets); each
training seed is one run of its agent. The report states every agent's
training recipe (:func:`recipe`: learner, interface, features, curriculum,
training env keywords, budget) beside its row: evaluation is always on the
env's defaults, whatever it trained on.

A residual agent trained with ``select_best`` whose selected model is the
one of step 0 (the zero correction: the analytic controller itself) learned
nothing that beat its base on the validation episodes; its row says "no
improvement found" for those seeds, whatever its score (which is then the
controller's).

Normalised score, per task: ``(R - R_zero) / (R_best - R_zero)`` with R the
mean return over the evaluation episodes, R_zero that of the ``zero``
policy and R_best that of the best analytic controller on the same
episodes: 0 is doing nothing, 1 is the best controller of the theory.

Aggregates (Agarwal et al., "Deep Reinforcement Learning at the Edge of the
Statistical Precipice", NeurIPS 2021, through their ``rliable`` library):

- per task and across tasks, the interquartile mean (IQM) and the mean of
  the agents' normalised scores, with 95 % stratified-bootstrap confidence
  intervals over the training seeds (``reps`` resamples); across tasks only
  for agents trained on every task, with the same number of seeds used on
  each (the smallest, stated);
- performance profiles: the fraction of runs with a normalised score above
  τ, with bootstrap bands;
- for each analytic controller and agent, the probability of improvement
  P(controller > agent) (rliable's Mann-Whitney form; ties count half): the
  controller is deterministic on the fixed episodes, so this is the
  fraction of training seeds whose agent it beats, with its interval over
  the seeds (at most 2000 resamples: each is a Mann-Whitney test);
- the cost ratio R_best / R of each run (returns here are negative costs:
  1 is as cheap as the best controller, 0.5 twice its cost), aggregated as
  the scores are: the stricter reading where ``zero`` is very costly and
  every reasonable policy scores near 1;
- the controllers' own rows: their normalised score with a 95 % percentile
  bootstrap interval over the evaluation episodes (they have no training
  seeds).

Written to ``--out`` (default ``SWEEP_DIR/report``): ``report.md`` (the
tables), ``report.json`` (every number, the per-episode returns and the
runs' steps and wall time), ``intervals.png``, ``profiles.png`` and
``learning_curves.png`` (normalised training-episode returns from the runs'
monitor files against env steps, mean over seeds with a 95 % bootstrap
band, on a log step axis when one task's budgets differ tenfold; training
episodes use the stochastic policy, so they sit below the evaluation;
left out, with a note, when no run has a finished training episode). A
report that fails leaves no empty output folder behind.
"""

from __future__ import annotations

import csv
import json
import warnings
import zipfile
from pathlib import Path

import numpy as np

from ... import controllers
from ..rl.rundir import read_record
from .parallel import CONFIDENCE, episode_interval, evaluate_all

#: the largest seed (as ``train.py``'s: numpy's legacy generator takes [0, 2**32 - 1])
MAX_SEED = 2**32 - 1

INSTALL_HINT = 'rliable is not installed; install it with: pip install -e ".[sweep]"'
#: bootstrap resamples of the probabilities of improvement (each one a Mann-Whitney test)
PI_REPS = 2000


class ReportError(ValueError):
    """A report that cannot be made (one ``error:`` line, exit code 2)."""


def require_rliable():
    """rliable's ``library`` and ``metrics``, or a :class:`ReportError` saying
    how to install it. arch (rliable's bootstrap) warns that the
    ``random_state`` rliable passes is deprecated: silenced here, the
    resamples are seeded through it on purpose."""
    warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
    try:
        from rliable import library, metrics
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in ("rliable", "arch", "seaborn"):
            raise ReportError(INSTALL_HINT) from None
        raise
    return library, metrics


# --------------------------------------------------------------------------- runs


def find_runs(sweep_dirs) -> tuple[list[dict], list[str]]:
    """(the finished runs under ``sweep_dirs``, notes on directories skipped).

    A run: ``{"dir", "env_id", "algo", "agent", "seed", "env_kwargs",
    "task", "steps", "train_seconds", "n_envs"}``.

    Args:
        sweep_dirs: the directories to search (each a run directory or the
            parent of run directories).

    Returns:
        ``(runs, notes)``.

    Raises:
        ReportError: if one is not a directory, or no finished run is found.
    """
    runs, notes = [], []
    for top in sweep_dirs:
        top = Path(top)
        if not top.is_dir():
            raise ReportError(f"{top} is not a directory")
        candidates = [top] if (top / "config.yaml").exists() else sorted(top.iterdir())
        for d in candidates:
            if not (d / "config.yaml").exists():
                continue
            try:
                rec = read_record(d)
            except Exception as exc:  # a damaged record is reported, not fatal
                notes.append(f"{d}: unreadable config.yaml ({exc})")
                continue
            # done, or trained without train's end-of-run evaluation (a tune trial)
            if rec.get("status") not in ("done", "trained") or not (d / "model.zip").exists():
                notes.append(f"{d}: not finished (status {rec.get('status')!r}); skipped")
                continue
            damage = zip_damage(d / "model.zip")
            if damage:
                notes.append(f"{d}: unreadable model.zip ({damage}); skipped")
                continue
            cfg = rec["hyperparams"]
            # evaluated as train.py's own evaluation is: on eval_env_kwargs
            # (none: the env's defaults, whatever the agent trained on)
            env_kwargs = dict(cfg.get("eval_env_kwargs") or {})
            agent = agent_name(rec)
            runs.append(
                {
                    "dir": str(d),
                    "env_id": rec["env_id"],
                    "algo": rec["algo"],
                    "agent": agent,
                    "seed": int(rec["seed"]),
                    "env_kwargs": env_kwargs,
                    "train_env_kwargs": dict(cfg.get("env_kwargs") or {}),
                    "task": task_name(rec["env_id"], env_kwargs),
                    "steps": int(rec.get("num_timesteps", 0)),
                    "train_seconds": float(rec.get("train_seconds", 0.0)),
                    "n_envs": int(cfg.get("n_envs", 1)),
                    "budget": int(cfg.get("n_timesteps", 0)),
                    "recipe": recipe(rec),
                    "no_improvement": no_improvement(rec),
                    # select_best: the step of the model kept (None: the last)
                    "selected_step": (rec.get("selected") or {}).get("step"),
                }
            )
    _label_budgets(runs)
    if not runs:
        raise ReportError(
            f"no finished run directory (config.yaml with status done) under "
            f"{', '.join(map(str, sweep_dirs))}"
        )
    return runs, notes


def zip_damage(path: Path) -> str | None:
    """Why ``path``, a model saved by SB3 (or SBX: the same format), is
    damaged: not a zip, no ``data`` member (a truncated one can still open
    as the zip of a torch file inside it), a member failing its CRC; None if
    it reads back whole. Whether the model loads is only known on loading.

    Args:
        path: the ``model.zip`` file.

    Returns:
        The reason, or None.
    """
    try:
        with zipfile.ZipFile(path) as z:
            if "data" not in z.namelist():
                return "no 'data' member: not a saved model, or truncated"
            bad = z.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return None if bad is None else f"member {bad!r} fails its CRC check"


def agent_name(record: dict) -> str:
    """The agent of a run record: the algorithm, ``-rates``/``-wrench`` for a
    multirotor action interface, ``-residual-NAME`` for a residual agent, and
    the :func:`recipe_tag` of its features and shaping in brackets (``ppo``,
    ``ppo-rates``, ``ppo-residual-se3``, ``sbx-td3 [h8 I asym]``).

    Args:
        record: the run record.

    Returns:
        The agent's name.
    """
    interface = record["hyperparams"].get("action_interface", "direct")
    name = record["algo"] + ("" if interface == "direct" else f"-{interface}")
    name += f"-residual-{record['residual']}" if record.get("residual") else ""
    tag = recipe_tag(record)
    return f"{name} [{tag}]" if tag else name


#: the training env keywords that shape training (named in the recipe tag)
SHAPING_ENV_KEYS = {"disturbance": "dist", "randomize": "rand", "w_precision": "prec"}


def recipe_tag(record: dict) -> str:
    """The learner's features and training shaping, short: ``h<K>`` action
    history, ``o<H>`` observation history, ``I`` error integral, ``asym``
    asymmetric critic, ``cur`` reward curriculum, ``dist``/``rand`` a
    per-episode disturbance or randomised plant in training, ``prec`` the
    precision term in the training reward (``w_precision``).

    Args:
        record: the run record.

    Returns:
        The tags joined by spaces (``""`` for a plain agent).
    """
    cfg = record["hyperparams"]
    parts = []
    if cfg.get("action_history"):
        parts.append(f"h{cfg['action_history']}")
    if cfg.get("obs_history"):
        parts.append(f"o{cfg['obs_history']}")
    if cfg.get("error_integral"):
        parts.append("I")
    if cfg.get("asymmetric_critic"):
        parts.append("asym")
    if cfg.get("curriculum"):
        parts.append("cur")
    env_kwargs = cfg.get("env_kwargs") or {}
    parts += [tag for key, tag in SHAPING_ENV_KEYS.items() if env_kwargs.get(key)]
    return " ".join(parts)


#: the hyperparameters that size an agent's learning (named in its recipe)
RECIPE_KEYS = (
    "n_envs",
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "learning_rate",
    "train_freq",
    "gradient_steps",
    "buffer_size",
    "learning_starts",
    "noise_std",
)


def recipe(record: dict) -> dict:
    """How an agent was trained, from its run record: learner and backend,
    action interface, residual base, features, curriculum, the training env's
    keywords (evaluation is on the defaults), budget, network and the
    hyperparameters that size its learning.

    Args:
        record: the run record.

    Returns:
        ``{"algo", "backend", "action_interface", "residual", "features",
            "asymmetric_critic", "curriculum", "train_env_kwargs", "budget",
            "net_arch", "hyperparams", "select_best"}``.
    """
    cfg = record["hyperparams"]
    return {
        "algo": record["algo"],
        "backend": "sbx" if record["algo"].startswith("sbx-") else "sb3",
        "action_interface": cfg.get("action_interface", "direct"),
        "residual": record.get("residual"),
        "features": {
            k: cfg.get(k)
            for k in ("action_history", "obs_history", "error_integral", "integral_limit")
            if cfg.get(k) and (k != "integral_limit" or cfg.get("error_integral"))
        },
        "asymmetric_critic": bool(cfg.get("asymmetric_critic")),
        "curriculum": cfg.get("curriculum"),
        "train_env_kwargs": dict(cfg.get("env_kwargs") or {}),
        "budget": int(cfg.get("n_timesteps", 0)),
        "net_arch": (cfg.get("policy_kwargs") or {}).get("net_arch"),
        "hyperparams": {k: cfg[k] for k in RECIPE_KEYS if k in cfg},
        "select_best": (
            {
                "every": cfg.get("checkpoint_freq"),
                "episodes": cfg.get("validation_episodes"),
                "seed": (record.get("selected") or {}).get("validation_seed"),
                "on": cfg.get("select_on", "return"),
            }
            if cfg.get("select_best")
            else None
        ),
    }


def no_improvement(record: dict) -> bool:
    """A residual run whose model selection kept step 0: the zero correction.

    Args:
        record: the run record.

    Returns:
        True for such a run.
    """
    sel = record.get("selected")
    return bool(record.get("residual")) and isinstance(sel, dict) and sel.get("step") == 0


def _label_budgets(runs) -> None:
    """Runs of one agent on one task trained with different budgets are
    different agents: their labels get the budget (``ppo (1,000,000 steps)``)."""
    budgets: dict[tuple, set] = {}
    for r in runs:
        budgets.setdefault((r["task"], r["agent"]), set()).add(r["budget"])
    for r in runs:
        if len(budgets[(r["task"], r["agent"])]) > 1:
            r["agent"] = f"{r['agent']} ({r['budget']:,} steps)"


def task_name(env_id: str, env_kwargs: dict) -> str:
    """``RedundantArm-v0`` on the defaults, ``RedundantArm-v0 {k: v}`` otherwise.

    Args:
        env_id: the env id (its namespace dropped).
        env_kwargs: the evaluation env's keywords.

    Returns:
        The task's name.
    """
    name = env_id.split("/")[-1]
    return name if not env_kwargs else f"{name} {json.dumps(env_kwargs, sort_keys=True)}"


# --------------------------------------------------------------------------- statistics


def normalise(returns, r_zero: float, r_best: float) -> np.ndarray:
    """(R - R_zero) / (R_best - R_zero); a ``ReportError`` when the best
    controller does not beat zero (no scale to normalise by).

    Args:
        returns: the returns.
        r_zero: zero's mean return.
        r_best: the best controller's mean return.

    Returns:
        The normalised scores.

    Raises:
        ReportError: if ``r_best <= r_zero``.
    """
    if not r_best > r_zero:
        raise ReportError(
            f"the best analytic controller's mean return {r_best:.6g} does not exceed "
            f"zero's {r_zero:.6g}: no normalisation"
        )
    return (np.asarray(returns, dtype=float) - r_zero) / (r_best - r_zero)


def cost_ratio(mean_return: float, best_return: float) -> float | None:
    """R_best / R when both returns are costs (negative): 1 is as cheap as the
    best controller, 0.5 twice its cost, above 1 cheaper; None otherwise.

    Args:
        mean_return: the policy's mean return.
        best_return: the best controller's mean return.

    Returns:
        The ratio, or None.
    """
    if mean_return < 0 and best_return < 0:
        return float(best_return / mean_return)
    return None


def interval_estimates(score_dict: dict, reps: int, seed: int = 0) -> dict:
    """IQM and mean with 95 % stratified-bootstrap intervals (rliable) of each
    agent's score matrix (runs x tasks): ``{agent: {"iqm": [lo, point, hi],
    "mean": [...], "runs": n, "tasks": t}}``.

    Args:
        score_dict: agent -> scores ``(runs, tasks)``.
        reps: the number of bootstrap resamples.
        seed: the resampling seed.

    Returns:
        Agent -> intervals, as above.

    Raises:
        ReportError: if rliable is not installed.
    """
    library, metrics = require_rliable()

    def aggregates(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    scores = {k: np.asarray(v, dtype=float) for k, v in score_dict.items()}
    point, ci = library.get_interval_estimates(
        scores,
        aggregates,
        reps=reps,
        confidence_interval_size=CONFIDENCE,
        random_state=np.random.RandomState(seed),
    )
    out = {}
    for k, x in scores.items():
        out[k] = {
            "iqm": [float(ci[k][0, 0]), float(point[k][0]), float(ci[k][1, 0])],
            "mean": [float(ci[k][0, 1]), float(point[k][1]), float(ci[k][1, 1])],
            "runs": int(x.shape[0]),
            "tasks": int(x.shape[1]),
        }
    return out


def improvement_probabilities(x_scores: dict, y_scores: dict, reps: int, seed: int = 0) -> dict:
    """P(x > y) with 95 % intervals for every pair (rliable's probability of
    improvement; each a runs x tasks matrix on the same tasks):
    ``{(x, y): [lo, point, hi]}``.

    Args:
        x_scores: name -> scores ``(runs, tasks)``.
        y_scores: name -> scores ``(runs, tasks)``.
        reps: the number of bootstrap resamples.
        seed: the resampling seed.

    Returns:
        ``(x, y)`` -> ``[lo, P(x > y), hi]`` (empty without pairs).

    Raises:
        ReportError: if rliable is not installed.
    """
    library, metrics = require_rliable()
    pairs = {
        f"{x}|{y}": [np.asarray(x_scores[x], float), np.asarray(y_scores[y], float)]
        for x in x_scores
        for y in y_scores
    }
    if not pairs:
        return {}
    point, ci = library.get_interval_estimates(
        pairs,
        metrics.probability_of_improvement,
        reps=reps,
        confidence_interval_size=CONFIDENCE,
        random_state=np.random.RandomState(seed),
    )
    out = {}
    for k in pairs:
        lo, hi = np.ravel(ci[k])
        out[tuple(k.split("|", 1))] = [float(lo), float(point[k]), float(hi)]
    return out


# --------------------------------------------------------------------------- the report


def report(
    sweep_dirs,
    *,
    episodes: int | None = None,
    seed: int = 1000,
    out: str | Path | None = None,
    reps: int = 10_000,
    progress=None,
    jobs: int = 1,
    gym_packages=(),
    reuse: bool = True,
) -> dict:
    """Evaluate, aggregate and write the report (module docstring); returns
    what ``report.json`` holds.

    ``jobs`` > 1 evaluates that many policies at once, each in its own
    process (spawned; ``gym_packages`` are imported there first, as
    ``--gym-packages`` does here). Every policy runs on the same seeded
    episodes either way, so the report does not depend on ``jobs``.

    ``reuse``: an agent whose run already holds its own evaluation on the
    same episodes (``eval/eval.json`` of ``train.py``, newer than
    ``model.zip``) is not evaluated again *if* the analytic policies and
    ``zero`` recorded beside it score exactly as they do now, episode by
    episode and from the same initial states (so the env has not changed
    since); otherwise it is evaluated afresh. The notes say how many were
    reused.

    Args:
        sweep_dirs: the sweep (or run) directories.
        episodes: evaluation episodes per policy; None: the first run's
            ``eval_episodes`` of each task.
        seed: the first reset seed (episode i: ``seed + i``).
        out: the output directory; None: ``<first sweep dir>/report``.
        reps: the number of bootstrap resamples.
        progress: called with a message, or None.
        jobs: the evaluations run at once (processes).
        gym_packages: modules each process imports first.
        reuse: reuse the runs' own evaluations where they still hold.

    Returns:
        The summary (:func:`summarise`, with ``"notes"`` and ``"files"``).

    Raises:
        ReportError: if rliable is not installed, no run is found or could
            be evaluated, a task has no analytic controller, the seeds pass
            :data:`MAX_SEED`, or no controller beats ``zero``.
        RuntimeError: if a task's policies did not start from the same
            states.
    """
    require_rliable()
    runs, notes = find_runs(sweep_dirs)
    out = Path(out) if out else Path(sweep_dirs[0]) / "report"
    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        return _report(runs, notes, episodes, seed, out, reps, progress, jobs, gym_packages, reuse)
    except BaseException:
        if made:  # a report that failed leaves no empty folder behind
            try:
                out.rmdir()
            except OSError:  # something was written into it: kept
                pass
        raise


def _report(runs, notes, episodes, seed, out, reps, progress, jobs, gym_packages, reuse) -> dict:
    """The body of :func:`report` (``out`` exists)."""
    tasks: dict[str, dict] = {}
    for run in runs:
        t = tasks.setdefault(
            run["task"],
            {"env_id": run["env_id"], "env_kwargs": run["env_kwargs"], "runs": []},
        )
        t["runs"].append(run)
    work = []  # (task, spec, episodes): one evaluation each
    for name, t in tasks.items():
        env_id = t["env_id"]
        ctrl = [c for c in controllers.POLICIES.get(env_id, {}) if c != "zero"]
        if not ctrl:
            raise ReportError(f"{env_id} has no analytic controller registered to normalise by")
        n_ep = episodes or read_record(Path(t["runs"][0]["dir"]))["hyperparams"]["eval_episodes"]
        if seed + n_ep - 1 > MAX_SEED:
            raise ReportError(
                f"--seed {seed} with {n_ep} episodes reaches seed {seed + n_ep - 1}, past "
                f"{MAX_SEED} (episode i is reset with seed S+i)"
            )
        specs = [f"sb3:{r['dir']}" for r in t["runs"]] + [f"ctrl:{c}" for c in ctrl] + ["zero"]
        t.update(controller_names=ctrl, episodes=n_ep)
        work += [(name, spec, n_ep) for spec in specs]
        if progress:
            progress(f"{name}: evaluating {len(specs)} policies on {n_ep} episodes (seed {seed}+)")
    run_of = {f"sb3:{r['dir']}": r for r in runs}
    recorded = {}  # work index -> the run's own evaluation of its agent
    if reuse:
        for i, (_, spec, n_ep) in enumerate(work):
            if spec in run_of and (rec := recorded_evaluation(run_of[spec], n_ep, seed)):
                recorded[i] = rec

    def evaluate_indices(indices):
        """index -> evaluation; an agent that cannot be evaluated (its files)
        is dropped from its task with a note, any other failure raised."""
        args = []
        for i in indices:
            name, spec, n_ep = work[i]
            args.append((tasks[name]["env_id"], spec, n_ep, seed, tasks[name]["env_kwargs"]))
        results = evaluate_all(args, jobs, gym_packages, progress, errors=True)
        done = {}
        for i, r in zip(indices, results):
            if not isinstance(r, BaseException):
                done[i] = r
                continue
            name, spec, _ = work[i]
            if spec not in run_of:  # an analytic controller or zero: not a run's problem
                raise r
            run = run_of[spec]
            why = f"{type(r).__name__}: {r}" if str(r) else type(r).__name__
            notes.append(f"{run['dir']}: its agent could not be evaluated ({why}); skipped")
            tasks[name]["runs"].remove(run)
            dropped.add(i)
        return done

    dropped: set[int] = set()
    evaluated = evaluate_indices([i for i in range(len(work)) if i not in recorded])
    stale = []
    for i, rec in recorded.items():
        now = {work[j][1]: e for j, e in evaluated.items() if work[j][0] == work[i][0]}
        if reusable(rec, now):
            evaluated[i] = rec["agent"]
        else:
            stale.append(i)
    evaluated.update(evaluate_indices(stale))
    for name in [n for n, t in tasks.items() if not t["runs"]]:
        notes.append(f"{name}: no agent left to report after the runs skipped")
        del tasks[name]
    if not tasks:
        raise ReportError(
            "no agent could be evaluated: " + "; ".join(n for n in notes if "skipped" in n)
        )
    work = [(n, spec, k) if i not in dropped else None for i, (n, spec, k) in enumerate(work)]
    if recorded:
        notes.append(
            f"{len(recorded) - len(stale)} agents' evaluations were taken from their runs' "
            f"own eval/eval.json (the policies recorded there scored identically now); "
            f"{len(stale)} with a differing record were evaluated afresh"
        )
    for name, t in tasks.items():
        ctrl = t.pop("controller_names")
        policies = {w[1]: evaluated[i] for i, w in enumerate(work) if w and w[0] == name}
        starts = {json.dumps(p["initial_obs_sha256"]) for p in policies.values()}
        if len(starts) != 1:  # as evaluate() checks within one call
            raise RuntimeError(f"{name}: the policies did not start from the same initial states")
        ret = {s: [e["return"] for e in p["episodes"]] for s, p in policies.items()}
        metric = final_error_metric(next(iter(policies.values()))["episodes"][0])
        final = (
            {s: [e[metric] for e in p["episodes"]] for s, p in policies.items()} if metric else {}
        )
        r_zero = float(np.mean(ret["zero"]))
        means = {c: float(np.mean(ret[f"ctrl:{c}"])) for c in ctrl}
        best = max(means, key=means.get)
        t.update(
            seed=seed,
            zero_return=r_zero,
            best_controller=best,
            returns=ret,
            success={s: p["mean"].get("success") for s, p in policies.items()},
            final_error_metric=metric,
            final_errors=final,
        )
        t["controllers"] = {
            c: {
                "mean_return": means[c],
                "score_episodes": normalise(ret[f"ctrl:{c}"], r_zero, means[best]).tolist(),
            }
            for c in ctrl
        }
        for r in t["runs"]:
            r["mean_return"] = float(np.mean(ret[f"sb3:{r['dir']}"]))
            r["score"] = float(normalise([r["mean_return"]], r_zero, means[best])[0])
            r["cost_ratio"] = cost_ratio(r["mean_return"], means[best])
            r["success"] = t["success"][f"sb3:{r['dir']}"]
            if metric:
                r["final_error_median"] = float(np.median(final[f"sb3:{r['dir']}"]))
    summary = summarise(tasks, reps)
    summary["notes"] = notes
    summary["files"] = write_report(summary, out)
    return summary


def final_error_metric(row: dict) -> str | None:
    """The env's tracking error at the end of an episode: the first
    ``final_*`` metric of an evaluation row (the env's METRICS order: the
    quadrotor's and hexarotor's ``final_pos_error`` [m], the FJR's
    ``final_tracking_error`` [rad], the arm's ``final_task_error`` [m]), or
    None.

    Args:
        row: the metrics of one evaluation episode.

    Returns:
        The metric's name, or None.
    """
    return next((k for k in row if k.startswith("final_")), None)


def recorded_evaluation(run: dict, episodes: int, seed: int) -> dict | None:
    """The run's own evaluation at the end of training (``eval/eval.json``,
    written by ``train.py``) if it covers ``episodes`` episodes from
    ``seed`` on the env the report uses and is newer than ``model.zip``:
    ``{"agent": entry, "others": {spec: entry}}`` (entries as
    :func:`.parallel.evaluate_one` returns), else None.

    Args:
        run: a run of :func:`find_runs`.
        episodes: the number of episodes the report uses.
        seed: its first reset seed.

    Returns:
        The recorded evaluation, or None (also for a file that does not
            load).
    """
    path = Path(run["dir"]) / "eval" / "eval.json"
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        newer = path.stat().st_mtime >= (Path(run["dir"]) / "model.zip").stat().st_mtime
        same = (d["env_id"], d["env_kwargs"], d["episodes"], d["seed"]) == (
            run["env_id"],
            run["env_kwargs"],
            episodes,
            seed,
        )
        agents = [s for s in d["policies"] if s.startswith("sb3:")]
        if not (newer and same and len(agents) == 1):
            return None
        entries = {
            s: {**p, "initial_obs_sha256": d["initial_obs_sha256"][s]}
            for s, p in d["policies"].items()
        }
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return {"agent": entries.pop(agents[0]), "others": entries}


def reusable(recorded: dict, now: dict) -> bool:
    """Whether a :func:`recorded_evaluation` still holds: every other policy
    recorded with it (the env's default analytic policy, ``zero``) is in
    ``now`` (spec -> :func:`.parallel.evaluate_one` entry of today's evaluation) with
    the same episodes, metric by metric, from the same initial states.

    Args:
        recorded: a :func:`recorded_evaluation` result.
        now: spec -> today's evaluation entry.

    Returns:
        True if it holds (False when nothing was recorded beside the agent).
    """
    others = recorded["others"]
    return bool(others) and all(
        s in now
        and list(now[s]["initial_obs_sha256"]) == list(e["initial_obs_sha256"])
        and _same_rows(now[s]["episodes"], e["episodes"])
        for s, e in others.items()
    )


def _same_rows(a, b) -> bool:
    return len(a) == len(b) and all(
        x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x) for x, y in zip(a, b)
    )


def summarise(tasks: dict, reps: int) -> dict:
    """The aggregates of evaluated tasks (see :func:`report`).

    Args:
        tasks: task name -> the evaluated task (its runs with their scores,
            controllers, returns, success and final errors).
        reps: the number of bootstrap resamples.

    Returns:
        ``{"normalisation", "confidence", "bootstrap_reps", "tasks",
            "per_task", "across_tasks", "p_controller_beats_agent",
            "compute"}``.
    """
    per_task, probs = {}, {}
    for name, t in tasks.items():
        agents: dict[str, list] = {}
        for r in sorted(t["runs"], key=lambda r: r["seed"]):
            agents.setdefault(r["agent"], []).append(r["score"])
        scores = {a: np.array(v)[:, None] for a, v in agents.items()}
        ratios = {}
        for a in agents:
            rs = [r.get("cost_ratio") for r in t["runs"] if r["agent"] == a]
            if rs and all(x is not None for x in rs):
                ratios[a] = np.array(rs, dtype=float)[:, None]
        success = {}
        for a in agents:
            ss = [
                r.get("success")
                for r in sorted(t["runs"], key=lambda r: r["seed"])
                if r["agent"] == a
            ]
            if ss and all(x is not None for x in ss):
                success[a] = np.array(ss, dtype=float)[:, None]
        ctrl_scores = {
            c: np.array([[float(np.mean(v["score_episodes"]))]])
            for c, v in t["controllers"].items()
        }
        per_task[name] = {
            "agents": interval_estimates(scores, reps),
            "cost_ratio": interval_estimates(ratios, reps) if ratios else {},
            "controllers": {
                c: {
                    "score": episode_interval(v["score_episodes"], reps),
                    "mean_return": v["mean_return"],
                    "success": t["success"][f"ctrl:{c}"],
                }
                for c, v in t["controllers"].items()
            },
            # the mean over the seeds, for agents whose env declares a success
            "agent_success": {a: float(v.mean()) for a, v in success.items()},
            # each seed's success fraction as an IQM with its interval, like the scores
            "success": interval_estimates(success, reps) if success else {},
            "success_per_seed": {a: v[:, 0].tolist() for a, v in success.items()},
        }
        metric = t.get("final_error_metric")
        if metric:
            # the median over every evaluation episode of every seed (controllers: episodes)
            finals = t["final_errors"]
            per_task[name]["final_error"] = {
                "metric": metric,
                "agents": {
                    a: float(
                        np.median(
                            [
                                x
                                for r in t["runs"]
                                if r["agent"] == a
                                for x in finals[f"sb3:{r['dir']}"]
                            ]
                        )
                    )
                    for a in agents
                },
                "controllers": {c: float(np.median(finals[f"ctrl:{c}"])) for c in t["controllers"]},
            }
        # rliable's probability of improvement runs a Mann-Whitney test per
        # resample (~4 ms): at most PI_REPS resamples
        pi = improvement_probabilities(ctrl_scores, scores, min(reps, PI_REPS))
        for (c, a), v in pi.items():
            probs.setdefault(name, {})[f"{c} > {a}"] = v
    across, used = across_tasks(tasks)
    aggregate = interval_estimates(across, reps) if across else {}
    return {
        "normalisation": "(R - R_zero) / (R_best - R_zero), R: mean evaluation return; "
        "0 = zero policy, 1 = best analytic controller on the same episodes",
        "confidence": CONFIDENCE,
        "bootstrap_reps": reps,
        "tasks": {
            name: {k: v for k, v in t.items() if k != "runs"}
            | {"runs": [dict(r) for r in t["runs"]]}
            for name, t in tasks.items()
        },
        "per_task": per_task,
        "across_tasks": {"agents": aggregate, "seeds_used": used, "tasks": sorted(tasks)},
        "p_controller_beats_agent": probs,
        "compute": {
            "runs": sum(len(t["runs"]) for t in tasks.values()),
            "env_steps": sum(r["steps"] for t in tasks.values() for r in t["runs"]),
            "train_seconds": sum(r["train_seconds"] for t in tasks.values() for r in t["runs"]),
        },
    }


def across_tasks(tasks: dict) -> tuple[dict, dict]:
    """The score matrices (runs x tasks) of the agents trained on every task
    (more than one task), truncated to the smallest seed count (seeds in
    ascending order); and that count per agent.

    Args:
        tasks: task name -> the evaluated task (its runs with scores).

    Returns:
        ``(agent -> scores (seeds, tasks), agent -> seeds used)``; both empty
            with fewer than two tasks.
    """
    if len(tasks) < 2:
        return {}, {}
    names = sorted(tasks)
    per = {
        name: {
            a: [
                r["score"]
                for r in sorted(tasks[name]["runs"], key=lambda r: r["seed"])
                if r["agent"] == a
            ]
            for a in {r["agent"] for r in tasks[name]["runs"]}
        }
        for name in names
    }
    common = set.intersection(*(set(per[n]) for n in names))
    out, used = {}, {}
    for a in sorted(common):
        k = min(len(per[n][a]) for n in names)
        out[a] = np.array([per[n][a][:k] for n in names]).T
        used[a] = k
    return out, used


# --------------------------------------------------------------------------- output


def _fmt(ci) -> str:
    lo, x, hi = ci
    return f"{x:.3f} [{lo:.3f}, {hi:.3f}]"


def _pct_ci(ci) -> str:
    lo, x, hi = ci
    return f"{100 * x:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def _final(fe: dict | None, kind: str, name: str) -> str:
    """A median final error in the env's unit, m as cm and rad as mrad: two
    significant digits, whole units from 10 on, "< 0.01" below that."""
    if not fe or name not in fe[kind]:
        return "–"
    x = fe[kind][name]
    v, unit = (1000 * x, "mrad") if fe["metric"] == "final_tracking_error" else (100 * x, "cm")
    if abs(v) < 0.01:
        return f"< 0.01 {unit}"
    return f"{v:.0f} {unit}" if abs(v) >= 10 else f"{v:.2g} {unit}"


def markdown(summary: dict) -> str:
    """The report's Markdown: per task the agents' and controllers' table,
    the training recipes and P(controller > agent), then the overview and
    the across-tasks table.

    Args:
        summary: the :func:`summarise` result.

    Returns:
        The text (``report.md``).
    """
    lines = [
        "Normalised score: " + summary["normalisation"] + ". Cost ratio: R_best / R "
        "(returns are costs: 1 = as cheap as the best controller, 0.5 = twice its cost). "
        "Intervals: "
        f"{100 * summary['confidence']:.0f} % stratified bootstrap over training seeds "
        f"(agents, rliable, {summary['bootstrap_reps']} resamples) or over evaluation "
        "episodes (controllers).",
        "",
    ]
    for name, pt in summary["per_task"].items():
        t = summary["tasks"][name]
        fe = pt.get("final_error")
        fe_head = f"median {fe['metric']}" if fe else "median final error"
        lines += [
            f"### {name}",
            "",
            f"{t['episodes']} evaluation episodes, seeds {t['seed']}–{t['seed'] + t['episodes'] - 1}; "
            f"zero's mean return {t['zero_return']:.4g}; best controller "
            f"`{t['best_controller']}` ({t['controllers'][t['best_controller']]['mean_return']:.4g}).",
            "",
            f"| policy | seeds | score IQM | score mean | cost ratio IQM | success IQM "
            f"| success per seed | {fe_head} |",
            "|---|---|---|---|---|---|---|---|",
        ]
        best_r = t["controllers"][t["best_controller"]]["mean_return"]
        for a, v in pt["agents"].items():
            succ = pt.get("success", {}).get(a)
            per_seed = pt.get("success_per_seed", {}).get(a)
            cr = pt.get("cost_ratio", {}).get(a)
            none = [r["seed"] for r in t["runs"] if r["agent"] == a and r.get("no_improvement")]
            note = (
                f" (no improvement found: seeds {', '.join(map(str, none))} kept the zero "
                "correction)"
                if none
                else ""
            )
            lines.append(
                f"| {a}{note} | {v['runs']} | {_fmt(v['iqm'])} | {_fmt(v['mean'])} | "
                f"{_fmt(cr['iqm']) if cr else '–'} | "
                f"{_pct_ci(succ['iqm']) if succ else '–'} | "
                f"{' / '.join(f'{100 * x:.0f}' for x in per_seed) + ' %' if per_seed else '–'} | "
                f"{_final(fe, 'agents', a)} |"
            )
        for c, v in pt["controllers"].items():
            succ = v["success"]
            cr = cost_ratio(v["mean_return"], best_r)
            lines.append(
                f"| `{c}` (analytic) | – | – | {_fmt(v['score'])} | "
                f"{'–' if cr is None else f'{cr:.3f}'} | "
                f"{'–' if succ is None else f'{100 * succ:.0f} %'} | – | "
                f"{_final(fe, 'controllers', c)} |"
            )
        recipes = {r["agent"]: r["recipe"] for r in t["runs"] if r.get("recipe")}
        if recipes:
            lines += ["", "Training recipes (evaluation is on the row's env, its own reward):", ""]
            for a, rc in recipes.items():
                line = f"- {a}: {recipe_text(rc)}"
                steps = [
                    r["selected_step"]
                    for r in sorted(t["runs"], key=lambda r: r["seed"])
                    if r["agent"] == a and r.get("selected_step") is not None
                ]
                if rc.get("select_best") and steps:
                    line += "; selected steps by seed " + " / ".join(f"{x:,}" for x in steps)
                lines.append(line)
        probs = summary["p_controller_beats_agent"].get(name, {})
        if probs:
            lines += ["", "| P(controller > agent) | value [95 % CI] |", "|---|---|"]
            lines += [f"| {k} | {_fmt(v)} |" for k, v in probs.items()]
        lines.append("")
    if len(summary["per_task"]) > 1:
        lines += overview(summary)
    agg = summary["across_tasks"]["agents"]
    if agg:
        lines += [
            "### Across tasks",
            "",
            f"Tasks: {', '.join(summary['across_tasks']['tasks'])}.",
            "",
            "| agent | seeds per task | IQM | mean |",
            "|---|---|---|---|",
        ]
        for a, v in agg.items():
            lines.append(f"| {a} | {v['runs']} | {_fmt(v['iqm'])} | {_fmt(v['mean'])} |")
        lines.append("")
    c = summary["compute"]
    lines.append(
        f"Compute: {c['runs']} training runs, {c['env_steps']:,} env steps, "
        f"{c['train_seconds'] / 3600:.2f} h of training wall time in all (one CPU core each)."
    )
    return "\n".join(lines) + "\n"


def overview(summary: dict) -> list[str]:
    """The "All tasks" table: per task, the agent with the highest score IQM
    beside the task's best analytic controller.

    Args:
        summary: the :func:`summarise` result.

    Returns:
        The table's lines.
    """
    lines = [
        "### All tasks",
        "",
        "Per task the agent with the highest score IQM, and the best analytic controller.",
        "",
        "| task | agent | seeds | score IQM | cost ratio IQM | success IQM | median final error "
        "| best controller | its success | its median final error |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, pt in summary["per_task"].items():
        if not pt["agents"]:
            continue
        t = summary["tasks"][name]
        a = max(pt["agents"], key=lambda k: pt["agents"][k]["iqm"][1])
        c = t["best_controller"]
        fe = pt.get("final_error")
        cr = pt.get("cost_ratio", {}).get(a)
        succ = pt.get("success", {}).get(a)
        c_succ = pt["controllers"][c]["success"]
        lines.append(
            f"| {name} | {a} | {pt['agents'][a]['runs']} | {_fmt(pt['agents'][a]['iqm'])} | "
            f"{_fmt(cr['iqm']) if cr else '–'} | {_pct_ci(succ['iqm']) if succ else '–'} | "
            f"{_final(fe, 'agents', a)} | `{c}` | "
            f"{'–' if c_succ is None else f'{100 * c_succ:.0f} %'} | "
            f"{_final(fe, 'controllers', c)} |"
        )
    return lines + [""]


def recipe_text(rc: dict) -> str:
    """One line of an agent's :func:`recipe`.

    Args:
        rc: the :func:`recipe` of an agent.

    Returns:
        The line, its parts joined by ``"; "``.
    """
    out = [f"{rc['algo']} ({rc['backend']})", f"{rc['budget']:,} steps"]
    if rc.get("net_arch"):
        out.append(f"net {rc['net_arch']}")
    out.append(", ".join(f"{k} {v}" for k, v in rc["hyperparams"].items()))
    if rc["action_interface"] != "direct":
        out.append(f"interface {rc['action_interface']}")
    if rc.get("residual"):
        out.append(f"residual on {rc['residual']}")
    if rc["features"]:
        out.append("features " + ", ".join(f"{k}={v}" for k, v in rc["features"].items()))
    if rc["asymmetric_critic"]:
        out.append("asymmetric critic")
    if rc.get("curriculum"):
        out.append(f"curriculum {json.dumps(rc['curriculum'])}")
    if rc["train_env_kwargs"]:
        out.append(f"trained on `{json.dumps(rc['train_env_kwargs'], sort_keys=True)}`")
    sel = rc.get("select_best")
    if sel:
        every = f"{sel['every']:,} steps" if sel.get("every") else "checkpoint"
        by = " by success rate" if sel.get("on") == "success" else ""
        out.append(
            f"model selection: the best{by} on {sel['episodes']} validation episodes "
            + (f"(seeds {sel['seed']}...) " if sel.get("seed") is not None else "")
            + f"of every {every}"
        )
    return "; ".join(out)


def write_report(summary: dict, out: Path) -> list[str]:
    """report.md, report.json and the figures; the figures first, as a
    figure skipped adds its note to ``summary["notes"]``.

    Args:
        summary: the :func:`summarise` result (its ``notes`` may grow).
        out: the output directory.

    Returns:
        The paths written.
    """
    out.mkdir(parents=True, exist_ok=True)
    figures = plot_report(summary, out)
    files = [out / "report.md", out / "report.json"]
    files[0].write_text(markdown(summary), encoding="utf-8")
    files[1].write_text(json.dumps(summary, indent=1, default=float), encoding="utf-8")
    return [str(f) for f in files + figures]


def plot_report(summary: dict, out: Path) -> list[Path]:
    """intervals.png, profiles.png, learning_curves.png. A task none of
    whose runs has a finished training episode gets a panel saying so; with
    none anywhere, learning_curves.png is not written and
    ``summary["notes"]`` says why.

    Args:
        summary: the :func:`summarise` result.
        out: the output directory.

    Returns:
        The paths of the figures written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    names = list(summary["per_task"])
    # intervals: one panel per task (+ across), IQM of agents, mean of controllers
    panels = names + (["across tasks"] if summary["across_tasks"]["agents"] else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.2), squeeze=False)
    for ax, name in zip(axes[0], panels):
        if name == "across tasks":
            rows = [(a, v["iqm"], "C0") for a, v in summary["across_tasks"]["agents"].items()]
        else:
            pt = summary["per_task"][name]
            rows = [(a, v["iqm"], "C0") for a, v in pt["agents"].items()]
            rows += [(c, v["score"], "C1") for c, v in pt["controllers"].items()]
        for i, (label, (lo, x, hi), color) in enumerate(rows):
            ax.plot([lo, hi], [i, i], color=color, lw=6, alpha=0.5)
            ax.plot([x], [i], "|", color="k", ms=12)
        ax.set_yticks(range(len(rows)), [r[0] for r in rows])
        ax.axvline(0, color="0.6", lw=0.8)
        ax.axvline(1, color="0.6", lw=0.8, ls="--")
        ax.set_title(f"{name}\nagents: IQM, controllers: mean", fontsize=9)
        ax.set_xlabel("normalised score")
    files.append(_save(fig, out / "intervals.png"))
    # performance profiles over every run of every task, per agent: of the
    # normalised score and of the cost ratio (which still separates runs
    # where every reasonable policy scores near 1)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, label in (
        (axes[0], "score", "normalised score τ"),
        (axes[1], "cost_ratio", "cost ratio R_best / R = τ"),
    ):
        profiles: dict[str, list] = {}
        for name in names:
            for r in summary["tasks"][name]["runs"]:
                if r.get(key) is not None:
                    profiles.setdefault(r["agent"], []).append(r[key])
        tau = np.linspace(-0.5 if key == "score" else 0.0, 1.5, 81)
        for a, values in profiles.items():
            lo, frac, hi = performance_profile(values, tau)
            ax.plot(tau, frac, label=f"{a} ({len(values)} runs)")
            ax.fill_between(tau, lo, hi, alpha=0.2)
        ax.axvline(1.0, color="0.5", ls="--", lw=0.8, label="best analytic controller")
        ax.set_xlabel(label)
        ax.set_ylabel("fraction of runs above τ")
        ax.legend(fontsize=8)
    files.append(_save(fig, out / "profiles.png"))
    # learning curves from the monitors
    curves_of = {}
    for name in names:
        t = summary["tasks"][name]
        r_zero = t["zero_return"]
        r_best = t["controllers"][t["best_controller"]]["mean_return"]
        by_agent: dict[str, list] = {}
        for r in t["runs"]:
            by_agent.setdefault(r["agent"], []).append(r)
        curves_of[name] = {}
        for a, rs in by_agent.items():
            grid, curves = learning_curves(rs, r_zero, r_best)
            if curves is not None:
                curves_of[name][a] = (grid, curves, len(rs))
    if not any(curves_of.values()):
        summary.setdefault("notes", []).append(
            "learning_curves.png not written: no run has a finished training episode in its "
            "monitor files (monitor/*.monitor.csv)"
        )
        return files
    fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 3.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        ends = []
        if not curves_of[name]:
            ax.text(
                0.5,
                0.5,
                "no finished training episode",
                ha="center",
                va="center",
                transform=ax.transAxes,
            )
        for a, (grid, curves, n_runs) in curves_of[name].items():
            lo, mid, hi = curve_band(curves)
            ax.plot(grid, mid, label=f"{a} ({n_runs} seeds)")
            ax.fill_between(grid, lo, hi, alpha=0.25)
            ends.append(float(np.max(grid)))
        ax.axhline(1.0, color="0.5", ls="--", lw=0.8)
        ax.axhline(0.0, color="0.7", lw=0.8)
        ax.set_title(name, fontsize=9)
        if ends and max(ends) >= 10 * min(ends):  # budgets 10x apart: all visible on a log axis
            ax.set_xscale("log")
            ax.set_xlabel("env steps (log scale)")
        else:
            ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
            ax.set_xlabel("env steps")
        ax.set_ylabel("normalised training return")
        if curves_of[name]:
            ax.legend(fontsize=8)
    files.append(_save(fig, out / "learning_curves.png"))
    return files


def _save(fig, path: Path) -> Path:
    """Lay out, write and close a report figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def monitor_episodes(run: dict) -> tuple[np.ndarray, np.ndarray]:
    """(env steps at each training episode's end, its return) of a run, from
    ``monitor/<i>.monitor.csv``: the n_envs worlds step in lockstep, so world
    i's k-th episode ends at n_envs x (its cumulative length) steps.

    Args:
        run: a run (``dir``, ``n_envs``).

    Returns:
        ``(steps [env steps], returns)``, ordered by step.
    """
    steps, returns = [], []
    for path in sorted((Path(run["dir"]) / "monitor").glob("*.monitor.csv")):
        with open(path) as f:
            rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
        lengths = np.cumsum([int(row["l"]) for row in rows])
        steps.extend((run["n_envs"] * lengths).tolist())
        returns.extend(float(row["r"]) for row in rows)
    order = np.argsort(steps, kind="stable")
    return np.asarray(steps, float)[order], np.asarray(returns, float)[order]


def learning_curves(runs, r_zero, r_best, points: int = 50):
    """(step grid, runs x points) of the normalised mean training return of
    the episodes that ended in each grid cell (carried forward where none did).

    Args:
        runs: the runs of one agent on one task.
        r_zero: zero's mean return.
        r_best: the best controller's mean return.
        points: the grid's number of points.

    Returns:
        ``(grid [env steps] (points,), curves (runs, points))``, the grid up
            to the shortest run's last episode (NaN before a run's first); or
            ``(None, None)`` when no run has an episode.
    """
    data = [monitor_episodes(r) for r in runs]
    data = [(s, x) for s, x in data if s.size]
    if not data:
        return None, None
    end = min(s[-1] for s, _ in data)
    grid = np.linspace(end / points, end, points)
    curves = []
    for s, x in data:
        y = normalise(x, r_zero, r_best)
        idx = np.searchsorted(grid, s)
        row, last = np.full(points, np.nan), np.nan
        for k in range(points):
            sel = y[idx == k]
            last = float(sel.mean()) if sel.size else last
            row[k] = last
        curves.append(row)
    return grid, np.array(curves)


def performance_profile(values, tau, reps: int = 2000, seed: int = 0):
    """(lo, fraction, hi) at each threshold of ``tau``: the fraction of runs
    whose value exceeds it (Agarwal et al. 2021's performance profile of one
    task's runs) with its 95 % percentile-bootstrap band over the runs,
    seeded. The resamples are drawn at once as a (reps, runs) index array,
    where rliable's ``create_performance_profile`` draws them one by one.

    Args:
        values: the runs' values (normalised scores or cost ratios).
        tau: the thresholds.
        reps: the number of bootstrap resamples.
        seed: the resampling seed.

    Returns:
        ``(lo, fraction, hi)``, each like ``tau`` (all three the fraction for
            fewer than two runs).
    """
    v = np.asarray(values, float)
    tau = np.asarray(tau, float)
    frac = (v[:, None] > tau).mean(axis=0)
    if v.size < 2:
        return frac, frac, frac
    idx = np.random.default_rng(seed).integers(0, v.size, (reps, v.size))
    boots = (v[idx][:, :, None] > tau).mean(axis=1)
    a = (1 - CONFIDENCE) / 2
    return np.quantile(boots, a, axis=0), frac, np.quantile(boots, 1 - a, axis=0)


def curve_band(curves, reps: int = 2000, seed: int = 0):
    """(lo, mean, hi) over seeds at each step: percentile bootstrap of the mean.

    Args:
        curves: the curves ``(seeds, points)`` (NaN: no value yet).
        reps: the number of bootstrap resamples.
        seed: the resampling seed.

    Returns:
        ``(lo, mean, hi)``, each ``(points,)`` (all three the mean for one
            seed).
    """
    rng = np.random.default_rng(seed)
    n = curves.shape[0]
    with warnings.catch_warnings():  # cells before any run's first episode are NaN: left blank
        warnings.simplefilter("ignore", RuntimeWarning)
        mid = np.nanmean(curves, axis=0)
        if n < 2:
            return mid, mid, mid
        boots = np.nanmean(curves[rng.integers(0, n, (reps, n))], axis=1)
        a = (1 - CONFIDENCE) / 2
        return np.nanquantile(boots, a, axis=0), mid, np.nanquantile(boots, 1 - a, axis=0)


def format_summary(summary: dict) -> str:
    """The Markdown tables and the files written.

    Args:
        summary: the :func:`report` result.

    Returns:
        The text, with a ``note:`` line per note and a ``wrote`` line per
            file.
    """
    text = markdown(summary)
    for note in summary.get("notes", []):
        text += f"note: {note}\n"
    return text + "".join(f"wrote {f}\n" for f in summary.get("files", []))

"""Hyperparameter search on Ray Tune (``train.py tune``).

    python train.py tune --env ID --algo ALGO --trials N [--timesteps N]
                         [--name NAME] [--address ADDRESS] [--resume] [--seed S]

The search space is rl-baselines3-zoo's for the algorithm
(``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER``: the same ``suggest_*``
calls rl_zoo3's own Optuna study makes), sampled by Optuna's TPE through
Ray Tune's ``OptunaSearch`` (define-by-run); poor trials are stopped early
by Ray's ASHA scheduler on the evaluation score. Each trial trains with
:func:`.train.train` into ``runs/tune/NAME/trials/<trial id>/`` (a standard
run directory) and evaluates the agent deterministically every 1/10 of its
budget on 5 episodes of a separate env (SB3's ``EvalCallback``, the
normalisation statistics synced from training); the score is the mean
return of the last evaluation. Ray starts locally with the machine's cores,
or joins a cluster at ``--address`` (:func:`.sweep.start_ray`).

Two adjustments to the zoo's samples, both as rl_zoo3's own trials would
need: PPO's ``batch_size`` is capped at ``n_steps x n_envs`` (SB3 needs the
rollout to be a multiple of it), and TD3's sampled action noise is written
as the tables' ``noise_type``/``noise_std``.

``--resume`` continues an interrupted search from Ray Tune's experiment
state (``Tuner.restore``: the searcher's history is kept, unfinished trials
start again). At the end the best configuration is printed and written as
``runs/tune/NAME/best.yml`` in the hyperparameter tables' format (one
complete entry under the env id, ``policy_kwargs`` in the zoo's
``dict(...)`` form, to paste into ``hyperparams/<algo>.yml``; the file also
holds the table's ``default`` entry, so it loads as a table on its own:
``rl_zoo3 -conf``) and every trial's score as ``trials.json``.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import yaml

from . import config as C
from .rundir import atomic_write_text
from .sweep import SweepError, progress_callback, require_ray, start_ray

TUNE_DIR = Path("runs") / "tune"
#: evaluations per trial (the ASHA rungs are on them) and episodes per evaluation
EVALUATIONS, EVAL_EPISODES = 10, 5


def require_optuna():
    try:
        import optuna  # noqa: F401
        from rl_zoo3 import hyperparams_opt  # noqa: F401
    except ModuleNotFoundError as exc:
        raise SweepError(
            f'{exc.name} is not installed; install it with: pip install -e ".[sweep,test]"'
        ) from None


def sampler(algo: str):
    """rl_zoo3's sampler of ``algo``: (optuna trial, n_actions, n_envs, args) -> kwargs
    (an SBX learner takes its algorithm's space: ``sbx-tqc`` rl_zoo3's ``tqc``).

    Args:
        algo: a name of :data:`~.config.ALGOS`.

    Returns:
        The sampler function.

    Raises:
        SweepError: if rl_zoo3 has no search space for the algorithm.
    """
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

    algo = C.base_algo(algo)
    if algo not in HYPERPARAMS_SAMPLER:
        raise SweepError(f"rl_zoo3 has no search space for {algo!r}")
    return HYPERPARAMS_SAMPLER[algo]


def sample_overrides(algo: str, params: dict, n_actions: int, n_envs: int, n_steps=None) -> dict:
    """The table overrides of the zoo sampler's output at ``params`` (the
    Optuna parameters of one trial), replayed through ``optuna.trial.FixedTrial``.

    Args:
        algo: a name of :data:`~.config.ALGOS`.
        params: the trial's Optuna parameters.
        n_actions: the env's action size.
        n_envs: the training envs per run.
        n_steps: the table's ``n_steps`` (on-policy: the rollout length, if
            the sampler does not set it), or None.

    Returns:
        Table key -> value (``activation_fn`` as a name, action noise as
            ``noise_type``/``noise_std``; on-policy ``batch_size`` capped at
            ``n_steps x n_envs``).
    """
    import optuna

    kwargs = sampler(algo)(
        optuna.trial.FixedTrial(params), n_actions, n_envs, {"using_her_replay_buffer": False}
    )
    out = {}
    for key, value in kwargs.items():
        if key == "policy_kwargs":
            pk = dict(value)
            if "activation_fn" in pk:
                pk["activation_fn"] = C.NN_NAMES[pk["activation_fn"].__name__]
            out[key] = pk
        elif key == "action_noise":
            out["noise_type"] = (
                "normal" if type(value).__name__ == "NormalActionNoise" else "ornstein-uhlenbeck"
            )
            out["noise_std"] = float(params.get("noise_std", value._sigma.flat[0]))
        else:
            out[key] = value
    if not C.is_off_policy(algo):
        rollout = out.get("n_steps", n_steps) * n_envs
        out["batch_size"] = min(out.get("batch_size", rollout), rollout)
    return out


def table_entry(algo: str, env_id: str, overrides: dict, timesteps: int | None) -> dict:
    """One complete table entry: the env's current entry with the sampled
    keys in place of its own (``policy_kwargs`` replaced whole, in the zoo's
    ``dict(...)`` string form).

    Args:
        algo: a name of :data:`~.config.ALGOS`.
        env_id: the env id.
        overrides: the sampled keys (:func:`sample_overrides`).
        timesteps: ``n_timesteps`` of the entry, or None (the table's).

    Returns:
        The entry.
    """
    entry = dict(C.zoo_entry(algo, env_id))
    entry.update({k: v for k, v in overrides.items() if k != "policy_kwargs"})
    if "policy_kwargs" in overrides:
        entry["policy_kwargs"] = python_mapping(overrides["policy_kwargs"])
    if timesteps is not None:
        entry["n_timesteps"] = timesteps
    return entry


def python_mapping(d: dict) -> str:
    """``{"net_arch": {"pi": [64]}, "activation_fn": "tanh"}`` ->
    ``dict(net_arch=dict(pi=[64]), activation_fn=nn.Tanh)`` (the zoo's form,
    read back by the tables without ``eval``).

    Args:
        d: the mapping (``activation_fn`` a name of
            :data:`~.config.ACTIVATIONS`).

    Returns:
        The ``dict(...)`` string.
    """
    names = {v: k for k, v in C.NN_NAMES.items()}

    def text(v):
        if isinstance(v, dict):
            return "dict(" + ", ".join(f"{k}={text(x)}" for k, x in v.items()) + ")"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(text(x) for x in v) + "]"
        return repr(v)

    parts = [
        f"{k}=nn.{names[v]}" if k == "activation_fn" else f"{k}={text(v)}" for k, v in d.items()
    ]
    return "dict(" + ", ".join(parts) + ")"


class ZooSpace:
    """Ray Tune's define-by-run space: rl_zoo3's sampler of ``algo`` called
    on the Optuna trial (its return value is rebuilt in the trial by
    :func:`sample_overrides`). A class, not a closure: Ray pickles the
    searcher with its experiment state (what ``--resume`` restores)."""

    def __init__(self, algo: str, n_actions: int, n_envs: int):
        self.algo, self.n_actions, self.n_envs = algo, n_actions, n_envs

    def __call__(self, trial):
        sampler(self.algo)(trial, self.n_actions, self.n_envs, {"using_her_replay_buffer": False})


def _problem(env_id: str, algo: str):
    """(n_actions, n_envs, n_steps) of the env and the algorithm's table entry."""
    import gymnasium as gym

    env = gym.make(env_id)
    n_actions = int(env.action_space.shape[0])
    env.close()
    cfg = C.resolve(algo, env_id)
    return n_actions, cfg["n_envs"], cfg.get("n_steps")


def _eval_callback(env_id, algo, cfg, seed, run_dir, report):
    """Every 1/EVALUATIONS of the budget: the agent, deterministic, on
    EVAL_EPISODES episodes of one separate env with the training env's
    wrappers (per-env path) and its observation statistics copied, frozen
    (SB3's ``evaluate_policy``); reports ``{"timesteps", "score"}``, the
    mean return in env reward units. The last evaluation is kept as
    ``final`` instead, for :func:`_tune_trial` to report once the run is
    saved: a report at the full budget makes ASHA stop the trial at once,
    which would leave its run directory unfinished (no ``model.zip``)."""
    import copy

    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize

    from .train import make_train_env

    venv = make_train_env(env_id, {**cfg, "n_envs": 1}, 10_000 + seed, run_dir / "eval", None)
    nk = C.normalize_kwargs(cfg)
    if nk is not None:
        venv = VecNormalize(venv, **{**nk, "norm_reward": False}, training=False)
    every = max(cfg["n_timesteps"] // EVALUATIONS, 1)

    class Evaluate(BaseCallback):
        final = None

        def _on_training_start(self):
            self.next = self.num_timesteps + every
            self.t0, self.n0 = time.perf_counter(), self.num_timesteps

        def _on_step(self):
            if self.num_timesteps < self.next:
                return True
            self.next += every
            train_norm = self.model.get_vec_normalize_env()
            if train_norm is not None and isinstance(venv, VecNormalize):
                venv.obs_rms = copy.deepcopy(train_norm.obs_rms)
            mean, _ = evaluate_policy(
                self.model, venv, n_eval_episodes=EVAL_EPISODES, deterministic=True
            )
            rate = (self.num_timesteps - self.n0) / max(time.perf_counter() - self.t0, 1e-9)
            metrics = {
                "timesteps": int(self.num_timesteps),
                "score": float(mean),
                "steps_per_s": rate,
            }
            if self.next > cfg["n_timesteps"]:  # the last one: reported after the run is saved
                self.final = metrics
            else:
                report(metrics)
            return True

        def _on_training_end(self):
            venv.close()

    return Evaluate()


def _tune_trial(config, spec):
    """The Ray Tune trainable of one search trial (``config``: the Optuna
    parameters; ``spec``: the search's description)."""
    from ray import tune

    from ...envs.registration import import_gym_packages
    from .train import train

    import_gym_packages(spec["gym_packages"])
    params = dict(config)
    overrides = sample_overrides(
        spec["algo"], params, spec["n_actions"], spec["n_envs"], spec["n_steps"]
    )
    if spec["timesteps"] is not None:
        overrides["n_timesteps"] = spec["timesteps"]
    cfg = C.resolve(spec["algo"], spec["env"], overrides)
    run_dir = Path(spec["dir"]) / "trials" / tune.get_context().get_trial_id()
    if run_dir.exists():  # a trial restarted by a resume: from scratch
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    (run_dir / "sampled.json").write_text(json.dumps({"params": params, "overrides": overrides}))
    cb = _eval_callback(spec["env"], spec["algo"], cfg, spec["seed"], run_dir, tune.report)
    train(
        spec["env"],
        spec["algo"],
        seed=spec["seed"],
        overrides=overrides,
        run_dir=run_dir,
        progress=False,
        evaluate_at_end=False,
        log=lambda m: None,
        extra_callbacks=[cb],
    )
    if cb.final is not None:
        tune.report(cb.final)


def tune_hyperparams(
    env_id: str,
    algo: str,
    trials: int,
    *,
    timesteps: int | None = None,
    name: str | None = None,
    address: str | None = None,
    resume: bool = False,
    seed: int = 0,
    gym_packages=(),
    root: Path | None = None,
    out=print,
) -> dict:
    """Run (or resume) the search; returns ``{"best": {...}, "trials": [...]}``
    and writes ``best.yml`` and ``trials.json`` (module docstring).

    Args:
        env_id: the registered env id.
        algo: a name of :data:`~.config.ALGOS`.
        trials: the number of trials.
        timesteps: each trial's budget [env steps]; None: the table's.
        name: the search's name (its directory under ``root``); None: from
            the algorithm, the env and the time.
        address: a Ray cluster's address; None: a local Ray instance.
        resume: continue the search of ``name``.
        seed: the seed of the trainings and of the TPE sampler.
        gym_packages: modules to import in the trials (a plugin's envs).
        root: the parent of the search directories; None: ``runs/tune``.
        out: the function that prints the progress lines.

    Returns:
        ``{"best": the best trial's row, "entry": its table entry, "trials":
            every trial's row, "dir": the search directory}``.

    Raises:
        SweepError: for an unknown algorithm, a missing dependency, a search
            that exists (without ``resume``) or does not (with it), or no
            trial with a score.
        ConfigError: for an unknown env id or bad ``trials``/``timesteps``.
    """
    require_optuna()
    from .train import check_env_id

    check_env_id(env_id)
    if algo not in C.ALGOS:
        raise SweepError(f"unknown algo {algo!r}; known: {sorted(C.ALGOS)}")
    sampler(algo)  # rl_zoo3 has a search space for it: checked before its backend and Ray load
    trials = C.positive_int("--trials", trials)
    if timesteps is not None:
        timesteps = C.positive_int("--timesteps", timesteps)
    name = name or time.strftime(f"{algo}-{env_id.split('/')[-1]}-%Y%m%d-%H%M%S")
    tdir = (Path(root or TUNE_DIR) / name).resolve()
    exp = tdir / "ray" / "search"
    n_actions, n_envs, n_steps = _problem(env_id, algo)
    budget = timesteps or C.resolve(algo, env_id)["n_timesteps"]
    spec = {
        "env": env_id,
        "algo": algo,
        "timesteps": timesteps,
        "seed": seed,
        "n_actions": n_actions,
        "n_envs": n_envs,
        "n_steps": n_steps,
        "dir": str(tdir),
        "gym_packages": list(gym_packages),
    }
    if not resume and exp.exists():
        raise SweepError(f"{tdir} already holds a search; continue it with --resume")
    if not resume:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        space = ZooSpace(algo, n_actions, n_envs)
    require_ray()
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    if resume and not tune.Tuner.can_restore(str(exp)):
        raise SweepError(f"{tdir} holds no search to resume")
    out(start_ray(address, gym_packages))
    trainable = tune.with_resources(tune.with_parameters(_tune_trial, spec=spec), {"cpu": 1})
    if resume:
        tuner = tune.Tuner.restore(
            str(exp), trainable=trainable, resume_unfinished=True, resume_errored=True
        )
        out(f"tune {name}: resuming in {tdir}")
    else:
        tuner = tune.Tuner(
            trainable,
            tune_config=tune.TuneConfig(
                num_samples=trials,
                search_alg=OptunaSearch(
                    space=space,
                    metric="score",
                    mode="max",
                    sampler=optuna.samplers.TPESampler(seed=seed),
                ),
                scheduler=ASHAScheduler(
                    time_attr="timesteps",
                    metric="score",
                    mode="max",
                    max_t=budget,
                    grace_period=max(budget // 4, 1),
                    reduction_factor=2,
                ),
            ),
            run_config=tune.RunConfig(
                storage_path=str(tdir / "ray"),
                name="search",
                verbose=0,
                callbacks=[progress_callback(out, name_of=lambda trial: trial.trial_id)],
            ),
        )
        out(f"tune {name}: {trials} trials of {algo} on {env_id}, {budget} steps each, in {tdir}")
    t0 = time.perf_counter()
    grid = tuner.fit()
    rows = []
    for r in grid:
        cfg = dict(r.config or {})
        rows.append(
            {
                "trial": r.path and Path(r.path).name,
                "params": cfg,
                "score": (r.metrics or {}).get("score"),
                "timesteps": (r.metrics or {}).get("timesteps"),
                "error": None if r.error is None else str(r.error).splitlines()[-1],
            }
        )
    scored = [r for r in rows if r["score"] is not None and r["error"] is None]
    if not scored:
        raise SweepError(f"tune {name}: no trial reported a score ({len(rows)} trials)")
    # the best score among the trials that ran furthest (ASHA stopped the others early)
    furthest = max(r["timesteps"] or 0 for r in scored)
    best = max((r for r in scored if (r["timesteps"] or 0) >= furthest), key=lambda r: r["score"])
    overrides = sample_overrides(algo, best["params"], n_actions, n_envs, n_steps)
    entry = table_entry(algo, env_id, overrides, timesteps)
    header = (
        f"# train.py tune: best of {len(rows)} trials of {algo} on {env_id} "
        f"(TPE over rl_zoo3's space, ASHA stopping; {budget} steps per trial, seed {seed}); "
        f"score {best['score']:.6g} = mean return of {EVAL_EPISODES} deterministic "
        f"evaluation episodes at step {best['timesteps']}\n"
    )
    text = header + yaml.safe_dump({env_id: entry}, sort_keys=False, default_flow_style=None)
    # the file is a table on its own (rl_zoo3 -conf, config.load_table): the
    # package's default entry beside the tuned one
    table = {"default": C.load_table(algo)["default"], env_id: entry}
    atomic_write_text(
        tdir / "best.yml",
        header + yaml.safe_dump(table, sort_keys=False, default_flow_style=None),
    )
    atomic_write_text(tdir / "trials.json", json.dumps(rows, indent=1, default=str))
    out(
        f"tune {name}: {len(scored)} trials scored, {len(rows) - len(scored)} failed, "
        f"{(time.perf_counter() - t0) / 60:.1f} min; best score {best['score']:.6g}"
    )
    out(text.rstrip())
    out(f"wrote {tdir / 'best.yml'} and {tdir / 'trials.json'}")
    import ray

    if address is None and ray.is_initialized():
        ray.shutdown()
    return {"best": best, "entry": entry, "trials": rows, "dir": str(tdir)}

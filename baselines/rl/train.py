"""Train and resume stable-baselines3 agents on ctrlgym envs.

``train(env_id, algo, ...)`` builds the training env (Monitor -> the
learner's action map -> VecNormalize; with ``n_envs > 1`` on a ctrlgym env,
the native batch of :mod:`.vec` in place of ``DummyVecEnv``), learns into a run directory (its
layout: :mod:`.rundir`), checkpoints on the way and evaluates the agent at
the end against the env's default analytic policy and ``zero``. Ctrl-C (or
SIGTERM) saves a checkpoint and ``model.zip`` before raising
:class:`~.rundir.TrainingInterrupted`. ``resume(run_dir)`` continues from
``latest.json`` with ``reset_num_timesteps=False``: the step count, the
learning-rate schedule (progress = steps / n_timesteps) and, off-policy, the
replay buffer continue where they stopped. A checkpoint whose files do not
load (empty, truncated, a damaged ``latest.json``) is skipped with a warning
naming the file, for the next older complete one; with none left, one
``ConfigError`` names them.

The run directory records the training env as a Gymnasium ``EnvSpec``
(``env_spec.json``: env id and keywords, the action map in
``additional_wrappers``), so SB3's own loading and ``evaluate_policy`` on
``gym.make(spec)`` give what ``train.py eval`` gives.

Any env registered with Gymnasium can be trained on; the evaluation at the
end needs reference policies registered for it (``controllers.register``).
"""

from __future__ import annotations

import copy
import inspect
import os
import platform
import shutil
import signal
import sys
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import stable_baselines3
import torch
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecNormalize

from ... import controllers
from ..evaluation.evaluate import evaluate
from . import config as C
from .agent import ActionMap, learner_env, train_env_spec
from .callbacks import callbacks, save_checkpoint, save_final, step_budget
from .curriculum import (
    CurriculumCallback,
    RewardCurriculum,
    TermReplayBuffer,
    check_terms,
    parse_schedule,
)
from .features import FeatureMap, FeatureSpec
from .rundir import (
    ENV_SPEC,
    TrainingInterrupted,
    atomic_write_text,
    checkpoints,
    default_run_dir,
    read_record,
    write_record,
)
from .select import BEST_DIR, BestOnValidation, install_best, validation_env
from .vec import (
    BatchLearnerAction,
    BatchLearnerFeatures,
    BatchMonitor,
    has_native_batch,
    make_native_vec_env,
)


def set_threads(threads: int) -> None:
    """The learner's CPU threads: torch's, and for SBX's JAX (when JAX is not
    imported yet: XLA reads its flags once) one thread for its CPU backend's
    operations when ``threads`` is 1 (by default XLA spreads each operation
    over every core, and two trainings on a 2-core machine then slow each
    other down); an ``XLA_FLAGS`` set by the user is kept.

    Args:
        threads: the number of threads, in [1, :func:`max_threads`].

    Raises:
        ConfigError: as :func:`check_threads`.
    """
    check_threads(threads)
    torch.set_num_threads(threads)
    if threads == 1 and "jax" not in sys.modules and "XLA_FLAGS" not in os.environ:
        os.environ["XLA_FLAGS"] = XLA_ONE_THREAD


def max_threads() -> int:
    """The most learner threads :func:`set_threads` takes: the machine's CPUs."""
    return os.cpu_count() or 1


def check_threads(threads) -> int:
    """``threads`` for :func:`set_threads`: an integer in [1, the machine's
    CPUs] (torch crashes on, say, 100000 threads), refused before any work.

    Args:
        threads: the requested number of threads.

    Returns:
        ``threads``.

    Raises:
        ConfigError: for a non-integer, one below 1 or above the CPUs.
    """
    hi = max_threads()
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise C.ConfigError(f"--threads must be a positive integer, got {threads!r}")
    if threads > hi:
        raise C.ConfigError(
            f"--threads must be at most {hi} (the CPUs of this machine), got {threads!r}"
        )
    return threads


#: XLA's CPU flags of one thread per learner (set_threads)
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def check_device(device: str) -> str:
    """The torch device ``device``, checked.

    Args:
        device: ``"cpu"``, ``"cuda"``, ``"cuda:0"``, ...

    Returns:
        ``device``.

    Raises:
        ConfigError: if it is not a torch device, or CUDA is not available
            for a ``cuda`` one.
    """
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise C.ConfigError(
            f"--device {device!r} is not a torch device (cpu, cuda, cuda:0, ...)"
        ) from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise C.ConfigError(f"--device {device!r}: CUDA is not available on this machine")
    return device


def check_env_id(env_id: str) -> None:
    """Refuse an env id that is not registered with Gymnasium.

    Args:
        env_id: the env id.

    Raises:
        ConfigError: naming it.
    """
    if env_id not in gym.registry:
        raise C.ConfigError(
            f"unknown env {env_id!r} (not registered with Gymnasium; a plugin's "
            "envs: --gym-packages MODULE)"
        )


# --------------------------------------------------------------------------- envs


def make_train_env(
    env_id: str,
    cfg: dict,
    seed: int,
    run_dir: Path,
    residual: str | None,
    append_monitor: bool = False,
    native: bool | None = None,
):
    """The vectorised training env of ``cfg["n_envs"]`` envs, env i seeded
    with ``seed + i`` at the first reset, monitor files
    ``run_dir/monitor/<i>.monitor.csv`` (appended to with ``append_monitor``).

    ``native`` (default: ``n_envs > 1``, the env has a ctrlgym native
    batch, :func:`.vec.has_native_batch`, and the env keywords do not
    ``randomize`` the plant, which the batch's one model cannot): ``BatchLearnerAction(BatchMonitor(
    NativeVecEnv))``, the N worlds stepped by one C call (:mod:`.vec`);
    ``native=False`` (and any env without a native batch): the per-env path,
    ``DummyVecEnv`` of ``LearnerAction(Monitor(env))``. Both give the same
    episodes for the same seed and actions. The learner's observation
    features (:mod:`.features`) wrap the action map on either path
    (``LearnerFeatures`` per env, ``BatchLearnerFeatures`` on the batch), and
    a ``curriculum`` puts :class:`~.curriculum.RewardCurriculum` outermost.

    Args:
        env_id: the registered env id.
        cfg: the resolved config.
        seed: the seed of env 0.
        run_dir: the run directory (its ``monitor/`` is created).
        residual: None, or the residual controller's name.
        append_monitor: append to existing monitor files (a resume).
        native: use the native batch (True), the per-env path (False), or
            None (decide as above).

    Returns:
        The SB3 ``VecEnv``.

    Raises:
        ConfigError: for an unknown env id, ``native=True`` for an env
            without a native batch, or env keywords the batch refuses.
    """
    check_env_id(env_id)
    mon = run_dir / "monitor"
    mon.mkdir(parents=True, exist_ok=True)
    n, rs, rg = cfg["n_envs"], cfg["residual_scale"], cfg["residual_gains"]
    ai = cfg["action_interface"]
    features = FeatureSpec.from_config(cfg)
    if native is None:  # randomize draws a plant per world: the batch has one model
        native = n > 1 and has_native_batch(env_id) and not cfg["env_kwargs"].get("randomize")
    elif native and not has_native_batch(env_id):
        raise C.ConfigError(f"{env_id} has no ctrlgym native vector env (vector entry point)")
    if native:
        try:
            venv = make_native_vec_env(
                env_id,
                n,
                seed=seed,
                env_kwargs=cfg["env_kwargs"],
                num_threads=cfg.get("vec_threads", 1),
            )
        except ValueError as exc:  # a keyword the single env takes but the batch refuses
            raise C.ConfigError(
                f"{env_id}: the native batch of n_envs={n} refused the env keywords "
                f"({exc}); train with --set n_envs=1"
            ) from None
        venv = BatchMonitor(venv, mon, override_existing=not append_monitor)
        venv = BatchLearnerAction(venv, residual, rs, rg, ai)
        if features.any:
            venv = BatchLearnerFeatures(venv, features)
    else:
        venv = make_vec_env(
            env_id,
            n_envs=n,
            seed=seed,
            env_kwargs=cfg["env_kwargs"],
            monitor_dir=str(mon),
            monitor_kwargs={"override_existing": not append_monitor},
            wrapper_class=learner_env,
            wrapper_kwargs={
                "residual": residual,
                "residual_scale": rs,
                "residual_gains": rg,
                "interface": ai,
                "features": features.kwargs(),
            },
        )
    if cfg["curriculum"] is not None:
        terms = reward_terms(env_id, cfg["env_kwargs"])
        venv = RewardCurriculum(venv, parse_schedule(cfg["curriculum"]), terms)
    return venv


def reward_terms(env_id: str, env_kwargs: dict) -> tuple[str, ...]:
    """The names of the env's reward terms, in its order (the keys
    ``info["reward_<term>"]`` of one step at the neutral action).

    Args:
        env_id: the registered env id.
        env_kwargs: the env's keywords.

    Returns:
        The term names.
    """
    env = gym.make(env_id, **env_kwargs)
    try:
        env.reset(seed=0)
        info = env.step(env.unwrapped.neutral_action())[4]
    finally:
        env.close()
    return tuple(k[len("reward_") :] for k in info if k.startswith("reward_"))


def find_wrapper(venv, cls):
    """The first ``cls`` in a VecEnv's wrapper chain (None if there is none).

    Args:
        venv: the outermost VecEnv.
        cls: the wrapper class.

    Returns:
        The wrapper, or None.
    """
    while venv is not None:
        if isinstance(venv, cls):
            return venv
        venv = getattr(venv, "venv", None)
    return None


def write_env_spec(run_dir: Path, env_id: str, cfg: dict, residual) -> None:
    """``env_spec.json``: one training env (without Monitor) as a Gymnasium ``EnvSpec``.

    A spec that cannot be written (:func:`~.agent.train_env_spec` refuses
    it) is warned about on stderr, and nothing is written.

    Args:
        run_dir: the run directory.
        env_id: the env id.
        cfg: the resolved config.
        residual: None, or the residual controller's name.
    """
    try:
        spec = train_env_spec(
            env_id,
            cfg["env_kwargs"],
            residual,
            cfg["residual_scale"],
            cfg["residual_gains"],
            cfg["action_interface"],
            FeatureSpec.from_config(cfg).kwargs(),
        )
    except ValueError as exc:  # the run still trains; load_agent falls back to config.yaml
        _warn(f"{ENV_SPEC} not written: {exc}")
        return
    atomic_write_text(run_dir / ENV_SPEC, spec.to_json())


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


def check_run(env_id: str, algo: str, cfg: dict, residual: str | None = None) -> None:
    """Everything of a resolved config that only the env or the learner can
    refuse, checked before a run directory is touched: the env keywords (one
    env built and reset), the action map, features and curriculum
    (:func:`_check_env_kwargs`) and the ``policy_kwargs`` keys
    (:func:`check_policy_kwargs`). A refusal is a ``ConfigError`` naming the
    value.

    Args:
        env_id: the registered env id.
        algo: a name of :data:`~.config.ALGOS`.
        cfg: the resolved config.
        residual: None, or the residual controller's name.

    Raises:
        ConfigError: naming the refused value.
    """
    check_policy_kwargs(algo, cfg)
    if cfg["residual_gains"] and residual is None:
        raise C.ConfigError(
            f"residual_gains {cfg['residual_gains']!r} are the gains of a residual agent's "
            "controller: they need --residual CONTROLLER (without it they would be ignored)"
        )
    train_env = _check_env_kwargs(env_id, cfg, residual)
    _check_eval_env(env_id, cfg, train_env)


def _check_eval_env(env_id: str, cfg: dict, train_spaces) -> None:
    """Build and reset the env of the end-of-training evaluation as it will
    be built (``gym.make(env_id, **eval_env_kwargs)``, with the env's default
    controller on it), so that a bad ``eval_env_kwargs`` key or value fails
    now and not after the whole training budget; its observation and action
    spaces must be the training env's, which the agent acts on."""
    if env_id not in controllers.DEFAULT_POLICY:  # no evaluation at the end
        return
    kw = cfg["eval_env_kwargs"]
    try:
        env = gym.make(env_id, **kw)
    except (ValueError, TypeError) as exc:
        raise C.ConfigError(f"eval_env_kwargs {kw!r}: {exc}") from None
    try:
        env.reset(seed=0)
        controllers.make(controllers.default_name(env_id), env)
        spaces = (env.unwrapped.observation_space.shape, env.unwrapped.action_space.shape)
    except (ValueError, TypeError) as exc:
        raise C.ConfigError(f"eval_env_kwargs {kw!r}: {exc}") from None
    finally:
        env.close()
    if spaces != train_spaces:
        raise C.ConfigError(
            f"eval_env_kwargs {kw!r}: the evaluation env's observation and action shapes "
            f"{spaces} are not the training env's {train_spaces} (env_kwargs "
            f"{cfg['env_kwargs']!r}), which the agent acts on"
        )


def check_policy_kwargs(algo: str, cfg: dict) -> None:
    """Refuse ``policy_kwargs`` keys that the policy class of ``algo`` does not
    take (SB3 and SBX would refuse them only on building the model, after the
    training env is made), naming them and the keys it takes.

    Args:
        algo: a name of :data:`~.config.ALGOS`.
        cfg: the resolved config (``policy_kwargs``, ``policy``,
            ``asymmetric_critic``).

    Raises:
        ConfigError: naming the unknown keys and the known ones.
    """
    if cfg["asymmetric_critic"]:
        from .policies import policy_class

        cls = policy_class(algo)
    else:
        cls = C.algo_class(algo).policy_aliases[cfg["policy"]]
    known = _init_keywords(cls)
    if known is None:  # the class takes any keyword: nothing to check here
        return
    bad = sorted(k for k in cfg["policy_kwargs"] if k not in known)
    if bad:
        raise C.ConfigError(
            f"policy_kwargs: unknown key(s) {bad} for {algo}'s {cls.__name__}; "
            f"known: {sorted(known)}"
        )


def _init_keywords(cls) -> set[str] | None:
    """The keyword arguments ``cls(observation_space, action_space,
    lr_schedule, **kw)`` accepts: the named parameters of its ``__init__``
    and, while an ``__init__`` passes ``**kwargs`` on, those of the next
    class's in the MRO; None if the last one takes any keyword."""
    names: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        names |= {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            return names - {"self", "observation_space", "action_space", "lr_schedule"}
    return None


def _check_env_kwargs(env_id, cfg, residual=None):
    """Build and reset one env with the config's env_kwargs, its action map
    and its features, so that a bad keyword (also one refused only at a
    reset), a bad ``action_interface``, features the env cannot give or a
    curriculum naming no reward term of it fail early and clearly; returns
    the env's (observation, action) shapes."""
    try:
        env = gym.make(env_id, **cfg["env_kwargs"])
    except (ValueError, TypeError) as exc:
        raise C.ConfigError(str(exc)) from None
    try:
        env.reset(seed=0)
        amap = ActionMap(
            env,
            residual,
            cfg["residual_scale"],
            cfg["residual_gains"],
            interface=cfg["action_interface"],
        )
        spec = FeatureSpec.from_config(cfg)
        if spec.any:
            FeatureMap(env, spec, amap.n_actions)
        if cfg["curriculum"] is not None:
            check_terms(parse_schedule(cfg["curriculum"]), reward_terms(env_id, cfg["env_kwargs"]))
        return env.unwrapped.observation_space.shape, env.unwrapped.action_space.shape
    except (ValueError, TypeError) as exc:
        raise C.ConfigError(str(exc)) from None
    finally:
        env.close()


def _remove_created(paths) -> None:
    """Remove ``paths`` (files and directories a failed start created),
    innermost first; a directory only once it is empty of anything else."""
    for p in reversed(paths):
        if p.is_dir() and not p.is_symlink():
            if p.name == "monitor":
                shutil.rmtree(p, ignore_errors=True)
            else:
                try:
                    p.rmdir()
                except OSError:
                    pass
        else:
            p.unlink(missing_ok=True)


def build_model(
    env_id: str,
    algo: str,
    cfg: dict,
    seed: int,
    run_dir: Path,
    residual: str | None = None,
    device: str = "cpu",
):
    """A fresh SB3 model on the training env of ``cfg`` (monitor logs in ``run_dir``).

    With ``initial_action: neutral`` the untrained policy starts at the env's
    neutral action (:func:`start_policy_at`).

    Args:
        env_id: the registered env id.
        algo: a name of :data:`~.config.ALGOS`.
        cfg: the resolved config.
        seed: the seed of the model and of env 0.
        run_dir: the run directory.
        residual: None, or the residual controller's name.
        device: the torch device.

    Returns:
        The model (on its training env).

    Raises:
        ConfigError: if the algorithm rejects the hyperparameters.
    """
    venv = make_train_env(env_id, cfg, seed, run_dir, residual)
    nk = C.normalize_kwargs(cfg)
    if nk is not None:
        venv = VecNormalize(venv, **nk)
    kwargs = C.algo_kwargs(algo, cfg, venv.action_space.shape[0])
    policy = cfg["policy"]
    if cfg["asymmetric_critic"]:
        from .policies import policy_class

        policy = policy_class(algo)
        kwargs["policy_kwargs"]["actor_dim"] = venv.get_attr("features", [0])[0].actor_dim
    curriculum = find_wrapper(venv, RewardCurriculum)
    if curriculum is not None and C.is_off_policy(algo):
        kwargs["replay_buffer_class"] = TermReplayBuffer
        kwargs["replay_buffer_kwargs"] = {"n_terms": len(curriculum.terms) + 1}
    try:
        model = C.algo_class(algo)(policy, venv, seed=seed, device=device, verbose=0, **kwargs)
    except (TypeError, ValueError, AssertionError, RuntimeError, IndexError, KeyError) as exc:
        # RuntimeError: torch refusing the network, e.g. a layer of negative size
        venv.close()
        why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        raise C.ConfigError(
            f"{algo} rejected the hyperparameters (policy_kwargs {cfg['policy_kwargs']!r}): {why}"
        ) from None
    if cfg["initial_action"] == "neutral":
        # residual: a zero correction, so that the start policy is the controller
        a0 = 0.0 if residual else learner_action(env_id, cfg["env_kwargs"], cfg["action_interface"])
        start_policy_at(model, np.broadcast_to(a0, venv.action_space.shape))
    return model


def learner_action(env_id: str, env_kwargs: dict, interface: str = "direct") -> np.ndarray:
    """The env's ``neutral_action()`` as the learner's action in [-1, 1]
    (the inverse of the map of :class:`~.agent.ActionMap`).

    Args:
        env_id: the registered env id.
        env_kwargs: the env's keywords.
        interface: the action interface.

    Returns:
        The learner action, not clipped.
    """
    env = gym.make(env_id, **env_kwargs)
    try:
        return ActionMap(env, interface=interface).learner_action(env.unwrapped.neutral_action())
    finally:
        env.close()


def start_policy_at(model, a0: np.ndarray) -> None:
    """Make the untrained policy's mean (deterministic) action ``a0`` in
    [-1, 1], whatever the observation, by setting the bias of the layer
    that outputs it and zeroing that layer's weights: PPO's Gaussian mean
    directly; SAC and TD3 squash with tanh, so their bias is atanh(a0).
    The hidden layers keep their initialisation, so the gradients flow.

    Args:
        model: a fresh SB3 or SBX model.
        a0: the learner action(s) in [-1, 1] (clipped to +-0.999).

    Raises:
        ConfigError: for an SBX policy without the expected output layer.
    """
    a0 = np.clip(np.asarray(a0, dtype=np.float64), -0.999, 0.999)
    policy = model.policy
    if C.backend(_algo_name(model)) == "sbx":
        return _start_sbx_policy_at(model, a0)
    if hasattr(policy, "action_net"):  # PPO (ActorCriticPolicy)
        layers, value = [policy.action_net], a0
    else:  # SAC (actor.mu: Linear) and TD3 (actor.mu, actor_target.mu: Sequential, Tanh last)
        actors = [policy.actor] + ([policy.actor_target] if hasattr(policy, "actor_target") else [])
        layers = []
        for actor in actors:
            mu = actor.mu
            linear = (
                mu
                if isinstance(mu, torch.nn.Linear)
                else [m for m in mu if isinstance(m, torch.nn.Linear)][-1]
            )
            layers.append(linear)
        value = np.arctanh(a0)
    with torch.no_grad():
        for layer in layers:
            layer.weight.mul_(0.0)
            layer.bias.copy_(torch.as_tensor(value, dtype=layer.bias.dtype))


def _algo_name(model) -> str:
    module = type(model).__module__.split(".")[0]
    name = type(model).__name__
    return next(k for k, (m, c) in C.ALGOS.items() if m == module and c == name)


def _start_sbx_policy_at(model, a0: np.ndarray) -> None:
    """:func:`start_policy_at` for SBX (flax parameters): the actor's output
    layer (``Dense_<L>``, L = the number of hidden layers; inside the masking
    module of an asymmetric policy) gets a zero kernel and the bias a0 (PPO,
    a Gaussian mean) or atanh(a0) (TD3, SAC, TQC, CrossQ squash with tanh)."""
    import jax.numpy as jnp

    policy = model.policy
    hidden = getattr(policy, "net_arch_pi", None)
    if hidden is None:
        raise C.ConfigError(f"initial_action: neutral is not supported for {type(model).__name__}")
    squashed = C.is_off_policy(_algo_name(model))
    value = np.arctanh(a0) if squashed else a0
    name = f"Dense_{len(hidden)}"

    def set_output(tree):
        tree = dict(tree)
        if name in tree and "kernel" in tree[name]:
            layer = dict(tree[name])
            layer["kernel"] = jnp.zeros_like(layer["kernel"])
            layer["bias"] = jnp.asarray(value, dtype=layer["bias"].dtype)
            tree[name] = layer
            return tree, True
        for key, sub in tree.items():
            if isinstance(sub, dict) or hasattr(sub, "items"):
                new, done = set_output(sub)
                if done:
                    tree[key] = new
                    return tree, True
        return tree, False

    state = policy.actor_state
    params, done = set_output(state.params)
    if not done:
        raise C.ConfigError(f"initial_action: no output layer {name} in the SBX actor")
    changes = {"params": params}
    if hasattr(state, "target_params"):
        changes["target_params"] = set_output(state.target_params)[0]
    policy.actor_state = state.replace(**changes)


# --------------------------------------------------------------------------- train / resume


def train(
    env_id: str,
    algo: str,
    *,
    timesteps: int | None = None,
    seed: int = 0,
    overrides: dict | None = None,
    run_dir: str | Path | None = None,
    residual: str | None = None,
    device: str = "cpu",
    threads: int = 1,
    progress: bool = True,
    evaluate_at_end: bool = True,
    log=print,
    extra_callbacks=(),
    say_budget: bool = True,
) -> dict:
    """Train an agent from scratch into ``run_dir``; returns the run summary.

    ``extra_callbacks``: SB3 callbacks run after the checkpointer and the
    progress display (the sweeps report to Ray Tune through one).
    ``say_budget=False``: no ``log`` line on the rounded step budget (the
    caller has stated it). A failure after the run's record is written is
    recorded in it (:func:`_learn`).

    Args:
        env_id: the registered env id.
        algo: a name of :data:`~.config.ALGOS`.
        timesteps: the budget [env steps]; None: the table's.
        seed: the seed, an integer in [0, 2**32).
        overrides: hyperparameter overrides (:func:`.config.resolve`), or None.
        run_dir: the run directory (must not hold a run); None:
            :func:`~.rundir.default_run_dir`.
        residual: None, or the analytic controller a residual agent corrects.
        device: the torch device.
        threads: the learner's CPU threads.
        progress: show the progress display.
        evaluate_at_end: evaluate against the analytic policies at the end.
        log: the function that prints the log lines.
        extra_callbacks: more SB3 callbacks.
        say_budget: log the rounded step budget.

    Returns:
        The run record (with the evaluation under ``"eval"`` when there was
            one).

    Raises:
        ConfigError: for a bad argument or config, or a run directory that
            holds a run.
        TrainingInterrupted: after Ctrl-C or SIGTERM (the run saved).
    """
    check_env_id(env_id)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise C.ConfigError(f"--seed must be an integer in [0, 2**32), got {seed!r}")
    overrides = dict(overrides or {})
    if timesteps is not None:
        overrides["n_timesteps"] = timesteps
    cfg = C.resolve(algo, env_id, overrides)
    if residual is not None and residual not in controllers.POLICIES.get(env_id, {}):
        raise C.ConfigError(
            f"--residual {residual!r} is not a controller of {env_id}; "
            f"known: {list(controllers.POLICIES.get(env_id, {}))}"
        )
    check_device(device)
    set_threads(threads)
    run_dir = Path(run_dir) if run_dir else default_run_dir(env_id, algo, seed)
    if (run_dir / "config.yaml").exists():
        raise C.ConfigError(
            f"{run_dir} already holds a run; continue it with --resume {run_dir} "
            "or choose another --run-dir"
        )
    check_run(env_id, algo, cfg, residual)
    record = {
        "env_id": env_id,
        "algo": algo,
        "seed": seed,
        "residual": residual,
        "device": device,
        "threads": threads,
        "hyperparams": cfg,
        "status": "running",
        "num_timesteps": 0,
        "train_seconds": 0.0,
        "versions": versions(algo),
    }
    # until the record is written a failure leaves nothing behind: what this
    # call created (the directory, monitor/, env_spec.json) is removed again
    created = [p for p in (run_dir, run_dir / "monitor", run_dir / ENV_SPEC) if not p.exists()]
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        model = build_model(env_id, algo, cfg, seed, run_dir, residual, device)
        amap = model.get_env().get_attr("map", [0])[0]
        record["action_bounds"] = [amap.low.tolist(), amap.high.tolist()]  # of the training env
        write_env_spec(run_dir, env_id, cfg, residual)
        write_record(run_dir, record)
    except BaseException:
        _remove_created(created)
        raise
    return _learn(
        model,
        run_dir,
        record,
        progress=progress,
        evaluate_at_end=evaluate_at_end,
        log=log,
        extra_callbacks=extra_callbacks,
        say_budget=say_budget,
    )


def resume(
    run_dir: str | Path,
    *,
    timesteps: int | None = None,
    device: str | None = None,
    threads: int | None = None,
    progress: bool = True,
    evaluate_at_end: bool = True,
    log=print,
    warn=_warn,
    extra_callbacks=(),
) -> dict:
    """Continue a run from its newest intact checkpoint (see the module docstring);
    ``warn(message)`` is told of each damaged one skipped (default: stderr);
    ``extra_callbacks`` as in :func:`train`.

    A run that failed or was stopped (``status`` failed, interrupted or
    still running after a hard kill) always continues: from its newest
    checkpoint; at its budget already (it stopped while saving, selecting
    or evaluating) only those steps are done again; without any checkpoint
    it starts again from step 0 with its recorded configuration, saying so.
    A finished run (done, trained) continues only from a checkpoint below a
    larger ``timesteps``.

    Args:
        run_dir: the run directory.
        timesteps: a new budget [env steps]; None: the recorded one.
        device: the torch device; None: the recorded one.
        threads: the learner's CPU threads; None: the recorded number.
        progress: show the progress display.
        evaluate_at_end: evaluate against the analytic policies at the end.
        log: the function that prints the log lines.
        warn: called with a message for each damaged checkpoint skipped.
        extra_callbacks: more SB3 callbacks.

    Returns:
        The run record, as :func:`train` returns it.

    Raises:
        ConfigError: for a record that cannot be continued, a finished run
            without a checkpoint or already at its budget, or no intact
            checkpoint.
        TrainingInterrupted: after Ctrl-C or SIGTERM (the run saved).
    """
    run_dir = Path(run_dir)
    record = read_record(run_dir)
    check_resume_record(run_dir, record, device=device, threads=threads)
    algo, env_id, cfg = record["algo"], record["env_id"], record["hyperparams"]
    if timesteps is not None:
        cfg["n_timesteps"] = C.positive_int(
            "--timesteps", timesteps, C.INT_BOUNDS["n_timesteps"][1]
        )
    device = check_device(record["device"] if device is None else device)
    set_threads(record["threads"] if threads is None else threads)
    candidates = checkpoints(
        run_dir,
        vecnormalize=C.normalize_kwargs(cfg) is not None,
        replay_buffer=C.is_off_policy(algo),
        warn=warn,
    )
    before = _failure_text(record)
    learn = dict(
        progress=progress, evaluate_at_end=evaluate_at_end, log=log, extra_callbacks=extra_callbacks
    )
    finished = record.get("status") in ("done", "trained")
    if not candidates and finished:  # a finished run is never trained over
        raise C.ConfigError(
            f"{run_dir} is {record['status']} but has no checkpoint (checkpoints/latest.json) "
            "to continue from; train a new run to extend it"
        )
    if not candidates:
        log(
            f"{run_dir} has no checkpoint ({before or 'status ' + repr(record.get('status'))}): "
            f"training {algo} on {env_id} again from step 0 with its recorded configuration"
        )
        return _restart(run_dir, record, cfg, device, learn)
    if candidates[0]["step"] >= cfg["n_timesteps"] and finished:
        raise C.ConfigError(
            f"{run_dir} is already at step {candidates[0]['step']} of "
            f"{cfg['n_timesteps']}; pass a larger --timesteps to extend it"
        )
    model = _load_checkpoint(run_dir, record, cfg, candidates, device, warn)
    # the training time up to the checkpoint loaded: after a hard kill the
    # record still holds that of the last clean stop (0 for a first session)
    at = next((e for e in candidates if e["step"] == model.num_timesteps), None)
    if at is not None and "train_seconds" in at:
        record["train_seconds"] = at["train_seconds"]
    if not (run_dir / ENV_SPEC).exists():  # a run made before env_spec.json
        write_env_spec(run_dir, env_id, cfg, record["residual"])
    record.pop("error", None)
    record.update(status="running", device=device, hyperparams=cfg)
    write_record(run_dir, record)
    why = f" ({before})" if before else ""
    if model.num_timesteps >= cfg["n_timesteps"]:
        log(
            f"finishing {algo} on {env_id}: its training reached step {model.num_timesteps} of "
            f"{cfg['n_timesteps']}{why}; only what follows the training is done again"
        )
    else:
        log(
            f"resuming {algo} on {env_id} from step {model.num_timesteps} of "
            f"{cfg['n_timesteps']}{why}"
        )
    return _learn(model, run_dir, record, **learn)


def check_resume_record(run_dir: Path, record: dict, device=None, threads=None) -> None:
    """Refuse, with one ``ConfigError`` naming ``config.yaml`` and the field,
    a run record that :func:`resume` cannot continue: ``algo`` one of
    :data:`~.config.ALGOS`, ``env_id`` registered, ``seed`` an integer in
    [0, 2**32), ``residual`` present, ``device`` and ``threads`` (unless
    given), and ``hyperparams`` a resolved config that :func:`.config.validate`
    takes. ``hyperparams`` gets the defaults of the keys it lacks (a run
    recorded before a key existed) and the validated values (in place); the
    rest is :func:`.agent.check_agent_record`'s check.

    Args:
        run_dir: the run directory.
        record: its run record (``hyperparams`` modified in place).
        device: the device the resume is given, or None.
        threads: the threads the resume is given, or None.

    Raises:
        ConfigError: naming ``config.yaml`` and the field.
    """
    from .agent import check_agent_record

    path = run_dir / "config.yaml"
    if record["algo"] not in C.ALGOS:
        raise C.ConfigError(
            f"{path}: field algo must be one of {sorted(C.ALGOS)}, got {record['algo']!r}"
        )
    if record["env_id"] not in gym.registry:
        raise C.ConfigError(
            f"{path}: field env_id {record['env_id']!r} is not a registered env (a plugin's "
            "envs: --gym-packages MODULE)"
        )
    seed = record.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        why = "no field seed" if "seed" not in record else f"field seed {seed!r}"
        raise C.ConfigError(f"{path}: {why}: the run's seed must be an integer in [0, 2**32)")
    for field, given in (("device", device), ("threads", threads)):
        if given is None and field not in record:
            raise C.ConfigError(f"{path}: no field {field} (or give --{field})")
    if "hyperparams" not in record:
        raise C.ConfigError(f"{path}: no field hyperparams (the run's resolved hyperparameters)")
    cfg = record["hyperparams"]
    for key, value in C.META_DEFAULTS.items():  # a run recorded before the key existed
        cfg.setdefault(key, copy.deepcopy(value))
    try:
        C.validate(record["algo"], cfg)
    except C.ConfigError as exc:
        raise C.ConfigError(f"{path}: field hyperparams: {exc}") from None
    check_agent_record(path, record)


def _failure_text(record: dict) -> str:
    """What the record says about how its last session ended, '' if nothing."""
    err = record.get("error")
    if record.get("status") == "failed" and isinstance(err, dict):
        return (
            f"it failed during {err.get('during')} at step {err.get('step')}: "
            f"{err.get('type')}: {err.get('message')}"
        )
    if record.get("status") == "interrupted":
        return "it was interrupted"
    return ""


def _restart(run_dir: Path, record: dict, cfg: dict, device: str, learn: dict) -> dict:
    """Train a run without any checkpoint again from step 0 (its monitor
    files are rewritten, its validation record, if any, dropped)."""
    env_id, algo, residual = record["env_id"], record["algo"], record["residual"]
    check_run(env_id, algo, cfg, residual)
    shutil.rmtree(run_dir / BEST_DIR, ignore_errors=True)
    for key in ("error", "selected", "eval_file", "train_mean_return", "action_bounds"):
        record.pop(key, None)
    record.update(
        status="running",
        device=device,
        hyperparams=cfg,
        num_timesteps=0,
        train_seconds=0.0,
        versions=versions(algo),
    )
    model = build_model(env_id, algo, cfg, record["seed"], run_dir, residual, device)
    amap = model.get_env().get_attr("map", [0])[0]
    record["action_bounds"] = [amap.low.tolist(), amap.high.tolist()]
    write_env_spec(run_dir, env_id, cfg, residual)
    write_record(run_dir, record)
    return _learn(model, run_dir, record, **learn)


def _load_checkpoint(run_dir: Path, record: dict, cfg: dict, candidates, device, warn):
    """The model of the newest checkpoint in ``candidates`` whose files all
    load, on a fresh training env; each damaged one is ``warn``-ed and
    skipped. None loading: a ``ConfigError`` naming every damaged file."""
    algo, ck = record["algo"], run_dir / "checkpoints"
    damaged = []
    for i, entry in enumerate(candidates):
        venv = make_train_env(
            record["env_id"],
            cfg,
            record["seed"] + entry["step"],
            run_dir,
            record["residual"],
            append_monitor=True,
        )
        path = None
        try:
            if "vecnormalize" in entry:
                path = ck / entry["vecnormalize"]
                venv = VecNormalize.load(str(path), venv)
                venv.training = True
            path = ck / entry["model"]
            model = C.algo_class(algo).load(path, env=venv, device=device)
            if "replay_buffer" in entry:
                path = ck / entry["replay_buffer"]
                model.load_replay_buffer(path)
            return model
        except Exception as exc:  # any failure to load a file: the checkpoint is unusable
            venv.close()
            why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            if path is not None and path.exists() and path.stat().st_size == 0:
                why = f"empty file ({why})"
            damaged.append(f"{path} ({why})")
            if i + 1 < len(candidates):
                warn(
                    f"checkpoint at step {entry['step']} is damaged: {path}: {why}; "
                    f"falling back to step {candidates[i + 1]['step']}"
                )
    raise C.ConfigError(f"{run_dir}: no intact checkpoint to resume from: {'; '.join(damaged)}")


def _learn(
    model,
    run_dir: Path,
    record: dict,
    *,
    progress,
    evaluate_at_end,
    log,
    extra_callbacks=(),
    say_budget: bool = True,
) -> dict:
    """Learn to the budget, save, select (``select_best``) and evaluate.

    A failure at any of these steps (an env that raises at a reset, a full
    disk, the evaluation) leaves the record saying so before the exception
    propagates: ``status: failed`` and ``error: {type, message, during,
    step}`` (``interrupted`` for a Ctrl-C after the learning itself); the
    exception gets the run directory as ``failed_run`` and ``failure:
    {during, step}`` (:func:`resume` continues such a run)."""
    during, env_open = "setup", True
    try:
        cfg, algo = record["hyperparams"], record["algo"]
        total = cfg["n_timesteps"]
        every = cfg["checkpoint_freq"] or max(total // 10, 1)
        rounded, how = step_budget(model, total)
        if rounded != total and say_budget:
            log(f"{total} steps requested -> {rounded} ({how})")
        part = len(list((run_dir / "logs").glob("part*"))) if (run_dir / "logs").exists() else 0
        model.set_logger(configure(str(run_dir / "logs" / f"part{part}"), ["csv", "tensorboard"]))
        start = int(model.num_timesteps)
        t0 = time.perf_counter()
        interrupted = False
        extra = list(extra_callbacks)
        curriculum = find_wrapper(model.get_env(), RewardCurriculum)
        if curriculum is not None:
            extra.insert(0, CurriculumCallback(curriculum))
        if cfg["select_best"]:
            env = validation_env(record["env_id"], cfg, record["residual"])
            extra.append(
                BestOnValidation(run_dir, env, every, cfg["validation_episodes"], cfg["select_on"])
            )
        during = "training"
        previous = _install_sigterm()
        try:
            model.learn(
                total_timesteps=max(total - start, 0),
                reset_num_timesteps=False,
                callback=callbacks(
                    run_dir,
                    rounded,
                    every,
                    C.is_off_policy(algo),
                    progress,
                    record.get("train_seconds", 0.0),
                )
                + extra,
            )
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
        seconds = time.perf_counter() - t0
        during = "saving"
        save_checkpoint(
            model,
            run_dir,
            C.is_off_policy(algo),
            train_seconds=record.get("train_seconds", 0.0) + seconds,
        )
        save_final(model, run_dir)
        if cfg["select_best"] and not interrupted:
            during = "model selection"
            record["selected"] = install_best(run_dir)
            sel = record["selected"]
            log(
                f"selected the policy of step {sel['step']} (validation return "
                f"{sel['validation_return']:.4g} on {sel['validation_episodes']} episodes; "
                f"the final one, step {sel['final_step']}: {sel['final_validation_return']:.4g})"
            )
        returns = [e["r"] for e in model.ep_info_buffer]
        record.update(
            num_timesteps=int(model.num_timesteps),
            train_seconds=record.get("train_seconds", 0.0) + seconds,
            status="interrupted" if interrupted else "trained",
            train_mean_return=float(np.mean(returns)) if returns else None,
        )
        write_record(run_dir, record)
        env_open = False
        model.get_env().close()
        if interrupted:
            raise TrainingInterrupted(run_dir, int(model.num_timesteps))
        steps = model.num_timesteps - start
        mr = record["train_mean_return"]
        ret = (
            f"mean training return {mr:.4g} over the last {len(returns)} episodes"
            if returns
            else "no training episode finished"
        )
        log(
            f"trained {algo} on {record['env_id']}: {model.num_timesteps} steps "
            f"({steps / max(seconds, 1e-9):.0f} steps/s, {_hms(seconds)} this session, "
            f"{_hms(record['train_seconds'])} in total), {ret}; run dir {run_dir}"
        )
        if evaluate_at_end and record["env_id"] in controllers.DEFAULT_POLICY:
            during = "evaluation"
            result = evaluate_run(
                run_dir,
                cfg["eval_episodes"],
                env_kwargs=cfg["eval_env_kwargs"],
                progress=_eval_progress if progress else None,
                progress_every=EVAL_PROGRESS_EVERY,
            )
            record.update(status="done", eval_file="eval/eval.json")
            write_record(run_dir, record)
            return {**record, "eval": result}
        return record
    except TrainingInterrupted:
        raise
    except BaseException as exc:
        _record_failure(model, run_dir, record, exc, during, close_env=env_open)
        raise


#: the end-of-training evaluation's progress: a line every this many episodes
EVAL_PROGRESS_EVERY = 5


def _eval_progress(message: str) -> None:
    """A progress line of the end-of-training evaluation (stderr, as the
    training's progress lines)."""
    print(f"  evaluating {message}", file=sys.stderr, flush=True)


def _record_failure(
    model, run_dir: Path, record: dict, exc: BaseException, during: str, close_env: bool
) -> None:
    """Record in ``config.yaml`` that the session ended with ``exc`` (see
    :func:`_learn`) and close the training env (``close_env``); a record
    that cannot be written is warned about, and the original exception
    still propagates."""
    step = int(model.num_timesteps)
    if isinstance(exc, KeyboardInterrupt):  # a Ctrl-C while saving or evaluating
        record["status"] = "interrupted"
    else:
        record["status"] = "failed"
        record["error"] = {
            "type": type(exc).__name__,
            "message": str(exc),
            "during": during,
            "step": step,
        }
    try:
        write_record(run_dir, record)
    except Exception as write_exc:
        _warn(f"could not record the failure in {run_dir / 'config.yaml'}: {write_exc}")
    if close_env:  # the env may be what failed: closing it is best effort
        try:
            model.get_env().close()
        except Exception as close_exc:
            _warn(f"closing the training env after the failure failed too: {close_exc}")
    if isinstance(exc, Exception):  # for the command line's message (cli.main)
        exc.failed_run = run_dir
        exc.failure = {"during": during, "step": step}


def evaluate_run(
    run_dir: Path,
    episodes: int,
    seed: int = 1000,
    env_kwargs=None,
    progress=None,
    progress_every: int = 1,
) -> dict:
    """Evaluate the agent, the env's default analytic policy and zero on the
    same seeds (``progress(message)`` every ``progress_every`` episodes of
    each policy and at its last).

    Writes the evaluation to ``run_dir/eval`` (:func:`.evaluation.evaluate.evaluate`;
    a residual agent's controller is evaluated too).

    Args:
        run_dir: the run directory.
        episodes: the number of episodes per policy.
        seed: the first reset seed (episode i: ``seed + i``).
        env_kwargs: the evaluation env's keywords, or None (the defaults).
        progress: called with a message, or None.
        progress_every: episodes between progress messages.

    Returns:
        The result of :func:`~ctrlgym.baselines.evaluation.evaluate.evaluate`.
    """
    record = read_record(run_dir)
    env_id = record["env_id"]
    specs = [f"sb3:{run_dir}", f"ctrl:{controllers.default_name(env_id)}", "zero"]
    if record["residual"] and f"ctrl:{record['residual']}" not in specs:
        specs.insert(2, f"ctrl:{record['residual']}")
    return evaluate(
        env_id,
        specs,
        episodes,
        seed,
        env_kwargs=env_kwargs,
        out_dir=run_dir / "eval",
        progress=progress,
        progress_every=progress_every,
    )


def versions(algo: str | None = None) -> dict:
    """Versions of Python and the libraries a run depends on (with SBX and
    JAX for an SBX ``algo``).

    Args:
        algo: a name of :data:`~.config.ALGOS`, or None.

    Returns:
        Library name -> version string.
    """
    out = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "mujoco": mujoco.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
    }
    if algo is not None and C.backend(algo) == "sbx":
        import jax
        import sbx

        out.update(sbx=sbx.__version__, jax=jax.__version__)
    return out


def _install_sigterm():
    """SIGTERM raises KeyboardInterrupt (a saved, interrupted run); returns
    the previous handler, or None off the main thread (a Ray Tune trial runs
    in one), where Python cannot install handlers and nothing is changed."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        return None


def _hms(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m} min {s:02d} s" if m else f"{s} s"

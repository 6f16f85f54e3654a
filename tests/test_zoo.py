"""The hyperparameter tables are rl-baselines3-zoo tables: rl_zoo3 reads them unchanged.

For every (algo, env) entry, the settings ``baselines/rl/config.py`` resolves
(what ``train.py train`` trains with) equal the ones rl_zoo3's own reader
(``ExperimentManager.read_hyperparameters`` and its preprocessing) makes of
the same file: the algorithm's keyword arguments, n_envs, n_timesteps,
normalisation, env_kwargs and the env wrapper. The slow test trains a tiny
PPO with ``python -m rl_zoo3.train -conf baselines/rl/hyperparams/ppo.yml``
and runs it with ``python -m rl_zoo3.enjoy``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import yaml

import ctrlgym  # noqa: F401  (registers the envs)
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl.agent import LearnerAction

#: an env registered with Gymnasium that no table has an entry for: both get `default`
UNLISTED = "MountainCarContinuous-v0"
PROGRESS = (1.0, 0.7, 0.25, 0.0)


def _cases():
    for algo in sorted(C.ALGOS):
        table = C.load_table(algo)
        for env_id in [k for k in table if k != "default"] + [UNLISTED]:
            yield algo, env_id


def _zoo(algo, env_id, path, tmp_path):
    """rl_zoo3's reading of ``path``: (algorithm kwargs, manager, env wrapper)."""
    from rl_zoo3.exp_manager import ExperimentManager  # here: seconds to import

    exp = ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(tmp_path),
        config=str(path),
        seed=0,
        device="cpu",
        verbose=0,
    )
    hp, _saved = exp.read_hyperparameters()
    hp, wrapper, _callbacks, vec_wrapper = exp._preprocess_hyperparams(hp)
    assert vec_wrapper is None and exp.frame_stack is None
    env = gym.make(env_id, **exp.env_kwargs)
    wrapped = wrapper(env) if wrapper is not None else env
    hp = exp._preprocess_action_noise(hp, {}, wrapped)
    return hp, exp, wrapped


def _same(a, b, key):
    # schedules: ConstantSchedule / SimpleLinearSchedule in the zoo, float / LinearSchedule here
    if key in C.SCHEDULE_KEYS:
        at = lambda v, p: float(v(p)) if callable(v) else float(v)  # noqa: E731
        return all(at(a, p) == pytest.approx(at(b, p)) for p in PROGRESS)
    if key == "action_noise":
        return (
            type(a) is type(b)
            and np.array_equal(a._mu, b._mu)
            and np.array_equal(a._sigma, b._sigma)
        )
    return a == b


def _assert_same_settings(algo, env_id, zoo_path, cfg, tmp_path):
    hp, exp, wrapped = _zoo(algo, env_id, zoo_path, tmp_path)
    try:
        # the env: same keywords, same wrapper (the learner's action map)
        assert exp.env_kwargs == cfg["env_kwargs"]
        assert cfg["env_wrapper"] == C.ENV_WRAPPER
        assert isinstance(wrapped, LearnerAction)
        assert exp.n_envs == cfg["n_envs"]
        assert exp.n_timesteps == cfg["n_timesteps"]
        # normalisation: VecNormalize's keyword arguments (its defaults: both on)
        ours = C.normalize_kwargs(cfg)
        if ours is None:
            assert not exp.normalize
        else:
            assert exp.normalize is True
            assert {"norm_obs": True, "norm_reward": True, **exp.normalize_kwargs} == ours
        # the algorithm's constructor arguments
        assert hp.pop("policy") == cfg["policy"]
        kw = C.algo_kwargs(algo, cfg, wrapped.action_space.shape[0])
        if not cfg["policy_kwargs"] and "policy_kwargs" not in hp:
            kw.pop("policy_kwargs")  # {} here, absent (None) in the zoo: the same policy
        assert sorted(kw) == sorted(hp)
        for key in kw:
            assert _same(kw[key], hp[key], key), (key, kw[key], hp[key])
    finally:
        wrapped.close()


@pytest.mark.parametrize("algo, env_id", list(_cases()))
def test_config_resolves_what_rl_zoo3_reads_from_the_same_table(algo, env_id, tmp_path):
    cfg = C.resolve(algo, env_id)
    _assert_same_settings(algo, env_id, C.HYPERPARAMS_DIR / f"{algo}.yml", cfg, tmp_path)


def test_the_zoo_string_forms_read_the_same_without_eval(tmp_path):
    """rl_zoo3 ``eval``s string values of normalize/policy_kwargs; config parses them."""
    entry = {
        "policy": "MlpPolicy",
        "env_wrapper": C.ENV_WRAPPER,
        "n_timesteps": 5000,
        "n_envs": 2,
        "normalize": "dict(norm_obs=True, norm_reward=False)",
        "policy_kwargs": "dict(net_arch=[32, 32], activation_fn=nn.Tanh, log_std_init=-0.5)",
        "learning_rate": "lin_1.0e-3",
        "clip_range": "lin_0.3",
        "n_steps": 64,
        "batch_size": 32,
        "gamma": 0.95,
    }
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump({"default": entry, "ctrlgym/RedundantArm-v0": entry}))
    table = C.load_table("ppo", path)
    cfg = C.resolve("ppo", "ctrlgym/RedundantArm-v0", table=table)
    assert cfg["normalize"] == {"norm_obs": True, "norm_reward": False}
    assert cfg["policy_kwargs"]["activation_fn"] == "tanh"
    _assert_same_settings("ppo", "ctrlgym/RedundantArm-v0", path, cfg, tmp_path)
    # a dotted override reaches into the parsed string and keeps the rest of it
    o = C.parse_overrides(["policy_kwargs.net_arch=[16]"])
    cfg = C.resolve("ppo", "ctrlgym/RedundantArm-v0", o, table=table)
    assert cfg["policy_kwargs"] == {"net_arch": [16], "activation_fn": "tanh", "log_std_init": -0.5}


@pytest.mark.parametrize(
    "text",
    [
        "__import__('os').system('echo hacked')",
        "dict(activation_fn=os.system)",
        "dict(**x)",
        "[1, 2]",
    ],
)
def test_python_strings_that_are_not_plain_mappings_are_refused(text):
    with pytest.raises(C.ConfigError, match="policy_kwargs"):
        C.resolve("ppo", "ctrlgym/RedundantArm-v0", {"policy_kwargs": text})


def test_zoo_tables_refuse_ctrlgym_only_keys_and_incomplete_entries(tmp_path):
    good = C.load_table("ppo")["default"]
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump({"default": {**good, "eval_episodes": 5}}))
    with pytest.raises(C.ConfigError, match="ctrlgym-only.*ctrlgym.yml"):
        C.load_table("ppo", path)
    pk = {"net_arch": [8], "activation_fn": "tanh"}  # the zoo would hand SB3 the string
    path.write_text(yaml.safe_dump({"default": {**good, "policy_kwargs": pk}}))
    with pytest.raises(C.ConfigError, match="activation_fn=nn.Tanh"):
        C.load_table("ppo", path)
    # an entry without `<<: *default` is not merged with it (as in rl_zoo3)
    path.write_text(yaml.safe_dump({"default": good, "ctrlgym/RedundantArm-v0": {"n_envs": 2}}))
    with pytest.raises(C.ConfigError, match=r"lacks \['policy', 'n_timesteps'\].*<<: \*default"):
        C.resolve("ppo", "ctrlgym/RedundantArm-v0", table=C.load_table("ppo", path))
    with pytest.raises(C.ConfigError, match="env_wrapper"):
        C.resolve("ppo", "ctrlgym/RedundantArm-v0", {"env_wrapper": "gymnasium.Wrapper"})


def test_ctrlgym_table_holds_ctrlgym_settings_only(tmp_path):
    table = C.load_ctrlgym_table()
    assert set(table["default"]) == set(C.CTRLGYM_KEYS)
    assert table["default"] == {k: C.META_DEFAULTS[k] for k in C.CTRLGYM_KEYS}
    # an env entry, then its per-algo entry, over default
    path = tmp_path / "ctrlgym.yml"
    path.write_text(
        yaml.safe_dump(
            {
                "default": table["default"],
                "ctrlgym/Quadrotor-v0": {"eval_episodes": 7, "sac": {"eval_episodes": 9}},
            }
        )
    )
    t = C.load_ctrlgym_table(path)
    assert C.ctrlgym_settings("ppo", "ctrlgym/Quadrotor-v0", t)["eval_episodes"] == 7
    assert C.ctrlgym_settings("sac", "ctrlgym/Quadrotor-v0", t)["eval_episodes"] == 9
    assert C.ctrlgym_settings("sac", "ctrlgym/RedundantArm-v0", t)["eval_episodes"] == 20
    path.write_text(yaml.safe_dump({"default": {"n_envs": 2}}))
    with pytest.raises(C.ConfigError, match="n_envs"):
        C.load_ctrlgym_table(path)


# --------------------------------------------------------------------------- rl_zoo3 itself


def _run(args, cwd):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


@pytest.mark.slow
def test_rl_zoo3_trains_on_the_ppo_table_and_enjoy_runs_the_agent(tmp_path):
    logs = tmp_path / "logs"
    env_id = "ctrlgym/RedundantArm-v0"
    common = ["--algo", "ppo", "--env", env_id, "--gym-packages", "ctrlgym", "--device", "cpu"]
    common += ["--num-threads", "1", "--seed", "0"]
    _run(
        [
            "rl_zoo3.train",
            *common,
            "-conf",
            str(C.HYPERPARAMS_DIR / "ppo.yml"),
            "-n",
            "2048",
            # a tiny budget: 2 envs x 512 steps, one epoch (the rest is the table's)
            "--hyperparams",
            "n_envs:2",
            "n_steps:512",
            "batch_size:256",
            "n_epochs:1",
            "--log-folder",
            str(logs),
            "--eval-freq",
            "-1",
            "--verbose",
            "0",
        ],
        tmp_path,
    )
    run = logs / "ppo" / "ctrlgym-RedundantArm-v0_1"
    assert (run / "ctrlgym-RedundantArm-v0.zip").is_file()
    params = run / "ctrlgym-RedundantArm-v0"
    assert (params / "vecnormalize.pkl").is_file()
    saved = yaml.unsafe_load((params / "config.yml").read_text())  # the zoo's OrderedDict dump
    saved = dict(saved)
    table = C.resolve("ppo", env_id)
    for key in ("env_wrapper", "policy", "gamma", "gae_lambda", "learning_rate", "policy_kwargs"):
        assert saved[key] == table[key], key
    _run(
        [
            "rl_zoo3.enjoy",
            *common,
            "--folder",
            str(logs),
            "--exp-id",
            "1",
            "-n",
            "200",
            "--no-render",
            "--deterministic",
        ],
        tmp_path,
    )

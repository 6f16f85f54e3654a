"""Bad hyperparameter values (issue #30): each is refused by one
``ConfigError`` naming the key and the value, before any work, and the
command line prints it as one ``error:`` line (exit 2) and leaves no run
directory; every value of the shipped tables and agents stays valid."""

import copy
import os

import pytest
import yaml
from conftest import REPO

from ctrlgym.baselines import cli
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl import train as T

ARM = "ctrlgym/RedundantArm-v0"


def refuse(algo, items, *names):
    """``--set items`` on ``algo`` must be a one-line ConfigError naming ``names``."""
    with pytest.raises(C.ConfigError) as info:
        C.resolve(algo, ARM, C.parse_overrides(items))
    msg = str(info.value)
    assert "\n" not in msg
    for name in names:
        assert name in msg, (name, msg)
    return msg


# (algo, --set items, what the message names)
BAD = [
    ("ppo", ["n_timesteps=1e99"], "n_timesteps", "<= 1e10"),
    ("ppo", ["n_timesteps=99999999999999999999999"], "n_timesteps", "99999999999999999999999"),
    ("ppo", ["n_timesteps=1.5"], "n_timesteps", "1.5"),
    ("ppo", ["n_timesteps=true"], "n_timesteps", "True"),
    ("ppo", ["n_timesteps=lots"], "n_timesteps", "'lots'"),
    ("ppo", ["eval_episodes=1e99"], "eval_episodes", "<= 1e6"),
    ("ppo", ["validation_episodes=10000000"], "validation_episodes", "<= 1e6"),
    ("ppo", ["select_on=median"], "select_on", "'median'"),
    ("ppo", ["checkpoint_freq=1e99"], "checkpoint_freq", "<= 1e10"),
    ("ppo", ["n_envs=100000"], "n_envs", "<= 65536"),
    ("ppo", ["vec_threads=0"], "vec_threads", "0"),
    ("ppo", ["n_steps=1e9"], "n_steps", "<= 1e6"),
    ("ppo", ["batch_size=abc"], "batch_size", "'abc'"),
    ("ppo", ["n_epochs=0"], "n_epochs", "0"),
    ("ppo", ["ent_coef=abc"], "ent_coef", "'abc'"),
    ("ppo", ["ent_coef=-0.1"], "ent_coef", "-0.1"),
    ("ppo", ["ent_coef=auto"], "ent_coef", "'auto'"),  # PPO has no automatic ent_coef
    ("ppo", ["vf_coef=abc"], "vf_coef", "'abc'"),
    ("ppo", ["max_grad_norm=abc"], "max_grad_norm", "'abc'"),
    ("ppo", ["max_grad_norm=0"], "max_grad_norm", "0"),
    ("ppo", ["target_kl=x"], "target_kl", "'x'"),
    ("ppo", ["target_kl=-1"], "target_kl", "-1"),
    ("ppo", ["use_sde=maybe"], "use_sde", "'maybe'"),
    ("ppo", ["normalize_advantage=1"], "normalize_advantage", "1"),
    ("ppo", ["sde_sample_freq=-2"], "sde_sample_freq", "-2"),
    ("ppo", ["stats_window_size=0"], "stats_window_size", "0"),
    ("ppo", ["clip_range=-0.2"], "clip_range", "-0.2"),
    ("ppo", ["clip_range_vf=-1"], "clip_range_vf", "-1"),
    ("ppo", ["learning_rate=.inf"], "learning_rate", "inf"),
    ("ppo", ["gamma=.nan"], "gamma", "nan"),
    ("ppo", ["rollout_buffer_kwargs=3"], "rollout_buffer_kwargs", "3"),
    ("ppo", ["normalize.norm_obs=maybe"], "normalize.norm_obs", "'maybe'"),
    ("ppo", ["normalize.clip_obs=-1"], "normalize.clip_obs", "-1"),
    ("ppo", ["normalize.clip_reward=.inf"], "normalize.clip_reward", "inf"),
    ("ppo", ["policy_kwargs.net_arch=[0]"], "policy_kwargs.net_arch", "0"),
    ("ppo", ["policy_kwargs.net_arch=[-1]"], "policy_kwargs.net_arch", "-1"),
    ("ppo", ["policy_kwargs.net_arch=abc"], "policy_kwargs.net_arch", "'abc'"),
    ("ppo", ["policy_kwargs.net_arch=[64, 1e9]"], "policy_kwargs.net_arch", "4096"),
    ("ppo", ["policy_kwargs.net_arch=[true]"], "policy_kwargs.net_arch", "True"),
    ("ppo", ["policy_kwargs.net_arch={pi: [64], qf: [64]}"], "policy_kwargs.net_arch", "qf"),
    ("ppo", ["policy_kwargs.net_arch={pi: [0], vf: [8]}"], "policy_kwargs.net_arch.pi", "0"),
    ("ppo", ["policy_kwargs.log_std_init=abc"], "policy_kwargs.log_std_init", "'abc'"),
    ("ppo", ["policy_kwargs.log_std_init=.nan"], "policy_kwargs.log_std_init", "nan"),
    ("ppo", ["policy_kwargs.ortho_init=maybe"], "policy_kwargs.ortho_init", "'maybe'"),
    ("ppo", ["policy_kwargs.optimizer_class=SGD"], "policy_kwargs.optimizer_class", "'SGD'"),
    ("ppo", ["policy_kwargs.optimizer_kwargs=3"], "policy_kwargs.optimizer_kwargs", "3"),
    ("sac", ["ent_coef=abc"], "ent_coef", "'abc'"),
    ("sac", ["ent_coef=auto_x"], "ent_coef", "'auto_x'"),
    ("sac", ["ent_coef=auto_-1"], "ent_coef", "'auto_-1'"),
    ("sac", ["target_entropy=x"], "target_entropy", "'x'"),
    ("sac", ["noise_std=-1"], "noise_std", "-1", "noise_type"),
    ("sac", ["noise_type=normal", "noise_std=-1"], "noise_std", "-1"),
    ("sac", ["train_freq=abc"], "train_freq", "'abc'"),
    ("sac", ["train_freq=[4, epoch]"], "train_freq", "epoch"),
    ("sac", ["train_freq=0"], "train_freq", "0"),
    ("sac", ["gradient_steps=0"], "gradient_steps", "0"),
    ("sac", ["learning_starts=-1"], "learning_starts", "-1"),
    ("sac", ["buffer_size=1e12"], "buffer_size", "<= 1e8"),
    ("sac", ["tau=0"], "tau", "0"),
    ("sac", ["n_steps=0"], "n_steps", "0"),
    ("sac", ["use_sde_at_warmup=yes!"], "use_sde_at_warmup", "'yes!'"),
    ("sac", ["policy_kwargs.net_arch={pi: [64]}"], "policy_kwargs.net_arch", "qf"),
    ("sac", ["policy_kwargs.n_critics=0"], "policy_kwargs.n_critics", "0"),
    ("td3", ["policy_delay=0"], "policy_delay", "0"),
    ("td3", ["target_policy_noise=-0.1"], "target_policy_noise", "-0.1"),
    ("td3", ["target_noise_clip=abc"], "target_noise_clip", "'abc'"),
    ("sac", ["target_update_interval=0"], "target_update_interval", "0"),
]


@pytest.mark.parametrize(("algo", "items", "names"), [(a, i, n) for a, i, *n in BAD])
def test_a_bad_value_is_one_config_error_naming_key_and_value(algo, items, names):
    refuse(algo, items, *names)


SBX_BAD = [
    ("sbx-sac", ["policy_kwargs.net_arch=[]"], "policy_kwargs.net_arch", "[]"),
    ("sbx-ppo", ["policy_kwargs.net_arch={pi: [8]}"], "policy_kwargs.net_arch", "vf"),
    ("sbx-tqc", ["top_quantiles_to_drop_per_net=30"], "top_quantiles_to_drop_per_net", "30"),
    ("sbx-tqc", ["policy_kwargs.dropout_rate=1"], "policy_kwargs.dropout_rate", "1"),
    ("sbx-sac", ["qf_learning_rate=-1"], "qf_learning_rate", "-1"),
    ("sbx-sac", ["param_resets=[-5]"], "param_resets", "-5"),
    ("sbx-crossq", ["policy_kwargs.batch_norm=maybe"], "policy_kwargs.batch_norm", "'maybe'"),
]


@pytest.mark.parametrize(("algo", "items", "names"), [(a, i, n) for a, i, *n in SBX_BAD])
def test_a_bad_sbx_value_is_refused_too(algo, items, names):
    pytest.importorskip("sbx")
    refuse(algo, items, *names)


GOOD = [
    ("ppo", ["n_timesteps=1e6"], "n_timesteps", 1_000_000),  # the zoo's !!float 1e6
    ("ppo", ["clip_range=lin_0.2"], "clip_range", "lin_0.2"),
    ("ppo", ["clip_range_vf=null"], "clip_range_vf", None),
    ("ppo", ["target_kl=null"], "target_kl", None),
    ("ppo", ["target_kl=0.02"], "target_kl", 0.02),
    ("ppo", ["ent_coef=0"], "ent_coef", 0.0),
    ("ppo", ["use_sde=true"], "use_sde", True),
    ("ppo", ["sde_sample_freq=-1"], "sde_sample_freq", -1),
    ("ppo", ["policy_kwargs.net_arch=[]"], "policy_kwargs", {"net_arch": []}),
    ("ppo", ["policy_kwargs.net_arch={pi: [8]}"], "policy_kwargs", {"net_arch": {"pi": [8]}}),
    ("sac", ["ent_coef=auto"], "ent_coef", "auto"),
    ("sac", ["ent_coef=auto_0.1"], "ent_coef", "auto_0.1"),
    ("sac", ["ent_coef=0.05"], "ent_coef", 0.05),
    ("sac", ["target_entropy=-3"], "target_entropy", -3.0),
    ("sac", ["train_freq=[1, episode]"], "train_freq", [1, "episode"]),
    ("sac", ["gradient_steps=-1"], "gradient_steps", -1),
    ("sac", ["learning_starts=0"], "learning_starts", 0),
    ("sac", ["n_steps=3"], "n_steps", 3),  # n-step returns
    ("sac", ["noise_type=normal", "noise_std=0.2"], "noise_std", 0.2),
    (
        "sac",
        ["policy_kwargs.net_arch={pi: [64], qf: [32, 32]}"],
        "policy_kwargs",
        {"net_arch": {"pi": [64], "qf": [32, 32]}},
    ),
]


@pytest.mark.parametrize(("algo", "items", "key", "value"), GOOD)
def test_the_values_sb3_and_the_zoo_take_are_accepted(algo, items, key, value):
    cfg = C.resolve(algo, ARM, C.parse_overrides(items))
    got = cfg[key]
    if key == "policy_kwargs":
        got = {k: v for k, v in got.items() if k in value}
    assert got == value


def test_every_constructor_argument_of_every_algorithm_is_checked():
    for algo in C.ALGOS:
        if C.backend(algo) == "sbx":
            pytest.importorskip("sbx")
        assert C.algo_keys(algo) <= C.CHECKED_KEYS, (algo, C.algo_keys(algo) - C.CHECKED_KEYS)


def test_every_shipped_table_entry_and_agent_config_still_validates():
    n = 0
    for algo in C.ALGOS:
        if C.backend(algo) == "sbx":
            pytest.importorskip("sbx")
        table = C.load_table(algo)
        for env_id in table:
            C.resolve(algo, "plugin/None-v0" if env_id == "default" else env_id)
            n += 1
    agents = sorted((REPO / "results" / "agents").glob("*/config.yaml"))
    assert agents
    for path in agents:
        record = yaml.safe_load(path.read_text())
        cfg = copy.deepcopy(record["hyperparams"])
        for key, value in C.META_DEFAULTS.items():  # as the loader completes a run older than a key
            cfg.setdefault(key, copy.deepcopy(value))
        C.validate(record["algo"], cfg)
        n += 1
    assert n > 20


def test_the_shipped_arm_entries_pass_check_run_with_their_eval_env():
    for algo in ("ppo", "sac", "td3"):
        T.check_run(ARM, algo, C.resolve(algo, ARM))


def test_threads_are_bounded_by_the_cpus():
    assert T.check_threads(1) == 1
    assert T.check_threads(T.max_threads()) == T.max_threads()
    for bad in (0, -1, True, 1.0, T.max_threads() + 1, 100000):
        with pytest.raises(C.ConfigError, match="--threads"):
            T.check_threads(bad)
    assert T.max_threads() == (os.cpu_count() or 1)


# ----------------------------------------------------------------- the command line


class Started(Exception):
    """The model would be built: training would start (the test fails)."""


@pytest.fixture
def no_model(monkeypatch):
    def build_model(*args, **kwargs):
        raise Started

    monkeypatch.setattr(T, "build_model", build_model)


def one_error(capsys, *names):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    for name in names:
        assert name in err[0], (name, err[0])
    return err[0]


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--timesteps", "99999999999999999999999"], ["n_timesteps", "1e10"]),
        (["--threads", "100000"], ["--threads", "100000"]),
        (["--set", "eval_env_kwargs.nope=1"], ["eval_env_kwargs", "nope"]),
        (["--set", "eval_env_kwargs.tau_max=-1"], ["eval_env_kwargs", "tau_max"]),
        (["--set", "residual_gains.nope=1"], ["residual_gains", "--residual"]),
        (
            ["--residual", "joint-damping", "--set", "residual_gains.nope=1"],
            ["joint-damping", "nope"],
        ),
        (["--set", "policy_kwargs.net_arch=[0]"], ["policy_kwargs.net_arch", "0"]),
        (["--set", "policy_kwargs.log_std_init=abc"], ["policy_kwargs.log_std_init", "abc"]),
        (["--algo", "td3", "--set", "policy_delay=0"], ["policy_delay", "0"]),
    ],
)
def test_train_refuses_before_any_work_and_leaves_no_run_dir(
    tmp_path, capsys, no_model, args, names
):
    run = tmp_path / "run"
    assert cli.main(["train", *args, "--run-dir", str(run), "--no-progress"]) == 2
    one_error(capsys, *names)
    assert not run.exists()
    assert list(tmp_path.iterdir()) == []


def test_a_torch_error_building_the_model_names_policy_kwargs(tmp_path, monkeypatch):
    """What validation lets through and torch refuses (RuntimeError) is a
    ConfigError naming policy_kwargs, not a traceback."""

    def broken(*args, **kwargs):
        raise RuntimeError("Trying to create tensor with negative dimension -1: [-1, 7]")

    monkeypatch.setattr(C, "algo_class", lambda algo: broken)
    monkeypatch.setattr(T, "make_train_env", lambda *a, **k: _FakeVenv())
    cfg = {"policy": "MlpPolicy", "policy_kwargs": {"net_arch": [8]}, "normalize": False}
    cfg.update(asymmetric_critic=False, initial_action=None, curriculum=None)
    monkeypatch.setattr(C, "algo_kwargs", lambda algo, cfg, n: {})
    with pytest.raises(C.ConfigError, match=r"policy_kwargs .*net_arch.*RuntimeError"):
        T.build_model(ARM, "ppo", cfg, 0, tmp_path)


class _FakeVenv:
    class action_space:
        shape = (7,)

    def close(self):
        pass

    def get_attr(self, *a):
        return [None]

    venv = None


RECORDS = {
    "minimal": ({"algo": "ppo", "env_id": ARM}, "seed"),
    "minimal_done": ({"algo": "ppo", "env_id": ARM, "status": "done"}, "seed"),
    "badalgo": (
        {"algo": "nope", "env_id": ARM, "status": "done", "hyperparams": {}, "seed": 0},
        "algo",
    ),
    "failed_nohp": (
        {"algo": "ppo", "env_id": ARM, "status": "failed", "hyperparams": {}},
        "seed",
    ),
    "noenv": (
        {"algo": "ppo", "env_id": "ctrlgym/Nope-v0", "hyperparams": {}, "seed": 0},
        "env_id",
    ),
    "nohp": (
        {"algo": "ppo", "env_id": ARM, "seed": 0, "residual": None, "device": "cpu", "threads": 1},
        "hyperparams",
    ),
    "emptyhp": (
        {
            "algo": "ppo",
            "env_id": ARM,
            "seed": 0,
            "residual": None,
            "device": "cpu",
            "threads": 1,
            "hyperparams": {},
        },
        "n_timesteps",
    ),
    "badhp": (
        {
            "algo": "ppo",
            "env_id": ARM,
            "seed": 0,
            "residual": None,
            "device": "cpu",
            "threads": 1,
            "hyperparams": {"n_timesteps": 100, "ent_coef": "abc"},
        },
        "ent_coef",
    ),
}


@pytest.mark.parametrize("name", sorted(RECORDS))
def test_resume_of_an_incomplete_record_names_the_file_and_field(tmp_path, capsys, no_model, name):
    record, field = RECORDS[name]
    run = tmp_path / name
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(record))
    before = sorted(p.name for p in run.iterdir())
    assert cli.main(["train", "--resume", str(run), "--no-progress"]) == 2
    one_error(capsys, str(run / "config.yaml"), field)
    assert sorted(p.name for p in run.iterdir()) == before


@pytest.mark.parametrize("seed", [-1, 2**32, True, 1.0])
def test_train_refuses_a_seed_that_seeding_would_refuse(seed, tmp_path):
    """The library's ``train`` takes the seeds its resume check and the sweeps
    take, [0, 2**32), and refuses others by value before any work."""
    with pytest.raises(C.ConfigError, match=r"--seed must be an integer in \[0, 2\*\*32\)"):
        T.train("ctrlgym/RedundantArm-v0", "ppo", seed=seed, run_dir=tmp_path / "run")
    assert not (tmp_path / "run").exists()

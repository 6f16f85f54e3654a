"""A damaged run directory is one clear error naming the file and the bad
field or value (issue #30): ``load_agent`` and the run-directory readers it
uses (``read_record``, ``model_files``) raise ``ConfigError`` (a
``ValueError``, one ``error:`` line and exit 2 on the command line), never a
raw ``IsADirectoryError``, ``UnicodeDecodeError``, YAML, ``KeyError``,
reshape or unpickling error.

Each case damages a copy of a shipped agent; the cases that fail before the
model is loaded need no learner backend. ``env_spec.json``'s entry points
are tests/test_env_spec_trust.py's.
"""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from ctrlgym.baselines import cli
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl import rundir
from ctrlgym.baselines.rl.agent import ActionMap, load_agent, read_env_spec

RESULTS = Path(__file__).resolve().parents[1] / "results"
#: the shipped agent the damaged run directories are copies of (the smallest env)
AGENT = RESULTS / "agents" / "redundantarm-sbx-tqc"
#: another shipped agent's normalisation statistics (30 observations; AGENT's are 17)
OTHER_NORM = RESULTS / "agents" / "flexiblejointarm-sbx-sac" / "vecnormalize.pkl"
ARM = "ctrlgym/RedundantArm-v0"


@pytest.fixture
def run(tmp_path):
    """A copy of the shipped agent ``AGENT``."""
    dst = tmp_path / "run"
    shutil.copytree(AGENT, dst)
    return dst


def _record(run: Path, edit) -> None:
    """Rewrite ``run/config.yaml`` after ``edit(record)``."""
    path = run / "config.yaml"
    record = yaml.safe_load(path.read_text())
    edit(record)
    path.write_text(yaml.safe_dump(record))


def _hyper(key, value):
    return lambda run: _record(run, lambda r: r["hyperparams"].__setitem__(key, value))


def _top(key, value):
    return lambda run: _record(run, lambda r: r.__setitem__(key, value))


def _drop(key):
    return lambda run: _record(run, lambda r: r.pop(key))


def _replace_by_dir(name):
    def damage(run):
        (run / name).unlink()
        (run / name).mkdir()

    return damage


def _write(name, data: bytes):
    return lambda run: (run / name).write_bytes(data)


def _truncate(name):
    def damage(run):
        data = (run / name).read_bytes()
        (run / name).write_bytes(data[: len(data) // 2])

    return damage


def _checkpoint_only(truncated: bool = False, missing: bool = False, vecnormalize: bool = False):
    """The run as one that never finished: its model as checkpoint step 5
    (half of it if ``truncated``; none at all if ``missing``), ``latest.json``
    pointing at it (and at a statistics file, which is missing, if
    ``vecnormalize``)."""

    def damage(run):
        ck = run / "checkpoints"
        ck.mkdir()
        data = (run / "model.zip").read_bytes()
        (run / "model.zip").unlink()
        if not missing:
            (ck / "step_5.zip").write_bytes(data[: len(data) // 2] if truncated else data)
        entry = {"step": 5, "model": "step_5.zip"}
        if vecnormalize:
            entry["vecnormalize"] = "step_5_vecnormalize.pkl"
        (ck / "latest.json").write_text(json.dumps(entry))

    return damage


def _spec_kwargs(run):
    path = run / "env_spec.json"
    spec = json.loads(path.read_text())
    spec["kwargs"] = {"no_such_keyword": 1}
    path.write_text(json.dumps(spec))


def _no_spec_and_kwargs(run):
    (run / "env_spec.json").unlink()
    _hyper("env_kwargs", {"no_such_keyword": 1})(run)


#: (id, damage(run), file, the words the message must hold, whether the model loads first)
CASES = [
    ("model-zip-is-a-directory", _replace_by_dir("model.zip"), "model.zip", ["directory"], 0),
    ("model-zip-truncated", _truncate("model.zip"), "model.zip", ["sbx-tqc model"], 1),
    ("model-zip-empty", _write("model.zip", b""), "model.zip", ["sbx-tqc model"], 1),
    (
        "checkpoint-truncated",
        _checkpoint_only(truncated=True),
        "checkpoints/step_5.zip",
        ["sbx-tqc model"],
        1,
    ),
    (
        "checkpoint-missing",
        _checkpoint_only(missing=True),
        "checkpoints/latest.json",
        ["step_5.zip", "missing"],
        0,
    ),
    (
        "checkpoint-statistics-missing",
        _checkpoint_only(vecnormalize=True),
        "checkpoints/latest.json",
        ["step_5_vecnormalize.pkl", "missing"],
        0,
    ),
    (
        "latest-json-names-a-path",
        lambda run: (
            (run / "model.zip").unlink(),
            (run / "checkpoints").mkdir(),
            (run / "checkpoints" / "latest.json").write_text(
                json.dumps({"step": 5, "model": "/etc/passwd"})
            ),
        ),
        "checkpoints/latest.json",
        ["'model'", "'/etc/passwd'"],
        0,
    ),
    (
        "env-spec-not-utf8",
        _write("env_spec.json", b'{"id": "\xff"}'),
        "env_spec.json",
        ["UTF-8"],
        0,
    ),
    (
        "env-spec-is-a-directory",
        _replace_by_dir("env_spec.json"),
        "env_spec.json",
        ["directory"],
        0,
    ),
    ("env-spec-bad-kwargs", _spec_kwargs, "env_spec.json", ["no_such_keyword"], 0),
    (
        "no-env-spec-bad-env-kwargs",
        _no_spec_and_kwargs,
        "config.yaml",
        ["hyperparams.env_kwargs", "no_such_keyword"],
        0,
    ),
    ("config-not-yaml", _write("config.yaml", b"{not yaml: ["), "config.yaml", ["line 1"], 0),
    (
        "config-python-tag",
        _write("config.yaml", b"!!python/object/apply:os.system ['touch RAN']\n"),
        "config.yaml",
        ["python/object/apply:os.system", "nothing was run"],
        0,
    ),
    ("config-not-utf8", _write("config.yaml", b"env_id: \xff\n"), "config.yaml", ["UTF-8"], 0),
    ("config-is-a-directory", _replace_by_dir("config.yaml"), "config.yaml", ["directory"], 0),
    ("config-a-list", _write("config.yaml", b"- 1\n"), "config.yaml", ["mapping", "list"], 0),
    ("config-env-id-not-str", _top("env_id", 5), "config.yaml", ["env_id", "5"], 0),
    ("no-hyperparams", _drop("hyperparams"), "config.yaml", ["hyperparams"], 0),
    ("hyperparams-a-list", _top("hyperparams", [1]), "config.yaml", ["hyperparams", "[1]"], 0),
    ("no-residual", _drop("residual"), "config.yaml", ["residual"], 0),
    ("residual-a-number", _top("residual", 3), "config.yaml", ["residual", "3"], 0),
    ("residual-unknown", _top("residual", "nope"), "config.yaml", ["residual", "'nope'"], 0),
    ("unknown-algo", _top("algo", "nope"), "config.yaml", ["algo", "'nope'"], 0),
    (
        "no-residual-scale",
        lambda run: _record(run, lambda r: r["hyperparams"].pop("residual_scale")),
        "config.yaml",
        ["hyperparams.residual_scale"],
        0,
    ),
    (
        "residual-scale-a-string",
        _hyper("residual_scale", "abc"),
        "config.yaml",
        ["hyperparams.residual_scale", "'abc'"],
        0,
    ),
    (
        "residual-gains-a-list",
        _hyper("residual_gains", [1]),
        "config.yaml",
        ["hyperparams.residual_gains", "[1]"],
        0,
    ),
    (
        "action-interface-unknown",
        _hyper("action_interface", "foo"),
        "config.yaml",
        ["hyperparams.action_interface", "'foo'"],
        0,
    ),
    (
        "action-history-a-string",
        _hyper("action_history", "x"),
        "config.yaml",
        ["hyperparams.action_history", "'x'"],
        0,
    ),
    (
        "integral-limit-null",
        _hyper("integral_limit", None),
        "config.yaml",
        ["hyperparams.integral_limit", "None"],
        0,
    ),
    (
        "error-integral-a-string",
        _hyper("error_integral", "yes"),
        "config.yaml",
        ["hyperparams.error_integral", "'yes'"],
        0,
    ),
    (
        "action-bounds-wrong-shape",
        _top("action_bounds", [[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]),
        "config.yaml",
        ["action_bounds", "shape (2, 3)", "need (2, 2)"],
        0,
    ),
    (
        "action-bounds-ragged",
        _top("action_bounds", [[-1.0], [1.0, 1.0]]),
        "config.yaml",
        ["action_bounds", "[[-1.0], [1.0, 1.0]]"],
        0,
    ),
    (
        "action-bounds-nan",
        _top("action_bounds", [[float("nan"), -1.0], [1.0, 1.0]]),
        "config.yaml",
        ["action_bounds", "nan"],
        0,
    ),
    (
        "action-bounds-inverted",
        _top("action_bounds", [[1.0, 1.0], [-1.0, -1.0]]),
        "config.yaml",
        ["action_bounds", "low <= high"],
        0,
    ),
    (
        "vecnormalize-garbage",
        _write("vecnormalize.pkl", b"garbage, not a pickle"),
        "vecnormalize.pkl",
        ["VecNormalize", "UnpicklingError"],
        1,
    ),
    (
        "vecnormalize-empty",
        _write("vecnormalize.pkl", b""),
        "vecnormalize.pkl",
        ["VecNormalize", "EOFError"],
        1,
    ),
    (
        "vecnormalize-a-dict",
        _write("vecnormalize.pkl", pickle.dumps({"mean": 0})),
        "vecnormalize.pkl",
        ["VecNormalize", "builtins.dict"],
        1,
    ),
    (
        "vecnormalize-of-another-agent",
        lambda run: shutil.copy(OTHER_NORM, run / "vecnormalize.pkl"),
        "vecnormalize.pkl",
        ["(30,)", "(17,)"],
        1,
    ),
    (
        "vecnormalize-is-a-directory",
        lambda run: (run / "vecnormalize.pkl").mkdir(),
        "vecnormalize.pkl",
        ["directory"],
        0,
    ),
]


@pytest.mark.parametrize(
    "damage, name, words, loads_model", [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_a_damaged_run_is_one_config_error_naming_the_file_and_field(
    run, monkeypatch, damage, name, words, loads_model
):
    if loads_model:
        pytest.importorskip("sbx")
    monkeypatch.chdir(run)  # where the refused os.system would touch RAN
    damage(run)
    with pytest.raises(C.ConfigError) as info:
        load_agent(run)
    message = str(info.value)
    assert str(run / name) in message, message
    for word in words:
        assert word in message, (word, message)
    assert "\n" not in message  # one line on the command line
    assert not (run / "RAN").exists()


@pytest.mark.parametrize("value", [None, 123, 1.5, ["run"]], ids=repr)
def test_a_run_dir_that_is_no_path_is_a_type_error_naming_it(value):
    for read in (load_agent, rundir.read_record, rundir.model_files, read_env_spec):
        with pytest.raises(TypeError, match=r"^run_dir must be a path") as info:
            read(value)
        assert repr(value) in str(info.value) and type(value).__name__ in str(info.value)


def test_the_readers_name_the_file_too(run):
    """``read_record`` and ``model_files`` on their own, without ``load_agent``."""
    (run / "config.yaml").write_bytes(b"algo: [\n")
    with pytest.raises(C.ConfigError, match="config.yaml is not valid YAML at line 2"):
        rundir.read_record(run)
    _replace_by_dir("model.zip")(run)
    with pytest.raises(C.ConfigError, match="model.zip is a directory"):
        rundir.model_files(run)


def test_action_map_refuses_bounds_of_another_shape_by_name():
    import gymnasium as gym

    env = gym.make(ARM)
    with pytest.raises(ValueError, match=r"action shape \(2,\), got shapes \(3,\) and \(3,\)"):
        ActionMap(env, bounds=(np.zeros(3), np.ones(3)))
    env.close()


def test_an_intact_copy_and_a_checkpoint_only_run_still_load(run, tmp_path):
    pytest.importorskip("sbx")
    agent = load_agent(run)
    obs, _ = agent.env.reset(seed=0)
    u, _ = agent.predict(obs)
    other = tmp_path / "ck"
    shutil.copytree(AGENT, other)
    _checkpoint_only()(other)
    v, _ = load_agent(other).predict(obs)
    np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize(
    "damage, name",
    [
        (_replace_by_dir("model.zip"), "model.zip"),
        (_write("config.yaml", b"!!python/object:os.system {}\n"), "config.yaml"),
        (_drop("hyperparams"), "config.yaml"),
    ],
    ids=["model-dir", "python-tag", "no-hyperparams"],
)
def test_on_the_command_line_it_is_one_error_line_and_exit_2(run, capsys, damage, name):
    damage(run)
    argv = ["eval", "--env", ARM, "--policy", f"sb3:{run}", "--episodes", "1"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {run / name}"), err

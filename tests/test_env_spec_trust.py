"""A run directory's ``env_spec.json`` names code: ``gym.make`` of it imports
and calls its entry points. ``load_agent`` and ``read_env_spec`` accept by
default only a registered env's own entry points and ctrlgym's
agent wrappers, checked before anything is imported; ``trust=True`` lifts it
(issue #30). The entry points the envs had before they moved into one folder
per plant (``MOVED_ENTRY_POINTS``: the shipped agents record them) are accepted
for their env and loaded as the present ones.

The refusals are checked on a copy of a shipped agent whose ``env_spec.json``
is edited: they happen before its model is loaded. The tests that load a
model share one warm-up of its backend (``loaded``, module scope).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import shutil
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctrlgym
from ctrlgym.baselines.evaluation.evaluate import make_policy
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl.agent import (
    TRUSTED_WRAPPERS,
    LearnerAction,
    UntrustedEnvSpec,
    check_env_spec,
    load_agent,
    read_env_spec,
    train_env_spec,
)
from ctrlgym.baselines.rl.features import LearnerFeatures
from ctrlgym.baselines.rl.rundir import read_record
from ctrlgym.baselines.rl.ship import shipped_agents
from ctrlgym.envs.registration import ENV_IDS, MOVED_ENTRY_POINTS, VECTOR_ENTRY_POINTS

RESULTS = Path(__file__).resolve().parents[1] / "results"
AGENTS = shipped_agents(RESULTS)
#: the shipped agent the run directories here are copies of (the smallest env)
AGENT = RESULTS / "agents" / "redundantarm-sbx-tqc"
ARM = "ctrlgym/RedundantArm-v0"
#: a module that marks the file MARKER_FILE when it is imported, and its env
EVIL = "ctrlgym_issue30_evil"

#: the calls of :func:`make_arm`
CALLS: list[dict] = []


def make_arm(**kwargs):
    """A foreign (harmless) entry point: records its call, builds the arm."""
    CALLS.append(dict(kwargs))
    return gym.make(ARM, **kwargs).unwrapped


@pytest.fixture
def run(tmp_path):
    """A copy of the shipped agent ``AGENT``."""
    dst = tmp_path / "run"
    shutil.copytree(AGENT, dst)
    return dst


@pytest.fixture
def evil(tmp_path, monkeypatch):
    """The module ``EVIL`` on the path: importing it creates the file
    ``imported``, calling its ``Env`` the file ``called``; returns tmp_path."""
    (tmp_path / f"{EVIL}.py").write_text(
        "from pathlib import Path\n"
        f"Path({str(tmp_path / 'imported')!r}).touch()\n"
        "def Env(*args, **kwargs):\n"
        f"    Path({str(tmp_path / 'called')!r}).touch()\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, EVIL, raising=False)
    return tmp_path


@pytest.fixture(scope="module")
def loaded():
    """``AGENT`` loaded once (its backend's import and first call warm up here)."""
    if C.backend(read_record(AGENT)["algo"]) == "sbx":
        pytest.importorskip("sbx")
    agent = load_agent(AGENT)
    obs, _ = agent.env.reset(seed=0)
    agent.predict(obs)
    return agent


def _edit(run: Path, **changes) -> dict:
    """Rewrite ``run/env_spec.json`` with ``changes`` (``wrapper_<i>`` edits
    the entry point of wrapper i, ``extra_wrapper`` appends one)."""
    path = run / "env_spec.json"
    spec = json.loads(path.read_text())
    for key, value in changes.items():
        if key.startswith("wrapper_"):
            spec["additional_wrappers"][int(key[8:])]["entry_point"] = value
        elif key == "extra_wrapper":
            spec["additional_wrappers"].append(value)
        else:
            spec[key] = value
    path.write_text(json.dumps(spec))
    return spec


def _actions(agent, env, n=20, seed=3):
    obs, _ = env.reset(seed=seed)
    out, state = [], None
    for _ in range(n):
        u, state = agent.predict(obs, state)
        out.append(u)
        obs, *_ = env.step(u)
    return np.array(out)


# --------------------------------------------------------------------------- refused


def test_an_os_system_env_entry_point_is_refused_and_its_command_never_runs(run, tmp_path):
    marker = tmp_path / "pwned"
    _edit(run, entry_point="os:system", kwargs={"command": f"touch {marker}"})
    with pytest.raises(UntrustedEnvSpec) as info:
        load_agent(run)
    assert not marker.exists()
    msg = str(info.value)
    assert isinstance(info.value, ValueError)
    assert str(run / "env_spec.json") in msg
    assert "entry_point 'os:system'" in msg
    assert f"registered with {ENV_IDS[ARM]!r}" in msg
    assert "trust=True" in msg
    assert info.value.refused[0][:2] == ("entry_point", "os:system")
    with pytest.raises(UntrustedEnvSpec, match="os:system"):
        ctrlgym.load_agent(run)  # the package's own name for it
    assert not marker.exists()


def test_an_os_system_wrapper_is_refused_and_its_command_never_runs(run, tmp_path):
    marker = tmp_path / "pwned"
    evil = {"name": "Evil", "entry_point": "os:system", "kwargs": {"command": f"touch {marker}"}}
    _edit(run, extra_wrapper=evil)
    with pytest.raises(UntrustedEnvSpec) as info:
        load_agent(run)
    assert not marker.exists()
    assert "additional_wrappers[2].entry_point 'os:system'" in str(info.value)
    assert [f for f, *_ in info.value.refused] == ["additional_wrappers[2].entry_point"]


@pytest.mark.parametrize("field", ["entry_point", "vector_entry_point", "wrapper_0", "wrapper_1"])
def test_nothing_is_imported_from_a_refused_entry_point(run, evil, field):
    """The check comes before any import: the module is never imported, so
    neither its top level nor its ``Env`` runs (a wrapper named like the
    agent's own, ``...:LearnerAction``, is no exception)."""
    name = "LearnerAction" if field.startswith("wrapper") else "Env"
    _edit(run, **{field: f"{EVIL}:{name}"})
    with pytest.raises(UntrustedEnvSpec) as info:
        load_agent(run)
    with pytest.raises(UntrustedEnvSpec):
        read_env_spec(run)
    assert EVIL not in sys.modules
    assert not (evil / "imported").exists() and not (evil / "called").exists()
    label = f"additional_wrappers[{field[8:]}].entry_point" if name != "Env" else field
    assert f"{label} '{EVIL}:{name}'" in str(info.value)


def test_a_registered_env_is_trusted_and_an_unregistered_id_refused(run, evil):
    """A registered id vouches for the entry points it is registered with
    (Gymnasium's own Pendulum); an unregistered id names no trusted entry
    point at all."""
    entry = gym.registry["Pendulum-v1"].entry_point
    _edit(run, id="Pendulum-v1", entry_point=entry, vector_entry_point=None)
    assert read_env_spec(run).entry_point == entry
    _edit(run, id="Pendulum-v1", entry_point=f"{EVIL}:Env", vector_entry_point=None)
    with pytest.raises(UntrustedEnvSpec, match="Pendulum-v1 is registered with"):
        read_env_spec(run)
    assert read_env_spec(run, trust=True).entry_point == f"{EVIL}:Env"
    _edit(run, id="evil/Thing-v0", entry_point=f"{EVIL}:Env")
    with pytest.raises(UntrustedEnvSpec, match="'evil/Thing-v0' is not registered") as info:
        load_agent(run)
    assert f"entry_point '{EVIL}:Env'" in str(info.value)
    assert EVIL not in sys.modules


def test_a_ctrlgym_id_with_another_ctrlgym_entry_point_is_refused(run):
    """Equal to the registered one, not just somewhere in ctrlgym."""
    quad = ENV_IDS["ctrlgym/Quadrotor-v0"]
    _edit(run, entry_point=quad)
    with pytest.raises(UntrustedEnvSpec, match=f"entry_point '{quad}'"):
        load_agent(run)


# --------------------------------------------------------------------------- moved


#: the entry points of the four envs before they moved into one folder per plant
OLD_ENTRY_POINTS = {
    "ctrlgym.envs.redundant_arm:RedundantArmEnv": ARM,
    "ctrlgym.envs.flexible_joint:FlexibleJointArmEnv": "ctrlgym/FlexibleJointArm-v0",
    "ctrlgym.envs.quadrotor:QuadrotorEnv": "ctrlgym/Quadrotor-v0",
    "ctrlgym.envs.hexarotor:HexarotorEnv": "ctrlgym/Hexarotor-v0",
}
OLD_VECTOR_ENTRY_POINTS = {
    "ctrlgym.envs.vector.redundant_arm:RedundantArmVectorEnv": ARM,
    "ctrlgym.envs.vector.flexible_joint:FlexibleJointArmVectorEnv": "ctrlgym/FlexibleJointArm-v0",
    "ctrlgym.envs.vector.quadrotor:QuadrotorVectorEnv": "ctrlgym/Quadrotor-v0",
    "ctrlgym.envs.vector.hexarotor:HexarotorVectorEnv": "ctrlgym/Hexarotor-v0",
}


def test_moved_entry_points_map_exactly_the_old_ones_to_the_registered_ones():
    assert MOVED_ENTRY_POINTS == {
        **{old: ENV_IDS[i] for old, i in OLD_ENTRY_POINTS.items()},
        **{old: VECTOR_ENTRY_POINTS[i] for old, i in OLD_VECTOR_ENTRY_POINTS.items()},
    }
    for old in MOVED_ENTRY_POINTS:  # no module is left at an old path
        assert importlib.util.find_spec(old.partition(":")[0]) is None, old


def test_an_old_entry_point_is_accepted_and_builds_the_same_env(run):
    """The shipped agent's ``env_spec.json`` records the old entry points: they
    pass the check, ``read_env_spec`` returns the registered ones, and the env
    built from it is the one built from the present entry points, step for step."""
    old = json.loads((run / "env_spec.json").read_text())
    assert MOVED_ENTRY_POINTS[old["entry_point"]] == ENV_IDS[ARM]
    assert MOVED_ENTRY_POINTS[old["vector_entry_point"]] == VECTOR_ENTRY_POINTS[ARM]
    check_env_spec(gym.envs.registration.EnvSpec.from_json(json.dumps(old)))
    spec = read_env_spec(run)
    assert (spec.entry_point, spec.vector_entry_point) == (ENV_IDS[ARM], VECTOR_ENTRY_POINTS[ARM])
    _edit(run, entry_point=ENV_IDS[ARM], vector_entry_point=VECTOR_ENTRY_POINTS[ARM])
    assert read_env_spec(run) == spec
    moved, new = gym.make(spec), gym.make(read_env_spec(run))
    assert type(moved.unwrapped) is type(new.unwrapped) is ctrlgym.envs.RedundantArmEnv
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(moved.reset(seed=5)[0], new.reset(seed=5)[0])
    for _ in range(20):
        a = rng.uniform(-1.0, 1.0, moved.action_space.shape)
        for x, y in zip(moved.step(a), new.step(a)):
            if isinstance(x, dict):
                assert x.keys() == y.keys()
                for k in x:
                    np.testing.assert_array_equal(x[k], y[k], err_msg=k)
            else:
                np.testing.assert_array_equal(x, y)
    # and the trusted path maps them too (the old modules no longer exist)
    (run / "env_spec.json").write_text(json.dumps(old))
    assert read_env_spec(run, trust=True) == spec


def test_every_old_entry_point_is_accepted_for_its_own_env_only():
    """An old entry point stands for its own env id's present one, not any
    ctrlgym env's: on another id it is refused like any foreign one."""
    shipped = gym.envs.registration.EnvSpec.from_json((AGENT / "env_spec.json").read_text())
    owners = {**OLD_ENTRY_POINTS, **OLD_VECTOR_ENTRY_POINTS}
    for env_id in ENV_IDS:
        own = {"entry_point": ENV_IDS[env_id], "vector_entry_point": VECTOR_ENTRY_POINTS[env_id]}
        for old, owner in owners.items():
            field = "vector_entry_point" if old in OLD_VECTOR_ENTRY_POINTS else "entry_point"
            spec = dataclasses.replace(shipped, id=env_id, kwargs={}, **{**own, field: old})
            if owner == env_id:
                check_env_spec(spec)
            else:
                with pytest.raises(UntrustedEnvSpec) as info:
                    check_env_spec(spec)
                assert [f for f, *_ in info.value.refused] == [field]
                assert f"{field} '{old}'" in str(info.value)


@pytest.mark.parametrize(
    "field, entry",
    [
        ("entry_point", "ctrlgym.envs.pendulum:PendulumEnv"),
        ("entry_point", "ctrlgym.envs.redundant_arm:Other"),
        ("vector_entry_point", "ctrlgym.envs.vector.base:BatchedEnv"),
        ("vector_entry_point", "ctrlgym.envs.vector.redundant_arm:Other"),
    ],
)
def test_an_unknown_entry_point_is_still_refused(run, field, entry):
    """Not in the table (nor the registered one): refused before any import."""
    assert entry not in MOVED_ENTRY_POINTS
    _edit(run, **{field: entry})
    with pytest.raises(UntrustedEnvSpec, match=f"{field} '{entry}'"):
        read_env_spec(run)
    with pytest.raises(UntrustedEnvSpec, match=f"{field} '{entry}'"):
        load_agent(run)


def test_a_run_without_env_spec_json_needs_a_registered_ctrlgym_env_id(run, evil):
    """The ``config.yaml`` fallback: ``gym.make("module:ID")`` would import
    the module, so the record's ``env_id`` is checked the same way."""
    (run / "env_spec.json").unlink()
    cfg = run / "config.yaml"
    cfg.write_text(cfg.read_text().replace(f"env_id: {ARM}", f"env_id: {EVIL}:Evil-v0"))
    with pytest.raises(UntrustedEnvSpec, match=f"env_id '{EVIL}:Evil-v0'") as info:
        load_agent(run)
    assert str(run / "config.yaml") in str(info.value)
    assert EVIL not in sys.modules and not (evil / "imported").exists()


# --------------------------------------------------------------------------- trusted


def test_trust_true_uses_a_foreign_entry_point(run, loaded):
    CALLS.clear()
    entry = f"{__name__}:make_arm"
    _edit(run, entry_point=entry, vector_entry_point=None)
    with pytest.raises(UntrustedEnvSpec, match=entry):
        load_agent(run)
    assert CALLS == []
    agent = load_agent(run, trust=True)
    assert CALLS == [{}]  # built by it, with the spec's keywords (none)
    assert agent.env.spec.entry_point == entry
    np.testing.assert_array_equal(_actions(agent, agent.env), _actions(loaded, gym.make(ARM)))


def test_a_genuine_run_dir_loads_by_default_and_acts_exactly_as_the_shipped_agent(run, loaded):
    agent = load_agent(run)  # built from its own env_spec.json
    assert agent.env.spec.id == ARM
    np.testing.assert_array_equal(_actions(agent, agent.env), _actions(loaded, gym.make(ARM)))


def test_every_shipped_and_every_freshly_written_env_spec_passes_the_check():
    assert TRUSTED_WRAPPERS == tuple(
        f"{cls.__module__}:{cls.__name__}" for cls in (LearnerAction, LearnerFeatures)
    )
    assert AGENTS
    for agent_dir in AGENTS:
        assert read_env_spec(agent_dir) is not None  # checked, not refused
    features = {"action_history": 2, "error_integral": True, "privileged": True}
    for env_id in ctrlgym.ENV_IDS:
        for residual in (None, "default"):
            name = None if residual is None else _default_controller(env_id)
            spec = train_env_spec(env_id, {}, name, 0.2, {}, features=features)
            check_env_spec(gym.envs.registration.EnvSpec.from_json(spec.to_json()))


def _default_controller(env_id: str) -> str:
    from ctrlgym import controllers

    return controllers.default_name(env_id)


def test_eval_with_a_given_env_never_reads_env_spec_json(run, tmp_path, loaded):
    """``train.py eval --policy sb3:DIR`` (``make_policy`` with the eval env)
    builds no env from the run, so it needs no trust."""
    marker = tmp_path / "pwned"
    _edit(run, entry_point="os:system", kwargs={"command": f"touch {marker}"})
    env = gym.make(ARM)
    policy = make_policy(f"sb3:{run}", env)
    assert not marker.exists()
    np.testing.assert_array_equal(_actions(policy, env), _actions(loaded, gym.make(ARM)))

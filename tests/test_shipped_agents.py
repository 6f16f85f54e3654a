"""The trained agents shipped in ``results/agents`` (``train.py ship``): each
fits in 1 MB, loads with ctrlgym's ``load_agent`` and with its learner's own
``load``, and reproduces the evaluation recorded when it was shipped.

The tolerance is float32's: the agents are float32 networks, and a return
summed over 500-1000 steps of a stable closed loop moves by a few parts in
1e6 when the last bits of an action do (another BLAS, another CPU); a
mis-loaded normalisation, feature or action map changes it by far more.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl.rundir import read_record
from ctrlgym.baselines.rl.ship import MAX_BYTES, RECORD, evaluate_shipped, shipped_agents

RESULTS = Path(__file__).resolve().parents[1] / "results"
AGENTS = shipped_agents(RESULTS)
#: relative tolerance of a reproduced return (float32 networks, see the module docstring)
RTOL = 1e-5


def _needs_backend(agent_dir: Path) -> None:
    algo = read_record(agent_dir)["algo"]
    if C.backend(algo) == "sbx":
        pytest.importorskip("sbx")


def test_agents_are_shipped():
    assert AGENTS, f"no shipped agent under {RESULTS / 'agents'}"


@pytest.mark.parametrize("agent_dir", AGENTS, ids=[p.name for p in AGENTS])
def test_a_shipped_agent_fits_in_one_megabyte(agent_dir):
    size = sum(f.stat().st_size for f in agent_dir.iterdir())
    assert size <= MAX_BYTES, f"{agent_dir.name}: {size:,} bytes"


@pytest.mark.slow
@pytest.mark.parametrize("agent_dir", AGENTS, ids=[p.name for p in AGENTS])
def test_a_shipped_agent_reproduces_its_recorded_evaluation(agent_dir):
    _needs_backend(agent_dir)
    recorded = json.loads((agent_dir / RECORD).read_text())
    rows = recorded["episodes"]
    now = evaluate_shipped(agent_dir, len(rows), rows[0]["seed"])
    for a, b in zip(now["episodes"], rows):
        assert a["seed"] == b["seed"]
        assert a["return"] == pytest.approx(b["return"], rel=RTOL), a["seed"]
        assert a["success"] == b["success"], a["seed"]


@pytest.mark.slow
def test_a_shipped_agent_acts_the_same_through_its_learners_own_loader():
    """SB3's (SBX's) own ``load`` + ``VecNormalize.load`` on
    ``gym.make(read_env_spec(dir))`` (``EnvSpec.from_json`` of env_spec.json,
    checked, with the entry points recorded before the envs moved into one
    folder per plant mapped to the present ones): the first plain shipped
    agent's first recorded episode, on its training env (the env_spec's keywords)
    but reset like the evaluation; the actions match load_agent's bit for
    bit."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from ctrlgym.baselines.rl.agent import load_agent, read_env_spec

    plain = [p for p in AGENTS if not read_record(p).get("residual")]
    if not plain:
        pytest.skip("no plain (non-residual) agent shipped")
    agent_dir = plain[0]
    _needs_backend(agent_dir)
    record = read_record(agent_dir)
    spec = read_env_spec(agent_dir)
    venv = DummyVecEnv([lambda: gym.make(spec)])
    if (agent_dir / "vecnormalize.pkl").exists():
        venv = VecNormalize.load(str(agent_dir / "vecnormalize.pkl"), venv)
        venv.training, venv.norm_reward = False, False
    model = C.algo_class(record["algo"]).load(agent_dir / "model.zip")
    agent = load_agent(agent_dir)
    venv.seed(1000)
    x = venv.reset()
    obs, _ = agent.env.reset(seed=1000)
    amap = venv.get_attr("map")[0]
    state = None
    for _ in range(200):
        a, _ = model.predict(x, deterministic=True)
        u, state = agent.predict(obs, state)
        np.testing.assert_array_equal(u, np.clip(amap(obs, a[0])[0], amap.low, amap.high))
        x, _, done, _ = venv.step(a)
        obs, _, term, trunc, _ = agent.env.step(u)
        if done[0] or term or trunc:
            break


def test_ship_refuses_a_bad_name_a_run_without_a_model_and_an_oversized_agent(
    tmp_path, monkeypatch
):
    from stable_baselines3 import PPO

    from ctrlgym.baselines.rl import ship as S

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("env_id: Pendulum-v1\nalgo: ppo\nseed: 0\n")
    with pytest.raises(C.ConfigError, match="'Best Agent'"):
        S.ship(run, "Best Agent", results=tmp_path)
    with pytest.raises(C.ConfigError, match="no model.zip"):
        S.ship(run, "quad", results=tmp_path)
    PPO("MlpPolicy", "Pendulum-v1", n_steps=64, device="cpu").save(run / "model.zip")
    monkeypatch.setattr(S, "MAX_BYTES", 10_000)
    with pytest.raises(C.ConfigError, match="more than the 10,000"):
        S.ship(run, "quad", results=tmp_path)
    assert list((tmp_path / "agents").iterdir()) == []  # nothing half-shipped

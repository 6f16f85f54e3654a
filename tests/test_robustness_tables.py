"""The committed mass-robustness result of the quadrotor's yaw-last agents
(``results/reports/quad-yaw-last``): its table is what its episodes say,
the agent picked on validation alone is the one shipped, and that agent
meets the mass target on the stored episodes."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

REPORT = Path(__file__).resolve().parents[1] / "results" / "reports" / "quad-yaw-last"
MASS = REPORT / "robustness-mass"


def _module(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _table_module():
    return _module("quad_yaw_last_table", REPORT / "table.py")


@pytest.mark.parametrize(
    "folder", ["robustness-mass", "robustness-axes", "residual-mass", "delay-probe"]
)
def test_the_committed_table_is_the_stored_episodes(folder):
    """table.md is table.py's output on robustness.json, line for line."""
    result = json.loads((REPORT / folder / "robustness.json").read_text())
    assert _table_module().table(result) == (REPORT / folder / "table.md").read_text()


def test_the_validation_pick_is_the_shipped_agent_and_meets_the_mass_target():
    """The randomised runs' pick by their own validation (success on
    episodes 5000-5019 of randomised plants, then return; no test episode
    read) is YR0, the shipped agent's run; on the test episodes 1000-1019
    it succeeds in >= 95 % at every mass x0.7-1.3 with a median final
    error <= 2 cm (the issue's target)."""
    # the ranking of the best-of-restarts picks (quad-restarts/pick.py), over these five runs
    best = _module("pick", REPORT.parent / "quad-restarts" / "pick.py").best
    selected = {}
    for run in sorted((REPORT / "seeds").glob("YR*")):
        sel = yaml.safe_load((run / "config.yaml").read_text())["selected"]
        assert sel["validation_seed"] == 5000 and sel["select_on"] == "success"
        record = best(run)
        selected[run.name] = (record["success"], record["mean_return"])
    assert len(selected) == 5
    pick = max(selected, key=selected.get)
    assert pick == "YR0"
    shipped = REPORT.parents[1] / "agents" / "quadrotor-sbx-tqc-yaw-last-randomized"
    shipped_cfg = yaml.safe_load((shipped / "config.yaml").read_text())
    picked_cfg = yaml.safe_load((REPORT / "seeds" / pick / "config.yaml").read_text())
    assert (shipped_cfg["seed"], shipped_cfg["selected"]) == (
        picked_cfg["seed"],
        picked_cfg["selected"],
    )
    result = json.loads((MASS / "robustness.json").read_text())
    assert result["seed"] == 1000 and result["episodes"] == 20
    points = result["sweeps"][0]["points"]
    assert [round(pt["value"], 6) for pt in points] == [0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3]
    for pt in points:
        eps = pt["episodes"]["sb3:runs/q32p/YR0"]
        assert len(eps) == 20
        assert np.mean([e["success"] for e in eps]) >= 0.95, pt["value"]
        assert np.median([e["final_pos_error"] for e in eps]) <= 0.02, pt["value"]

"""The quadrotor's best-of-four-restarts report (results/reports/quad-restarts)
rests on its committed validation records: picking again from them gives
the five runs the report evaluated, and no evaluation episode took part in
the pick."""

import importlib.util
import json

from conftest import REPO

DIR = REPO / "results" / "reports" / "quad-restarts"


def _pick_module():
    spec = importlib.util.spec_from_file_location("pick", DIR / "pick.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_reported_runs_are_the_pick_of_the_committed_validation_records():
    picks = _pick_module().picks(DIR / "seeds")
    report = json.loads((DIR / "report.json").read_text())
    (task,) = report["tasks"].values()
    reported = sorted(int(k.rsplit("seed", 1)[1]) for k in task["returns"] if k.startswith("sb3:"))
    assert sorted(seed for seed, _ in picks) == reported == [4, 10, 13, 16, 17]
    for run, (seed, scores) in enumerate(picks):
        assert set(scores) == {run, run + 5, run + 10, run + 15}
        record = json.loads((DIR / "seeds" / f"seed{seed}" / "best.json").read_text())
        # ranked on validation episodes 5000-5019 only, by success then return
        assert record["select_on"] == "success" and len(record["best"]["successes"]) == 20
        assert scores[seed] == max(scores.values())

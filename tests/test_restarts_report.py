"""The quadrotor's best-of-restarts reports (results/reports/quad-restarts:
four restarts per run; results/reports/quad-position-weight: two) rest on
their committed validation records: picking again from them gives the five
runs each report evaluated, and no evaluation episode took part in the
pick."""

import importlib.util
import json

import pytest
from conftest import REPO

REPORTS = REPO / "results" / "reports"
PICK = REPORTS / "quad-restarts" / "pick.py"


def _pick_module():
    spec = importlib.util.spec_from_file_location("pick", PICK)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(
    "report, restarts, prefix, expected",
    [
        ("quad-restarts", 4, "seed", [4, 10, 13, 16, 17]),
        ("quad-position-weight", 2, "D", [0, 3, 4, 6, 7]),
    ],
)
def test_the_reported_runs_are_the_pick_of_the_committed_validation_records(
    report, restarts, prefix, expected
):
    folder = REPORTS / report
    picks = _pick_module().picks(folder / "seeds", restarts, prefix)
    (task,) = json.loads((folder / "report.json").read_text())["tasks"].values()
    reported = sorted(
        int(k.rsplit("/", 1)[1].removeprefix(prefix))
        for k in task["returns"]
        if k.startswith("sb3:")
    )
    assert sorted(seed for seed, _ in picks) == reported == expected
    for run, (seed, scores) in enumerate(picks):
        assert set(scores) == set(range(run, run + 5 * restarts, 5))
        record = json.loads((folder / "seeds" / f"{prefix}{seed}" / "best.json").read_text())
        # ranked on validation episodes 5000-5019 only, by success then return
        assert record["select_on"] == "success" and len(record["best"]["successes"]) == 20
        assert scores[seed] == max(scores.values())

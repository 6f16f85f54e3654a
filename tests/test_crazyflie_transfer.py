"""``train.py reproduce crazyflie-transfer``: the Crazyflie hover flown by the
same policy in ctrlgym and in RotorPy (its aerodynamics on), from the same
start, on a short horizon."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from ctrlgym.baselines.cli import main  # noqa: E402
from ctrlgym.baselines.experiments import crazyflie_transfer as T  # noqa: E402
from ctrlgym.baselines.experiments.crazyflie import rotorpy_state  # noqa: E402

AGENT = Path(__file__).resolve().parents[1] / "results" / "agents" / "quadrotor-sbx-tqc"


def test_rotorpy_starts_where_ctrlgym_starts_with_the_rotors_at_hover():
    env = T.make_env(1.0)
    T.start(env, 1003)
    s = rotorpy_state(env)
    d = env.data
    np.testing.assert_array_equal(s["x"], d.qpos[:3])
    np.testing.assert_array_equal(s["w"], d.qvel[3:6])
    assert np.linalg.norm(s["v"]) > 0.1 and abs(s["q"][3]) < 1.0  # a moving, tilted start
    np.testing.assert_allclose(d.actuator_force, env.hover_thrust, rtol=1e-12)


@pytest.mark.slow
def test_se3_flies_the_same_in_both_simulators_and_the_drag_acts():
    """se3 from one tilted, moving start for 1.5 s. Without RotorPy's
    aerodynamics the two simulators differ only in the motor model (RotorPy
    lags the rotor speed w, ctrlgym the thrust f = k w^2; their thrust rates
    differ by a factor 1 - (w_c - w) / (w_c + w), about 1 - df / (4 f)): the
    RMS errors agree to 3 % (1.4 % measured). With the aerodynamics on, the
    rotor drag changes RotorPy's flight by more than its integration
    tolerance and, at these speeds (< 1 m/s), by less than 3 %."""
    ours = T.fly_ctrlgym("se3", 1000, 1.5)
    dry = T.fly_rotorpy("se3", 1000, 1.5, aero=False)
    wet = T.fly_rotorpy("se3", 1000, 1.5, aero=True)
    for e in (ours, dry, wet):
        assert not e["crashed"]
    assert ours["rms_pos_error"] == pytest.approx(dry["rms_pos_error"], rel=0.03)
    change = abs(wet["rms_pos_error"] / dry["rms_pos_error"] - 1)
    assert 1e-4 < change < 0.03, change


@pytest.mark.slow
def test_the_command_tables_every_policy_and_an_agent_in_both_simulators(tmp_path, capsys):
    """One start, 0.5 s: the analytic policies, RotorPy's SE3Control and a
    shipped agent (trained on Lee's vehicle, not the Crazyflie: what matters
    here is that its features and action map run in both loops)."""
    out = tmp_path / "cf"
    summary = T.reproduce(out, agents=[AGENT], seconds=0.5, seeds=[1000])
    rows = {(r["policy"], r["simulator"]) for r in summary["rows"]}
    names = list(T.POLICIES) + [str(AGENT)]
    assert rows == {(p, s) for p in names for s in ("ctrlgym", "rotorpy-aero")}
    saved = json.loads((out / "crazyflie_transfer.json").read_text())
    assert saved["seeds"] == [1000] and len(saved["rows"]) == 2 * len(names)
    text = T.format_summary(summary)
    assert "| se3 | rotorpy-aero |" in text and "median RMS error" in text
    assert main(["reproduce", "crazyflie-transfer", "--agent", str(tmp_path / "nope")]) == 2
    assert "--agent: no run directory" in capsys.readouterr().err
    assert main(["reproduce", "quad", "--agent", str(AGENT)]) == 2
    assert "--agent is for crazyflie-transfer" in capsys.readouterr().err
    assert main(["reproduce", "quad", "--group", "g", str(AGENT)]) == 2
    assert "--group is for crazyflie-transfer" in capsys.readouterr().err
    assert main(["reproduce", "crazyflie-transfer", "--group", "g"]) == 2
    assert "--group needs a NAME and at least one DIR" in capsys.readouterr().err
    assert main(["reproduce", "crazyflie-transfer", "--group", "g", str(tmp_path / "no")]) == 2
    assert "--group g: no run directory" in capsys.readouterr().err
    assert main(["reproduce", "crazyflie-transfer", "--group", "se3", str(AGENT)]) == 2
    assert "--group 'se3': the name is one of the table's policies" in capsys.readouterr().err
    assert main(["reproduce", "crazyflie-transfer", "--jobs", "0"]) == 2
    assert "--jobs must be an integer in [1, 64], got 0" in capsys.readouterr().err
    assert main(["reproduce", "crazyflie-transfer", "--jobs", "100000"]) == 2
    assert "--jobs must be an integer in [1, 64], got 100000" in capsys.readouterr().err


def test_a_group_pools_its_members_episodes_with_an_interval(monkeypatch):
    """Synthetic flights whose aggregates are known: member a succeeds on 3 of
    4 starts, member b on none; the pooled rate is the mean 3/8 (the IQM of
    the pooled 0/1 would be 1/4), each member's own rate is kept, and the
    stratified interval brackets the pooled rate."""
    wins = {"a": [1, 1, 1, 0], "b": [0, 0, 0, 0], "se3": [1, 1, 1, 1]}

    def fake_fly(name, simulator, seeds, seconds, aero=True):
        return [
            {
                "final_pos_error": 0.01 * (2 - w),
                "rms_pos_error": 0.1,
                "success": bool(w),
                "crashed": False,
            }
            for w in wins[name]
        ]

    monkeypatch.setattr(T, "fly", fake_fly)
    lines = []
    rows = T.transfer(("se3",), seeds=range(4), groups={"g": ["a", "b"]}, progress=lines.append)
    assert len(lines) == 6 and lines[2].startswith("flown a in ctrlgym: 3/4 succeeded (3/6,")
    assert [(r["policy"], r["simulator"]) for r in rows] == [
        ("se3", "ctrlgym"),
        ("se3", "rotorpy-aero"),
        ("g", "ctrlgym"),
        ("g", "rotorpy-aero"),
    ]
    g = rows[2]
    assert g["success"] == 0.375 and g["member_success"] == [0.75, 0.0]
    assert len(g["episodes"]) == 8 and g["median_final_pos_error"] == pytest.approx(0.02)
    lo, mid, hi = g["success_interval"]
    assert mid == 0.375 and 0.0 <= lo < 0.375 < hi <= 1.0
    assert "interval" not in rows[0] and "success_interval" not in rows[0]
    text = T.format_summary({"seconds": 1.0, "seeds": [0, 1, 2, 3], "rows": rows, "elapsed": 0})
    assert "| g | ctrlgym | 38 % [" in text and "(per seed 75/0)" in text
    with pytest.raises(ValueError, match="'se3' is named like a policy"):
        T.transfer(("se3",), seeds=range(4), groups={"se3": ["a"]})


@pytest.mark.slow
def test_two_jobs_fly_the_same_episodes_as_one(tmp_path):
    """The flights in two spawned processes give the same numbers, bit for
    bit: each start comes from its seed, not from the process."""
    one = T.transfer(("se3",), seeds=[1001], seconds=0.3, groups={"g": [str(AGENT)]}, jobs=1)
    two = T.transfer(("se3",), seeds=[1001], seconds=0.3, groups={"g": [str(AGENT)]}, jobs=2)
    assert json.dumps(one) == json.dumps(two)

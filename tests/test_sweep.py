"""Sweeps, hyperparameter search and the statistics report (train.py sweep,
tune, report).

Fast tier: the pure parts (seed ranges, trial names and states, the
planning checks, rliable's aggregates on synthetic scores whose IQM and
intervals are known, probabilities of improvement, normalisation, the
learning-curve steps of lockstep monitors, the table entries of sampled
hyperparameters, the one-line errors without the optional extra). Slow
tier: small sweeps on local Ray through the command line (a killed sweep
resumed, a failing trial not stopping the others, then a report on it) and
a 2-trial search that writes a table the package loads.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO, train_py
from conftest import TESTS as HERE
from conftest import subprocess_env as _env

from ctrlgym.baselines.commands.common import DEFAULT_ALGO
from ctrlgym.baselines.evaluation import report as R
from ctrlgym.baselines.rl import config as C
from ctrlgym.baselines.rl import hpo
from ctrlgym.baselines.rl import sweep as S
from ctrlgym.baselines.rl.rundir import write_record

ARM, FJR = "ctrlgym/RedundantArm-v0", "ctrlgym/FlexibleJointArm-v0"
PEND, BROKEN = "ctrlgym-test/Pendulum-v0", "ctrlgym-test/BrokenPendulum-v0"


# --------------------------------------------------------------------------- planning


def test_seed_ranges_parse_and_bad_ones_are_named():
    assert S.parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert S.parse_seeds("0,3,7") == [0, 3, 7]
    assert S.parse_seeds("2") == [2]
    assert S.parse_seeds("0-2,9,1") == [0, 1, 2, 9]  # duplicates once, in order
    for bad in ("4-0", "-1", "a-b", "", "1,,2"):
        with pytest.raises(S.SweepError, match="seeds"):
            S.parse_seeds(bad)


def test_seeds_past_numpys_range_or_too_many_are_refused_at_once_and_ranges_cost_linear_time():
    """A seed past 2**32 - 1 is named before any list is built (the
    de-duplication was quadratic: 0-99999999999 never ended, 0-20000 took
    8 s); more than MAX_SEEDS seeds are refused by their count."""
    for bad, match in (
        ("0-99999999999", "seed 99999999999 is outside [0, 4294967295]"),
        ("4294967296", "seed 4294967296 is outside"),
        ("3,0-4294967296", "seed 4294967296 is outside"),
        ("0-4294967295", "gives 4294967296 seeds; a sweep takes at most 100000"),
        ("0-60000,30000-100000", "gives 100001 seeds"),
    ):
        with pytest.raises(S.SweepError, match=re.escape(match)):
            S.parse_seeds(bad)
    assert len(S.parse_seeds("0-60000,30000-99999")) == S.MAX_SEEDS  # overlaps count once
    seeds = S.parse_seeds("5-20004,0-9,20004")
    assert seeds[:3] == [5, 6, 7] and seeds[-5:] == [0, 1, 2, 3, 4] and len(seeds) == 20005
    assert S.parse_seeds("4294967295") == [4294967295]
    plan = S.plan([ARM], ["ppo"], S.parse_seeds("0-20000"), timesteps=1000)
    assert len(plan["trials"]) == 20001


def test_sweep_refuses_bad_seeds_before_any_work_and_defaults_to_ppo(tmp_path, monkeypatch, capsys):
    from ctrlgym.baselines import cli

    monkeypatch.chdir(tmp_path)
    plans = []

    def run_sweep(plan, sweep_dir, **kwargs):
        plans.append(plan)
        return {"done": len(plan["trials"]), "trials": plan["trials"]}

    monkeypatch.setattr(S, "run_sweep", run_sweep)
    assert cli.main(["sweep", "--env", ARM, "--seeds", "0-99999999999"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "error: --seeds '0-99999999999': seed 99999999999 is outside [0, 4294967295] "
        "(a seed of numpy's generator, which SB3 seeds)"
    ]
    assert plans == [] and not any(tmp_path.iterdir())
    # no --algo: train's default learner
    assert cli.main(["sweep", "--env", ARM, "--seeds", "0-2"]) == 0
    assert plans[0]["algos"] == [DEFAULT_ALGO] == ["ppo"] and len(plans[0]["trials"]) == 3
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    assert "default ppo, as train's" in " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize(
    "argv, message",
    [
        (["tune", "--seed", "4294967296"], "must be an integer in [0, 4294967295], got 4294967296"),
        (["report", ".", "--seed", "4294967296"], "must be an integer in [0, 4294967295]"),
        (
            ["report", ".", "--seed", "4294967295", "--episodes", "2"],
            "4294967295 with 2 episodes reaches seed 4294967296, past 4294967295",
        ),
    ],
)
def test_tune_and_report_refuse_seeds_past_numpys_range(
    argv, message, tmp_path, monkeypatch, capsys
):
    from ctrlgym.baselines import cli

    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --seed ") and message in err[0], err
    assert not any(tmp_path.iterdir())


def test_trial_names_are_plain_directory_names():
    assert S.trial_name(ARM, "ppo", 3, None) == "RedundantArm-v0__ppo__seed3"
    assert (
        S.trial_name(FJR, "sac", 0, "motor-pd")
        == "FlexibleJointArm-v0__sac-residual-motor-pd__seed0"
    )
    assert S.trial_name(PEND, "ppo", 1, None) == "ctrlgym-test-Pendulum-v0__ppo__seed1"


def test_plan_checks_every_input_before_any_work():
    p = S.plan([ARM, FJR], ["ppo", "sac"], [0, 1], timesteps=1000)
    assert len(p["trials"]) == 8 and {t["algo"] for t in p["trials"]} == {"ppo", "sac"}
    assert len({t["name"] for t in p["trials"]}) == 8
    with pytest.raises(ValueError, match="no/Such-v0"):
        S.plan(["no/Such-v0"], ["ppo"], [0])
    with pytest.raises(S.SweepError, match="'a2c'"):
        S.plan([ARM], ["a2c"], [0])
    with pytest.raises(S.SweepError, match="'se3'"):
        S.plan([ARM], ["ppo"], [0], residual="se3")
    with pytest.raises(ValueError, match="n_timesteps|--timesteps"):
        S.plan([ARM], ["ppo"], [0], timesteps=0)
    with pytest.raises(ValueError, match="bogus"):
        S.plan([ARM], ["ppo"], [0], overrides={"bogus": 1})
    with pytest.raises(S.SweepError, match="--env"):
        S.plan([], ["ppo"], [0])


def test_trial_state_reads_the_run_directory(tmp_path):
    d = tmp_path / "run"
    assert S.trial_state(d) == "new"
    d.mkdir()
    write_record(d, {"algo": "ppo", "env_id": ARM, "status": "running"})
    assert S.trial_state(d) == "stale"  # started, no checkpoint
    (d / "checkpoints").mkdir()
    (d / "checkpoints" / "latest.json").write_text("{}")
    assert S.trial_state(d) == "checkpointed"
    write_record(d, {"algo": "ppo", "env_id": ARM, "status": "trained"})
    (d / "model.zip").write_bytes(b"x")
    assert S.trial_state(d) == "trained"
    write_record(d, {"algo": "ppo", "env_id": ARM, "status": "done"})
    assert S.trial_state(d) == "done"
    (d / "config.yaml").write_text("{not yaml: [")
    assert S.trial_state(d) == "stale"


# --------------------------------------------------------------------------- statistics


def test_interval_estimates_on_scores_with_known_aggregates():
    # constant scores: the point and both ends of the interval are the value
    out = R.interval_estimates({"flat": np.full((5, 2), 0.7)}, reps=500)
    assert out["flat"]["iqm"] == pytest.approx([0.7, 0.7, 0.7], abs=1e-12)
    assert out["flat"]["mean"] == pytest.approx([0.7, 0.7, 0.7], abs=1e-12)
    # 100 runs 0.00 .. 0.99: the IQM is the mean of the middle 50 (0.25 .. 0.74)
    grid = (np.arange(100) / 100)[:, None]
    out = R.interval_estimates({"grid": grid}, reps=500)
    assert out["grid"]["iqm"][1] == pytest.approx(0.495, abs=1e-12)
    assert out["grid"]["mean"][1] == pytest.approx(0.495, abs=1e-12)
    # an outlier run: the IQM drops the outer quarters (two runs each side of
    # eight), the mean does not: IQM = mean(0.3, 0.4, 0.5, 0.6), mean = 12.8 / 8
    skew = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 10.0])[:, None]
    out = R.interval_estimates({"skew": skew}, reps=500)
    assert out["skew"]["iqm"][1] == pytest.approx(0.45, abs=1e-12)
    assert out["skew"]["mean"][1] == pytest.approx(1.6, abs=1e-12)
    # 400 runs of N(0.7, 0.1): the 95 % interval of the mean is 0.7 +- 1.96 * 0.1 / 20
    x = np.random.default_rng(0).normal(0.7, 0.1, (400, 1))
    lo, m, hi = R.interval_estimates({"n": x}, reps=4000)["n"]["mean"]
    half = 1.96 * 0.1 / math.sqrt(400)
    assert m == pytest.approx(float(x.mean()), abs=1e-12)
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.12)
    assert lo < 0.7 < hi
    # the same for the episodes' percentile bootstrap of the controllers
    lo, m, hi = R.episode_interval(x[:, 0], reps=4000)
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.12)


def test_probability_of_improvement_counts_beaten_seeds():
    ctrl = {"c": np.array([[0.9]])}
    agents = {"a": np.array([[0.5], [1.0], [0.95], [0.8]]), "tie": np.array([[0.9], [0.9]])}
    p = R.improvement_probabilities(ctrl, agents, reps=500)
    assert p[("c", "a")][1] == pytest.approx(0.5)  # beats 0.5 and 0.8 of four seeds
    assert p[("c", "tie")][1] == pytest.approx(0.5)  # ties count half
    lo, _, hi = p[("c", "a")]
    assert 0.0 <= lo <= 0.5 <= hi <= 1.0


def test_normalisation_maps_zero_and_the_best_controller_to_0_and_1():
    assert R.normalise([-100.0, -10.0, -55.0], -100.0, -10.0).tolist() == [0.0, 1.0, 0.5]
    with pytest.raises(R.ReportError, match="does not exceed"):
        R.normalise([1.0], -5.0, -5.0)


def _fake_run(tmp_path, task, agent, seed, score, n_envs=2, episodes=((10, -80.0), (10, -20.0))):
    d = tmp_path / f"{task}-{agent}-{seed}"
    (d / "monitor").mkdir(parents=True)
    for i in range(n_envs):
        rows = "".join(f"{r},{length},{k}\n" for k, (length, r) in enumerate(episodes))
        (d / "monitor" / f"{i}.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n' + rows)
    return {
        "dir": str(d),
        "env_id": task,
        "agent": agent,
        "seed": seed,
        "score": score,
        "steps": 40,
        "train_seconds": 1.5,
        "n_envs": n_envs,
        "success": 1.0,
        "mean_return": -20.0,
        "cost_ratio": score / 2,
    }


def _fake_task(runs, episodes=4):
    ctrl = {
        "best": {"mean_return": -10.0, "score_episodes": [1.0, 1.1, 0.9, 1.0]},
        "other": {"mean_return": -40.0, "score_episodes": [0.7, 0.6, 0.65, 0.65]},
    }
    return {
        "env_id": runs[0]["env_id"],
        "env_kwargs": {},
        "runs": runs,
        "episodes": episodes,
        "seed": 1000,
        "zero_return": -100.0,
        "best_controller": "best",
        "controllers": ctrl,
        "success": {"ctrl:best": 1.0, "ctrl:other": 0.5},
    }


def test_monitor_steps_of_lockstep_worlds(tmp_path):
    run = _fake_run(tmp_path, "T", "ppo", 0, 0.5, n_envs=3, episodes=((10, -1.0), (5, -2.0)))
    steps, returns = R.monitor_episodes(run)
    # each world's episodes end at 10 and 15 of its own steps: 30 and 45 env steps in all
    assert steps.tolist() == [30, 30, 30, 45, 45, 45]
    assert returns.tolist() == [-1.0, -1.0, -1.0, -2.0, -2.0, -2.0]


def _recorded_run(tmp_path, returns=(-1.0, -2.0)):
    """A finished run's files as train.py leaves them: model.zip, then
    eval/eval.json (agent, its env's default controller, zero)."""
    d = tmp_path / "run"
    (d / "eval").mkdir(parents=True)
    (d / "model.zip").write_bytes(b"")

    def entry(rs):
        return {"episodes": [{"return": r, "success": True} for r in rs], "mean": {}, "std": {}}

    policies = {
        "sb3:/trained/here": entry(returns),
        "ctrl:pd": entry((-0.5, -0.6)),
        "zero": entry((-9.0, -8.0)),
    }
    record = {
        "env_id": "E-v0",
        "env_kwargs": {},
        "episodes": 2,
        "seed": 1000,
        "policies": policies,
        "initial_obs_sha256": {s: ["h0", "h1"] for s in policies},
    }
    (d / "eval" / "eval.json").write_text(json.dumps(record))
    return {"dir": str(d), "env_id": "E-v0", "env_kwargs": {}}, record


def test_a_runs_own_evaluation_is_reused_only_on_the_same_episodes_of_an_unchanged_env(tmp_path):
    run, record = _recorded_run(tmp_path)
    rec = R.recorded_evaluation(run, 2, 1000)
    assert [e["return"] for e in rec["agent"]["episodes"]] == [-1.0, -2.0]
    assert sorted(rec["others"]) == ["ctrl:pd", "zero"]
    # other episodes, another env or its keywords: not the same evaluation
    assert R.recorded_evaluation(run, 3, 1000) is None
    assert R.recorded_evaluation(run, 2, 1001) is None
    assert R.recorded_evaluation({**run, "env_kwargs": {"w": 1.0}}, 2, 1000) is None
    now = {
        s: {**record["policies"][s], "initial_obs_sha256": ["h0", "h1"]}
        for s in ("ctrl:pd", "zero")
    }
    assert R.reusable(rec, now)
    # the env changed since the run: a recorded policy scores differently, or
    # starts elsewhere, or is not evaluated now
    changed = json.loads(json.dumps(now))
    changed["zero"]["episodes"][1]["return"] = -8.0 + 1e-12
    assert not R.reusable(rec, changed)
    moved = json.loads(json.dumps(now))
    moved["ctrl:pd"]["initial_obs_sha256"] = ["h0", "h2"]
    assert not R.reusable(rec, moved)
    assert not R.reusable(rec, {"zero": now["zero"]})
    # a model saved after its evaluation (a resumed run) is evaluated afresh
    later = Path(run["dir"]) / "eval" / "eval.json"
    os.utime(Path(run["dir"]) / "model.zip", (later.stat().st_mtime + 10,) * 2)
    assert R.recorded_evaluation(run, 2, 1000) is None


def test_summary_tables_and_figures_of_synthetic_tasks(tmp_path):
    a = [_fake_run(tmp_path, "A", "ppo", s, v) for s, v in enumerate([0.2, 0.4, 0.7])]
    a += [_fake_run(tmp_path, "A", "sac", s, v) for s, v in enumerate([0.9, 1.1])]
    b = [_fake_run(tmp_path, "B", "ppo", s, v) for s, v in enumerate([0.5, 0.7])]
    summary = R.summarise({"A": _fake_task(a), "B": _fake_task(b)}, reps=100)
    pa = summary["per_task"]["A"]
    assert pa["agents"]["ppo"]["mean"][1] == pytest.approx(1.3 / 3)
    assert pa["agents"]["ppo"]["runs"] == 3 and pa["agents"]["sac"]["runs"] == 2
    assert pa["controllers"]["best"]["score"][1] == pytest.approx(1.0)
    assert pa["cost_ratio"]["ppo"]["iqm"][1] == pytest.approx(0.65 / 3)  # 3 runs: nothing trimmed
    # P(best > ppo): beats all three seeds; P(other (0.65) > ppo): 0.2 and 0.4 of three
    probs = summary["p_controller_beats_agent"]["A"]
    assert probs["best > ppo"][1] == pytest.approx(1.0)
    assert probs["other > ppo"][1] == pytest.approx(2 / 3)
    # across tasks: only ppo trained on both, truncated to its 2 seeds of B
    across = summary["across_tasks"]
    assert list(across["agents"]) == ["ppo"] and across["seeds_used"] == {"ppo": 2}
    assert across["agents"]["ppo"]["mean"][1] == pytest.approx(np.mean([0.2, 0.4, 0.5, 0.7]))
    files = R.write_report(summary, tmp_path / "out")
    md = (tmp_path / "out" / "report.md").read_text()
    assert (
        "| ppo | 3 |" in md
        and "cost ratio" in md
        and "### Across tasks" in md
        and "best > ppo" in md
    )
    # the overview: per task the agent of the highest score IQM (A: sac, B: ppo)
    assert "| A | sac | 2 |" in md and "| B | ppo | 2 |" in md
    back = json.loads((tmp_path / "out" / "report.json").read_text())
    assert back["per_task"]["A"]["agents"]["sac"]["mean"][1] == pytest.approx(1.0)
    for name in ("intervals.png", "profiles.png", "learning_curves.png"):
        assert str(tmp_path / "out" / name) in files
        assert (tmp_path / "out" / name).stat().st_size > 10_000


def test_the_performance_profile_is_rliables_with_a_seeded_band():
    """The profile's fraction of runs above tau is rliable's, exactly; its
    band is a percentile bootstrap over the same 7 runs, so with 2000
    resamples each end lies within one run (1/7) of rliable's, and a seed
    gives the same band twice."""
    library, _ = R.require_rliable()
    v = np.array([0.1, 0.35, 0.4, 0.8, 0.9, 0.95, 1.2])
    tau = np.linspace(-0.5, 1.5, 81)
    lo, frac, hi = R.performance_profile(v, tau)
    dist, cis = library.create_performance_profile({"a": v[:, None]}, tau, reps=2000)
    np.testing.assert_array_equal(frac, dist["a"])
    assert np.abs(lo - cis["a"][0]).max() <= 1 / 7 + 1e-12
    assert np.abs(hi - cis["a"][1]).max() <= 1 / 7 + 1e-12
    assert (lo <= frac).all() and (frac <= hi).all() and (hi - lo).max() > 0.2
    np.testing.assert_array_equal(R.performance_profile(v, tau)[0], lo)


def test_success_per_seed_and_the_median_final_error_are_reported(tmp_path):
    """Success is a per-seed fraction aggregated like the scores (IQM with
    its bootstrap interval; with 4 seeds the IQM is the mean of the middle
    two), and the final error is the median over every episode of every seed."""
    runs = [_fake_run(tmp_path, "Q", "tqc", s, 0.5) for s in range(4)]
    for r, succ in zip(runs, [0.0, 0.5, 1.0, 0.75]):
        r["success"] = succ
    task = _fake_task(runs)
    task["final_error_metric"] = "final_pos_error"
    task["final_errors"] = {f"sb3:{r['dir']}": [0.01 * (s + 1), 0.5] for s, r in enumerate(runs)}
    task["final_errors"] |= {"ctrl:best": [0.001, 0.002, 0.003, 0.004], "ctrl:other": [1.0] * 4}
    pt = R.summarise({"Q": task}, reps=100)["per_task"]["Q"]
    assert pt["success_per_seed"]["tqc"] == [0.0, 0.5, 1.0, 0.75]
    lo, iqm, hi = pt["success"]["tqc"]["iqm"]
    assert iqm == pytest.approx((0.5 + 0.75) / 2) and lo <= iqm <= hi
    # 8 values 0.01, 0.02, 0.03, 0.04, 0.5 x 4: the median is (0.04 + 0.5) / 2
    assert pt["final_error"]["agents"]["tqc"] == pytest.approx(0.27)
    assert pt["final_error"]["controllers"]["best"] == pytest.approx(0.0025)
    R.write_report(R.summarise({"Q": task}, reps=100), tmp_path / "out")
    md = (tmp_path / "out" / "report.md").read_text()
    assert "| median final_pos_error |" in md
    assert "| 0 / 50 / 100 / 75 % | 27 cm |" in md
    assert "### All tasks" not in md  # one task: its table is the overview


def test_a_report_skips_runs_with_a_damaged_model_and_a_failed_one_leaves_no_folder(
    tmp_path, recwarn, capsys
):
    """Three finished runs of one task: one intact (its monitors emptied: no
    finished training episode), one with a truncated model.zip (refused
    before any evaluation), one whose model.zip holds garbage for the model
    (fails when its agent is evaluated). The report is made of the intact
    one, each other skipped with a note saying why; the learning-curve
    figure, which would be empty, is left out with a note (no matplotlib
    warning). With nothing left to report: one error, no empty folder."""
    import zipfile

    import pendulum_plugin  # noqa: F401  (registers PEND and its policies)

    from ctrlgym.baselines import cli
    from ctrlgym.baselines.rl import train as T

    sweep = tmp_path / "sweep"
    good = sweep / "good"
    overrides = {
        "n_timesteps": 128,
        "n_envs": 1,
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
        "policy_kwargs.net_arch": [8],
        "env_kwargs.episode_seconds": 0.1,
        "eval_episodes": 1,
        "eval_env_kwargs": {"episode_seconds": 0.1},
    }
    T.train(  # trained, not evaluated: the report takes it
        PEND,
        "ppo",
        run_dir=good,
        overrides=overrides,
        progress=False,
        evaluate_at_end=False,
        log=lambda m: None,
    )
    truncated, hollow = sweep / "truncated", sweep / "hollow"
    shutil.copytree(good, truncated)
    data = (truncated / "model.zip").read_bytes()
    (truncated / "model.zip").write_bytes(data[: len(data) // 2])
    shutil.copytree(good, hollow)
    with zipfile.ZipFile(hollow / "model.zip", "w") as z:
        z.writestr("data", "not the model's JSON")
    for f in (good / "monitor").glob("*.monitor.csv"):
        f.write_text("".join(f.read_text().splitlines(keepends=True)[:2]))  # the headers

    summary = R.report([sweep], episodes=1, reps=100)
    notes = summary["notes"]
    assert (
        f"{truncated}: unreadable model.zip (no 'data' member: not a saved model, or "
        in "".join(notes)
    )
    assert any(n.startswith(f"{hollow}: its agent could not be evaluated (") for n in notes)
    assert any(
        n.startswith("learning_curves.png not written: no run has a finished") for n in notes
    )
    (task,) = summary["tasks"].values()
    assert [r["dir"] for r in task["runs"]] == [str(good)]
    assert sorted(p.name for p in (sweep / "report").iterdir()) == [
        "intervals.png",
        "profiles.png",
        "report.json",
        "report.md",
    ]
    assert not [w for w in recwarn if "No artists" in str(w.message)]

    bad = tmp_path / "bad"
    bad.mkdir()
    for d in (truncated, hollow):
        shutil.move(d, bad / d.name)
    with pytest.raises(R.ReportError, match="no agent could be evaluated: .*hollow"):
        R.report([bad], episodes=1, reps=100)
    assert not (bad / "report").exists()
    out = tmp_path / "made" / "for" / "it"
    argv = ["report", str(bad), "--episodes", "1", "--reps", "100", "--out", str(out)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: no agent could be evaluated: ") and "hollow" in err[-1]
    assert not (tmp_path / "made").exists()


# --------------------------------------------------------------------------- tune's tables


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_sampled_hyperparameters_make_a_table_entry_the_package_loads(algo, tmp_path):
    import optuna

    n_actions, n_envs, n_steps = hpo._problem(ARM, algo)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    for _ in range(5):
        trial = study.ask()
        hpo.ZooSpace(algo, n_actions, n_envs)(trial)
        params = trial.params
        over = hpo.sample_overrides(algo, params, n_actions, n_envs, n_steps)
        cfg = C.resolve(algo, ARM, over)  # a configuration train() accepts
        if algo == "ppo":
            assert (cfg["n_steps"] * cfg["n_envs"]) % cfg["batch_size"] == 0
        entry = hpo.table_entry(algo, ARM, over, 5000)
        path = tmp_path / f"{algo}.yml"
        default = C.load_table(algo)["default"]
        path.write_text(yaml.safe_dump({"default": default, ARM: entry}, sort_keys=False))
        table = C.load_table(algo, path)
        back = C.resolve(algo, ARM, table=table)
        assert back["n_timesteps"] == 5000
        assert back["policy_kwargs"] == over["policy_kwargs"]
        for k, v in over.items():
            if k != "policy_kwargs":
                assert back[k] == pytest.approx(v) if isinstance(v, float) else back[k] == v


def test_the_zoo_mapping_form_reads_back():
    d = {"net_arch": {"pi": [64, 64], "vf": [64]}, "activation_fn": "relu"}
    text = hpo.python_mapping(d)
    assert text == "dict(net_arch=dict(pi=[64, 64], vf=[64]), activation_fn=nn.ReLU)"
    assert C._parse_python_mapping("policy_kwargs", text) == d


# --------------------------------------------------------------------------- without the extra

BLOCK = """
import importlib.abc, sys
class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {names!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, _Block())
"""


@pytest.mark.parametrize(
    "args, blocked",
    [
        (["sweep", "--env", ARM, "--algo", "ppo"], ["ray"]),
        (["tune", "--env", ARM, "--algo", "ppo", "--trials", "2"], ["ray"]),
        (["report", "runs"], ["rliable"]),
    ],
)
@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_without_the_extra_the_commands_say_how_to_install_it(args, blocked, tmp_path):
    (tmp_path / "sitecustomize.py").write_text(BLOCK.format(names=set(blocked)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(HERE)]))
    r = train_py(*args, cwd=tmp_path, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install -e ".[sweep]"' in lines[0], r.stderr


# --------------------------------------------------------------------------- on Ray


def _status(sweep_dir):
    return json.loads((sweep_dir / "status.json").read_text())


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray instance at a time (conftest.py)
def test_a_killed_sweep_resumes_only_what_did_not_finish_and_a_failing_trial_stops_nothing(
    tmp_path,
):
    sweep = tmp_path / "runs" / "sweeps" / "small"
    args = [
        "sweep",
        "--gym-packages",
        "pendulum_plugin",
        "broken_plugin",
        "--env",
        PEND,
        "--env",
        BROKEN,
        "--algo",
        "ppo",
        "--seeds",
        "0-1",
        "--timesteps",
        "8192",
        "--set",
        "checkpoint_freq=2048",
        "--set",
        "eval_episodes=2",
        "--name",
        "small",
    ]
    p = subprocess.Popen(
        [sys.executable, str(REPO / "train.py"), *args],
        cwd=tmp_path,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    first = sweep / S.trial_name(PEND, "ppo", 0, None)
    t0 = time.monotonic()
    while not (first / "checkpoints" / "latest.json").exists():
        assert p.poll() is None, p.stdout.read()
        assert time.monotonic() - t0 < 300, "no checkpoint within 300 s"
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGKILL)  # the driver, Ray and the trials, mid-training
    p.wait()
    time.sleep(3)  # Ray's workers notice their raylet is gone
    killed_at = json.loads((first / "checkpoints" / "latest.json").read_text())["step"]
    assert S.trial_state(first) == "checkpointed" and killed_at < 8192

    r = train_py(*args[:1], "--resume", "--name", "small", cwd=tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr  # the broken trials failed
    status = _status(sweep)
    good = [S.trial_name(PEND, "ppo", s, None) for s in (0, 1)]
    bad = [S.trial_name(BROKEN, "ppo", s, None) for s in (0, 1)]
    assert all(status["trials"][n]["state"] == "done" for n in good), status
    assert all("broken on purpose" in status["trials"][n]["error"] for n in bad), status
    assert status["failed"] == 2 and status["done"] == 2
    assert "FAILED" in r.stdout and "continue with: python train.py sweep --resume" in r.stdout
    log = (first / "trial.log").read_text()
    assert f"resuming ppo on {PEND} from step {killed_at} of 8192" in log, log
    assert status["trials"][good[0]]["steps"] == 8192

    # again: the finished trials are not touched, the failing ones run (and fail) again
    stamps = {n: (sweep / n / "model.zip").stat().st_mtime_ns for n in good}
    r = train_py(*args[:1], "--resume", "--name", "small", cwd=tmp_path)
    assert r.returncode == 1
    assert "(2 already done, 2 to run)" in r.stdout, r.stdout
    assert stamps == {n: (sweep / n / "model.zip").stat().st_mtime_ns for n in good}

    # a new sweep under the same name is refused; the report takes the finished runs
    r = train_py(*args, cwd=tmp_path)
    assert r.returncode == 2 and "already holds a sweep" in r.stderr
    r = train_py(
        "report", str(sweep), "--reps", "100", "--gym-packages", "pendulum_plugin", cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr
    rep = json.loads((sweep / "report" / "report.json").read_text())
    (task,) = rep["per_task"].values()
    assert task["agents"]["ppo"]["runs"] == 2
    assert rep["tasks"]["Pendulum-v0"]["best_controller"] == "pd"
    assert sum("not finished" in n for n in rep["notes"]) == 2  # the broken runs, skipped
    assert "| ppo | 2 |" in r.stdout
    # the runs' own evaluations (eval_episodes=2, seeds 1000+) were taken
    assert any(n.startswith("2 agents' evaluations were taken") for n in rep["notes"]), rep

    # evaluated afresh by two processes: the same numbers as the reused
    # evaluations (the plugin is imported in the spawned workers too)
    r2 = train_py(
        "report",
        str(sweep),
        "--reps",
        "500",
        "--gym-packages",
        "pendulum_plugin",
        "--no-reuse",
        "--jobs",
        "2",
        "--out",
        str(tmp_path / "jobs2"),
        cwd=tmp_path,
    )
    assert r2.returncode == 0, r2.stderr
    rep2 = json.loads((tmp_path / "jobs2" / "report.json").read_text())
    assert rep2["tasks"]["Pendulum-v0"]["returns"] == rep["tasks"]["Pendulum-v0"]["returns"]
    assert rep2["per_task"] == rep["per_task"]
    assert f"evaluated zero on {PEND}" in r2.stderr
    assert not any("evaluations were taken" in n for n in rep2["notes"])


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray instance at a time (conftest.py)
def test_tune_with_two_trials_writes_a_table_the_package_loads(tmp_path):
    r = train_py(
        "tune",
        "--gym-packages",
        "pendulum_plugin",
        "--env",
        PEND,
        "--algo",
        "ppo",
        "--trials",
        "2",
        "--timesteps",
        "4096",
        "--name",
        "t",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    tdir = tmp_path / "runs" / "tune" / "t"
    rows = json.loads((tdir / "trials.json").read_text())
    assert len(rows) == 2 and all(row["score"] is not None for row in rows)
    table = C.load_table("ppo", tdir / "best.yml")
    cfg = C.resolve("ppo", PEND, table=table)
    # the best score among the trials that ran furthest (ASHA may stop one
    # early, at a score that is not comparable; hpo.py)
    furthest = max(row["timesteps"] or 0 for row in rows)
    best = max(
        (row for row in rows if (row["timesteps"] or 0) >= furthest), key=lambda row: row["score"]
    )
    want = hpo.sample_overrides("ppo", best["params"], 1, cfg["n_envs"], cfg["n_steps"])
    assert cfg["learning_rate"] == pytest.approx(want["learning_rate"])
    assert cfg["n_timesteps"] == 4096
    assert "best of 2 trials" in (tdir / "best.yml").read_text()
    # a trial that ran its whole budget is a finished run directory (its last
    # evaluation is reported after the run is saved, so ASHA does not cut it off)
    full = [row for row in rows if row["timesteps"] >= 10 * (4096 // 10)]
    assert full
    for row in full:
        run = tdir / "trials" / row["trial"].split("_")[3]
        assert (run / "model.zip").exists()
        # trained (the search evaluates it itself, not train's end-of-run evaluation)
        assert yaml.safe_load((run / "config.yaml").read_text())["status"] == "trained"


def test_runs_of_one_algorithm_with_different_budgets_are_different_agents():
    runs = [
        {"task": "A", "agent": "ppo", "budget": 200704},
        {"task": "A", "agent": "ppo", "budget": 1000000},
        {"task": "A", "agent": "sac", "budget": 1000},
        {"task": "B", "agent": "ppo", "budget": 5},
    ]
    R._label_budgets(runs)
    assert [r["agent"] for r in runs] == [
        "ppo (200,704 steps)",
        "ppo (1,000,000 steps)",
        "sac",
        "ppo",
    ]


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray instance at a time (conftest.py)
def test_a_sweep_joins_a_running_ray_cluster_and_ships_the_plugin_to_it(tmp_path):
    """``--address``: a head node started by ``ray start`` without the tests
    folder on its path; the trial imports pendulum_plugin all the same (the
    sweep ships its --gym-packages) and trains on the cluster's CPU."""
    port = 6400 + os.getpid() % 500
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "RAY_ADDRESS")}
    head = subprocess.Popen(
        [
            sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block",
            f"--port={port}", "--num-cpus=1", "--include-dashboard=false",
            "--disable-usage-stats",
        ],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    try:
        args = [
            "sweep", "--env", PEND, "--algo", "ppo", "--seeds", "3", "--timesteps", "2048",
            "--set", "eval_episodes=2", "--name", "remote", "--address", f"127.0.0.1:{port}",
            "--gym-packages", "pendulum_plugin",
        ]  # fmt: skip
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:  # the head's GCS port opens first (cheap to poll)
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                time.sleep(0.25)
        while True:  # then the head may still take a moment to accept drivers
            r = train_py(*args, cwd=tmp_path)
            if "cannot join the Ray cluster" not in r.stderr or time.monotonic() - t0 > 60:
                break
            time.sleep(2)
        assert r.returncode == 0, r.stdout + r.stderr
        assert f"ray: cluster at 127.0.0.1:{port} with 1 CPUs" in r.stdout
        status = _status(tmp_path / "runs" / "sweeps" / "remote")
        (trial,) = status["trials"].values()
        assert trial["state"] == "done" and trial["steps"] == 2048
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_a_trial_on_an_env_without_reference_policies_ends_done(tmp_path):
    """Without Ray (run_trial is the trainable's body): train() evaluates only
    against reference policies, so the trial marks the run done itself, and
    a rerun of the done trial trains nothing."""
    import gymnasium as gym
    import pendulum_plugin as P

    env_id = "ctrlgym-test/BarePendulum-v0"
    if env_id not in gym.registry:
        gym.register(id=env_id, entry_point=P.PendulumEnv)
    plan = S.plan([env_id], ["ppo"], [0], timesteps=2048)
    run_dir = tmp_path / plan["trials"][0]["name"]
    reports = []
    rec = S.run_trial(plan["trials"][0], plan, run_dir, report=reports.append)
    assert rec["status"] == "done" and S.trial_state(run_dir) == "done"
    assert "nothing to evaluate against" in (run_dir / "trial.log").read_text()
    assert reports[-1] == {"timesteps": 2048, "status": "done", "skipped": False}
    stamp = (run_dir / "model.zip").stat().st_mtime_ns
    S.run_trial(plan["trials"][0], plan, run_dir, report=reports.append)
    assert reports[-1]["skipped"] and (run_dir / "model.zip").stat().st_mtime_ns == stamp


def test_tune_keeps_a_trials_last_evaluation_for_after_the_run_is_saved(tmp_path):
    """The search's evaluation callback reports the first EVALUATIONS - 1
    evaluations and keeps the last one as ``final`` (reported by the trial
    once train has saved the run: a report at the full budget lets ASHA stop
    the trial before model.zip exists)."""
    from ctrlgym.baselines.rl import train as T

    env_id = "ctrlgym/RedundantArm-v0"
    cfg = C.resolve(
        "ppo",
        env_id,
        {
            "n_timesteps": 1024,
            "n_steps": 64,
            "batch_size": 64,
            "n_epochs": 1,
            "env_kwargs": {"episode_seconds": 0.05},
        },
    )
    reports = []
    cb = hpo._eval_callback(env_id, "ppo", cfg, 0, tmp_path, reports.append)
    model = T.build_model(env_id, "ppo", cfg, 0, tmp_path)
    model.learn(cfg["n_timesteps"], callback=cb)
    assert len(reports) == hpo.EVALUATIONS - 1
    assert cb.final is not None and cb.final["timesteps"] >= 10 * (1024 // 10)
    assert all(r["timesteps"] < cb.final["timesteps"] for r in reports)

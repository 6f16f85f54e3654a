"""The short soak (issue #7): every env with random, extreme and invalid
actions and every reference policy, ~10^4 step calls per env, checked by the
same counters ``python train.py soak`` prints (that command runs 10^6)."""

import copy
import json

import pytest

from ctrlgym import controllers
from ctrlgym.baselines.tools import soak
from ctrlgym.envs.registration import ENV_IDS, FJR_ID, QUAD_ID

# every test reads the 10^4-step soak of each env (or runs the soak command)
# one worker runs the module (its 10^4-step soak is computed once: conftest.py)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("soak")]

STEPS = 10_000
ENVS = list(ENV_IDS)


@pytest.fixture(scope="module")
def report():
    # rendering has its own test (tests/test_render_load.py)
    return soak.soak(STEPS, ENVS, seed=0, render_frames=0)


def test_report_is_json_and_passes(report):
    back = json.loads(json.dumps(report))
    assert back["steps_per_env"] == STEPS and [e["env_id"] for e in back["envs"]] == ENVS
    assert soak.violations(report) == []


@pytest.mark.parametrize("env_id", ENVS)
def test_every_step_is_accounted_for_and_nothing_is_non_finite(report, env_id):
    e = next(x for x in report["envs"] if x["env_id"] == env_id)
    assert e["steps"] == STEPS == sum(c["steps"] for c in e["configs"])
    assert e["accepted"] + e["refused"] == STEPS
    # every invalid attempt was refused (and none else): 13 kinds, each tried
    assert e["refused"] == sum(e["invalid_kinds"].values())
    assert min(e["invalid_kinds"].values()) >= 5
    assert 0.02 * STEPS < e["refused"] < 0.08 * STEPS
    for key in (
        "nonfinite",
        "outside_space",
        "info_nonfinite",
        "exceptions",
        "not_refused",
        "wrong_refusal",
        "refusal_changed_state",
        "clip_mismatch",
        "divergence_not_undone",
        "policy_bad_actions",
    ):
        assert e[key] == 0, (key, e["samples"].get(key))
    # actions beyond the box are clipped, not refused: at least every
    # 'beyond', 'huge' and 'max-float' action was clipped
    k = e["extreme_kinds"]
    assert e["clipped_steps"] >= k["beyond"] + k["huge"] + k["max-float"] > 0
    # the diverging configuration diverges (nearly) every step, the others
    # stay healthy; every divergence ended its episode
    div = next(c for c in e["configs"] if c["name"] == "diverging")
    assert div["divergences"] >= 0.5 * div["steps"] * (1 - soak.POLICY_SHARE)
    assert e["divergences"] <= e["terminations"] and e["divergences"] == sum(
        c["divergences"] for c in e["configs"]
    )
    assert e["resets"] >= e["terminations"] + e["truncations"]
    assert e["extreme_resets"] >= 5
    # each registered policy drove its share, except where it refuses the
    # configuration with a clear error
    names = controllers.names(env_id)
    assert set(e["policy_steps"]) == set(names)
    assert min(e["policy_steps"].values()) >= 0.5 * soak.POLICY_SHARE * STEPS / len(names)
    # the refusals that are expected: the arm's single-task policies on a
    # task stack, the hexarotor's fully-actuated-se3 with untilted rotors
    allowed = {
        "stack:": "single built-in task",
        "untilted:fully-actuated-se3": "not fully actuated",
    }
    for key, msg in e["skipped_policies"].items():
        assert any(key.startswith(k) and m in msg for k, m in allowed.items()), (key, msg)
    assert e["rss_growth_mb"] < soak.RSS_GROWTH_LIMIT_MB and e["fds_end"] == e["fds_warm"]
    assert e["steps_per_s"] > 100


def test_quadrotor_terminations_include_ground_contacts(report):
    e = next(x for x in report["envs"] if x["env_id"] == QUAD_ID)
    flags = e["termination_flags"]
    assert flags["ground_contact"] > 10
    # each termination has a documented cause (ground, box or divergence)
    causes = (flags["ground_contact"], flags.get("out_of_box", 0), e["divergences"])
    assert max(causes) <= e["terminations"] <= sum(causes)


@pytest.mark.parametrize(
    "key, value, needle",
    [
        ("nonfinite", 1, "non-finite observations"),
        ("exceptions", 2, "unexpected exceptions"),
        ("refusal_changed_state", 1, "changed the state"),
        ("rss_growth_mb", 10.5, "resident memory grew 10.5 MB"),
        ("fds_end", 99, "file descriptors grew"),
        ("steps", STEPS - 1, f"ran {STEPS - 1} of {STEPS}"),
    ],
)
def test_violations_flag_each_requirement(report, key, value, needle):
    bad = copy.deepcopy(report)
    bad["envs"][0][key] = value
    lines = soak.violations(bad)
    assert len(lines) == 1 and needle in lines[0], lines


def test_format_shows_the_figures(report):
    text = soak.format_soak(report)
    for e in report["envs"]:
        assert f"## {e['env_id']}: {STEPS:,} steps" in text
        assert f"({e['steps_per_s']:.0f} steps/s)" in text
        assert f"{e['rss_warm_mb']:.1f} MB after warm-up" in text
    assert "| accepted | refused |" in text and "| stack |" in text


def test_cli_soak_exits_zero_when_clean_and_one_on_a_violation(monkeypatch, capsys):
    from ctrlgym.baselines import cli

    monkeypatch.setattr(soak, "RENDER_FRAMES", 5)
    monkeypatch.setattr(soak, "RENDER_WARMUP", 2)
    monkeypatch.setattr(soak, "RENDER_CYCLES", 1)
    assert cli.main(["soak", "--steps", "200", "--env", FJR_ID]) == 0
    out = capsys.readouterr().out
    assert "## ctrlgym/FlexibleJointArm-v0: 200 steps" in out and "soak: passed" in out
    assert "render: 5 frames" in out
    monkeypatch.setattr(soak, "RSS_GROWTH_LIMIT_MB", -1e3)  # every run "grows"
    monkeypatch.setattr(soak, "RENDER_FRAMES", 0)
    assert cli.main(["soak", "--steps", "200", "--env", FJR_ID]) == 1
    out = capsys.readouterr().out
    assert "VIOLATION: ctrlgym/FlexibleJointArm-v0: resident memory grew" in out
    assert "soak: FAILED" in out

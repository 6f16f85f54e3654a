"""``train.py starts``: many seeded starts flown at once in the batched env.

The batched run must be the same episodes as ``train.py eval`` (single env,
seeds S..S+N-1), a failure must carry the cause the env itself reports, and
the reference policies must succeed from every start the README claims
(the full seeds 0-999 run is the ``starts`` command of the README; the slow
tests here cover a subset that includes the start that once crashed).
"""

import json

import numpy as np
import pytest

from ctrlgym.baselines.cli import main
from ctrlgym.baselines.evaluation.evaluate import evaluate
from ctrlgym.baselines.tools.starts import starts

ARM, FJR, QUAD = (
    "ctrlgym/RedundantArm-v0",
    "ctrlgym/FlexibleJointArm-v0",
    "ctrlgym/Quadrotor-v0",
)


@pytest.mark.parametrize(
    "env_id, policy, kw",
    [
        (QUAD, "se3", {"episode_seconds": 0.3}),
        (FJR, "motor-pd", {"episode_seconds": 0.3}),
        (ARM, "joint-damping", {"episode_seconds": 0.3}),
    ],
)
def test_batched_starts_are_evals_episodes(env_id, policy, kw):
    """Same seeds, same returns as the single-env evaluation: the batched env
    agrees with the single env to round-off (rtol 1e-9 on a return summed over
    hundreds of steps), so a success counted here is eval's success."""
    batched = starts(env_id, policy, episodes=3, seed=16, env_kwargs=kw)
    single = evaluate(env_id, [policy], episodes=3, seed=16, env_kwargs=kw)
    rows = single["policies"][policy]["episodes"]
    np.testing.assert_allclose(batched["returns"], [r["return"] for r in rows], rtol=1e-9)
    assert batched["success"] == sum(int(r["success"]) for r in rows)
    assert batched["vectorization"] == "vector_entry_point"


def test_sync_vectorization_flies_the_same_episodes_and_a_randomized_batch_is_refused():
    """``vectorization="sync"`` (``--vectorization sync``: one env per start)
    gives the native batch's episodes; a ``randomize`` on the native batch is
    refused by name before any env is built, pointing at it."""
    from ctrlgym.baselines.tools import starts as S

    kw = {"episode_seconds": 0.2}
    native = starts(ARM, "joint-damping", episodes=3, seed=16, env_kwargs=kw)
    sync = starts(ARM, "joint-damping", episodes=3, seed=16, env_kwargs=kw, vectorization="sync")
    assert sync["vectorization"] == "sync" and native["vectorization"] == "vector_entry_point"
    np.testing.assert_allclose(sync["returns"], native["returns"], rtol=1e-9)
    box = {"mass": (0.8, 1.2)}
    with pytest.raises(S.NativeBatchRefused, match=r"randomize=.*vectorization='sync'") as exc:
        S.vector_mode(QUAD, {"randomize": box})
    assert "make_vec" not in str(exc.value) and exc.value.reason.startswith(QUAD)
    assert S.vector_mode(QUAD, {"randomize": box}, "sync") == "sync"
    with pytest.raises(ValueError, match="vectorization must be one of"):
        S.vector_mode(QUAD, {}, "async")


def test_a_crash_is_reported_with_the_envs_own_cause():
    """The zero thrust drops the vehicle: every start ends on the floor, and
    the record says so with the step it happened. The hover start is within
    0.5 m of the origin with |v_z| <= 0.5 m/s and the floor 2 m below, so the
    free fall covers h = 1.5-2.5 m: t = (sqrt(v0^2 + 2 g h) - v0) / g (v0
    downward) lies in 0.50-0.77 s, 50-77 agent steps of 10 ms (of the
    episode's 1000); the airframe's legs touch a few centimetres early."""
    r = starts(QUAD, "zero", episodes=3, seed=0)
    assert r["success"] == 0
    assert [f["seed"] for f in r["failures"]] == [0, 1, 2]
    for f in r["failures"]:
        assert f["cause"] == "terminated: ground_contact", f
        assert 45 <= f["steps"] <= 78, f
        assert f["pos_error"] > 1.0


def test_a_missed_bound_is_reported_with_the_final_error():
    """Zero motor torque leaves the flexible-joint links hanging away from
    q_des: the episode runs to its end and misses the 0.01 rad bound."""
    r = starts(FJR, "zero", episodes=2, seed=0, env_kwargs={"episode_seconds": 0.5})
    assert r["success"] == 0
    for f in r["failures"]:
        assert f["cause"] == "missed the success criterion", f
        assert f["steps"] == 50
        assert f["tracking_error"] > 0.01


def test_the_command_exits_1_on_a_failure_and_writes_every_result(tmp_path, capsys):
    out = tmp_path / "starts"
    rc = main(
        [
            "starts",
            "--env",
            QUAD,
            "--policy",
            "se3",
            "--policy",
            "zero",
            "--episodes",
            "2",
            "--env-kw",
            "episode_seconds=3",
            "--out",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 1
    assert "se3: 2/2 episodes succeed" in text
    assert "seed 0: terminated: ground_contact" in text
    assert "  2 x terminated: ground_contact" in text
    assert "starts: 2/4 episodes succeed (FAILED)" in text
    saved = json.loads((out / "starts.json").read_text())
    assert [(r["policy"], r["success"]) for r in saved] == [("se3", 2), ("zero", 0)]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--policy", "pid"], "--policy 'pid' is not a policy of ctrlgym/Quadrotor-v0"),
        (["--variant", "windy"], "--variant 'windy' of ctrlgym/Quadrotor-v0 is unknown"),
        (["--set", "se3-simple.k_x=1"], "'se3-simple' is not among the policies"),
        (["--episodes", "0"], "--episodes must be a positive integer, got 0"),
        (["--seed", "-1"], "--seed"),
        (["--policy", "sb3:runs/x"], "is not a policy of"),
    ],
)
def test_bad_input_is_refused_before_any_episode(argv, message, capsys):
    assert main(["starts", "--env", QUAD, *argv]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["se3", "se3-simple"])
def test_every_hover_start_of_a_subset_succeeds(policy):
    """Seeds 0-19 and 103 of the default hover task: seed 16 flipped and
    crashed before the bounded command (docs/theory.md (99a)), seed 103 held
    se3-simple 0.47 m above the target under a mixer that raised the
    collective ((109a)). docs/reproductions.md's table runs seeds 0-999 for
    every hover option with the same command."""
    r = starts(QUAD, policy, episodes=20, seed=0)
    assert r["success"] == 20, r["failures"]
    r = starts(QUAD, policy, episodes=1, seed=103)
    assert r["success"] == 1, r["failures"]


def test_a_long_list_of_failures_is_counted_and_cut():
    from ctrlgym.baselines.tools.starts import format_starts

    r = starts(QUAD, "zero", episodes=25, seed=0, env_kwargs={"episode_seconds": 1.0})
    text = format_starts(r, limit=20)
    assert "  25 x terminated: ground_contact" in text
    assert "seed 19:" in text and "seed 20:" not in text
    assert "... and 5 more seeds" in text
    assert len(r["failures"]) == 25

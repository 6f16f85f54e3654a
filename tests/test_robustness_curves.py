"""``train.py robustness``: sweeps of env keywords, every policy on the same
seeded episodes at each point.

The curves are checked against the theory where it gives a number. A
constant wind force F along x on a vehicle flown by ``se3`` (no integral
action, ``feedforward="commanded"``) settles at rest with a position error
larger than F / k_x: the commanded feed-forward predicts e_v' from the
nominal model, which does not know F, so it sees e_v' = -F/m and turns
b3_des at Omega_d = k_v F / (m * m g), with Omega_d' = k_x F / (m * m g).
At rest the moment (docs/theory.md (105)) is then zero only with an
attitude lag e_R = (k_Omega Omega_d + J_yy Omega_d') / k_R, and the thrust
balances F only when k_x e_x = F + m g e_R:

    e_x / F = (1 + (k_Omega k_v + J_yy k_x) / (k_R m)) / k_x

(2.77 F / k_x with Lee's gains; ``se3-simple`` has no J term: 2.40). The
small-angle steps drop terms of relative size theta^2, theta the tilt of
b3_des (0.13 rad at F = 2 N), so rtol = 2 %.
"""

import json

import gymnasium as gym
import numpy as np
import pytest

from ctrlgym.baselines.cli import main
from ctrlgym.baselines.evaluation import robustness as RB
from ctrlgym.controllers.geometric import SE3Gains, SE3SimpleGains

QUAD, FJR = "ctrlgym/Quadrotor-v0", "ctrlgym/FlexibleJointArm-v0"


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_the_wind_curve_is_the_steady_state_error_of_the_theory():
    """6.5 s episodes: the position loop's slowest pole, Re s = -k_v / (2 m)
    = -2.8 1/s, leaves e^-18 = 1.5e-8 of the transient; the transient of
    these starts is below 2 m (at 5 s it is 1.6e-6 m), so what remains is
    < 1e-7 m, inside atol 1e-6 at F = 0 and 2 % of the offset at F > 0 (the
    module docstring derives the steady state)."""
    r = RB.robustness(
        QUAD,
        ["se3", "se3-simple"],
        [RB.parse_vary("wind[0]=0:2:3")],
        episodes=2,
        env_kwargs={"episode_seconds": 6.5},
    )
    (sweep,) = r["sweeps"]
    assert sweep["values"] == [0.0, 1.0, 2.0] and sweep["unit"] == "N"
    vehicle = gym.make(QUAD).unwrapped.params  # Lee 2010's: 4.34 kg, J_yy 0.0845 kg m^2
    m, J_yy = vehicle["m"], vehicle["J"][1, 1]  # a wind along x pitches about y
    for pt in sweep["points"]:
        F = pt["value"]
        assert pt["env_kwargs"]["wind"] == (F, 0.0, 0.0)
        for spec, g, J in (("se3", SE3Gains(), J_yy), ("se3-simple", SE3SimpleGains(), 0.0)):
            gain = (1 + (g.k_Omega * g.k_v + J * g.k_x) / (g.k_R * m)) / g.k_x
            final = [e["final_pos_error"] for e in pt["episodes"][spec]]
            np.testing.assert_allclose(final, gain * F, rtol=0.02, atol=1e-6, err_msg=spec)
            if F > 0:  # and not the F / k_x of a controller that knew F
                assert min(final) > 2 * F / g.k_x
            lo, mean, hi = pt["policies"][spec]["final_pos_error"]
            assert lo <= mean <= hi


def test_each_point_is_evals_episodes_for_every_policy():
    """The same episodes as train.py eval at that point, every policy from
    the same starts (the sha256 of the initial observations)."""
    from ctrlgym.baselines.evaluation.evaluate import evaluate

    r = RB.robustness(
        FJR,
        ["motor-pd", "zero"],
        [RB.parse_vary("action_delay=0:2:2")],
        episodes=2,
        seed=7,
        env_kwargs={"episode_seconds": 0.5},
    )
    for pt in r["sweeps"][0]["points"]:
        ev = evaluate(FJR, ["motor-pd", "zero"], 2, 7, env_kwargs=pt["env_kwargs"])
        for spec in ("motor-pd", "zero"):
            assert [e["return"] for e in pt["episodes"][spec]] == [
                e["return"] for e in ev["policies"][spec]["episodes"]
            ]
    # and the delay matters: the delayed motor-pd does worse
    pts = r["sweeps"][0]["points"]
    assert pts[1]["policies"]["motor-pd"]["return"][1] < pts[0]["policies"]["motor-pd"]["return"][1]


@pytest.mark.parametrize(
    "text, match",
    [
        ("gust", "PARAM=LO:HI:N"),
        ("gust=0:1", "PARAM=LO:HI:N"),
        ("gust=a:1:3", "LO and HI must be numbers"),
        ("gust=1:0:3", "LO < HI and N >= 2"),
        ("gust=0:1:1", "LO < HI and N >= 2"),
        ("gust=0:inf:3", "finite"),
        ("2gust=0:1:3", "PARAM=LO:HI:N"),
    ],
)
def test_a_bad_vary_is_named(text, match):
    with pytest.raises(RB.RobustnessError, match=match):
        RB.parse_vary(text)


@pytest.mark.parametrize(
    "param, value, match",
    [
        ("windy", 1.0, "has no keyword 'windy'"),
        ("action_delay", 1.5, "takes integers; the grid gives 1.5"),
        ("wind[3]", 1.0, "has no entry 3"),
        ("task", 1.0, "not a numeric keyword"),
        ("gust.x", 1.0, "not a dict keyword"),
    ],
)
def test_a_bad_parameter_is_named(param, value, match):
    kw = {"gust": 0.5} if param == "gust.x" else {}
    with pytest.raises(RB.RobustnessError, match=match):
        RB.apply(QUAD, kw, param, value)


def test_entries_of_dict_and_vector_keywords_keep_the_others():
    kw = {"obs_noise": {"q": 0.1}, "wind": (1.0, 2.0, 3.0)}
    assert RB.apply(QUAD, kw, "obs_noise.omega", 0.2)["obs_noise"] == {"q": 0.1, "omega": 0.2}
    assert RB.apply(QUAD, kw, "wind[1]", 5.0)["wind"] == (1.0, 5.0, 3.0)
    assert RB.apply(QUAD, {}, "wind[2]", 5.0)["wind"] == (0.0, 0.0, 5.0)
    assert kw == {"obs_noise": {"q": 0.1}, "wind": (1.0, 2.0, 3.0)}  # not modified


def test_entries_of_per_entry_values_keep_the_others_at_their_neutral_value():
    ARM = "ctrlgym/RedundantArm-v0"
    # controller_model="exact" (the default) becomes a table of scale factors
    kw = RB.apply(ARM, {}, "controller_model.link_masses[0]", 1.3)
    assert kw == {"controller_model": {"link_masses": (1.3, 1.0)}}
    kw = RB.apply(ARM, {"n_links": 3}, "plant.link_lengths[2]", 0.9)
    assert kw["plant"] == {"link_lengths": (1.0, 1.0, 0.9)}
    kw = RB.apply(QUAD, {"plant": {"J": 1.2, "mass": 0.9}}, "plant.J[1]", 1.5)
    assert kw["plant"] == {"J": (1.2, 1.5, 1.2), "mass": 0.9}
    assert RB.apply(QUAD, {}, "obs_noise.omega[2]", 0.1)["obs_noise"] == {"omega": (0, 0, 0.1)}
    with pytest.raises(RB.RobustnessError, match="no plant parameter 'K'"):
        RB.apply(ARM, {}, "plant.K[0]", 1.0)
    with pytest.raises(RB.RobustnessError, match="has 2 entries, not 3"):
        RB.apply(ARM, {}, "plant.link_masses[2]", 1.0)
    with pytest.raises(RB.RobustnessError, match="no observation slice 'spin'"):
        RB.apply(QUAD, {}, "obs_noise.spin[0]", 1.0)


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_the_mass_error_curve_is_the_hover_offset_of_the_theory():
    """plant.mass scales the vehicle, not se3's model: the hover settles
    (k_v / (2 m) = 2.8 1/s, 10 s) at |e_z| = |m - m_hat| g / k_x
    (docs/theory.md (127)); of the start, e^-28 is left."""
    r = RB.robustness(QUAD, ["se3"], [RB.parse_vary("plant.mass=0.8:1.2:3")], episodes=2)
    g, m_hat = SE3Gains(), gym.make(QUAD).unwrapped.params["m"]
    for pt in r["sweeps"][0]["points"]:
        s = pt["value"]
        assert pt["env_kwargs"]["plant"] == {"mass": s}
        final = [e["final_pos_error"] for e in pt["episodes"]["se3"]]
        np.testing.assert_allclose(final, abs(s - 1) * m_hat * 9.81 / g.k_x, rtol=1e-6, atol=1e-9)


def test_an_invalid_point_fails_before_any_episode_with_the_envs_message():
    with pytest.raises(RB.RobustnessError, match=r"--vary gust=-1.0: .*gust"):
        RB.robustness(QUAD, ["se3"], [RB.parse_vary("gust=-1:1:3")], episodes=1)


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_the_command_writes_json_and_a_figure_per_metric(tmp_path, capsys):
    out = tmp_path / "rb"
    argv = ["robustness", "--env", FJR, "--policy", "motor-pd", "--vary", "action_delay=0:1:2"]
    argv += ["--episodes", "2", "--env-kw", "episode_seconds=0.3", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "action_delay (episodes 1000..1001" in text
    saved = json.loads((out / "robustness.json").read_text())
    assert [p["value"] for p in saved["sweeps"][0]["points"]] == [0.0, 1.0]
    for metric in saved["metrics"]:
        assert (out / f"action_delay__{metric}.png").stat().st_size > 1000
    assert main(["robustness", "--env", FJR, "--policy", "motor-pd", "--vary", "K"]) == 2
    assert "--vary must look like PARAM=LO:HI:N" in capsys.readouterr().err


def test_the_axes_carry_the_varied_keywords_and_the_metrics_units():
    sweep = {"param": "wind[0]", "unit": "N"}
    assert RB.axis_labels(sweep, "final_pos_error", "m") == ("wind[0] [N]", "final_pos_error [m]")
    assert RB.axis_labels({"param": "obs_noise.omega", "unit": ""}, "success", "-") == (
        "obs_noise.omega",
        "success",
    )


# --- groups: one curve for several runs (IQM, stratified bootstrap) -------------


def test_iqm_is_the_mean_of_the_middle_half():
    from scipy.stats import trim_mean

    rng = np.random.default_rng(0)
    for n in (4, 7, 50, 101):
        x = rng.standard_normal(n) ** 3
        assert RB.iqm(x) == pytest.approx(trim_mean(x, 0.25), rel=1e-12)
    assert RB.iqm([0, 1, 2, 3, 100, -100, 1.5, 2.5]) == pytest.approx(np.mean([1, 1.5, 2, 2.5]))


def test_group_interval_brackets_the_iqm_and_shrinks_with_agreement():
    rng = np.random.default_rng(1)
    spread = rng.standard_normal((5, 10))
    lo, mid, hi = RB.group_interval(spread, reps=2000)
    assert lo <= mid <= hi and mid == RB.iqm(spread)
    # five runs that agree give a narrower interval than five that do not
    agree = 0.1 * spread
    lo2, _, hi2 = RB.group_interval(agree, reps=2000)
    assert hi2 - lo2 == pytest.approx(0.1 * (hi - lo), rel=1e-9)  # the same resamples, scaled
    # identical scores: a point interval
    assert RB.group_interval(np.full((3, 4), 2.5), reps=200) == [2.5, 2.5, 2.5]
    # the interval is over runs: one outlying run widens it, the episodes alone do not
    runs = np.zeros((5, 10))
    runs[0] = 10.0
    lo3, _, hi3 = RB.group_interval(runs, reps=2000)
    assert hi3 > 0.0


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_a_group_is_the_iqm_of_its_members_episodes_on_the_same_starts(tmp_path, capsys):
    r = RB.robustness(
        FJR,
        ["zero"],
        [RB.parse_vary("action_delay=0:1:2")],
        episodes=4,
        env_kwargs={"episode_seconds": 0.3},
        groups={"pd": ["motor-pd", "online-gravity-pd"]},
    )
    assert r["policies"] == ["zero"] and r["groups"] == {"pd": ["motor-pd", "online-gravity-pd"]}
    # success and the flags are 0/1 per episode: a group shows their pooled rate
    assert {"success", "diverged"} <= set(r["group_rates"])
    assert "return" not in r["group_rates"]
    for pt in r["sweeps"][0]["points"]:
        pooled = [e["return"] for s in ("motor-pd", "online-gravity-pd") for e in pt["episodes"][s]]
        lo, mid, hi = pt["groups"]["pd"]["return"]
        assert mid == pytest.approx(RB.iqm(pooled)) and lo <= mid <= hi
        wins = [e["success"] for s in ("motor-pd", "online-gravity-pd") for e in pt["episodes"][s]]
        assert pt["groups"]["pd"]["success"][1] == pytest.approx(np.mean(wins), abs=1e-15)
    files = RB.write(r, tmp_path)
    assert any(f.endswith("action_delay__return.png") for f in files)
    assert "pd (2 runs)" in RB.format_result(r)
    assert "a 0/1 outcome its pooled rate" in RB.format_result(r)


def test_the_iqm_of_a_success_rate_would_overstate_it():
    """Why a group's success is its pooled rate (module docstring): of 0/1
    scores the IQM is (rate - 25 %) / 50 %, clipped; 75 % succeed -> 1."""
    runs = np.zeros((4, 20))
    runs[:, :15] = 1.0  # 75 % of every run's episodes succeed
    assert RB.group_interval(runs, reps=200)[1] == 1.0
    assert RB.group_interval(runs, reps=200, trim=0.0)[1] == 0.75
    runs[:, 15:] = 0.0
    runs[:, 10:15] = 0.0  # 50 %: the IQM equals the rate only here
    assert RB.group_interval(runs, reps=200)[1] == 0.5


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--group", "g"], "needs a NAME and at least one SPEC"),
        (["--group", "g", "motor-pd", "--group", "g", "zero"], "given twice"),
        (["--group", "zero", "motor-pd", "--policy", "zero"], "also a --policy"),
        ([], "at least one --policy or --group"),
        (["--group", "g", "motor-pd", "--policy", "motor-pd"], "motor-pd"),
    ],
)
def test_bad_groups_are_refused_before_any_episode(argv, match, capsys, tmp_path):
    base = ["robustness", "--env", FJR, "--vary", "action_delay=0:1:2", "--episodes", "1"]
    assert main(base + argv + ["--out", str(tmp_path / "x")]) == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_gains_keyed_by_the_full_spec_reach_every_evaluation():
    """``--set ctrl:NAME.gain=...`` is the same as ``--set NAME.gain=...``:
    the gains the policy is checked with are the ones it is evaluated with
    (a ``ctrl:`` key once fell back to the default gains in the episodes)."""
    FJR = "ctrlgym/FlexibleJointArm-v0"
    vary = [RB.parse_vary("plant.K=0.8:1.2:2")]

    def returns(policy, gains):
        kw = {"episode_seconds": 0.5}
        r = RB.robustness(FJR, [policy], vary, episodes=1, gains=gains, env_kwargs=kw)
        return [pt["episodes"][policy][0]["return"] for pt in r["sweeps"][0]["points"]]

    default = returns("ctrl:motor-pd", None)
    by_name = returns("ctrl:motor-pd", {"motor-pd": {"K_P": 40.0}})
    by_spec = returns("ctrl:motor-pd", {"ctrl:motor-pd": {"K_P": 40.0}})
    assert by_spec == by_name
    assert all(abs(a - b) > 1e-6 for a, b in zip(by_name, default))


def test_regroup_gives_a_group_its_pooled_success_rate_and_the_iqm_otherwise():
    """regroup on a synthetic result: two members, 75 % of whose episodes
    succeed (the IQM would read 100 %), and a continuous metric whose IQM
    differs from its mean."""
    eps = lambda wins, errs: [{"success": w, "err": e} for w, e in zip(wins, errs)]  # noqa: E731
    errs = [0.0, 1.0, 2.0, 100.0]
    result = {
        "metrics": {"success": "-", "err": "m"},
        "groups": {"g": ["a", "b"]},
        "sweeps": [
            {"points": [{"episodes": {"a": eps([1, 1, 1, 0], errs), "b": eps([1, 0, 1, 1], errs)}}]}
        ],
    }
    RB.regroup(result)
    assert result["group_rates"] == ["success"]
    g = result["sweeps"][0]["points"][0]["groups"]["g"]
    assert g["success"][1] == 0.75
    assert g["err"][1] == pytest.approx(RB.iqm(errs + errs))  # 1.5, not the mean 25.75

"""Goals G1-G7 of design note §5.4 judged in CI: the whole ``imdrive report`` (its scenario
runs and goal runs, without the PNGs; ~3 s here with the fused loop) on the shipped
defaults, every goal at its own bound, and, where the goal is far looser than what the
defaults measure, a regression margin beside it (issue 14: "test at the goal, and add a
stated margin"): 2x the value measured with the defaults (``MEASURED``), with a floor
where the measured value is near zero. A change of defaults that moves a figure beyond
its margin fails here: re-measure with ``imdrive report`` and state the change.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from imdrive_ros.analysis.report import goals, run_report
from imdrive_ros.core.params import load_params

# Measured with the shipped defaults (imdrive report, 2026-12-17); the margins are 2x these.
MEASURED = {
    "G1_worst_abs_mean": 0.25,  # rpm (goal 7)
    "G1_worst_rms": 0.25,  # rpm (goal: none; pinned)
    "G3_abs_mean": 0.00,  # rpm (goal 5; floor 0.1)
    "G4_max": 1.53,  # rpm (goal 20)
    "G5_worst_s": 0.0044,  # s (goal 0.05)
    "G6_adapted_rms": 0.09,  # rpm, S5a / S5b after 5 s of R_r adaptation (goal 10)
    "G7_S5e_max": 49.4,  # rpm (goal: stable)
    "G7_S5f_max": 41.9,  # rpm (goal: stable)
}
MARGIN = 2.0


def margin(key: str, floor: float = 0.0) -> float:
    return max(MARGIN * MEASURED[key], floor)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return run_report(out, log=lambda s: None, progress=False, plots=False)


def test_every_goal_of_the_report_is_judged_and_met(report):
    by = {g.goal: g for g in report.goals}
    assert sorted(by) == [f"G{i}" for i in range(1, 8)]
    failed = {k: g.measured for k, g in by.items() if g.met is not True}
    assert not failed, failed


def test_G1_steady_error_over_the_grid(report):
    grid = report.extra["g1_grid"]
    assert len(grid) == 25
    worst_mean = max(abs(p["mean"]) for p in grid)
    worst_rms = max(p["rms"] for p in grid)
    assert worst_mean <= 7.0  # the goal: 0.5 % of rated
    assert worst_mean <= margin("G1_worst_abs_mean", 0.1)
    assert worst_rms <= margin("G1_worst_rms", 0.1)


def test_G2_low_speed_under_load_with_noise(report):
    w = report.rows["S5g"].windows["loaded_30rpm"].sensorless
    assert abs(w.mean) <= 1.0 and w.rms <= 1.0  # the goal (its bound is near the measurement)
    assert report.rows["S5g"].loss_of_control_s is None


def test_G3_load_step_against_the_sensored_drive(report):
    s4 = report.rows["S4"]
    (ls,) = s4.load_steps.values()
    assert ls.dip_ratio <= 1.2 and ls.recovery <= 0.5  # the goal (near the measurement)
    assert ls.dip_sensored > 50.0  # a real step: the ratio is not 0/0
    w = s4.windows["loaded_0rpm"].sensorless
    assert abs(w.mean) <= 5.0 and abs(w.mean) <= margin("G3_abs_mean", 0.1)
    assert w.rms <= margin("G3_abs_mean", 0.1)


def test_G4_speed_transient(report):
    e = report.rows["S2"].max_abs_e
    assert e <= 20.0 and e <= margin("G4_max")


def test_G5_initial_error_removed(report):
    pts = report.extra["g5"]
    assert len(pts) == 8 and {p["error_rpm"] for p in pts} == {30.0, -30.0}
    worst = max(p["t_threshold"] for p in pts)
    assert math.isfinite(worst) and worst <= 0.05 and worst <= margin("G5_worst_s")


def test_G6_bias_prediction_and_R_r_adaptation(report):
    """The bias without adaptation is the model's (ΔR_r/R_r)·ω_sl within 20 % (S5a +50 %,
    S5b −50 %), and with the identification overlay the error is gone after 5 s."""
    slip = report.extra["rated_slip_rpm"]
    for sid, scale in (("S5a", 1.5), ("S5b", 0.5)):
        bias = report.rows[sid].windows["loaded_bias"].sensorless.mean
        pred = (scale - 1.0) * slip
        assert abs(bias - pred) <= 0.2 * abs(pred), (sid, bias, pred)
        ident = report.extra["g6_identification"][sid]
        assert not ident["diverged"] and abs(ident["adapted_mean"]) <= 10.0
        assert ident["adapted_rms"] <= margin("G6_adapted_rms", 0.1)
        assert ident["R_r_ratio"] == pytest.approx(1.0, abs=0.01)


def test_G7_stable_with_R_s_detuned_at_30_rpm(report):
    for sid in ("S5e", "S5f"):
        r = report.rows[sid]
        assert not r.diverged_sensorless
        assert r.max_abs_e <= margin(f"G7_{sid}_max"), (sid, r.max_abs_e)


def test_no_recovery_event_in_the_report_runs(report):
    """Issue 20 part 4: the ASMO's loss-of-track warning (design §3.7 (R10)) never fires in
    G1-G7: the scenario runs, the G1 grid, the G5 kicks and the G6 runs."""
    rows = {k: r.recoveries for k, r in report.rows.items() if r.recoveries}
    assert not rows, rows
    grid = [(p["speed_rpm"], p["load_Nm"]) for p in report.extra["g1_grid"] if p["recoveries"]]
    assert not grid, grid
    g5 = [(p["speed_rpm"], p["load_Nm"]) for p in report.extra["g5"] if p.get("recoveries")]
    assert not g5, g5
    g6 = {k: v["recoveries"] for k, v in report.extra["g6_identification"].items()}
    assert not any(g6.values()), g6


def test_the_goals_fail_when_the_runs_say_so(report):
    """The judge can fail: the same rows with G4's transient pushed past 20 rpm and G7's
    S5f marked diverged are not met."""
    p = load_params()
    rows = dict(report.rows)
    rows["S2"] = replace(rows["S2"], max_abs_e=20.5)
    rows["S5f"] = replace(rows["S5f"], diverged_sensorless=True)
    by = {g.goal: g for g in goals(rows, p, report.extra)}
    assert by["G4"].met is False and by["G7"].met is False and by["G3"].met is True

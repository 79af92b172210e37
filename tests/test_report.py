"""``imdrive report``: strict JSON, goals judged as §5.4 now writes them, skipped runs said."""

from __future__ import annotations

import json
import math

import pytest

from imdrive_ros.analysis.report import Goal, ScenarioRow, WindowRow, goals, run_report, to_markdown
from imdrive_ros.core.metrics import ErrorStats
from imdrive_ros.core.params import load_params

# A load step 0.1 s before the end: the speed has not recovered, so the recovery is nan
SHORT = """scenario:
  name: rep_short
  description: "short run for the report test: zero speed, rated load step at 0.5 s"
  t_end: 0.6
  speed_reference: [[0.0, 0.0]]
  load_torque: [[0.0, 0.0], [0.5, 0.0], [0.5, 7.2]]
  windows: [{name: noload_0rpm, t0: 0.35, t1: 0.5}]
  load_steps: [0.5]
"""


def _strict(text: str):
    def refuse(c):
        raise ValueError(f"not JSON: {c}")

    return json.loads(text, parse_constant=refuse)


def test_report_json_is_strict_json_with_null_for_undefined_numbers(tmp_path):
    """Before the fix report.json carried NaN (here: a recovery that never happened)."""
    scen = tmp_path / "rep_short.yaml"
    scen.write_text(SHORT)
    res = run_report(
        tmp_path / "out", scenarios=(str(scen),), log=lambda s: None, with_goal_runs=False
    )
    assert math.isnan(res.rows["rep_short"].load_steps["0.5s"].recovery)
    data = _strict((tmp_path / "out" / "report.json").read_text())
    row = data["scenarios"]["rep_short"]
    assert row["load_steps"]["0.5s"]["recovery"] is None
    w = row["windows"]["noload_0rpm"]["sensorless"]
    assert set(w) >= {"mean", "rms", "max_abs"} and w["n"] == 1501
    md = (tmp_path / "out" / "report.md").read_text()
    assert (
        "| sensorless mean | RMS | max |" in md and (tmp_path / "out" / "rep_short.png").is_file()
    )
    assert "| G1 |" in md and "not run (imdrive report --quick)" in md


def _row(name, mean, rms, windows=("loaded_30rpm",), **kw) -> ScenarioRow:
    st = ErrorStats(mean, rms, 3.0 * rms, abs(mean), 1000)
    r = ScenarioRow(name, "", False, False, max_abs_e=10.0, **kw)
    for w in windows:
        r.windows[w] = WindowRow(st, st, 0.0)
    return r


def _goal(goal_rows, name) -> Goal:
    return next(g for g in goal_rows if g.goal == name)


@pytest.mark.parametrize(
    "mean, rms, met",
    [(0.08, 9.0, False), (0.08, 0.9, True), (-1.2, 0.5, False), (0.5, 1.0, True)],
)
def test_g2_needs_mean_and_rms_within_1_rpm(mean, rms, met):
    """G2 as §5.4 now writes it: a mean of 0.08 rpm with a 9 rpm RMS ripple is not met."""
    p = load_params()
    g = _goal(goals({"S5g": _row("S5g", mean, rms)}, p, {"rated_slip_rpm": 59.0}), "G2")
    assert g.met is met and f"RMS {rms:.2f} rpm" in g.measured
    lost = _row("S5g", 0.0, 0.1, loss_of_control_s=1.2)
    g = _goal(goals({"S5g": lost}, p, {"rated_slip_rpm": 59.0}), "G2")
    assert g.met is False and "loss of control" in g.measured


def test_quick_report_says_not_run_for_the_runs_it_skipped():
    """Before the fix G6 printed "+nan rpm ... not met" for the identification runs
    --quick does not make, and G1/G5 were silently left out."""
    p = load_params()
    rows = {
        "S5a": _row("S5a", 29.5, 29.5, windows=("loaded_bias",)),
        "S5b": _row("S5b", -29.5, 29.5, windows=("loaded_bias",)),
    }
    goal_rows = goals(rows, p, {"rated_slip_rpm": 59.0})
    g6 = _goal(goal_rows, "G6")
    assert g6.met is None and "nan" not in g6.measured and "not run" in g6.measured
    assert _goal(goal_rows, "G1").met is None and _goal(goal_rows, "G5").met is None
    md = to_markdown(rows, goal_rows, "test", 0.0)
    assert "| G6 |" in md and md.count("| not run |") == 3 and "not met" not in md
    # a bias that misses the prediction is known to fail even without the runs
    rows["S5a"] = _row("S5a", 10.0, 10.0, windows=("loaded_bias",))
    assert _goal(goals(rows, p, {"rated_slip_rpm": 59.0}), "G6").met is False

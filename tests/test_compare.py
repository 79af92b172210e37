"""`imdrive compare`: observers run offline over bags, metrics, tables and plots."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from imdrive_ros import topics as T
from imdrive_ros.bag import BagWriter, read_bag
from imdrive_ros.cli import main
from imdrive_ros.compare import (
    OBSERVERS,
    _detect_windows,
    compare,
    load_inputs,
    parse_windows,
    run_observer,
)
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import parse_scenario
from imdrive_ros.recording import write_sim_bag
from imdrive_ros.sim import simulate
from imdrive_ros.wire import cdr_vector3_stamped

RPM = 30.0 / math.pi
SCENARIO = """scenario:
  name: cmp_short
  description: "short sensorless run for the comparison test"
  t_end: 0.9
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.5, 300.0]]
  load_torque: [[0.0, 0.0], [0.6, 0.0], [0.6, 3.6]]
  windows: [{name: loaded_300rpm, t0: 0.75, t1: 0.9}]
"""
MINIMAL_PARAMS = """/**:
  ros__parameters:
    motor: {R_s: 1.54, R_r: 1.294, L_s: 0.1004, L_r: 0.0969, L_m: 0.0915, n_p: 2,
            J: 0.015, B: 0.002}
    drive: {T_s: 1.0e-4}
    inverter: {V_dc: 320.0}
    estimator: {some_future_knob: 1.0}
"""


@pytest.fixture(scope="module")
def sim():
    """Sensorless drive on the ASMO (voltage_source = command), 0.9 s."""
    p = load_params({"estimator.type": "asmo", "estimator.voltage_source": "command"})
    sc = parse_scenario(SCENARIO, n_rated_rpm=1440.0, T_rated=7.2, source="cmp")
    r = simulate(p, sc, sensored=False)
    assert r.error is None
    return r


@pytest.fixture(scope="module")
def bag(sim, tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "cmp_short"
    write_sim_bag(sim, path)
    return path


@pytest.fixture(scope="module")
def bare_bag(sim, tmp_path_factory):
    """Only what a bag must have to replay: currents, one voltage topic, imdrive.params.

    The voltage is the applied one (the params ask for the command: fallback), and there
    is no ground truth and no scenario."""
    path = tmp_path_factory.mktemp("bags") / "bare"
    s = sim.signals
    with BagWriter(path, MINIMAL_PARAMS) as w:
        hi, hv = w.add_topic(T.PHASE_CURRENTS), w.add_topic(T.PHASE_VOLTAGES)
        for k, t in enumerate(sim.t_ns.tolist()):
            w.write(
                hi, t, cdr_vector3_stamped(t, T.FRAME_ABC, s["i_a"][k], s["i_b"][k], s["i_c"][k])
            )
            w.write(
                hv, t, cdr_vector3_stamped(t, T.FRAME_ABC, s["v_a"][k], s["v_b"][k], s["v_c"][k])
            )
    return path


def test_asmo_offline_equals_the_recorded_estimate_bit_for_bit(bag):
    inp = load_inputs(bag)
    assert inp.voltage_topic == T.VOLTAGE_COMMAND and inp.notes == []
    run = run_observer("asmo", inp)
    rec = read_bag(bag, topics=[T.EST_JOINT_STATE]).topics[T.EST_JOINT_STATE]
    assert run["error"] is None and run["samples"] == inp.n == rec.count
    assert np.array_equal(run["w_m"], rec.fields["velocity"])  # same bits, every sample
    assert run["gate"].any() and not run["gate"][0]
    # a different voltage source would not reproduce it: the check can fail
    from dataclasses import replace

    inp2 = replace(inp, v_ab=np.roll(inp.v_ab, 1))
    assert not np.array_equal(run_observer("asmo", inp2)["w_m"], rec.fields["velocity"])


def test_compare_writes_metrics_table_and_plot(bag, sim, tmp_path):
    out = tmp_path / "out"
    res = compare([bag], out)
    text = (out / "metrics.json").read_text()
    assert "NaN" not in text and "Infinity" not in text  # strict JSON
    data = json.loads(text)
    assert data["observers"] == list(OBSERVERS) == res["observers"]
    b = data["bags"][0]
    assert b["ground_truth"] and b["true_flux"] and b["windows_source"] == "imdrive.scenario"
    assert b["windows"] == [["loaded_300rpm", 0.75, 0.9]]
    assert set(b["observers"]) == set(OBSERVERS)
    err_rec = (sim["w_m_hat"] - sim["w_m"]) * RPM  # what the drive's ASMO recorded
    a = b["observers"]["asmo"]
    assert a["samples"] == sim.n and a["error"] is None and a["us_per_sample"] > 0
    assert a["speed"]["rmse_rpm"] == pytest.approx(float(np.sqrt(np.mean(err_rec**2))), rel=1e-12)
    assert a["speed"]["max_abs_rpm"] == pytest.approx(float(np.abs(err_rec).max()), rel=1e-12)
    m = (sim.t >= 0.75) & (sim.t <= 0.9)
    assert a["windows"]["loaded_300rpm"]["mean_rpm"] == pytest.approx(
        float(err_rec[m].mean()), rel=1e-9, abs=1e-12
    )
    assert a["R_r"] == {"estimated": False, "final_ohm": pytest.approx(1.294)}
    for name, o in b["observers"].items():
        assert o["samples"] == sim.n and o["error"] is None, name
        s = o["speed"]
        assert {"rmse_rpm", "mean_rpm", "mean_abs_rpm", "max_abs_rpm"} <= set(s)
        assert s["mean_abs_rpm"] <= s["rmse_rpm"] <= s["max_abs_rpm"]
        assert o["windows"]["loaded_300rpm"]["max_abs_rpm"] < 30.0, name  # all track here
        assert o["flux"]["rms_mag_err_pct"] < 5.0, name
    md = (out / "metrics.md").read_text()
    assert md.count("| ok |") == len(OBSERVERS) and "loaded_300rpm mean / max" in md
    png = (out / b["plot"]).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000


def test_bag_without_ground_truth_still_runs(bare_bag, sim, tmp_path):
    out = tmp_path / "out"
    res = compare([bare_bag], out, observers=("asmo", "luenberger"))
    b = json.loads((out / "metrics.json").read_text())["bags"][0]
    assert not b["ground_truth"] and not b["true_flux"]
    assert b["voltage_topic"] == T.PHASE_VOLTAGES
    notes = " ".join(b["notes"])
    assert "voltage_source = command" in notes and T.PHASE_VOLTAGES in notes
    assert "estimator.some_future_knob" in notes and "no ground truth" in notes
    for name in ("asmo", "luenberger"):
        o = b["observers"][name]
        assert o["samples"] == sim.n and o["error"] is None
        assert "no ground truth" in o["speed"]["note"] and "rmse_rpm" not in o["speed"]
        assert o["speed"]["mean_estimate_rpm"] > 50.0  # it did estimate a speed
    assert "No ground truth" in (out / "metrics.md").read_text()
    assert (out / b["plot"]).is_file()
    # ideal inverter: applied == command, so the ASMO still reproduces the drive's estimate
    assert res["bags"][0]["observers"]["asmo"]["speed"]["mean_estimate_rpm"] == pytest.approx(
        float(np.mean(sim["w_m_hat"])) * RPM, rel=1e-9
    )


def test_cli_compare_with_windows_and_subset(bag, tmp_path, capsys):
    out = tmp_path / "cli"
    rc = main(
        [
            "compare",
            str(bag),
            "--observers",
            "mras,ekf",
            "--windows",
            "late:0.8:0.9",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    b = json.loads((out / "metrics.json").read_text())["bags"][0]
    assert list(b["observers"]) == ["mras", "ekf"] and b["windows_source"] == "--windows"
    assert set(b["observers"]["ekf"]["windows"]) == {"late"}
    assert "| EKF |" in capsys.readouterr().out
    assert main(["compare", str(bag), "--observers", "kalman", "--out", str(out)]) == 2
    assert main(["compare", str(tmp_path / "nope"), "--out", str(out)]) == 2


def test_progress_and_rotor_resistance_metrics(bag, tmp_path):
    inp = load_inputs(bag)
    calls = []
    run = run_observer("mras", inp, lambda k, n: calls.append((k, n)))
    assert calls[-1] == (inp.n, inp.n) and len(calls) >= 2
    assert all(a[0] < b[0] for a, b in zip(calls, calls[1:]))
    assert not run["estimates_R_r"]
    # the ASMO with R_r adaptation on (via --params): R_r error against the plant's R_r
    f = tmp_path / "rr.yaml"
    f.write_text("/**:\n  ros__parameters:\n    estimator: {lambda_eta: 2000.0}\n")
    res = compare([bag], tmp_path / "out", observers=("asmo",), params_files=[f])
    rr = res["bags"][0]["observers"]["asmo"]["R_r"]
    assert rr["estimated"] and rr["true_final_ohm"] == pytest.approx(1.294)
    assert rr["error_final_pct"] == pytest.approx((rr["final_ohm"] / 1.294 - 1.0) * 100.0)
    assert "R_r err %" in (tmp_path / "out" / "metrics.md").read_text()


def test_windows_option_and_detection():
    assert parse_windows("a:0.5:1.0,b:1:2") == [("a", 0.5, 1.0), ("b", 1.0, 2.0)]
    for bad in ("a:1", "a:x:2", "a:2:1"):
        with pytest.raises(ValueError):
            parse_windows(bad)
    t = np.arange(0, 3.0, 1e-3)
    ref = np.where(t < 1.0, 0.0, 100.0)
    load = np.where(t < 2.0, 0.0, 5.0)
    wins = _detect_windows(t, [ref, load])
    assert [(round(a, 3), round(b, 3)) for a, b in wins] == [
        (0.5, 0.999),
        (1.5, 1.999),
        (2.5, 2.999),
    ]

"""`imdrive compare`: observers run offline over bags, metrics, tables and plots; the
shipped sample bags reproduce ``bags/golden_metrics.json``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from imdrive_ros import topics as T
from imdrive_ros.analysis.compare import OBSERVERS, compare
from imdrive_ros.analysis.inputs import load_inputs
from imdrive_ros.analysis.run import run_observer
from imdrive_ros.analysis.windows import detect_windows, parse_windows
from imdrive_ros.bag import BagWriter, read_bag
from imdrive_ros.cli import main
from imdrive_ros.core import metrics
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
    assert run.error is None and run.samples == inp.n == rec.count
    assert np.array_equal(run.w_m, rec.fields["velocity"])  # same bits, every sample
    assert run.gate.any() and not run.gate[0]
    # a different voltage source would not reproduce it: the check can fail
    from dataclasses import replace

    inp2 = replace(inp, v_ab=np.roll(inp.v_ab, 1))
    assert not np.array_equal(run_observer("asmo", inp2).w_m, rec.fields["velocity"])


def test_compare_writes_metrics_table_and_plot(bag, sim, tmp_path):
    out = tmp_path / "out"
    res = compare([bag], out)
    text = (out / "metrics.json").read_text()
    assert "NaN" not in text and "Infinity" not in text  # strict JSON
    data = json.loads(text)
    assert data["observers"] == list(OBSERVERS) == res.observers and data["failed"] == []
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
    w = a["windows"]["loaded_300rpm"]
    assert w["mean_rpm"] == pytest.approx(float(err_rec[m].mean()), rel=1e-9, abs=1e-12)
    assert w["rmse_rpm"] == pytest.approx(float(np.sqrt(np.mean(err_rec[m] ** 2))), rel=1e-9)
    # §5.4 run metrics: max from 0.3 s, J = window RMS + 0.1 run max, no divergence here
    run_max = float(np.abs(err_rec[sim.t >= 0.3]).max())
    assert a["score"] == {
        "settle_s": 0.3,
        "run_max_abs_rpm": pytest.approx(run_max, rel=1e-12),
        "diverged": False,
        "diverged_at_s": None,
        "steady_rms_rpm": pytest.approx(w["rmse_rpm"], rel=1e-12),
        "J": pytest.approx(w["rmse_rpm"] + 0.1 * run_max, rel=1e-12),
    }
    assert a["R_r"] == {"estimated": False, "final_ohm": pytest.approx(1.294)}
    for name, o in b["observers"].items():
        assert o["samples"] == sim.n and o["error"] is None, name
        s = o["speed"]
        assert {"rmse_rpm", "mean_rpm", "mean_abs_rpm", "max_abs_rpm"} <= set(s)
        assert s["mean_abs_rpm"] <= s["rmse_rpm"] <= s["max_abs_rpm"]
        assert o["windows"]["loaded_300rpm"]["max_abs_rpm"] < 30.0, name  # all track here
        assert o["flux"]["rms_mag_err_pct"] < 5.0, name
    md = (out / "metrics.md").read_text()
    assert md.count("| ok |") == len(OBSERVERS) and "loaded_300rpm mean / RMS / max" in md
    assert f"{w['mean_rpm']:.2f} / {w['rmse_rpm']:.2f} / {w['max_abs_rpm']:.2f}" in md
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
    assert "score" not in b["observers"]["asmo"]  # nothing to score against
    # ideal inverter: applied == command, so the ASMO still reproduces the drive's estimate
    assert res.bags[0].observers["asmo"].mean_estimate_rpm == pytest.approx(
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
    assert not run.estimates_R_r
    # the ASMO with R_r adaptation on (via --params): R_r error against the plant's R_r
    f = tmp_path / "rr.yaml"
    f.write_text("/**:\n  ros__parameters:\n    estimator: {lambda_eta: 2000.0}\n")
    res = compare([bag], tmp_path / "out", observers=("asmo",), params_files=[f])
    rr = res.bags[0].observers["asmo"].R_r
    assert rr.estimated and rr.true_final_ohm == pytest.approx(1.294)
    assert rr.error_final_pct == pytest.approx((rr.final_ohm / 1.294 - 1.0) * 100.0)
    assert "R_r err %" in (tmp_path / "out" / "metrics.md").read_text()


def test_windows_option_and_detection():
    assert parse_windows("a:0.5:1.0,b:1:2") == [("a", 0.5, 1.0), ("b", 1.0, 2.0)]
    for bad in ("a:1", "a:x:2", "a:2:1"):
        with pytest.raises(ValueError):
            parse_windows(bad)
    t = np.arange(0, 3.0, 1e-3)
    ref = np.where(t < 1.0, 0.0, 100.0)
    load = np.where(t < 2.0, 0.0, 5.0)
    wins = detect_windows(t, [ref, load])
    assert [(round(a, 3), round(b, 3)) for a, b in wins] == [
        (0.5, 0.999),
        (1.5, 1.999),
        (2.5, 2.999),
    ]


@pytest.mark.parametrize(
    "t_step, want",
    [(1.2, [(1.05, 1.2), (1.7, 2.0)]), (1.1, [(0.95, 1.1), (1.6, 2.0)]), (1.09, [(1.59, 2.0)])],
)
def test_every_steady_part_of_at_least_0_3_s_is_found(t_step, want):
    """The recording of issue 19, item 7 (w_m_ref ramped to 300 rpm until 0.8 s, no load,
    then a regenerating load step): the no-load part 0.8 s - t_step is found when it lasts
    0.3 s or more (its last 0.15-0.3 s), the regenerating part after it as before."""
    t = np.arange(0, 2.0 + 0.5e-4, 1e-4)
    ref = np.interp(t, [0.0, 0.3, 0.8], [0.0, 0.0, 300.0])
    load = np.where(t < t_step, 0.0, -3.6)
    wins = detect_windows(t, [ref, load])
    assert [(round(a, 4), round(b, 3)) for a, b in wins] == want


def test_detected_windows_leave_out_samples_without_a_value():
    """A reference that starts late (NaN before its first stamp) makes no window there."""
    t = np.arange(0, 3.0, 1e-3)
    ref = np.where(t < 1.0, np.nan, 100.0)
    assert [(round(a, 3), round(b, 3)) for a, b in detect_windows(t, [ref])] == [(2.0, 2.999)]


# ------------------------------------------------------------------ topics that start late
def _copy_bag(src, dst, keep):
    """``src`` rewritten to ``dst`` with the messages for which ``keep(topic, stamp)``."""
    from mcap.reader import make_reader

    from imdrive_ros.wire import uncdr_stamp

    data = read_bag(src, topics=[])
    with BagWriter(dst, data.params_text, data.scenario_text) as w:
        for f in sorted(src.glob("*.mcap")):
            with open(f, "rb") as fh:
                for _, ch, msg in make_reader(fh).iter_messages(log_time_order=True):
                    if keep(ch.topic, uncdr_stamp(msg.data)[0]):
                        w.write(ch.topic, msg.log_time, bytes(msg.data))
    return dst


def test_truth_that_starts_late_is_not_scored_before_its_first_stamp(bag, sim, tmp_path):
    """Before the fix the speed before the first /motor/joint_state was taken as 0 rpm, so
    the ramp (0.3-0.5 s) was scored as an error of up to 300 rpm."""
    t_late = 500_000_000  # ns: the machine turns at about 300 rpm by then
    late = _copy_bag(
        bag, tmp_path / "late_truth", lambda tp, st: tp != T.MOTOR_JOINT_STATE or st >= t_late
    )
    inp = load_inputs(late)
    k = int(np.searchsorted(sim.t_ns, t_late))
    assert inp.n == sim.n and np.isnan(inp.w_m[:k]).all() and np.isfinite(inp.w_m[k:]).all()
    assert any(
        f"{T.MOTOR_JOINT_STATE} starts at t = 0.5 s: the {k} sample(s)" in n for n in inp.notes
    )
    res = compare([late], tmp_path / "out", observers=("asmo",))
    a = res.bags[0].observers["asmo"]
    err = ((sim["w_m_hat"] - sim["w_m"]) * RPM)[k:]  # the samples that have a truth
    assert a.speed.n == err.size and a.speed.nonfinite == 0
    assert a.speed.rms == pytest.approx(float(np.sqrt(np.mean(err**2))), rel=1e-12)
    assert a.speed.max_abs == pytest.approx(float(np.abs(err).max()), rel=1e-12)
    assert a.speed.max_abs < 30.0 and not a.e.diverged  # not 300 rpm against a made-up 0


def test_voltage_that_starts_late_is_not_filled_in(bag, tmp_path):
    """Current samples before the first voltage are not used: the observers start at the
    first sample with a voltage, as on a bag cut there (before: zero volts were fed)."""
    t_late = 100_000_000
    late = _copy_bag(
        bag, tmp_path / "late_volt", lambda tp, st: tp != T.VOLTAGE_COMMAND or st >= t_late
    )
    cut = _copy_bag(bag, tmp_path / "cut", lambda tp, st: st >= t_late)
    a, b = load_inputs(late), load_inputs(cut)
    assert a.n == b.n and a.t_ns[0] == t_late and a.t[0] == pytest.approx(0.1)  # t from the bag
    assert any(f"{T.VOLTAGE_COMMAND} starts 1000 sample(s) after" in n for n in a.notes)
    assert np.array_equal(a.i_ab, b.i_ab) and np.array_equal(a.v_ab, b.v_ab)
    assert np.array_equal(run_observer("asmo", a).w_m, run_observer("asmo", b).w_m)


# ------------------------------------------------------------------ the shipped sample bags
BAGS = Path(__file__).resolve().parents[1] / "bags"
SAMPLE = ("S1short", "S2short", "S3short", "S4short")
# per observer, the fields before the §5.4 run metrics (score) were added: every value of
# these is unchanged by that change (they keep their keys); "score" is derived from them
OLD_OBSERVER_KEYS = {
    "observer", "label", "samples", "error", "ground_truth", "gate", "speed", "windows",
    "flux", "R_r",
}  # fmt: skip


def _golden_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "make_sample_bags", BAGS.parent / "scripts" / "make_sample_bags.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _close(a, b, where=""):
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{where}: keys {set(a) ^ set(b)}"
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool) and isinstance(b, (int, float)):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), f"{where}: {a} != {b}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


@pytest.mark.skipif(
    not all((BAGS / n / "metadata.yaml").is_file() for n in SAMPLE),
    reason="sample bags not made (scripts/make_sample_bags.py)",
)
def test_shipped_bags_reproduce_the_golden_metrics(tmp_path):
    """The code pinned to its own earlier output (a regression check; the goals these
    values must meet: tests/test_sample_bags.py), on bags whose content is the pinned one."""
    mod = _golden_module()
    res = compare([BAGS / n for n in SAMPLE], tmp_path / "cmp", progress=False, plots=False)
    want = json.loads((BAGS / "golden_metrics.json").read_text())
    got = json.loads(
        json.dumps(mod.golden(json.loads((tmp_path / "cmp" / "metrics.json").read_text())))
    )
    _close(got, {k: want[k] for k in got}, "golden")
    assert [b.samples for b in res.bags] == [15001, 16001, 16001, 15001]
    assert all(b.windows_source == "imdrive.scenario" for b in res.bags)
    assert all(not b.problems and len(b.checks) == 5 for b in res.bags)
    # the bags are the ones the metrics were made from, unchanged by the compare: the
    # per-topic hash of stamps, log times and payloads (not names, sizes and times)
    for n in SAMPLE:
        assert mod.content_hashes(BAGS / n) == want["content"][n], n
    size = sum(f.stat().st_size for n in SAMPLE for f in (BAGS / n).iterdir())
    assert size < 40e6
    # the fields of before plus "score", which follows from them (§5.4, core.metrics)
    diverged = set()
    for bname, b in want["bags"].items():
        for name, o in b["observers"].items():
            assert set(o) == OLD_OBSERVER_KEYS | {"score", "status"}, (bname, name)
            want_status = "diverged at" if o["score"]["diverged"] else "ok"
            assert o["status"].startswith(want_status), (bname, name, o["status"])
            sc, sp, wins = o["score"], o["speed"], o["windows"].values()
            assert sc["settle_s"] == metrics.SETTLE_S
            assert sc["run_max_abs_rpm"] <= sp["max_abs_rpm"]
            rms = float(np.mean([w["rmse_rpm"] for w in wins]))
            assert sc["steady_rms_rpm"] == pytest.approx(rms, rel=1e-12)
            if sc["diverged"]:
                diverged.add((bname, name))
                assert sc["J"] == 1000.0 and sp["max_abs_rpm"] > 300.0
            else:
                assert sc["J"] == pytest.approx(rms + 0.1 * sc["run_max_abs_rpm"], rel=1e-12)
                assert sc["run_max_abs_rpm"] == sp["max_abs_rpm"]  # |e| = 0 before 0.3 s
    assert diverged == {("S3short", "mras"), ("S4short", "mras")}


def test_cli_compare_into_a_read_only_folder_is_one_line_before_any_bag_is_read(
    bag, tmp_path, capsys
):
    """A read-only --out was an internal error after every observer had run; now one line,
    exit 2, before the run, nothing left."""
    from test_sim import read_only_dir

    with read_only_dir(tmp_path / "ro") as ro:
        out = ro / "cmp"
        assert main(["compare", str(bag), "--observers", "ekf", "--out", str(out)]) == 2
        assert list(ro.iterdir()) == []
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1, cap.err
    assert cap.err.startswith(f"imdrive compare: --out {out}: cannot write there: "), cap.err


def _enospc(*a, **k):
    import errno
    import os

    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("what", ["metrics", "plot"])
def test_cli_compare_on_a_full_disk_is_one_line_and_leaves_no_partial_file(
    bag, tmp_path, capsys, monkeypatch, what
):
    """The disk fills while metrics.json (or the PNG, drawn in the plotting process) is
    written: one line naming the folder and the error, exit 2; every file in --out is whole
    (none half-written, no temporary file)."""
    import matplotlib.figure

    def text_then_full(path, *a, **k):  # part of the file reaches the disk
        path.write_bytes(b"partial")
        _enospc()

    def png_then_full(fig, path, *a, **k):
        Path(path).write_bytes(b"\x89PNG partial")
        _enospc()

    if what == "metrics":
        monkeypatch.setattr(Path, "write_text", text_then_full)
    else:
        monkeypatch.setattr(matplotlib.figure.Figure, "savefig", png_then_full)
    out = tmp_path / "cmp"
    assert main(["compare", str(bag), "--observers", "ekf", "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.err.splitlines()[-1] == (
        f"imdrive compare: cannot write the results into {out}: No space left on device"
    ), cap.err
    assert "Traceback" not in cap.err and "internal error" not in cap.err
    left = sorted(p.name for p in out.iterdir()) if out.exists() else []
    assert not [n for n in left if n.startswith(".") or n.endswith(".tmp")], left
    assert "metrics.json" not in left and "metrics.md" not in left, left
    assert not [n for n in left if b"partial" in (out / n).read_bytes()[:16]], left
    if what == "plot":
        assert not [n for n in left if n.endswith(".png")], left


def test_a_params_files_node_sections_reach_the_estimator_as_in_the_network(bag, tmp_path):
    """`compare --params` applied every section of the file to the observer (a /controller
    section too, which the network gives to the controller alone); now the estimator's own
    view: /** and /estimator sections, the later file winning, over the bag's params."""
    from imdrive_ros.analysis.inputs import bag_params

    text = read_bag(bag).params_text
    files = {}
    for name, body in {
        "ctl": "/controller:\n  ros__parameters:\n    motor: {R_s: 3.0}\n",
        "est": "/estimator:\n  ros__parameters:\n    motor: {R_s: 2.0}\n",
        "all": "/**:\n  ros__parameters:\n    motor: {R_s: 1.7}\n",
    }.items():
        files[name] = tmp_path / f"{name}.yaml"
        files[name].write_text(body)
    R_s = lambda *f: bag_params(text, list(f), []).motor.R_s  # noqa: E731
    assert R_s() == R_s(files["ctl"]) == load_params().motor.R_s
    assert R_s(files["est"]) == 2.0 and R_s(files["ctl"], files["est"]) == 2.0
    assert R_s(files["est"], files["all"]) == 2.0  # a node's section over /**, as rcl does
    assert R_s(files["all"]) == 1.7

"""imdrive sweep: spec validation and expansion, the §5.4 scores, the Dask engine (2 worker
processes = serial, bit for bit), failing and dying cases as rows, resume after SIGKILL."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from imdrive_ros.analysis.sweep import case as C
from imdrive_ros.analysis.sweep.case import run_case
from imdrive_ros.analysis.sweep.engine import Engine, run_chunk
from imdrive_ros.analysis.sweep.spec import Case, expand, load_spec, parse_spec
from imdrive_ros.analysis.sweep.table import HEAD, METRICS, SweepTable
from imdrive_ros.core import metrics as M
from imdrive_ros.core.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "config" / "sweeps" / "small.yaml"
# every column of a row that run_case computes (the run's wall and CPU time left out)
COMPARED = [c for c in HEAD + METRICS if c not in ("cost_s", "cpu_s")]
SHORT = "{ramp_rpm_s: 6000.0, t_load_ramp: 0.02, t_settle: 0.05, t_window: 0.05}"


def spec_text(body: str) -> str:
    return "sweep:\n" + textwrap.indent(textwrap.dedent(body), "  ")


def parse(body: str, **kw):
    return parse_spec(spec_text(body), "t.yaml", **kw)


def same(a, b) -> bool:
    """Equal values, NaN equal to NaN, floats compared bit for bit."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b and type(a) is type(b)


# ----------------------------------------------------------------------------- spec


@pytest.mark.parametrize(
    "body, where",
    [
        ("observers: [asmo]\naxes: {speed_rpm: [1.0]}\nobservrs: [x]\n", "sweep.observrs"),
        ("observers: [asmo]\naxes: {speed_rpm: [1.0], sped: [1.0]}\n", "sweep.axes.sped"),
        ("observers: [asmo, kalman]\naxes: {speed_rpm: [1.0]}\n", "sweep.observers[1]"),
        ("observers: [current_model]\naxes: {speed_rpm: [1.0]}\n", "sweep.observers[0]"),
        (
            "observers: [asmo]\naxes: {speed_rpm: [1.0], noise_std: [0.0, -0.1]}\n",
            "sweep.axes.noise_std[1]",
        ),
        (
            "observers: [asmo]\naxes: {speed_rpm: [1.0], plant_R_r: [0.0]}\n",
            "sweep.axes.plant_R_r[0]",
        ),
        ("observers: [asmo]\naxes: {speed_rpm: {from: 1.0, to: 2.0}}\n", "sweep.axes.speed_rpm"),
        (
            "observers: [asmo]\naxes: {speed_rpm: {from: 1.0, to: 2.0, nun: 3}}\n",
            "sweep.axes.speed_rpm.nun",
        ),
        (
            "observers: [asmo]\naxes: {speed_rpm: [1.0], controller.dead_time_comp: [yes, 1]}\n",
            "sweep.axes.controller.dead_time_comp[1]",
        ),
        (
            "observers: [asmo]\naxes: {speed_rpm: [1.0], controller.dead_tim_comp: [true]}\n",
            "sweep.axes.controller.dead_tim_comp",
        ),
        (
            "observers: [asmo]\nset: {estimator.K1: -1.0}\naxes: {speed_rpm: [1.0]}\n",
            "sweep.set.estimator.K1",
        ),
        (
            "observers: [asmo]\ntimeline: {t_setle: 1.0}\naxes: {speed_rpm: [1.0]}\n",
            "sweep.timeline.t_setle",
        ),
        (
            "observers: [asmo]\nsampling: {mode: monte_carlo}\naxes: {speed_rpm: [1.0]}\n",
            "sweep.sampling.n",
        ),
        ("kind: bags\nobservers: [asmo]\naxes: {bag: [x], noise_std: [0.1]}\n", "sweep.axes"),
        ("observers: [asmo]\naxes: {load_pu: [1.0]}\n", "sweep.axes.speed_rpm"),
        ("observers: [asmo]\naxes: {scenario: [S1], speed_rpm: [1.0]}\n", "sweep.axes.speed_rpm"),
        (
            "observers: [asmo]\naxes: {speed_rpm: [1.0], plant_pwm: [average, carrier]}\n",
            "sweep.axes.plant_pwm[1]",
        ),
        (
            "observers: [asmo]\naxes: {speed_rpm: [1.0], plant_saturation: [0, 1]}\n",
            "sweep.axes.plant_saturation[0]",
        ),
        (
            "observers: [asmo]\naxes: {speed_rpm: [1.0], plant_theta_s0: [-5.0]}\n",
            "sweep.axes.plant_theta_s0[0]",
        ),
        ("observers: [asmo]\nplant: {pwm: triple}\naxes: {speed_rpm: [1.0]}\n", "sweep.plant.pwm"),
        (
            "observers: [asmo]\nplant: {saturation: {S: 7, psi: 0.6}}\naxes: {speed_rpm: [1.0]}\n",
            "sweep.plant.saturation.drop",
        ),
    ],
)
def test_bad_spec_is_one_line_naming_the_key(body, where):
    with pytest.raises(ParameterError) as ei:
        parse(body)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith("t.yaml: ") and where in msg, msg


def test_cli_bad_spec_exits_2_with_one_line(tmp_path, capsys):
    from imdrive_ros.analysis.sweep.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text(spec_text("observers: [asmo]\naxes: {speed_rpm: [1.0], sigma: [0.1]}\n"))
    assert main([str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "sweep.axes.sigma" in err and "unknown axis" in err
    assert not (tmp_path / "o").exists()


def test_expand_factorial_monte_carlo_and_keys():
    s = parse(
        """
        observers: [asmo, mras]
        timeline: {SHORT}
        axes:
          speed_rpm: {from: 100.0, to: 300.0, num: 3}
          load_pu: {from: -1.0, to: 1.0, step: 1.0}
          seed: {from: 1, to: 2}
        """.replace("{SHORT}", SHORT)
    )
    cases = expand(s)
    assert s.n_cases == len(cases) == 3 * 3 * 2 * 2
    assert [c.observer for c in cases[:4]] == ["asmo", "mras", "asmo", "mras"]
    assert sorted({dict(c.axes)["speed_rpm"] for c in cases}) == [100.0, 200.0, 300.0]
    assert sorted({dict(c.axes)["load_pu"] for c in cases}) == [-1.0, 0.0, 1.0]
    assert len({c.key for c in cases}) == len(cases)
    assert [c.key for c in expand(s)] == [c.key for c in cases]  # deterministic
    c = cases[0]
    other = Case(
        c.index,
        c.kind,
        c.observer,
        c.axes,
        c.params_text,
        c.scenario_text,
        c.seed,
        version="0.0.0-other",
    )
    assert other.key != c.key  # the project version is part of the key

    mc = (
        "observers: [asmo]\nsampling: {mode: monte_carlo, n: 20, seed: SEED}\naxes:\n"
        "  speed_rpm: {from: 30.0, to: 1440.0, log: true}\n  load_pu: [-1.0, 0.0, 1.0]\n"
    )
    a, b, d = (expand(parse(mc.replace("SEED", s))) for s in ("7", "7", "8"))
    sp = [dict(c.axes)["speed_rpm"] for c in a]
    assert len(a) == 20 and all(30.0 <= v <= 1440.0 for v in sp)
    assert [c.key for c in a] == [c.key for c in b] != [c.key for c in d]
    assert {dict(c.axes)["load_pu"] for c in a} == {-1.0, 0.0, 1.0}


def test_case_text_carries_every_axis():
    s = parse(
        f"""
        observers: [ekf]
        set: {{inverter.t_d: 2.0e-6}}
        timeline: {SHORT}
        axes:
          speed_pu: [0.5]
          load_Nm: [-3.6]
          noise_std: [0.05]
          offset_b: [0.02]
          plant_R_s: [1.1]
          plant_L_m: [0.9]
          controller.dead_time_comp: [true]
          motor: [../motor_2p2kw.yaml]
        """,
        base_dir=ROOT / "config" / "sweeps",
    )
    (c,) = expand(s)
    p = C.params_of(c.params_text)
    assert p.estimator.type == "ekf" and p.controller.dead_time_comp is True
    assert p.inverter.t_d == 2.0e-6 and p.motor.R_s == 3.7  # the 2.2 kW motor file
    sc = C.scenario_of(c, p)
    assert sc.sensor.noise_std == 0.05 and sc.sensor.offset == (0.0, 0.02, 0.0)
    w_ref = sc.speed_reference_samples(p.drive.T_s)
    assert w_ref[-1] == pytest.approx(0.5 * p.motor.w_m_rated, rel=1e-12)
    assert sc.load_torque_samples(p.drive.T_s)[-1] == -3.6
    (win,) = sc.windows
    assert win.t1 == sc.t_end and win.t1 - win.t0 == pytest.approx(0.05)
    ch = sc.plant_changes(p.drive.T_s, p.motor)[0]
    got = dict(ch)
    m = p.motor
    assert got["R_s"] == pytest.approx(1.1 * m.R_s)
    # L_m scaled with the leakage inductances held
    assert got["L_m"] == pytest.approx(0.9 * m.L_m)
    assert got["L_s"] - got["L_m"] == pytest.approx(m.L_s - m.L_m)
    assert got["L_r"] - got["L_m"] == pytest.approx(m.L_r - m.L_m)


def test_scenario_axis_overlays_sensor_and_refuses_a_second_plant_event():
    s = parse("observers: [asmo]\naxes: {scenario: [S3, S5e], noise_std: [0.05], seed: [4]}\n")
    cases = expand(s)
    for c in cases:
        sc = C.scenario_of(c, C.params_of(c.params_text))
        assert sc.sensor.noise_std == 0.05 and sc.sensor.seed == 4 and c.seed == 4
        assert sc.windows  # the file's own windows
    with pytest.raises(ParameterError, match=r"sweep.axes.plant_R_s: scenario 'S5e' already"):
        expand(parse("observers: [asmo]\naxes: {scenario: [S5e], plant_R_s: [0.9]}\n"))


def test_shipped_specs_parse():
    r = load_spec(ROOT / "config" / "sweeps" / "robustness.yaml")
    assert r.kind == "sensorless" and r.observers == ("asmo", "mras", "luenberger", "ekf", "smo")
    assert r.n_cases == 4050  # the count the README states
    speeds = dict((a.name, a.values) for a in r.axes)["speed_rpm"]
    assert min(speeds) == 15.0 and max(speeds) == 1440.0 and {30.0, 60.0} <= set(speeds)
    assert load_spec(SMALL).n_cases == 8
    m = load_spec(ROOT / "config" / "sweeps" / "realism.yaml")  # issue 20 item 5
    assert (m.sampling, m.n_draws, m.draw_seed, m.n_cases) == ("monte_carlo", 300, 1, 1500)
    assert m.observers == r.observers and m.timeline == r.timeline  # comparable maps
    ax = {a.name: a for a in m.axes}
    assert (ax["speed_rpm"].lo, ax["speed_rpm"].hi) == (15.0, 1440.0)
    assert ax["plant_pwm"].values == ("average", "single")
    assert ax["plant_saturation"].values == (False, True)
    readme = (ROOT / "config" / "sweeps" / "README.md").read_text()
    example = readme.split("```yaml\n")[1].split("```")[0]
    assert parse_spec(example, "README").n_cases == 5 * 3 * 5 * 2 * 3 * 2


# ----------------------------------------------------------------------------- scores


def test_sensored_replay_equals_the_observer_beside_the_drive():
    """kind sensored: the observer replayed on the recorded currents and voltages is the
    estimator that ran beside the drive, bit for bit, and its row matches."""
    s = parse(
        f"kind: sensored\nobservers: [asmo, luenberger]\ntimeline: {SHORT}\n"
        "axes: {speed_rpm: [300.0], load_pu: [0.5]}\n"
    )
    ca, cl = expand(s)
    assert ca.group == cl.group and ca.drive_params_text != cl.params_text
    p = C.params_of(ca.drive_params_text)
    sc = C.scenario_of(ca, p)
    run = C._closed_loop(p, sc, sensored=True)
    rep = C._replay(C.params_of(ca.params_text), "asmo", run, sc)
    assert np.array_equal(rep.w_m, run["w_m_hat"])
    row = run_case(ca)
    e = (run["w_m_hat"] - run["w_m"]) * C.RPM
    (w,) = sc.windows
    assert row["status"] == "ok" and row["lost_control"] is False
    # the scores are core.metrics' (tests/test_metrics.py checks their definitions)
    assert row["win_rms"] == [M.window_stats(run["t"], e, w.t0, w.t1).rms]
    assert row["run_max"] == M.run_max_abs(run["t"], e) > 0.0
    assert row["J"] == M.objective(row["win_rms"], row["run_max"], False)
    rl = run_case(cl)  # the drive run is shared, the observer is another one
    assert rl["status"] == "ok" and rl["win_rms"] != row["win_rms"]


def test_bag_kind_matches_the_golden_comparison():
    s = parse(
        "kind: bags\nobservers: [asmo]\naxes: {bag: [../../bags/S3short]}\n",
        base_dir=ROOT / "config" / "sweeps",
    )
    (c,) = expand(s)
    row = run_case(c)
    gold = json.loads((ROOT / "bags" / "golden_metrics.json").read_text())
    gw = gold["bags"]["S3short"]["observers"]["asmo"]["windows"]
    assert row["status"] == "ok" and row["lost_control"] is None
    assert sorted(row["win_names"]) == sorted(gw)
    for i, name in enumerate(row["win_names"]):
        assert row["win_mean"][i] == pytest.approx(gw[name]["mean_rpm"], rel=1e-9, abs=1e-12)
        assert row["win_rms"][i] == pytest.approx(gw[name]["rmse_rpm"], rel=1e-9, abs=1e-12)
        assert row["win_max"][i] == pytest.approx(gw[name]["max_abs_rpm"], rel=1e-9, abs=1e-12)


def test_plant_L_m_axis_runs_and_gives_observer_results():
    """plant_L_m 0.9 and 1.1 (L_s, L_r moved with it, the leakages held): every case runs
    to its end and is scored, as the nominal plant is (issue 19, item 6: each was refused
    at its first plant event, the L_m, L_s and L_r events checked one at a time, and scored
    as diverged)."""
    s = parse(
        f"observers: [asmo, mras]\ntimeline: {SHORT}\n"
        "axes: {speed_rpm: [300.0], load_pu: [0.5], plant_L_m: [0.9, 1.0, 1.1]}\n"
    )
    rows = [run_case(c) for c in expand(s)]
    for r in rows:
        assert r["status"] == "ok" and r["error"] is None, (r["plant_L_m"], r["error"])
        assert r["n_samples"] == 5701 and r["J"] < 1000.0 and math.isfinite(r["e_rms"])
    # the plant differs: the observers (nominal model) see another error than at 1.0
    rms = {(r["observer"], r["plant_L_m"]): r["e_rms"] for r in rows}
    for o in ("asmo", "mras"):
        assert len({rms[o, 0.9], rms[o, 1.0], rms[o, 1.1]}) == 3


def test_plant_option_axes_run_the_plant_options_and_the_table_records_them(tmp_path):
    """Issue 18: the plant options as sweep axes. 4 short cases (saturation off/on x
    averaged/carrier PWM) through the CLI (fused loop, serial): the table holds the axis
    values; a case runs its scenario's plant options (its score equals a run of the
    simulator on the same texts bit for bit, the saturated plant's L_s on the seed's curve);
    saturation off is the plain plant's case text, and on it changes the estimate error."""
    from imdrive_ros.analysis.sweep.cli import main
    from imdrive_ros.core.scenario import Saturation, Thermal
    from imdrive_ros.sim import simulate

    spec = tmp_path / "p.yaml"
    spec.write_text(
        spec_text(f"""
        observers: [asmo]
        timeline: {SHORT}
        axes: {{speed_rpm: [300.0], load_pu: [0.5], plant_saturation: [false, true],
                plant_pwm: [average, single]}}
        """)
    )
    cases = expand(load_spec(spec))
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "0", "--no-plots"]) == 0
    table = SweepTable(out).read().to_pylist()
    rows = {(r["plant_saturation"], r["plant_pwm"]): r for r in table}
    assert sorted(rows) == [
        (False, "average"),
        (False, "single"),
        (True, "average"),
        (True, "single"),
    ]
    for r in rows.values():
        assert r["status"] == "ok" and r["n_samples"] == 5701 and math.isfinite(r["e_rms"]), r
    by = {(dict(c.axes)["plant_saturation"], dict(c.axes)["plant_pwm"]): c for c in cases}
    plain = expand(
        parse(
            f"observers: [asmo]\ntimeline: {SHORT}\naxes: {{speed_rpm: [300.0], load_pu: [0.5]}}\n"
        )
    )[0]
    assert by[False, "average"].scenario_text == plain.scenario_text  # both off: the plain plant
    beta = (0.1 / 0.9) ** (1 / 7) / 0.605  # the seed's curve: L_s -10 % at 0.605 Wb, S = 7
    for (sat, pwm), c in by.items():
        sc = C.scenario_of(c, C.params_of(c.params_text))
        assert sc.plant.pwm == (None if pwm == "average" else "single")
        assert sc.plant.saturation == (
            Saturation(7, pytest.approx(beta, rel=1e-15)) if sat else None
        )
    # the sweep's run of the saturated case is the simulator's run with its plant options
    c = by[True, "average"]
    p = C.params_of(c.params_text)
    res = simulate(p, C.scenario_of(c, p), sensored=False)
    psi, L_s = res.signals["psi_s_true"], res.signals["L_s_true"]
    L_su = p.motor.L_s
    np.testing.assert_allclose(L_s, L_su / (1.0 + (beta * psi) ** 7), rtol=1e-12)
    (w,) = C.scenario_of(c, p).windows
    m = (res.t >= w.t0) & (res.t <= w.t1)
    e = (res.signals["w_m_hat"] - res.signals["w_m"]) * M.RPM
    assert rows[True, "average"]["e_rms"] == M.window_stats(res.t, e, w.t0, w.t1).rms
    assert 0.02 < 1.0 - np.mean(L_s[m]) / L_su < 0.10  # near psi_s_nom = 0.55 Wb: ~5 % down
    # saturation changes what the observer (nameplate model) sees, with either inverter
    for pwm in ("average", "single"):
        off, on = rows[False, pwm], rows[True, pwm]
        assert abs(on["e_mean"] - off["e_mean"]) > 1e-3 * max(1.0, abs(off["e_mean"])), pwm
    # a thermal axis: the seed's constants, the axis value as the initial rise
    (hot,) = expand(
        parse(
            f"observers: [asmo]\ntimeline: {SHORT}\n"
            "axes: {speed_rpm: [300.0], plant_theta_s0: [40.0], plant_tau_scale: [0.01]}\n"
        )
    )
    th = C.scenario_of(hot, p).plant.thermal
    assert th == Thermal(0.55, 1.6, 1200.0, 1800.0, tau_scale=0.01, theta_s0=40.0)


def test_a_refused_case_is_counted_as_refused_never_diverged(tmp_path):
    """A case whose plant event makes an invalid motor (L_m x1.2 > L_s, from 0.3 s) is
    refused before its run: status refused, no score, counted apart from diverged in the
    summary and marked R on the map, never an observer's result (issue 19, item 6)."""
    from imdrive_ros.analysis.sweep import outputs as O

    s = parse(f"observers: [asmo, mras]\ntimeline: {SHORT}\naxes: {{speed_rpm: [150.0, 300.0]}}\n")
    cases = expand(s)
    bad = "  plant_events:\n  - {t: 0.3, param: L_m, scale: 1.2, ramp: 0.0}\n"
    for i in (2, 3):  # the 300 rpm point, both observers
        c = cases[i]
        text = c.scenario_text.replace("  plant_events: []\n", bad)
        assert text != c.scenario_text
        cases[i] = Case(i, c.kind, c.observer, c.axes, c.params_text, text, c.seed)
    rows = [run_case(c) for c in cases]
    assert [r["status"] for r in rows] == ["ok", "ok", "refused", "refused"]
    for r in rows[2:]:
        assert r["failed"] and not r["diverged"] and r["n_samples"] == 0
        assert math.isnan(r["e_rms"]) and math.isnan(r["run_max"])
        assert r["error"] == (
            "scenario.plant_events: the plant at sample 3000 (t = 0.3000 s) is refused: "
            "motor.L_m = 0.1098: must be < motor.L_s = 0.1004"
        )
    counts = {o["observer"]: o for o in O.per_observer(rows, s.observers)}
    for o in ("asmo", "mras"):
        assert (counts[o]["ok"], counts[o]["refused"], counts[o]["diverged"]) == (1, 1, 0)
        assert counts[o]["failed"] == 0
    # the observer results stay counted by their flags: a diverged case that also lost
    # control counts in both columns (as the robustness map's summary always did)
    both = {**rows[0], "status": "diverged", "diverged": True, "lost_control": True}
    (c,) = O.per_observer([both, rows[2]], ["asmo"])
    assert (c["ok"], c["diverged"], c["lost_control"], c["refused"]) == (0, 1, 1, 1)
    md = O.summary_md(s, rows, [], len(rows))
    # observer, cases, ok, diverged, loss of control, tripped, recovered, refused, failed
    assert "| asmo | 2 | 1 | 0 | 0 | 0 | 0 | 1 | 0 |" in md
    assert "refused: scenario.plant_events: the plant at sample 3000" in md
    marks = []
    O._grid(_Ax(marks), rows[:1] + rows[2:3], None, "speed_rpm", [None], [150.0, 300.0], _norm())
    assert [m for m in marks if not m[0].replace(".", "").isdigit()] == [("R", 1)]


class _Ax:
    """The calls _grid makes on a matplotlib Axes; texts kept as (text, row)."""

    def __init__(self, marks):
        self.marks = marks

    def text(self, ix, iy, txt, **kw):
        self.marks.append((txt, iy))

    def __getattr__(self, name):
        return lambda *a, **k: None


def _norm():
    from matplotlib.colors import LogNorm

    return LogNorm(vmin=0.01, vmax=10.0)


# ----------------------------------------------------------------------------- engine


def _failing_cases() -> list[Case]:
    """An over-current trip, a diverging ASMO, and a case whose scenario text is broken."""
    trip = parse(
        "observers: [asmo]\nset: {inverter.trip_ratio: 1.01}\n"
        "timeline: {ramp_rpm_s: 1.0e+6, t_load_ramp: 0.02, t_settle: 0.05, t_window: 0.05}\n"
        "axes: {speed_rpm: [1000.0], load_pu: [0.0]}\n"
    )
    div = parse(
        f"observers: [asmo]\nset: {{estimator.lambda_eta: 10000000.0, estimator.eta_max: 20.0}}\n"
        f"timeline: {SHORT}\n"
        "axes: {speed_rpm: [300.0], load_pu: [0.0]}\n"
    )
    (a,), (b,) = expand(trip), expand(div)
    broken = Case(
        99,
        a.kind,
        a.observer,
        a.axes,
        a.params_text,
        a.scenario_text.replace("t_end: ", "t_end: -"),
        a.seed,
    )
    return [a, b, broken]


@pytest.fixture(scope="module")
def engine():
    eng = Engine(workers=2)
    eng.start()
    eng.warm(C.warm_params(expand(load_spec(SMALL))))
    yield eng
    eng.close()


def _run(eng, cases):
    rows = []
    eng.run(cases, rows.extend)
    return sorted(rows, key=lambda r: r["key"])


def test_cluster_equals_serial_bit_for_bit(engine):
    sensored = parse(
        f"kind: sensored\nobservers: [asmo, mras]\ntimeline: {SHORT}\n"
        "axes: {speed_rpm: [300.0], load_pu: [-0.5], noise_std: [0.05]}\n"
    )
    cases = expand(load_spec(SMALL)) + _failing_cases() + expand(sensored)
    assert engine.n_workers == 2
    got = _run(engine, cases)
    want = sorted((run_case(c) for c in cases), key=lambda r: r["key"])
    assert [r["key"] for r in got] == [r["key"] for r in want] == sorted(c.key for c in cases)
    for g, w in zip(got, want):
        bad = [k for k in COMPARED if not same(g[k], w[k])]
        assert not bad, (g["observer"], dict(g.get("speed_rpm", ())), bad)
    ok = [r for r in got if r["status"] == "ok"]
    assert len(ok) == 10 and all(r["J"] < 1000 and np.isfinite(r["e_rms"]) for r in ok)

    by_key = {r["key"]: r for r in got}
    trip, div, broken = (by_key[c.key] for c in cases[8:11])
    assert trip["status"] == "tripped" and trip["tripped"] and not trip["failed"]
    assert "over-current trip" in trip["error"] and trip["J"] == 1000.0
    assert trip["t_end"] < 0.4  # the run ended at the trip
    assert div["status"] == "diverged" and div["diverged"] and div["run_max"] > 300
    assert div["J"] == 1000.0 and div["error"] is None
    assert broken["status"] == "refused" and broken["failed"] and not broken["diverged"]
    assert broken["error"].startswith("scenario.t_end = -") and broken["J"] == 1000.0


def test_worker_death_is_retried_once_then_a_failed_row(engine, tmp_path):
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    cases = expand(load_spec(SMALL))[:3]
    victim = cases[1].key
    log = str(tmp_path / "attempts")

    def dying(chunk):
        with open(log, "a") as fh:
            fh.write("".join(c.key + "\n" for c in chunk))
        if any(c.key == victim for c in chunk):
            os._exit(3)
        return run_chunk(chunk)

    import imdrive_ros.analysis.sweep.engine as E

    orig = E.run_chunk
    E.run_chunk = dying
    try:
        rows = _run(engine, cases)
    finally:
        E.run_chunk = orig
    attempts = Path(log).read_text().split()
    assert attempts.count(victim) == 2  # the first try and one retry
    (dead,) = [r for r in rows if r["key"] == victim]
    assert dead["failed"] and "worker died twice" in dead["error"]
    assert sorted(r["key"] for r in rows) == sorted(c.key for c in cases)
    assert all(r["status"] == "ok" for r in rows if r["key"] != victim)


# ----------------------------------------------------------------------------- resume


def _sweep(spec, out, *extra):
    return [
        sys.executable,
        "-m",
        "imdrive_ros.analysis.sweep",
        str(spec),
        "--out",
        str(out),
        *extra,
    ]


def test_resume_after_sigkill(tmp_path, capsys):
    spec = tmp_path / "r.yaml"
    spec.write_text(
        spec_text("""
        observers: [asmo, mras]
        timeline: {ramp_rpm_s: 1.0e+5, t_load_ramp: 0.01, t_settle: 0.01, t_window: 0.01}
        axes: {speed_rpm: [150.0, 300.0], load_pu: [0.0, 0.5], seed: [1, 2]}
        """)
    )
    cases = expand(load_spec(spec))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    table = SweepTable(out)
    p = subprocess.Popen(
        _sweep(spec, out, "--workers", "2", "--batch", "1", "--no-plots"),
        start_new_session=True,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        t_end = time.monotonic() + 120
        while len(table.parts()) < 3 and p.poll() is None and time.monotonic() < t_end:
            time.sleep(0.02)
    finally:
        os.killpg(p.pid, signal.SIGKILL)  # the sweep and its cluster, at once
        p.wait()
    before = table.keys()
    assert 3 <= len(before) < len(cases), "the kill came too late to test a resume"
    assert len(set(before)) == len(before)

    from imdrive_ros.analysis.sweep.cli import main

    assert main([str(spec), "--out", str(out), "--workers", "2"]) == 2  # never by accident
    assert "--resume to continue" in capsys.readouterr().err

    # the rerun in this process, serially (the table logic is the same for every engine)
    assert main([str(spec), "--out", str(out), "--workers", "0", "--resume", "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert f"{len(before)} already in the table, {len(cases) - len(before)} to run" in err
    keys = table.keys()
    assert len(keys) == len(set(keys)) == len(cases)  # none lost, none twice
    assert set(keys) == {c.key for c in cases}
    assert set(before) <= set(keys)

    spec.write_text(spec.read_text().replace("seed: [1, 2]", "seed: [1, 3]"))
    assert main([str(spec), "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "holds another sweep" in err and "--restart" in err and err.count("\n") == 1
    assert len(table.keys()) == len(cases)  # refused: the table is untouched


def test_a_second_run_on_a_held_out_is_refused_naming_the_holder(tmp_path):
    """Issue 19, item 3: a sweep and a --resume of it 6 s later both ran (298 rows for 200
    keys). Two processes: while a sweep runs (stopped with SIGSTOP once it has written a
    part, so it cannot end during the test), a --resume and a tuning run on its --out are
    refused (exit 2, one line naming the holder's pid); once the holder is killed
    (SIGKILL: the kernel drops the lock) the --resume runs and every key is there once."""
    spec = tmp_path / "r.yaml"
    spec.write_text(
        spec_text(f"""
        observers: [asmo, mras]
        timeline: {SHORT}
        axes: {{speed_rpm: {{from: 100.0, to: 1400.0, num: 20}}, load_pu: [0.0, 0.5]}}
        """)
    )
    n = len(expand(load_spec(spec)))
    out = tmp_path / "out"
    table = SweepTable(out)
    first = subprocess.Popen(
        _sweep(spec, out, "--workers", "0", "--batch", "1", "--no-plots"),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        t_end = time.monotonic() + 120
        while not table.parts() and first.poll() is None and time.monotonic() < t_end:
            time.sleep(0.01)
        os.killpg(first.pid, signal.SIGSTOP)
        assert first.poll() is None and table.parts(), "the first sweep ended too soon"
        cmds = [
            _sweep(spec, out, "--workers", "0", "--resume", "--no-plots"),
            [sys.executable, "-m", "imdrive_ros.cli", "tune", "--observer", "asmo"]
            + ["--train", str(spec), "--validate", str(spec), "--workers", "0"]
            + ["--out", str(out)],
        ]
        for cmd in cmds:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
            assert r.returncode == 2, r.stderr
            assert r.stderr.count("\n") == 1 and r.stdout == "", r.stderr
            assert f"--out {out}: in use by another run (pid {first.pid}, imdrive sweep" in (
                r.stderr
            )
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    done = len(table.keys())
    assert 1 <= done < n
    r = subprocess.run(
        _sweep(spec, out, "--workers", "0", "--resume", "--no-plots"),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert f"{done} already in the table, {n - done} to run" in r.stderr
    keys = table.keys()
    assert len(keys) == len(set(keys)) == n


def test_report_goal_runs_on_the_engine_equal_the_serial_ones():
    """issue 11: `imdrive report`'s G1 grid, G5 and G6 runs go through the sweep engine;
    on a 2-process LocalCluster they equal the runs in this process bit for bit."""
    from imdrive_ros.analysis.report import goal_runs
    from imdrive_ros.core.params import load_params

    p = load_params()
    serial = goal_runs(p, workers=0, log=lambda s: None, progress=False)
    dask = goal_runs(p, workers=2, log=lambda s: None, progress=False)
    assert len(serial["g1_grid"]) == 25 and len(serial["g5"]) == 8
    assert set(serial["g6_identification"]) == {"S5a", "S5b"}
    assert json.dumps(dask, sort_keys=True) == json.dumps(serial, sort_keys=True)


def test_realism_map_counts_failures_per_observer_and_the_asmo_only_draws():
    """scripts/make_realism_map.py's analysis on rows made by hand: failures are the
    statuses diverged / lost_control / tripped / recovered (a recovery counts as a failure,
    issue 20; refused and failed apart), the steady
    statistics over the ok cases, and the draws where the ASMO fails while the EKF holds."""
    import importlib.util

    spec_ = importlib.util.spec_from_file_location("mrm", ROOT / "scripts" / "make_realism_map.py")
    R = importlib.util.module_from_spec(spec_)
    spec_.loader.exec_module(R)
    spec = parse(
        "observers: [asmo, ekf]\nsampling: {mode: monte_carlo, n: 5, seed: 1}\n"
        "axes: {speed_rpm: {from: 15.0, to: 1440.0}, plant_pwm: [average, single]}\n"
    )
    status = [("diverged", "ok"), ("ok", "tripped"), ("lost_control", "ok"), ("refused", "ok")]
    status += [("recovered", "ok")]
    rows = []
    for i, c in enumerate(expand(spec)):
        st = status[i // 2][i % 2]
        rows.append(
            {**dict(c.axes), "index": c.index, "observer": c.observer, "status": st}
            | {"e_rms": float(i), "e_mean": -float(i), "run_max": 1.0, "version": "v"}
        )
    res = R.analyse(rows, spec)
    a, e = res["per_observer"]
    got = (a["failures"], a["diverged"], a["lost_control"], a["recovered"], a["refused"], a["ok"])
    assert got == (3, 1, 1, 1, 1, 1)
    assert (e["failures"], e["tripped"], e["ok"]) == (1, 1, 4)
    assert res["asmo_fails_ekf_holds"] == [0, 2, 4] and res["ekf_fails_asmo_holds"] == [1]
    assert a["rms"] == {"n": 1, "median": 2.0, "mean": 2.0, "worst": 2.0}  # its ok case: #2
    assert e["rms"]["n"] == 4 and e["rms"]["worst"] == 9.0 and e["mean_of_mean"] == -22.0 / 4
    md = R.summary_md(res, {"cases": 10, "cpu_s": 1.0, "wall_s": 1.0, "cpu_per_case": 0.125})
    assert "fails where the EKF holds (`ok`) in **3** draws" in md


def test_a_params_file_with_one_nodes_section_is_refused_by_a_sweep(tmp_path):
    """A sweep case runs one parameter set for every block, so a /controller section (the
    controller's alone in the network) was applied to the plant and the observer too:
    refused now, naming the file and the section; a /** file is taken."""
    node = tmp_path / "ctl.yaml"
    node.write_text("/controller:\n  ros__parameters:\n    motor: {R_s: 3.0}\n")
    whole = tmp_path / "all.yaml"
    whole.write_text("/**:\n  ros__parameters:\n    motor: {R_s: 1.6}\n")
    body = "observers: [asmo]\naxes: {speed_rpm: [300.0]}\nparams: [%s]\n"
    with pytest.raises(ParameterError) as err:
        parse(body % node, base_dir=tmp_path)
    msg = str(err.value)
    assert f"sweep.params[0] = {node}: section /controller applies to one node" in msg, msg
    assert parse(body % whole, base_dir=tmp_path).params_files == (str(whole),)

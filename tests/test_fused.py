"""The fused loops equal the step-by-step path bit for bit: every recorded signal, the
health list, the stop sample and the error text; and the drive's state after a run.

``simulate`` runs the fused closed loop by default and ``simulate(..., stepwise=True)``
one ``lockstep_sample`` per sample (the blocks the ROS nodes call, tests/test_nodes.py);
``run_observer`` runs the compiled compare loop, ``stepwise=True`` the per-sample calls.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from imdrive_ros import sim
from imdrive_ros.analysis.inputs import BagInputs
from imdrive_ros.analysis.run import run_observer
from imdrive_ros.core.inverter import CurrentSensor
from imdrive_ros.core.lockstep import ControllerBlock, Drive
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import load_scenario, parse_scenario
from imdrive_ros.sim import simulate

RATED = {"n_rated_rpm": 1440.0, "T_rated": 7.2}
SHORT = """scenario:
  name: short
  t_end: 0.6
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.45, 600.0]]
  load_torque: [[0.0, 0.0], [0.5, 0.0], [0.5, 5.0]]
"""
NOISY = """scenario:
  name: noisy
  t_end: 0.6
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.45, 300.0]]
  load_torque: [[0.0, 0.0], [0.5, 0.0], [0.5, 5.0]]
  sensor: {noise_std: 0.03, offset: [0.02, -0.01, 0.005], quantum: 0.01, seed: 5}
"""
RAMPS = """scenario:
  name: ramps
  t_end: 1.0
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.45, 300.0]]
  load_torque: [[0.0, 0.0], [0.5, 0.0], [0.5, 5.0]]
  plant_events:
    - {t: 0.1, param: R_r, scale: 1.5, ramp: 0.2}
    - {t: 0.2, param: R_s, scale: 0.9, ramp: 0.1}
    - {t: 0.55, param: L_m, scale: 0.95, ramp: 0.05}
    - {t: 0.6, param: J, scale: 2.0}
    - {t: 0.7, param: R_r, scale: 1.0, ramp: 0.1}
    - {t: 0.8, param: B, scale: 3.0}
    - {t: 0.8, param: L_s, scale: 1.02}
    - {t: 0.85, param: L_r, scale: 1.01, ramp: 0.02}
"""
HARD_STEP = """scenario:
  name: hard_step
  t_end: 0.05
  speed_reference: [[0.0, 0.0], [0.015, 0.0], [0.015, 1440.0]]
"""
FAST = {"controller.t_magnetise": 0.01, "controller.psi_ramp": 0.005, "estimator.gate_hold": 0.005}


def scenario(text_or_name: str, t_end: float | None = None, p=None):
    p = p or load_params()
    if "\n" in text_or_name:
        sc = parse_scenario(text_or_name, **RATED, source="test")
    else:
        sc = load_scenario(text_or_name, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    return sc if t_end is None else dataclasses.replace(sc, t_end=t_end, windows=())


def assert_same(a, b) -> None:
    """Two runs agree: every signal bit for bit, the stamps, the health list, the error."""
    assert a.signals.keys() == b.signals.keys()
    assert a.t_ns.tobytes() == b.t_ns.tobytes()
    for name in a.signals:
        x, y = a.signals[name], b.signals[name]
        if x.tobytes() != y.tobytes():
            k = int(np.flatnonzero(x.view(np.int64) != y.view(np.int64))[0])
            pytest.fail(f"{name} differs first at sample {k}: {x[k]!r} != {y[k]!r}")
    assert a.health == b.health
    assert a.error == b.error


def both(over, text, sensored, t_end=None):
    p = load_params(over)
    sc = scenario(text, t_end, p)
    fused = simulate(p, sc, sensored=sensored)
    step = simulate(p, sc, sensored=sensored, stepwise=True)
    assert_same(fused, step)
    return fused


@pytest.mark.parametrize("name", ["S1", "S3"])
@pytest.mark.parametrize("sensored", [True, False], ids=["sensored", "sensorless"])
def test_s1_s3_fused_equals_stepwise(name, sensored):
    r = both({}, name, sensored)
    assert r.error is None and r.n == 30001
    assert [h[2] for h in r.health] == [
        "magnetising: |psi_r_hat| below the gate",
        "gate hold: waiting for the flux to stay above the gate",
        "ok",
    ]


CASES = {
    # every estimator (the current model needs the measured speed)
    "asmo": ({}, SHORT, False),
    "mras": ({"estimator.type": "mras"}, SHORT, False),
    "luenberger": ({"estimator.type": "luenberger"}, SHORT, False),
    "ekf": ({"estimator.type": "ekf"}, SHORT, False),
    "smo": ({"estimator.type": "smo"}, SHORT, False),
    "current_model": ({"estimator.type": "current_model"}, SHORT, True),
    "mras_sensored_noisy": ({"estimator.type": "mras"}, NOISY, True),
    # timing and voltage options
    "delay0": ({"controller.delay": 0}, SHORT, False),
    "applied": ({"estimator.voltage_source": "applied"}, SHORT, False),
    "delay0_applied_ekf": (
        {"controller.delay": 0, "estimator.voltage_source": "applied", "estimator.type": "ekf"},
        SHORT,
        False,
    ),
    "internal_flux": ({"controller.flux_source": "internal"}, SHORT, False),
    "internal_flux_sensored": ({"controller.flux_source": "internal"}, NOISY, True),
    "dead_time_comp": (
        {"inverter.t_d": 3.0e-6, "inverter.V_on": 1.0, "controller.dead_time_comp": True},
        SHORT,
        False,
    ),
    # the gate closes again (the plant's R_s x2 against the model: the ASMO's flux collapses
    # during the fast ramp, and the drive trips afterwards; 3 us of dead time did it until
    # the ASMO modelled the dead-time voltage (design §3.6 (R11)): it holds its flux there now)
    "gate_closes": (
        {},
        SHORT + "  plant_events:\n    - {t: 0.0, param: R_s, scale: 2.0}\n",
        True,
    ),
    # sensor errors
    "noise_offset_quantum": ({}, NOISY, False),
    # limits, field weakening, flux ripple
    "limits": ({"inverter.V_dc": 150.0, "controller.I_max": 6.0}, SHORT, False),
    "fw_ripple": (
        {"controller.field_weakening": True, "inverter.V_dc": 200.0, "controller.psi_ripple": 0.1},
        SHORT,
        False,
    ),
    # plant events with ramps; the ASMO's R_s and R_r estimates
    "ramps": ({}, RAMPS, False),
    "ramps_Rs_eta": (
        {"estimator.lambda_Rs": 50.0, "estimator.lambda_eta": 2000.0},
        RAMPS,
        False,
    ),
    # the ASMO's fault: a gate still closed 1 s after the start (the text every 10 ms)
    "gate_fault": ({"estimator.gate_hold": 1.2}, SHORT.replace("0.6", "1.3", 1), True),
}


@pytest.mark.parametrize("case", list(CASES))
def test_short_runs_fused_equal_stepwise(case):
    over, text, sensored = CASES[case]
    r = both(over, text, sensored)
    if case == "gate_closes":
        assert any("gate closed" in h[2] for h in r.health)
        assert r.error is None or "over-current trip" in r.error
    else:
        assert r.error is None
    if case == "gate_fault":
        assert sum("fault: adaptation gate closed" in h[2] for h in r.health) > 20


@pytest.mark.parametrize("name", ["S5a", "S5b", "S5c", "S5d", "S5e", "S5f"])
def test_s5_plant_events_fused_equal_stepwise(name):
    both({}, name, False, t_end=1.2)


def test_over_current_trip_same_stop_and_message():
    for delay in (1, 0):
        r = both({**FAST, "inverter.trip_ratio": 1.02, "controller.delay": delay}, HARD_STEP, False)
        assert r.error is not None and "over-current trip" in r.error
        assert r.error.startswith(f"sample {r.n - 1} (t = ") and 100 < r.n < 500


def test_diverged_plant_same_error_and_samples():
    text = SHORT.replace("  load_torque:", "  plant_events: [{t: 0.35, param: J, scale: 1.0e-6}]\n"
                         "  load_torque:")  # fmt: skip
    r = both({}, text, True)
    assert r.error.startswith("sample 3501 (t = 0.3501 s): plant state diverged (|i_s| = ")
    assert r.n == 3501


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_inductance_events_of_one_sample_apply_together(scale, capsys):
    """L_m x0.9 / x1.1 with the leakages held (L_s, L_r move by the same 9.15 mH: what the
    sweep's plant_L_m builds) from t = 0: one event alone makes an invalid motor, the
    three together a valid one; fused = stepwise, to the end, no fallback (issue 19,
    item 6). The plant ran the new circuit: at standstill, magnetised (0.28-0.299 s),
    eq. (2) settles to psi_r = L_m i_s, so |psi_r|/|i_s| is the plant's L_m (within 2 %:
    the flux is still settling, 0.2-1.2 % measured), not the model's."""
    m = load_params().motor
    d = (scale - 1.0) * m.L_m
    ev = "".join(
        f"    - {{t: 0.0, param: {k}, scale: {(getattr(m, k) + d) / getattr(m, k)!r}}}\n"
        for k in ("L_s", "L_r", "L_m")
    )
    r = both(
        {}, SHORT.replace("  load_torque:", "  plant_events:\n" + ev + "  load_torque:"), False
    )
    assert r.error is None and r.n == 6001
    assert "step by step" not in capsys.readouterr().err
    k = slice(2800, 2990)
    i_s = np.hypot(r["i_a"][k], (r["i_a"][k] + 2.0 * r["i_b"][k]) / math.sqrt(3.0))
    L_m = np.mean(np.hypot(r["psi_r_a"][k], r["psi_r_b"][k]) / i_s)
    assert L_m == pytest.approx(m.L_m + d, rel=0.02)


def test_a_refused_plant_event_stops_the_run_there_without_a_notice(capsys):
    """The samples before the refused event run fused, then the run ends there with the
    plant's error, as step by step (no step-by-step run, so no notice): it names the rule."""
    text = SHORT.replace(
        "  load_torque:", "  plant_events: [{t: 0.1, param: L_m, scale: 1.2, ramp: 0.1}]\n"
        "  load_torque:"
    )  # fmt: skip
    r = both({}, text, True)
    assert "step by step" not in capsys.readouterr().err
    # L_m ramps up 20 % over 0.1 s from 0.1 s: it passes L_r (x1.059) at 0.1296 s
    assert r.n == 1296 and r.error.startswith("sample 1296 (t = 0.1296 s): motor.L_m = 0.0969")
    assert r.error.endswith("must be <= motor.L_r = 0.0969")


def test_a_patched_block_runs_step_by_step(capsys):
    """A drive whose block was replaced (here: NaN currents after 1234 samples) is not
    the fused loop's: it says so and runs it step by step (the error named as there)."""
    p = load_params()
    sc = scenario(SHORT)
    drive = Drive(p, sensored=True)
    real = drive.estimator.correct
    calls = {"n": 0}

    def broken(i_abc, w):
        calls["n"] += 1
        return real((math.nan, 0.0, 0.0) if calls["n"] > 1234 else i_abc, w)

    drive.estimator.correct = broken
    r = simulate(p, sc, sensored=True, drive=drive)
    err = capsys.readouterr().err
    assert "running step by step from sample 0: the estimator's correct is replaced" in err
    assert r.n == 1234 and "i_s_ab" in r.error


def test_a_non_finite_input_ends_the_run_and_names_the_error(capsys):
    """A NaN reaching a block inside the fused loop (here an ASMO flux set to NaN): the
    run ends there with the stepwise block's error, which names the block and the values;
    the samples before are kept."""
    p = load_params()
    sc = scenario(SHORT)
    runs = []
    for stepwise in (False, True):
        drive = Drive(p, False)
        simulate(p, dataclasses.replace(sc, t_end=0.1), sensored=False, drive=drive)
        drive.estimator.estimator.set_state(psi_r_ab=complex(math.nan, 0.0))
        runs.append(simulate(p, sc, sensored=False, drive=drive, stepwise=stepwise))
    assert_same(*runs)
    assert "step by step" not in capsys.readouterr().err  # it stopped at once: no notice
    assert runs[0].n == 0 and "controller input psi_r_hat" in runs[0].error


def test_a_non_finite_value_mid_run_ends_the_fused_run_there(capsys):
    """An infinite load-torque estimate in the ASMO's state: harmless while the gate is
    closed, the speed estimate goes non-finite when it opens. The fused loop ends the run
    there: the same result as all step by step."""
    from imdrive_ros.core.observers.asmo import ASMO_STATE

    p = load_params()
    sc = scenario(SHORT)
    runs = []
    for stepwise in (False, True):
        drive = Drive(p, False)
        drive.estimator.estimator.vectors().st[ASMO_STATE.tau_L] = math.inf
        runs.append(simulate(p, sc, sensored=False, drive=drive, stepwise=stepwise))
    assert_same(*runs)
    k = runs[0].n
    assert 2000 < k < 6000 and runs[0].error.startswith(f"sample {k} (t = ")
    assert "step by step" not in capsys.readouterr().err  # it stopped at once: no notice


def test_both_paths_record_the_one_row_of_lockstep_sig():
    """The fused loop and the stepwise path fill the row of lockstep.SIG with the one
    sample_row (every column, in its order, the same bits)."""
    from imdrive_ros.core import lockstep

    p = load_params(FAST)
    a, b = (simulate(p, scenario(HARD_STEP), stepwise=s) for s in (False, True))
    assert list(a.signals)[: len(lockstep.SIG)] == list(lockstep.COLUMNS)
    assert list(b.signals) == list(a.signals)
    assert_same(a, b)


def test_the_sample_order_is_the_contract_and_both_paths_read_it(monkeypatch):
    """lockstep.SAMPLE_ORDER is the contract's order (docs/design.md §7.1): the output
    first, correct before the controller, the voltage of t_k before predict (computed in
    the sample without delay, in flight with), the plant's advance last. Both paths run
    that one table: with another order put in its place (predict before the controller
    without delay: the estimator predicts with the zero voltage) the run changes, and the
    stepwise path and the fused loop's source (run by CPython: the compiled loop folds the
    table in at compilation) change alike."""
    from imdrive_ros.core import fused, lockstep

    S = lockstep.STEP
    for delay, row in enumerate(lockstep.SAMPLE_ORDER):
        assert sorted(row) == list(range(len(S))), row  # every step once
        at = row.index
        assert at(S.output) == 0 and at(S.advance) == len(row) - 1
        assert at(S.correct) < at(S.control) < at(S.invert)
        assert at(S.correct) < at(S.predict)
        if not delay:
            assert at(S.invert) < at(S.predict)
    p = load_params(FAST)
    sc = scenario(HARD_STEP, 0.02, p)
    over = {"controller.delay": 0}
    p0 = load_params({**FAST, **over})
    normal = simulate(p0, sc, stepwise=True)
    swapped = (S.output, S.correct, S.predict, S.control, S.invert, S.advance)
    monkeypatch.setattr(lockstep, "SAMPLE_ORDER", (swapped, lockstep.SAMPLE_ORDER[1]))
    monkeypatch.setattr(fused, "SAMPLE_ORDER", lockstep.SAMPLE_ORDER)
    monkeypatch.setattr(fused, "drive_loop", fused.drive_loop_py)
    step = simulate(p0, sc, stepwise=True)
    loop = simulate(p0, sc)
    assert_same(step, loop)
    psi, psi0 = step.signals["psi_r_hat_a"], normal.signals["psi_r_hat_a"]
    assert np.abs(psi0).max() > 0.1  # magnetising: the voltage reaches the estimate
    assert psi.tobytes() != psi0.tobytes()


def test_a_drive_runs_on_from_its_state_like_the_stepwise_one():
    """Two runs on one drive (with a state change between, as the G5 experiment does), a
    controller replaced by another ControllerBlock, noisy sensors: the fused and stepwise
    drives end in the same state and give the same second run."""
    p = load_params()
    sc1, sc2 = scenario(NOISY), scenario(SHORT.replace("[0.0, 0.0], [0.3", "[0.0, 300.0], [0.3"))
    runs = []
    for stepwise in (False, True):
        drive = Drive(p, True, CurrentSensor.from_spec(sc1.sensor))
        drive.controller = ControllerBlock(load_params({"controller.psi_s_nom": 0.5}))
        a = simulate(p, sc1, sensored=True, drive=drive, stepwise=stepwise)
        drive.estimator.estimator.set_state(w_m=drive.plant.machine.w_m + 3.0)
        b = simulate(p, sc2, sensored=True, drive=drive, stepwise=stepwise)
        runs.append((a, b, drive))
    (a1, b1, d1), (a2, b2, d2) = runs
    assert_same(a1, a2)
    assert_same(b1, b2)
    assert d1.plant.machine.state.tobytes() == d2.plant.machine.state.tobytes()
    assert (
        d1.estimator.estimator.vectors().st.tobytes()
        == d2.estimator.estimator.vectors().st.tobytes()
    )
    assert d1.v_next == d2.v_next and d1.v_ref_next == d2.v_ref_next
    assert d1.plant.sensor.noise_rows(5).tobytes() == d2.plant.sensor.noise_rows(5).tobytes()


def test_a_run_that_stops_leaves_the_drive_as_the_stepwise_one():
    p = load_params({**FAST, "inverter.trip_ratio": 1.02})
    sc = scenario(HARD_STEP)
    drives = []
    for stepwise in (False, True):
        drive = Drive(p, False, CurrentSensor(noise_std=0.01, seed=3))
        simulate(p, sc, sensored=False, drive=drive, stepwise=stepwise)
        drives.append(drive)
    d1, d2 = drives
    assert d1.inverter.tripped and d2.inverter.tripped
    assert d1.inverter.trip_message == d2.inverter.trip_message
    assert d1.plant.machine.state.tobytes() == d2.plant.machine.state.tobytes()
    assert d1.plant.sensor.noise_rows(3).tobytes() == d2.plant.sensor.noise_rows(3).tobytes()
    # a tripped drive run again stops at its first sample, with the same message
    a = simulate(p, sc, sensored=False, drive=d1)
    b = simulate(p, sc, sensored=False, drive=d2, stepwise=True)
    assert_same(a, b)
    assert a.n == 1


# ---------------------------------------------------------------- compare replay


@pytest.fixture(scope="module")
def replay_inputs():
    p = load_params()
    r = simulate(p, scenario(NOISY), sensored=False)
    s = r.signals
    clarke = lambda a, b, c: (2 / 3) * a - (b + c) / 3.0 + 1j * ((b - c) * (1 / 3**0.5))  # noqa: E731
    return (
        p,
        r,
        clarke(s["i_a"], s["i_b"], s["i_c"]),
        clarke(s["v_ref_a"], s["v_ref_b"], s["v_ref_c"]),
    )


def _inputs(p, r, i_ab, v_ab):
    return BagInputs(
        Path("<run>"), "run", p, r.t_ns, r.t, i_ab, v_ab, "command", r["w_m"], None, [], "none",
        None,
    )  # fmt: skip


@pytest.mark.parametrize("name", ["asmo", "mras", "luenberger", "ekf", "smo"])
def test_compiled_compare_replay_equals_the_per_sample_calls(replay_inputs, name):
    p, r, i_ab, v_ab = replay_inputs
    inp = _inputs(p, r, i_ab, v_ab)
    a = run_observer(name, inp)
    b = run_observer(name, inp, stepwise=True)
    for f in ("w_m", "psi_abs", "R_r", "gate"):
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f
    assert (a.samples, a.error, a.estimates_R_r) == (b.samples, b.error, b.estimates_R_r)
    assert a.error is None and a.gate.sum() > 1500
    if name == "asmo":  # the replay is the closed loop's estimate
        assert a.w_m.tobytes() == r["w_m_hat"].tobytes()


@pytest.mark.parametrize(
    "name, bad, k, text",
    [
        ("luenberger", "i", 2500, "estimator input i_s_ab = (nan, 0.0)"),
        ("asmo", "v", 2500, "estimator input v_s_ab = (inf, 1.0)"),
        ("ekf", "i", 2500, "estimator input i_s_ab = (nan, 0.0)"),
    ],
)
def test_compare_replay_with_a_bad_sample_names_it_as_before(replay_inputs, name, bad, k, text):
    """The compiled loop ends on the estimator's checks where the per-sample calls raise:
    the same samples, the same error text (the estimator's own), the same estimates."""
    p, r, i_ab, v_ab = replay_inputs
    i_bad, v_bad = i_ab.copy(), v_ab.copy()
    if bad == "i":
        i_bad[2500] = complex(math.nan, 0.0)
    elif bad == "v":
        v_bad[2500] = complex(math.inf, 1.0)
    inp = _inputs(p, r, i_bad, v_bad)
    a = run_observer(name, inp)
    b = run_observer(name, inp, stepwise=True)
    assert a.error == b.error and a.error.startswith(f"stopped at sample {k} (t = ")
    assert text in a.error, a.error
    assert a.samples == b.samples == k
    for f in ("w_m", "psi_abs", "R_r", "gate"):
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f


def test_a_trip_before_a_refused_plant_event_ends_the_run_there():
    text = HARD_STEP + "  plant_events: [{t: 0.04, param: L_m, scale: 1.2}]\n"
    r = both({**FAST, "inverter.trip_ratio": 1.02}, text, False)
    assert "over-current trip" in r.error and r.n < 400


# ---------------------------------------------------------------- a block's check, fused


def _nan_at(monkeypatch, method: str, k: int, value: float) -> None:
    """The scenario's samples of ``method`` with ``value`` at sample ``k`` (both paths)."""
    from imdrive_ros.core.scenario import Scenario

    real = getattr(Scenario, method)

    def samples(self, T_s):
        x = real(self, T_s).copy()
        x[k] = value
        return x

    monkeypatch.setattr(Scenario, method, samples)


def _no_stepwise_sample(*args):
    raise AssertionError("the run fell back to the stepwise path")


def _poison(case: str, drive: Drive) -> None:
    """Put a non-finite value in a block's state (before the second run of a drive)."""
    from imdrive_ros.core.dsfoc import DSFOC_STATE
    from imdrive_ros.core.observers.ekf import EKF_STATE

    if case == "inverter":  # the speed PI's integrator: the command is not finite
        drive.controller.dsfoc._st[DSFOC_STATE.tau_i] = math.nan
    elif case == "ekf":  # the EKF's own check of its state (a correct block's status)
        drive.estimator.estimator.vectors().st[EKF_STATE.w_r] = math.inf


@pytest.mark.parametrize(
    ("case", "over", "sensored", "text"),
    [
        ("w_ref", {}, True, "controller input w_m_ref = (nan,)"),
        ("T_L", {}, False, "plant input T_L = (inf,)"),
        ("T_L", {"controller.delay": 0, "estimator.voltage_source": "applied"}, True,
         "plant input T_L = (inf,)"),
        ("inverter", {}, False, "inverter input voltage_command = ("),
        ("inverter", {"controller.delay": 0}, True, "inverter input voltage_command = ("),
        ("ekf", {"estimator.type": "ekf"}, True, "EKF state (diverged) = ("),
    ],
)  # fmt: skip
def test_a_block_check_ends_the_fused_run_as_the_stepwise_one(
    case, over, sensored, text, monkeypatch, capsys
):
    """A non-finite input meets a block's check mid-run: the fused loop ends the run there
    itself (no step-by-step run, no notice), with the stepwise run's samples, health and
    error text (the block's own message, from the one formatter), and leaves the drive
    as the stepwise run does (the sample's partial work included)."""
    p = load_params(over)
    sc = scenario(SHORT)
    k = 2345
    if case == "w_ref":
        _nan_at(monkeypatch, "speed_reference_samples", k, math.nan)
    elif case == "T_L":
        _nan_at(monkeypatch, "load_torque_samples", k, math.inf)
    runs, drives = [], []
    for stepwise in (False, True):
        drive = Drive(p, sensored, CurrentSensor(noise_std=0.01, seed=4))
        if case in ("inverter", "ekf"):  # a first run, then the state poisoned
            simulate(p, scenario(SHORT, 0.2345), sensored=sensored, drive=drive)
            _poison(case, drive)
        with monkeypatch.context() as m:
            if not stepwise:  # the fused run calls no stepwise sample (no fallback)
                m.setattr(sim, "lockstep_sample", _no_stepwise_sample)
            runs.append(simulate(p, sc, sensored=sensored, drive=drive, stepwise=stepwise))
        drives.append(drive)
    assert "step by step" not in capsys.readouterr().err
    a, b = runs
    assert_same(a, b)
    assert a.n == k if case in ("w_ref", "T_L") else a.n < k
    assert a.error.startswith(f"sample {a.n} (t = ") and text in a.error
    assert a.error.endswith(": must be finite (NaN or inf received)")
    d1, d2 = drives
    assert d1.plant.machine.state.tobytes() == d2.plant.machine.state.tobytes()
    for v1, v2 in zip(d1.estimator.estimator.vectors(), d2.estimator.estimator.vectors()):
        assert v1.tobytes() == v2.tobytes()
    assert d1.controller.dsfoc._st.tobytes() == d2.controller.dsfoc._st.tobytes()
    assert d1.controller.dsfoc.telemetry.tobytes() == d2.controller.dsfoc.telemetry.tobytes()
    assert repr((d1.v_next, d1.v_ref_next)) == repr((d2.v_next, d2.v_ref_next))
    assert d1.plant.sensor.noise_rows(3).tobytes() == d2.plant.sensor.noise_rows(3).tobytes()


def test_a_check_in_the_sample_that_tripped_leaves_the_trip_as_the_stepwise_run(monkeypatch):
    """The inverter trips in the sample whose plant input then fails its check: the run
    ends with the plant's error, and the inverter has latched the trip with its message,
    as the stepwise drive has."""
    p = load_params({**FAST, "inverter.trip_ratio": 1.02})
    sc = scenario(HARD_STEP)
    k = simulate(p, sc, sensored=False, stepwise=True).n - 1  # the sample that trips
    _nan_at(monkeypatch, "load_torque_samples", k, math.nan)
    runs, drives = [], []
    for stepwise in (False, True):
        drive = Drive(p, False)
        runs.append(simulate(p, sc, sensored=False, drive=drive, stepwise=stepwise))
        drives.append(drive)
    assert_same(*runs)
    assert runs[0].n == k and "plant input T_L = (nan,)" in runs[0].error
    d1, d2 = drives
    assert d1.inverter.tripped and d2.inverter.tripped
    assert d1.inverter.trip_message == d2.inverter.trip_message != ""
    assert d1.plant.machine.state.tobytes() == d2.plant.machine.state.tobytes()

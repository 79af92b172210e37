"""The estimator interface and its first member, the current-model flux observer."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from imdrive_ros.core.observers import AdaptationGate, CurrentModelObserver, Estimator
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import load_scenario, parse_scenario
from imdrive_ros.sim import simulate


@pytest.fixture(scope="module")
def params():
    return load_params({"estimator.type": "current_model"})


@pytest.fixture(scope="module")
def s1(params):
    sc = load_scenario("S1", n_rated_rpm=1440.0, T_rated=7.2)
    return simulate(params, sc, sensored=True)


def _i_ab(r):
    return (
        (2 / 3) * r["i_a"] - (r["i_b"] + r["i_c"]) / 3 + 1j * (r["i_b"] - r["i_c"]) / math.sqrt(3)
    )


def test_current_model_implements_the_interface(params):
    obs = CurrentModelObserver(params)
    assert isinstance(obs, Estimator)
    est = obs.correct(1.0 + 0.5j, 10.0)
    assert est.w_m == 10.0 and est.i_s_ab == 1.0 + 0.5j and est.R_r == params.motor.R_r
    obs.predict(0j)


def test_exact_parameters_track_true_rotor_flux_and_torque(s1):
    r = s1
    psi = r["psi_r_a"] + 1j * r["psi_r_b"]
    psi_hat = r["psi_r_hat_a"] + 1j * r["psi_r_hat_b"]
    for w in r.scenario.windows:
        m = (r.t >= w.t0) & (r.t <= w.t1)
        mag = np.abs(np.abs(psi_hat[m]) / np.abs(psi[m]) - 1.0)
        ang = np.abs(np.angle(psi_hat[m] / psi[m]))
        assert mag.max() < 2e-3, (w.name, mag.max())
        assert np.degrees(ang.max()) < 0.1, (w.name, np.degrees(ang.max()))
        te_err = np.abs(r["T_e_hat"][m] - r["T_e"][m]).max()
        assert te_err < 0.01 * 7.2, (w.name, te_err)


def test_rotor_resistance_detuning_biases_the_flux_as_theory_says(params):
    """Plant R_r x1.5, model nominal: in steady state the current model gives
    psi_hat = eta_hat·L_m·i_s/(eta_hat + j·w_sl) with the true slip frequency w_sl."""
    text = """scenario:
  name: rr_detuned
  t_end: 1.6
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.6, 300.0]]
  load_torque: [[0.0, 0.0], [0.8, 0.0], [0.8, 7.2]]
  plant_events: [{t: 0.0, param: R_r, scale: 1.5}]
  windows: [{name: loaded, t0: 1.3, t1: 1.6}]
"""
    sc = parse_scenario(text, n_rated_rpm=1440.0, T_rated=7.2, source="rr")
    r = simulate(params, sc, sensored=True)
    m = (r.t >= 1.3) & (r.t <= 1.6)
    psi = (r["psi_r_a"] + 1j * r["psi_r_b"])[m]
    psi_hat = (r["psi_r_hat_a"] + 1j * r["psi_r_hat_b"])[m]
    i_s = _i_ab(r)[m]
    w_e = np.gradient(np.unwrap(np.angle(psi)), r.t[m])
    w_sl = w_e - params.motor.n_p * r["w_m"][m]
    eta_hat = params.motor.eta
    ratio = psi_hat / (params.motor.L_m * i_s)
    expect = eta_hat / (eta_hat + 1j * w_sl)
    assert np.median(np.abs(ratio / expect - 1.0)) < 0.01
    # and the bias is real: the estimate is clearly off the true flux
    assert np.degrees(np.median(np.abs(np.angle(psi_hat / psi)))) > 2.0


def test_adaptation_gate_relative_level_hysteresis_and_hold():
    g = AdaptationGate(psi_r_nom=0.5, ratio=0.5, hysteresis=0.1, hold=0.01, T_s=1e-3)
    states = [g.update(0.3) for _ in range(9)]
    assert not any(states) and "hold" in g.reason
    assert g.update(0.3) and g.reason == "ok"  # 10th sample above 0.25 Wb
    assert g.update(0.23)  # inside the hysteresis band (0.225)
    assert not g.update(0.22) and "closed" in g.reason
    # a drive run at a lower flux (0.6 of nominal) still opens the relative gate
    low = AdaptationGate(psi_r_nom=0.5, ratio=0.5, hysteresis=0.1, hold=0.0, T_s=1e-3)
    assert low.update(0.6 * 0.5)


def test_gate_opens_after_magnetisation_in_s1(s1, params):
    h = s1.health
    assert h[0][1] is False and "magnetising" in h[0][2]
    opened = [k for k, g, reason in h if g]
    assert opened, h
    t_open = opened[0] * params.drive.T_s
    psi_hat = np.hypot(s1["psi_r_hat_a"], s1["psi_r_hat_b"])
    t_cross = s1.t[np.flatnonzero(psi_hat > 0.5 * params.psi_r_nom)[0]]
    assert t_open == pytest.approx(t_cross + params.estimator.gate_hold, abs=2e-4)


def test_every_estimator_is_on_the_one_base_with_its_registry_row():
    """All observers share ObserverBase; their name and needs_speed are the registry's."""
    from imdrive_ros.core.observers import ESTIMATORS
    from imdrive_ros.core.observers.base import ObserverBase

    p = load_params()
    for name, info in ESTIMATORS.items():
        est = info.make(p)
        assert isinstance(est, ObserverBase) and isinstance(est, Estimator), name
        assert est.name == name and est.needs_speed is info.needs_speed, name
        assert est.gate.on_level == p.estimator.psi_gate * p.psi_r_nom, name
    assert [n for n, e in ESTIMATORS.items() if e.needs_speed] == ["current_model"]


# ------------------------------------------------- the specs and what is generated from them
def test_generated_files_are_current():
    """The registry's table, the dispatch of observers/blocks.py and the observer list of
    config/seed_motor.yaml are what `python -m imdrive_ros.core.observers.generate`
    writes from the observers' specs (a new or changed spec without the generator run
    fails here, not silently in the fused loop)."""
    from imdrive_ros.core.observers import generate

    assert [str(p) for p in generate.stale()] == []
    found = generate.discover()
    from imdrive_ros.core.registry import ESTIMATORS

    assert sorted(found) == sorted(ESTIMATORS)  # every module with a SPEC has its row
    for name, (module, spec) in found.items():
        cls = getattr(__import__(f"imdrive_ros.core.observers.{module}", fromlist=["x"]), spec.cls)
        assert cls.spec is spec and cls.name == name, name


def test_unknown_kind_is_an_error_not_another_observers_kernels():
    """The fused loops' dispatch refuses a kind no observer has (ValueError naming the
    generator), for correct and predict, compiled or not; a class whose observer is not
    in the registry yet gets such a kind."""
    from imdrive_ros.core.observers import blocks
    from imdrive_ros.core.observers.base import ObserverBase

    est = CurrentModelObserver(load_params())
    st, c, g, gc, o = est.vectors()
    before = [a.copy() for a in (st, c, g, gc, o)]
    for fn in (blocks.estimator_correct, blocks.estimator_correct_py):
        with pytest.raises(ValueError, match="no observer has it.*generate"):
            fn(-1.0, st, c, g, gc, 1.0, 0.0, 0.0, o)
    for fn in (blocks.estimator_predict, blocks.estimator_predict_py):
        with pytest.raises(ValueError, match="no observer has it.*generate"):
            fn(99.0, st, c, g, gc, 1.0, 0.0)
    assert all(np.array_equal(a, b) for a, b in zip(before, (st, c, g, gc, o)))  # untouched

    spec = dataclasses.replace(CurrentModelObserver.spec, name="not_generated_yet")

    class Toy(ObserverBase, spec=spec):
        pass

    assert Toy.kind == -1.0 and Toy.name == "not_generated_yet"


def test_loading_params_imports_no_kernels():
    """`import imdrive_ros.core.params` (and the registry, the specs' light module) loads
    neither numba nor an observer module: the CLI parses and checks parameters without
    the kernels (measured with python -X importtime: 0.13 s against 1.4 s with them)."""
    code = (
        "import sys, imdrive_ros.core.params, imdrive_ros.core.registry, "
        "imdrive_ros.core.observers.spec\n"
        "bad = [m for m in sys.modules if m.split('.')[0] == 'numba' or m.startswith("
        "'imdrive_ros.core.observers.') and m != 'imdrive_ros.core.observers.spec' "
        "or m == 'imdrive_ros.core._kernels']\n"
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr

"""The observers' model of the inverter's dead-time voltage (docs/design.md §3.6 (R11),
docs/asmo_dead_time.md).

* the voltage it takes off the command is the one the averaging inverter takes off: with
  ideal current sensors the prediction integrates the applied voltage, sample by sample,
  with compensation off and on, with the one-sample delay and without;
* the break it removes: at standstill under 2 us of dead time the ASMO without the model
  (the study constant ``dv_dead = 0``) leaves the adaptation gate with a speed error above
  the rated slip, with it the estimate stays within a few rpm;
* fed the applied voltage there is nothing to subtract.
"""

from __future__ import annotations

import numpy as np
import pytest

from imdrive_ros.analysis.stability.closed import simulate_with
from imdrive_ros.core.lockstep import Drive, lockstep_sample
from imdrive_ros.core.metrics import RPM
from imdrive_ros.core.observers.base import BASE_CONST, BASE_STATE
from imdrive_ros.core.params import load_params
from imdrive_ros.core.registry import ESTIMATORS, make_estimator
from imdrive_ros.core.scenario import parse_scenario
from imdrive_ros.core.transforms import abc_to_ab

RATED = {"n_rated_rpm": 1440.0, "T_rated": 7.2}
# the maps' timeline (analysis.experiments.steady_timeline): magnetise and hold zero speed
# until 0.3 s, ramp at 2880 rpm/s to 175 rpm
START = """scenario:
  name: dead_time_start
  t_end: 0.5
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.3608, 175.0]]
  load_torque: [[0.0, 0.0]]
"""
# the rated slip, the loss-of-track test's speed error (R10): 59 rpm for the seed motor
LOST_RPM = 59.0


@pytest.mark.parametrize("comp", [False, True], ids=["comp_off", "comp_on"])
@pytest.mark.parametrize("delay", [1, 0])
def test_the_model_is_the_voltage_the_inverter_takes_off(comp, delay):
    p = load_params(
        {"inverter.t_d": 2.0e-6, "controller.dead_time_comp": comp, "controller.delay": delay}
    )
    d = Drive(p, sensored=False)
    g = d.estimator.estimator.vectors().g  # (R11) lives in the state every observer shares
    e = p.inverter.V_dc * p.inverter.t_d / p.drive.T_s
    err = []
    for k in range(4000):  # magnetising, the gate opening, the start of a ramp
        io = lockstep_sample(d, 0.0 if k < 2500 else (k - 2500) * 1e-4 * 300.0, 0.0)
        gap = abc_to_ab(*io.v_ref_abc) - abc_to_ab(*io.v_abc)  # command less applied
        err.append(abs(complex(g[BASE_STATE.vd_re], g[BASE_STATE.vd_im]) - gap))
        if k == 3999:
            assert abs(gap) > 0.9 * e  # the dead time is there (4/3·e on a phase axis)
    assert max(err) < 1e-9 * e


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_at_standstill_the_dead_time_no_longer_kicks_the_estimate(seed):
    # sensor noise (0.02 A) sets the start's current angle off the phase axes, where the
    # dead-time vector (on the nearest phase axis) has a part across i_s (asmo_dead_time.md §2)
    p = load_params({"inverter.t_d": 2.0e-6})
    text = START + f"  sensor: {{noise_std: 0.02, seed: {seed}}}\n"
    sc = parse_scenario(text, **RATED, source="test")
    out = {}
    for tag, const in (("model", None), ("without", {"dv_dead": 0.0})):
        r, _ = simulate_with(p, sc, const)
        e = (r.signals["w_m_hat"] - r.signals["w_m"]) * RPM
        out[tag] = float(np.max(np.abs(e[r.t <= 0.3])))  # until the ramp starts
    assert out["without"] > LOST_RPM, out  # the break: 1050-1520 rpm measured
    assert out["model"] < 0.5 * LOST_RPM, out  # 3.5-15 rpm measured (noise)


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_every_observer_gets_the_model_and_none_when_fed_the_applied_voltage(name):
    """(R11) is the observers' input, not the ASMO's alone: every observer's shared
    constants carry it (the baselines are compared on the same voltage), and none is
    subtracted from the applied voltage."""
    p = load_params({"inverter.t_d": 2.0e-6, "estimator.type": name})
    assert make_estimator(p).vectors().gc[BASE_CONST.dv_dead] == pytest.approx(
        320.0 * 2e-6 / 1e-4, rel=1e-12
    )
    q = load_params(
        {"inverter.t_d": 2.0e-6, "estimator.voltage_source": "applied", "estimator.type": name}
    )
    assert make_estimator(q).vectors().gc[BASE_CONST.dv_dead] == 0.0
    r = load_params({"inverter.t_d": 2.0e-6, "inverter.V_on": 0.5, "estimator.type": name})
    assert make_estimator(r).vectors().gc[BASE_CONST.dv_dead] == pytest.approx(
        320.0 * 2e-6 / 1e-4 + 0.5, rel=1e-12
    )

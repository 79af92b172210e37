"""The plant-realism options of the scenario's ``plant`` (docs/design.md §1.1-1.2, issue 18).

Each expected value is computed here, independently of the kernel:

* saturation off in effect (beta = 0): the Γ-model plant (S1)-(S5) is the T-model (1)-(5)
  in other coordinates, so the two agree to rounding;
* the saturated steady state at a held speed against the operating point solved by hand
  from the Γ-model equations in the synchronous frame (bisection on |psi_s|);
* the thermal model's final temperatures against the loss balance theta = R_th·P (the
  losses from the T-circuit's steady currents) and its exponential approach;
* R(theta) (T3) as the plant's DC current at a hot start;
* carrier PWM: the period average of the switched voltages against the command, the dead
  time against the averaged inverter's model, and the RK4 error of one switched period
  against its exact (matrix-exponential) solution, falling as h^4;
* fused = stepwise and network = offline bit for bit with each option on, and the compiled
  plant kernels = their Python source (IMDRIVE_NO_JIT=1 in a subprocess).
"""

from __future__ import annotations

import cmath
import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imdrive_ros import topics as T
from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.machine import InductionMachine
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import (
    ALPHA_AL,
    ALPHA_CU,
    PlantSpec,
    Saturation,
    Thermal,
    load_run,
    load_scenario,
    parse_scenario,
)
from imdrive_ros.sim import simulate

P = load_params()
MOTOR = P.motor
HELD = dataclasses.replace(MOTOR, J=1.0e6, B=0.0)  # the speed held by the inertia
RATED = {"n_rated_rpm": 1440.0, "T_rated": 7.2}
W_E = 2.0 * math.pi * 50.0
SEED_SAT = Saturation(7, (0.1 / 0.9) ** (1.0 / 7.0) / 0.605)  # S8's knee


def zoh(V: float, w_e: float, T_s: float):
    """Midpoint-sampled staircase of V·e^{jω t}, amplitude-corrected (tests/test_machine.py)."""
    x = 0.5 * w_e * T_s
    V_c = V * x / math.sin(x)
    return lambda k: V_c * cmath.exp(1j * w_e * (k + 0.5) * T_s)


def run(m: InductionMachine, v, T_L: float, T_s: float, n: int, k0: int = 0) -> int:
    for k in range(k0, k0 + n):
        m.step(v(k), T_L, T_s)
    return k0 + n


# ------------------------------------------------------------------ saturation


def test_saturation_with_beta_zero_equals_the_linear_plant():
    """beta = 0: L_s(psi_s) = L_su, the Γ-model plant is the T-model one to rounding over a
    direct-on-line start (every state, the torque and the stator flux)."""
    lin = InductionMachine(MOTOR)
    gam = InductionMachine(MOTOR, plant=PlantSpec(Saturation(7, 0.0)))
    assert gam.saturation and not lin.saturation
    v = zoh(180.0, W_E, 1.0e-4)
    rows = []
    for k in range(3000):
        lin.step(v(k), 2.0, 1.0e-4)
        gam.step(v(k), 2.0, 1.0e-4)
        rows.append(
            [(m.i_s_ab, m.psi_r_ab, m.psi_s_ab, m.i_r_ab, m.T_e, m.w_m) for m in (gam, lin)]
        )
    got, want = (np.array([r[j] for r in rows]) for j in (0, 1))
    # the error of each signal relative to its size over the run
    worst = np.max(np.abs(got - want), axis=0) / np.max(np.abs(want), axis=0)
    assert lin.w_m > 50.0  # it ran up
    assert np.all(worst < 1e-12), worst
    assert gam.L_s_true == MOTOR.L_s
    with pytest.raises(ValueError, match="the Γ-model fluxes"):
        gam.i_s_ab = 1.0 + 0j  # not a state with saturation on


def gamma_operating_point(sat: Saturation, V: float, w_e: float, w_r: float):
    """The Γ-model steady state (S1)-(S3) in the synchronous frame, solved here: with
    i_R = -j w_sl psi_s/(R_R + j w_sl L_sig) the stator equation reads
    V = psi_s·[j w_e + R_s (1/L_M(|psi_s|) + j w_sl/(R_R + j w_sl L_sig))]; bisection on |psi_s|."""
    m = MOTOR
    gam = m.L_s / m.L_m
    L_sig = gam * gam * m.L_r - m.L_s
    R_R = gam * gam * m.R_r
    w_sl = w_e - w_r
    y_R = 1j * w_sl / (R_R + 1j * w_sl * L_sig)

    def bracket(a: float) -> complex:
        L_M = m.L_s / (1.0 + (sat.beta * a) ** sat.S)
        return 1j * w_e + m.R_s * (1.0 / L_M + y_R)

    lo, hi = 0.01, 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid * abs(bracket(mid)) < V:
            lo = mid
        else:
            hi = mid
    psi_s = V / bracket(0.5 * (lo + hi))
    L_M = m.L_s / (1.0 + (sat.beta * abs(psi_s)) ** sat.S)
    i_R = -y_R * psi_s
    i_s = psi_s / L_M - i_R
    T_e = 1.5 * m.n_p * (psi_s.conjugate() * i_s).imag
    return psi_s, i_s, T_e, L_M


def test_saturated_steady_state_matches_the_hand_solved_operating_point():
    """At 50 Hz, 3 % slip held, |psi_s| about 0.63 Wb (on the knee: L_s 14 % below L_su):
    |i_s|, T_e, |psi_s| and L_s(psi_s) of the plant within 0.1 % of the hand-solved point,
    which differs from the unsaturated one by more than 10 % in current."""
    T_s = 2.0e-5
    V = 205.0
    w_r = 0.97 * W_E
    psi_s, i_s, T_e, L_M = gamma_operating_point(SEED_SAT, V, W_E, w_r)
    _psi0, i_lin, _T0, _L0 = gamma_operating_point(Saturation(7, 0.0), V, W_E, w_r)
    assert abs(i_s) > 1.1 * abs(i_lin) and L_M < 0.9 * MOTOR.L_s  # saturation matters here
    m = InductionMachine(HELD, w_m0=w_r / MOTOR.n_p, plant=PlantSpec(SEED_SAT))
    v = zoh(V, W_E, T_s)
    k = run(m, v, 0.0, T_s, int(1.0 / T_s))  # >10 rotor time constants
    got_i, got_T, got_psi, got_L = [], [], [], []
    for _ in range(int(0.02 / T_s)):  # one period: average out the ZOH ripple
        k = run(m, v, 0.0, T_s, 1, k)
        got_i.append(abs(m.i_s_ab))
        got_T.append(m.T_e)
        got_psi.append(abs(m.psi_s_ab))
        got_L.append(m.L_s_true)
    for got, want in (
        (np.mean(got_i), abs(i_s)),
        (np.mean(got_T), T_e),
        (np.mean(got_psi), abs(psi_s)),
        (np.mean(got_L), L_M),
    ):
        assert abs(got - want) < 1e-3 * abs(want), (got, want)


# ------------------------------------------------------------------ thermal


def ec_currents(m, V: float, w_e: float, s: float):
    """T-circuit steady currents (peak phasors) at slip s."""
    L_ls, L_lr = m.L_s - m.L_m, m.L_r - m.L_m
    Z_m = 1j * w_e * m.L_m
    Z_r = m.R_r / s + 1j * w_e * L_lr
    I_s = V / (m.R_s + 1j * w_e * L_ls + Z_m * Z_r / (Z_m + Z_r))
    return I_s, -I_s * Z_m / (Z_m + Z_r)


def test_thermal_rises_follow_the_loss_balance_and_the_exponential_approach():
    """Constant losses (resistances frozen: alpha = 0; speed held; 50 Hz, 4 % slip): each
    rise approaches R_th·P (P = (3/2) R |i|² from the T-circuit's currents) as
    theta(t) = R_th·P·(1 - e^{-t/tau}) within 1e-4 of R_th·P, the plant started on the
    electrical steady state."""
    T_s = 2.0e-5  # the ZOH's sideband current (test_machine.py) below 1e-4 of the losses
    th = Thermal(0.55, 1.6, 0.4, 0.7, alpha_s=0.0, alpha_r=0.0)
    s = 0.04
    m = InductionMachine(HELD, w_m0=(1 - s) * W_E / MOTOR.n_p, plant=PlantSpec(None, th))
    I_s, I_r = ec_currents(MOTOR, 180.0, W_E, s)
    m.i_s_ab, m.psi_r_ab = I_s, MOTOR.L_m * I_s + MOTOR.L_r * I_r  # on the steady state
    want_s = th.R_th_s * 1.5 * MOTOR.R_s * abs(I_s) ** 2
    want_r = th.R_th_r * 1.5 * MOTOR.R_r * abs(I_r) ** 2
    v = zoh(180.0, W_E, T_s)
    k = 0
    errs = []
    for t in (0.5, 1.0, 2.0, 5.0):
        k = run(m, v, 0.0, T_s, int(round(t / T_s)) - k, k)
        for got, want, tau in ((m.theta_s, want_s, th.tau_s), (m.theta_r, want_r, th.tau_r)):
            errs.append(abs(got - want * (1.0 - math.exp(-t / tau))) / want)
    assert max(errs) < 1e-4, errs
    assert m.R_s_true == MOTOR.R_s and m.R_r_true == MOTOR.R_r  # alpha = 0


def test_resistances_follow_the_temperature_law():
    """A hot start (stator +40 K, rotor +75 K, time constants so long the rises stay):
    R = R_nom (1 + alpha theta) (T3), R_s x 1.157, R_r x 1.302, and the plant runs on them:
    its DC current at standstill is V/R_s(theta_s)."""
    th = Thermal(0.55, 1.6, 1.0e9, 1.0e9, theta_s0=40.0, theta_r0=75.0)
    m = InductionMachine(MOTOR, plant=PlantSpec(None, th))
    assert m.R_s_true == pytest.approx(MOTOR.R_s * (1 + ALPHA_CU * 40.0), rel=1e-15)
    assert m.R_r_true == pytest.approx(MOTOR.R_r * (1 + ALPHA_AL * 75.0), rel=1e-15)
    assert round(m.R_s_true / MOTOR.R_s, 3) == 1.157 and round(m.R_r_true / MOTOR.R_r, 3) == 1.302
    run(m, lambda k: 10.0 + 0j, 0.0, 1.0e-4, 20000)  # DC: no torque, the shaft stays
    assert m.i_s_ab.real == pytest.approx(10.0 / m.R_s_true, rel=1e-6) and abs(m.w_m) < 1e-12
    assert m.theta_s == pytest.approx(40.0, rel=1e-6)


def test_the_thermal_model_off_and_on_with_cold_motor_and_no_current():
    """No current, no heat: a cold motor stays at rise 0 and equals the linear plant bit
    for bit at rest (no losses, no parameter change)."""
    m = InductionMachine(MOTOR, plant=PlantSpec(None, Thermal(0.55, 1.6, 1.0, 1.0)))
    run(m, lambda k: 0j, 0.0, 1.0e-4, 100)
    assert m.theta_s == 0.0 and m.theta_r == 0.0 and m.i_s_ab == 0j


# ------------------------------------------------------------------ equalities


FAST = {"controller.t_magnetise": 0.05, "controller.psi_ramp": 0.02, "estimator.gate_hold": 0.02}


def _same(a, b):
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        assert a.signals[name].tobytes() == b.signals[name].tobytes(), name
    assert a.health == b.health and a.error == b.error


@pytest.mark.parametrize("sid", ["S8", "S9", "S7", "S7c"])
def test_fused_equals_stepwise_with_each_option_on(sid):
    params, sc = load_run(sid, FAST)
    sc = dataclasses.replace(sc, t_end=1.2, windows=())
    fused = simulate(params, sc, sensored=False)
    step = simulate(params, sc, sensored=False, stepwise=True)
    assert fused.error is None and fused.n == sc.n_samples(params.drive.T_s)
    _same(fused, step)


def test_saturation_and_thermal_together_fused_equals_stepwise():
    params, sc = load_run("S9", FAST)
    plant = dataclasses.replace(sc.plant, saturation=SEED_SAT, pwm="double")
    sc = dataclasses.replace(sc, t_end=1.2, windows=(), plant=plant)
    _same(simulate(params, sc, sensored=True), simulate(params, sc, sensored=True, stepwise=True))


_KERNEL_RUN = r"""
import cmath, sys
from imdrive_ros.core import _kernels
from imdrive_ros.core.machine import InductionMachine
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import PlantSpec, Saturation, Thermal
assert _kernels.JIT == (sys.argv[1] == "jit")
beta = (0.1 / 0.9) ** (1.0 / 7.0) / 0.605
th = Thermal(0.55, 1.6, 0.3, 0.5, theta_s0=10.0, theta_r0=20.0)
p = load_params({"inverter.t_d": 2.0e-6, "inverter.V_on": 1.0})
out = []
for plant in (
    PlantSpec(Saturation(7, beta)),
    PlantSpec(None, th),
    PlantSpec(Saturation(7, beta), th),
    PlantSpec(pwm="single"),
    PlantSpec(Saturation(7, beta), th, "double"),
):
    m = InductionMachine(p.motor, substeps=2, plant=plant, inverter=p.inverter)
    for k in range(1500):
        v = 210.0 * cmath.exp(1j * 314.159 * k * 1e-4)
        if m.pwm:
            m.step_abc((v.real, -0.5 * v.real + 0.866 * v.imag, -0.5 * v.real - 0.866 * v.imag), 3.0, 1.0e-4)
        else:
            m.step(v, 3.0, 1.0e-4)
    out += [m._x.tobytes().hex(), float(m.T_e).hex()]
print(" ".join(out))
"""


def test_compiled_plant_equals_its_python_source():
    """The Γ-model and thermal kernels compiled = their Python source, bit for bit."""
    env = dict(os.environ, IMDRIVE_NO_JIT="1")
    root = Path(__file__).resolve().parents[1]
    py = subprocess.run(
        [sys.executable, "-c", _KERNEL_RUN, "py"], env=env, cwd=root, capture_output=True, text=True
    )
    assert py.returncode == 0, py.stderr
    jit = subprocess.run(
        [sys.executable, "-c", _KERNEL_RUN, "jit"], cwd=root, capture_output=True, text=True
    )
    assert jit.returncode == 0, jit.stderr
    assert py.stdout == jit.stdout


# ------------------------------------------------------------------ scenarios


def test_s8_and_s9_load_with_their_plant_and_overlay():
    p8, s8 = load_run("S8")
    assert s8.plant.saturation == SEED_SAT and s8.plant.thermal is None
    assert p8.controller.psi_s_nom == 0.605 and p8.motor == MOTOR  # the observers' model kept
    assert load_run("S8", {"controller.psi_s_nom": 0.5})[0].controller.psi_s_nom == 0.5
    p9, s9 = load_run("S9")
    th = s9.plant.thermal
    assert p9 == P and s9.plant.saturation is None
    assert (th.theta_s0, th.theta_r0, th.tau_scale) == (40.0, 75.0, 0.01)
    assert load_run("S1") == (P, load_scenario("S1", **RATED))  # no plant, no overlay


def _parse(plant: str) -> None:
    parse_scenario(
        f"scenario:\n  t_end: 1.0\n  speed_reference: [[0.0, 0.0]]\n  {plant}\n",
        **RATED,
        source=str(Path(__file__)),
    )


@pytest.mark.parametrize(
    "text, message",
    [
        ("plant: {saturation: {S: 7.5, psi: 0.6, drop: 0.1}}", "scenario.plant.saturation.S = 7.5"),
        ("plant: {saturation: {S: 7, psi: 0.6, drop: 1.0}}", "scenario.plant.saturation.drop"),
        ("plant: {saturation: {S: 7, psi: 0.6}}", "scenario.plant.saturation.drop = (missing)"),
        ("plant: {thermal: {R_th_s: 1.0, R_th_r: 1.0, tau_s: 0.0, tau_r: 1.0}}", "tau_s = 0.0"),
        (
            "plant: {thermal: {R_th_s: 1.0, R_th_r: 1.0, tau_s: 1.0, tau_r: 1.0, theta_s0: -5.0}}",
            "theta_s0 = -5.0",
        ),
        ("plant: {magnets: true}", "scenario.plant.magnets"),
        ("params: [no_such_file.yaml]", "scenario.params[0] = 'no_such_file.yaml'"),
    ],
)
def test_bad_plant_and_params_keys_are_named(text, message):
    with pytest.raises(ParameterError, match=None) as exc:
        _parse(text)
    assert message in str(exc.value)


def test_s9_drifts_hotter_under_rated_load():
    """S9 (offline, sensored, fused): the rises climb under the rated load from the hot
    start (time constants 12 s and 18 s), so R_s and R_r drift away from the nameplate."""
    params, sc = load_run("S9")
    sc = dataclasses.replace(sc, t_end=3.0, windows=())
    from imdrive_ros.core.inverter import CurrentSensor
    from imdrive_ros.core.lockstep import Drive

    d = Drive(params, True, CurrentSensor.from_spec(sc.sensor), sc.plant)
    r = simulate(params, sc, sensored=True, drive=d)
    m = d.plant.machine
    assert r.error is None
    assert 40.0 < m.theta_s < 70.0 and m.R_s_true > 1.157 * MOTOR.R_s
    assert abs(r.signals["w_m"][-1] * 30 / math.pi - 1440.0) < 5.0


def test_the_node_network_equals_the_offline_run_with_both_options_on(ros_domain, tmp_path):
    """The plant node applies the scenario's plant options as the offline simulator does:
    the network's messages equal the offline bag's bit for bit (one process, 501 samples,
    carrier PWM with a 2 us dead time, saturation and a fast-heating thermal model on, with
    an R_r plant event), the truth topics included."""
    pytest.importorskip("rclpy")
    import test_nodes as tn  # the network helpers of tests/test_nodes.py

    from imdrive_ros.nodes.ports import MSG_CLASSES, lockstep_qos

    text = tn.SHORT.replace(
        "  t_end: 0.05\n",
        "  t_end: 0.05\n  plant:\n    pwm: single\n    saturation: {S: 7, psi: 0.605, drop: 0.1}\n"
        "    thermal: {R_th_s: 0.55, R_th_r: 1.6, tau_s: 0.05, tau_r: 0.08,"
        " theta_s0: 40.0, theta_r0: 75.0}\n",
    )
    assert text != tn.SHORT
    files = (tmp_path / "short.yaml", tmp_path / "fast.yaml")
    files[0].write_text(text)
    files[1].write_text(
        tn.FAST.replace("    estimator:", "    inverter: {t_d: 2.0e-6}\n    estimator:")
    )
    net = tn.Network(tn.ros_args(files, "-p", "mode:=sensorless"), ros_domain)
    col = net.col
    for t in T.TRUTH:  # the truth topics too, waited for like the contract ones
        col.msgs[t] = []
        col.ready.subs[t] = col.create_subscription(
            MSG_CLASSES[T.VECTOR3_STAMPED], t, col.msgs[t].append, lockstep_qos(), raw=True
        )
    try:
        assert net.run() == 0, {n: x.error for n, x in net.nodes.items()}
        _, want = tn.offline_raw(tmp_path, [files[1]], files[0], False)
        assert net.nodes["inverter"].block.inverter.dv_dead == 0.0  # the plant switches
        assert set(T.TRUTH) <= set(want)  # the offline bag has the truth topics
        tn.assert_same_messages(net.col.msgs, want)
        m = net.nodes["plant"].block.machine
        assert m.saturation and m.thermal and m.theta_s != 40.0
    finally:
        net.close()


def test_the_truth_signals_only_with_their_option_on():
    """S1: no truth signal; S8: L_s(psi_s) and |psi_s| (S3 holds sample by sample, and the
    no-load window sits on the knee: L_s 6-12 % below L_su); S9: the rises and R_s, R_r
    (T3 sample by sample, the stator heating on)."""
    truth = {"L_s_true", "psi_s_true", "theta_s", "theta_r", "R_s_true", "R_r_true"}
    p1, s1 = load_run("S1", FAST)
    r1 = simulate(p1, dataclasses.replace(s1, t_end=0.2))
    assert not truth & set(r1.signals)
    p8, s8 = load_run("S8")
    r8 = simulate(p8, dataclasses.replace(s8, t_end=1.5))
    assert truth & set(r8.signals) == {"L_s_true", "psi_s_true"}
    L, psi = r8["L_s_true"], r8["psi_s_true"]
    want = MOTOR.L_s / (1.0 + (SEED_SAT.beta * psi) ** 7)
    assert np.max(np.abs(L - want) / want) < 1e-12
    win = (r8.t >= 1.2) & (r8.t <= 1.5)
    assert np.all((L[win] > 0.88 * MOTOR.L_s) & (L[win] < 0.94 * MOTOR.L_s))
    p9, s9 = load_run("S9")
    r9 = simulate(p9, dataclasses.replace(s9, t_end=3.0))
    assert truth & set(r9.signals) == {"theta_s", "theta_r", "R_s_true", "R_r_true"}
    assert r9["theta_s"][0] == 40.0 and r9["theta_r"][0] == 75.0
    assert np.allclose(r9["R_s_true"], MOTOR.R_s * (1 + ALPHA_CU * r9["theta_s"]), rtol=1e-15)
    assert np.allclose(r9["R_r_true"], MOTOR.R_r * (1 + ALPHA_AL * r9["theta_r"]), rtol=1e-15)
    assert r9["theta_s"][-1] > 45.0


def test_report_rows_show_every_observer_on_s7_to_s9():
    """imdrive report's plant-realism rows: every compared observer sensorless, each window
    with mean and RMS on the real and on the nameplate plant; on S8 and S9 the nameplate
    plant is accurate (|mean| and RMS < 1 rpm) and the hot motor of S9 costs every observer
    > 10 rpm of mean error (the drift the issue quotes)."""
    from imdrive_ros.analysis.report import realism_markdown, realism_rows
    from imdrive_ros.core.registry import COMPARED

    rows = realism_rows(log=lambda s: None)
    # S7, S7c, S8, S9 and hot_motor have two windows each
    assert len(rows) == len(COMPARED) * 10
    for r in rows:
        if r.scenario in ("S8", "S9"):
            assert abs(r.nameplate.mean) < 1.0 and r.nameplate.rms < 1.0, r
        if r.scenario == "S9":
            assert r.real.mean > 10.0 and r.real.rms >= abs(r.real.mean), r
    md = "\n".join(realism_markdown(rows))
    assert "| S9 | loaded_hotter |" in md and "nameplate plant mean" in md


# ------------------------------------------------------------------ carrier PWM


def _command(k: int, T: float, V: float = 120.0, f: float = 30.0):
    ang = 2.0 * math.pi * f * k * T
    return tuple(V * math.cos(ang - j * 2.0 * math.pi / 3.0) for j in range(3))


@pytest.mark.parametrize("mode", ["single", "double"])
def test_carrier_period_average_equals_the_command_without_dead_time(mode):
    """No dead time, no device drop: the period average of the switched phase voltages
    equals the phase-voltage command to 1e-12 of V_dc, every period (a ramp-up with load)."""
    inv = dataclasses.replace(P.inverter, t_d=0.0, V_on=0.0)
    m = InductionMachine(MOTOR, 1, plant=PlantSpec(pwm=mode), inverter=inv)
    worst = 0.0
    for k in range(2000):
        v = _command(k, 1.0e-4)
        m.step_abc(v, 2.0, 1.0e-4)
        worst = max(worst, max(abs(a - b) for a, b in zip(m.v_avg_abc, v)))
    assert m.w_m > 10.0 and worst < 1e-12 * inv.V_dc, worst


def test_carrier_dead_time_shifts_by_the_plant_current_sign():
    """Dead time t_d, single update: with the phase currents away from zero each leg's
    period-average pole voltage is off by -sgn(i)·V_dc·t_d/T (the averaged inverter's
    model, eq. P2), the phase voltages by that minus its mean, to 1e-12 of V_dc."""
    inv = dataclasses.replace(P.inverter, t_d=2.0e-6, V_on=0.0)
    m = InductionMachine(HELD, 1, plant=PlantSpec(pwm="single"), inverter=inv)
    m.i_s_ab = 5.0 * cmath.exp(0.3j)  # phase currents 4.8, 1.3, -6.1 A
    v = _command(7, 1.0e-4)
    i_abc = (m.i_s_ab.real, *[(m.i_s_ab * cmath.exp(-2j * math.pi * j / 3)).real for j in (1, 2)])
    assert min(abs(i) for i in i_abc) > 1.0
    m.step_abc(v, 0.0, 1.0e-4)
    e = [-math.copysign(inv.V_dc * inv.t_d / 1.0e-4, i) for i in i_abc]
    want = [vx + ex - sum(e) / 3.0 for vx, ex in zip(v, e)]
    assert max(abs(a - b) for a, b in zip(m.v_avg_abc, want)) < 1e-12 * inv.V_dc


def _exact_period(m0, v_abc, T, V_dc, w_r):
    """The linear electrical state (i_s, psi_r) after one single-update period at a frozen
    speed: the switching instants from the duties, each interval's exact solution by the
    matrix exponential of the augmented system (Taylor series, 40 terms)."""
    hi, lo = max(v_abc), min(v_abc)
    d = [0.5 + (vx - 0.5 * (hi + lo)) / V_dc for vx in v_abc]
    on = [(0.5 * (1 - dx) * T, 0.5 * (1 + dx) * T) for dx in d]
    edges = sorted({0.0, T, *[t for ab in on for t in ab]})
    m = MOTOR
    eta, wr = m.eta, w_r
    A = np.zeros((5, 5))
    # z = [i_re, i_im, psi_re, psi_im, 1]; di = -a1 i + c (eta - j w_r) psi + b v
    A[0, 0] = A[1, 1] = -m.a1
    A[0, 2], A[0, 3], A[1, 2], A[1, 3] = m.c * eta, m.c * wr, -m.c * wr, m.c * eta
    A[2, 0] = A[3, 1] = eta * m.L_m
    A[2, 2], A[2, 3], A[3, 2], A[3, 3] = -eta, -wr, wr, -eta
    z = np.array([m0.i_s_ab.real, m0.i_s_ab.imag, m0.psi_r_ab.real, m0.psi_r_ab.imag, 1.0])
    for t0, t1 in zip(edges, edges[1:]):
        mid = 0.5 * (t0 + t1)
        u = [(0.5 if a <= mid < b else -0.5) * V_dc for a, b in on]
        u = [ux - sum(u) / 3.0 for ux in u]
        v = complex((2 * u[0] - u[1] - u[2]) / 3.0, (u[1] - u[2]) / math.sqrt(3.0))
        Ak = A.copy()
        Ak[0, 4], Ak[1, 4] = m.b * v.real, m.b * v.imag
        E, term = np.eye(5), np.eye(5)
        for j in range(1, 40):
            term = term @ Ak * ((t1 - t0) / j)
            E = E + term
        z = E @ z
    return complex(z[0], z[1]), complex(z[2], z[3])


def test_carrier_rk4_error_against_the_exact_switched_period_falls_as_h4():
    """One period (a slow 2 ms carrier, so that the error is well above rounding) from a
    running state at a frozen speed: the error of i_s against the exact piecewise solution
    falls 16x per halving of the RK4 step (ratio 13-19 while above 1e-11 A)."""
    frozen = dataclasses.replace(MOTOR, J=1.0e12, B=0.0)
    inv = dataclasses.replace(P.inverter, t_d=0.0, V_on=0.0)
    T, w_m = 2.0e-3, 100.0
    errs = []
    for n in (1, 2, 4, 8):
        m = InductionMachine(frozen, n, w_m0=w_m, plant=PlantSpec(pwm="single"), inverter=inv)
        m.i_s_ab, m.psi_r_ab = 4.0 - 3.0j, 0.3 + 0.4j
        v = (150.0, -40.0, -110.0)
        want_i, want_p = _exact_period(m, v, T, inv.V_dc, MOTOR.n_p * w_m)
        m.step_abc(v, 0.0, T)
        errs.append(abs(m.i_s_ab - want_i) + abs(m.psi_r_ab - want_p))
    ratios = [a / b for a, b in zip(errs, errs[1:]) if b > 1e-11]
    assert len(ratios) >= 2 and all(13.0 < r < 19.0 for r in ratios), (errs, ratios)


@pytest.mark.parametrize("t_d", [0.0, 2.0e-6])
def test_the_switched_phase_voltages_are_recorded_beside_the_command(t_d):
    """Carrier PWM: the plant's period average of the switched phase voltages (truth topic
    /motor/phase_voltages, signals v_*_switched, for the period that starts at each sample
    as the command is) equals the command the legs switch from to 1e-12 V_dc without dead
    time; with t_d = 2 us, where the three currents keep one sign over the period and stay
    out of the ±i_band fade, it is the command plus the averaged dead-time error
    -s·V_dc·t_d/T_s per pole, seen on the phases (design §1.3) to 1e-9 V_dc. The last
    sample, whose period the run does not integrate, is NaN (not recorded)."""
    params, sc = load_run("S7", {**FAST, "inverter.t_d": t_d})
    r = simulate(
        params, dataclasses.replace(sc, t_end=1.0, windows=(), load_steps=()), sensored=True
    )
    assert r.error is None
    V_dc, T_s, band = params.inverter.V_dc, params.drive.T_s, params.inverter.i_band
    sw = np.array([r[f"v_{x}_switched"] for x in "abc"])
    cmd = np.array([r[f"v_{x}"] for x in "abc"])
    assert np.isnan(sw[:, -1]).all() and np.isfinite(sw[:, :-1]).all()
    sw, cmd = sw[:, :-1], cmd[:, :-1]
    if t_d == 0.0:
        assert np.max(np.abs(sw - cmd)) < 1e-12 * V_dc
        return
    i = np.array([r[f"i_{x}"] for x in "abc"])  # noise-free: the plant's own currents
    s = np.sign(i[:, :-1])
    one_sign = (np.abs(i[:, :-1]) > band).all(axis=0) & (s == np.sign(i[:, 1:])).all(axis=0)
    pole = -s * V_dc * t_d / T_s - s * params.inverter.V_on
    want = cmd + pole - pole.mean(axis=0)
    assert one_sign.sum() > 5000  # most of the run
    assert np.max(np.abs(sw - want)[:, one_sign]) < 1e-9 * V_dc
    err = (sw - cmd)[:, one_sign]
    assert np.max(np.abs(err)) > 0.5 * V_dc * t_d / T_s  # the dead time is there to see

"""Tests of the period-averaged inverter and the phase-current sensor.

Expectations are computed here from the physics, not from :mod:`imdrive_ros.core.inverter`:

* dead time t_d shifts every pole's average voltage by -sgn(i_x)·V_dc·t_d/T_s, a device
  drop V_on by -sgn(i_x)·V_on; the motor star point only sees the pole errors minus their
  mean (phase-to-neutral, no zero sequence);
* the min-max (SVPWM-equivalent) modulator passes a balanced command unchanged iff the
  pole references fit into ±V_dc/2, i.e. iff max(v_abc) - min(v_abc) <= V_dc (the
  hexagon with vertices 2/3·V_dc and inscribed circle V_dc/√3);
* the amplitude-invariant Clarke transform is written out in the test (own helper).
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from imdrive_ros.core.errors import ParameterError, SignalError
from imdrive_ros.core.inverter import CurrentSensor, Inverter, dead_time_compensation
from imdrive_ros.core.params import InverterParams

V_DC = 320.0
T_S = 1e-4
T_D = 2e-6
I_BAND = 0.1
DV = V_DC * T_D / T_S  # 6.4 V average pole-voltage error of the dead time

A = cmath.exp(2j * math.pi / 3)


def clarke(x) -> complex:
    """Amplitude-invariant Clarke transform (2/3)(x_a + a x_b + a² x_c), independent helper."""
    xa, xb, xc = x
    return (2.0 / 3.0) * (xa + A * xb + A * A * xc)


def balanced(mag: float, angle: float) -> tuple[float, float, float]:
    """Phase-to-neutral values of the space vector mag·e^{j·angle} (sum zero)."""
    return tuple(mag * math.cos(angle - k * 2 * math.pi / 3) for k in range(3))


def make_inv(t_d=0.0, V_on=0.0, i_band=I_BAND, V_dc=V_DC, T_s=T_S) -> Inverter:
    par = InverterParams(V_dc=V_dc, t_d=t_d, V_on=V_on, i_band=i_band, trip_ratio=1.3)
    return Inverter(par, T_s)


def diff(a, b) -> np.ndarray:
    return np.asarray(a, dtype=float) - np.asarray(b, dtype=float)


# A command well inside the linear range (|v| = 100 V < V_dc/√3 = 184.8 V).
V_CMD = balanced(100.0, 0.3)

# Six sector-centre current vectors of 5 A: every phase is >= 2.5 A in magnitude (>> i_band).
SECTOR_CURRENTS = [balanced(5.0, k * math.pi / 3) for k in range(6)]


# --------------------------------------------------------------------------- dead time


def test_dead_time_error_pattern_for_known_signs():
    inv = make_inv(t_d=T_D)
    i = (5.0, -2.0, -3.0)  # signs (+, -, -), far outside i_band
    v = inv.step(V_CMD, i)
    err = diff(v, V_CMD)
    expected = np.array([-4.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0]) * V_DC * T_D / T_S
    np.testing.assert_allclose(err, expected, rtol=0, atol=1e-10)
    # alpha-beta magnitude of the error: (4/3)·V_dc·t_d/T_s, pointing against the current
    e_ab = clarke(err)
    assert abs(e_ab) == pytest.approx(4.0 / 3.0 * DV, rel=1e-12)
    assert e_ab.real == pytest.approx(-4.0 / 3.0 * DV, rel=1e-12)
    assert abs(e_ab.imag) < 1e-10
    assert not inv.limited


@pytest.mark.parametrize("k", range(6))
def test_dead_time_error_all_sign_patterns(k):
    inv = make_inv(t_d=T_D)
    i = SECTOR_CURRENTS[k]
    signs = np.sign(i)
    pole_err = -signs * DV
    expected = pole_err - pole_err.mean()
    err = diff(inv.step(V_CMD, i), V_CMD)
    np.testing.assert_allclose(err, expected, rtol=0, atol=1e-10)
    e_ab = clarke(err)
    assert abs(e_ab) == pytest.approx(4.0 / 3.0 * DV, rel=1e-12)
    # opposite to the current's sector centre e^{j k pi/3}
    assert abs(e_ab - (-(4.0 / 3.0) * DV * cmath.exp(1j * k * math.pi / 3))) < 1e-10


def test_device_drop_adds_same_pattern():
    V_on = 1.7
    i = (5.0, -2.0, -3.0)
    pattern = np.array([-4.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0])
    err_on = diff(make_inv(V_on=V_on).step(V_CMD, i), V_CMD)
    np.testing.assert_allclose(err_on, pattern * V_on, rtol=0, atol=1e-10)
    err_both = diff(make_inv(t_d=T_D, V_on=V_on).step(V_CMD, i), V_CMD)
    np.testing.assert_allclose(err_both, pattern * (DV + V_on), rtol=0, atol=1e-10)


def test_ideal_inverter_has_no_error():
    v = make_inv().step(V_CMD, (5.0, -2.0, -3.0))
    np.testing.assert_allclose(v, V_CMD, rtol=0, atol=1e-12)


def test_dead_time_error_linear_inside_band():
    inv = make_inv(t_d=T_D)
    i1 = np.array([0.04, -0.01, -0.03])  # every phase inside ±i_band = ±0.1 A
    err1 = diff(inv.step(V_CMD, tuple(i1)), V_CMD)
    pole = -DV * i1 / I_BAND
    np.testing.assert_allclose(err1, pole - pole.mean(), rtol=0, atol=1e-10)
    # doubling the (still inside-band) current doubles the error
    err2 = diff(inv.step(V_CMD, tuple(2 * i1)), V_CMD)
    np.testing.assert_allclose(err2, 2 * err1, rtol=0, atol=1e-10)
    # half-way into the band is half of the full error
    i_edge = (I_BAND, -I_BAND, -I_BAND)
    i_half = (I_BAND / 2, -I_BAND / 2, -I_BAND / 2)
    e_full = diff(inv.step(V_CMD, i_edge), V_CMD)
    e_half = diff(inv.step(V_CMD, i_half), V_CMD)
    np.testing.assert_allclose(e_half, 0.5 * e_full, rtol=0, atol=1e-10)
    np.testing.assert_allclose(e_full, np.array([-4 / 3, 2 / 3, 2 / 3]) * DV, rtol=0, atol=1e-10)
    # zero current: no error at all
    np.testing.assert_allclose(inv.step(V_CMD, (0.0, 0.0, 0.0)), V_CMD, rtol=0, atol=1e-12)


def test_dead_time_compensation_cancels_error():
    inv = make_inv(t_d=T_D)
    rng = np.random.default_rng(7)
    for _ in range(300):
        intended = balanced(rng.uniform(0, 150.0), rng.uniform(-math.pi, math.pi))
        # mix of large currents and currents inside the band
        scale = rng.choice([0.05, 0.2, 5.0])
        i = tuple(rng.normal(0.0, scale, 3))
        comp = dead_time_compensation(i, DV, I_BAND)
        cmd = tuple(np.add(intended, comp))
        applied = inv.step(cmd, i)
        assert not inv.limited
        np.testing.assert_allclose(applied, intended, rtol=0, atol=1e-10)


def test_dead_time_compensation_with_device_drop():
    inv = make_inv(t_d=T_D, V_on=1.2)
    i = (5.0, -2.0, -3.0)
    comp = dead_time_compensation(i, DV + 1.2, I_BAND)
    applied = inv.step(tuple(np.add(V_CMD, comp)), i)
    np.testing.assert_allclose(applied, V_CMD, rtol=0, atol=1e-10)
    # and the compensation itself is the negated error pattern, without zero sequence
    np.testing.assert_allclose(comp, np.array([4 / 3, -2 / 3, -2 / 3]) * (DV + 1.2), atol=1e-12)
    assert abs(sum(comp)) < 1e-12


# --------------------------------------------------------------------------- linear range


def span(v) -> float:
    return max(v) - min(v)


@pytest.mark.parametrize(
    "mag, angle",
    [
        (0.99 * 2.0 / 3.0 * V_DC, 0.0),  # near a hexagon vertex
        (0.99 * 2.0 / 3.0 * V_DC, math.pi / 3),  # another vertex
        (0.99 * 2.0 / 3.0 * V_DC, -2 * math.pi / 3),
        (0.999 * V_DC / math.sqrt(3.0), math.pi / 6),  # edge midpoint (inscribed circle)
        (1.05 * V_DC / math.sqrt(3.0), 0.1),  # beyond the circle, inside hexagon
        (50.0, 1.234),
    ],
)
def test_inside_hexagon_passes_unchanged(mag, angle):
    v = balanced(mag, angle)
    assert span(v) <= V_DC  # the test's own hexagon criterion
    inv = make_inv()
    out = inv.step(v, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(out, v, rtol=0, atol=1e-12)
    assert inv.limited is False


def test_beyond_inscribed_circle_at_vertex_is_not_limited():
    mag = 0.99 * 2.0 / 3.0 * V_DC
    assert mag > V_DC / math.sqrt(3.0)
    inv = make_inv()
    out = inv.step(balanced(mag, 0.0), (1.0, -0.5, -0.5))
    assert abs(clarke(out)) == pytest.approx(mag, rel=1e-12)


@pytest.mark.parametrize(
    "mag, angle",
    [
        (1.01 * 2.0 / 3.0 * V_DC, 0.0),
        (1.01 * V_DC / math.sqrt(3.0), math.pi / 6),
        (400.0, 0.7),
        (1e4, -2.5),
    ],
)
def test_outside_hexagon_scaled_onto_boundary(mag, angle):
    v = balanced(mag, angle)
    assert span(v) > V_DC
    inv = make_inv()
    out = inv.step(v, (0.0, 0.0, 0.0))
    assert inv.limited is True
    assert span(out) == pytest.approx(V_DC, rel=1e-12)
    out_ab, v_ab = clarke(out), clarke(v)
    assert abs(cmath.phase(out_ab / v_ab)) < 1e-12  # direction kept
    assert abs(out_ab) == pytest.approx(abs(v_ab) * V_DC / span(v), rel=1e-12)
    assert abs(sum(out)) < 1e-9


def test_limited_flag_follows_last_period():
    inv = make_inv()
    inv.step(balanced(400.0, 0.0), (0.0, 0.0, 0.0))
    assert inv.limited
    inv.step(balanced(100.0, 0.0), (0.0, 0.0, 0.0))
    assert not inv.limited


def test_random_commands_pass_or_limit_exactly():
    rng = np.random.default_rng(12345)
    inv = make_inv()
    n_in = n_out = 0
    for _ in range(500):
        v = balanced(rng.uniform(0.0, 1.3 * 2 / 3 * V_DC), rng.uniform(-math.pi, math.pi))
        out = inv.step(v, (0.0, 0.0, 0.0))
        if span(v) <= V_DC:
            n_in += 1
            assert not inv.limited
            np.testing.assert_allclose(out, v, rtol=0, atol=1e-12)
        else:
            n_out += 1
            assert inv.limited
            assert span(out) == pytest.approx(V_DC, rel=1e-12)
            assert abs(cmath.phase(clarke(out) / clarke(v))) < 1e-12
    assert n_in > 50 and n_out > 50


@pytest.mark.parametrize("t_d, V_on", [(0.0, 0.0), (T_D, 0.0), (T_D, 1.5)])
def test_output_has_no_zero_sequence(t_d, V_on):
    rng = np.random.default_rng(2024)
    inv = make_inv(t_d=t_d, V_on=V_on)
    for _ in range(400):
        # arbitrary commands, including a zero-sequence part and magnitudes beyond the hexagon
        v = tuple(rng.uniform(-400.0, 400.0, 3))
        i = tuple(rng.normal(0.0, rng.choice([0.05, 3.0]), 3))
        out = inv.step(v, i)
        assert all(math.isfinite(x) for x in out)
        assert abs(sum(out)) < 1e-9


def test_zero_sequence_of_command_is_removed():
    inv = make_inv()
    v = balanced(100.0, 0.4)
    out = inv.step(tuple(x + 37.0 for x in v), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(out, v, rtol=0, atol=1e-12)


def test_limited_command_with_dead_time_adds_pattern():
    inv_ideal, inv_dt = make_inv(), make_inv(t_d=T_D)
    v = balanced(500.0, 0.2)
    i = (5.0, -2.0, -3.0)
    lim = inv_ideal.step(v, i)
    out = inv_dt.step(v, i)
    assert inv_dt.limited
    np.testing.assert_allclose(diff(out, lim), np.array([-4 / 3, 2 / 3, 2 / 3]) * DV, atol=1e-10)


# --------------------------------------------------------------------------- bad signals


@pytest.mark.parametrize(
    "cmd",
    [
        (math.nan, 0.0, 0.0),
        (0.0, math.inf, 0.0),
        (0.0, 0.0, -math.inf),
        (math.inf, -math.inf, 0.0),
        (math.nan, math.nan, math.nan),
    ],
)
@pytest.mark.parametrize("t_d", [0.0, T_D])
def test_non_finite_command_raises(cmd, t_d):
    inv = make_inv(t_d=t_d)
    with pytest.raises(SignalError) as ei:
        inv.step(cmd, (1.0, -0.5, -0.5))
    assert isinstance(ei.value, ValueError)
    assert "voltage_command" in str(ei.value)


# --------------------------------------------------------------------------- current sensor


def run(sensor: CurrentSensor, n: int, i=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.array([sensor.measure(i) for _ in range(n)])


def test_sensor_same_seed_same_sequence():
    a = run(CurrentSensor(noise_std=0.1, seed=42), 5000, (1.0, -0.5, -0.5))
    b = run(CurrentSensor(noise_std=0.1, seed=42), 5000, (1.0, -0.5, -0.5))
    np.testing.assert_array_equal(a, b)
    c = run(CurrentSensor(noise_std=0.1, seed=43), 5000, (1.0, -0.5, -0.5))
    assert not np.array_equal(a, c)
    assert np.mean(a != c) > 0.99
    # the noise is not the same in the three phases
    assert not np.array_equal(a[:, 0] - 1.0, a[:, 1] + 0.5)


def test_sensor_noise_statistics():
    sigma = 0.05
    offset = (0.02, -0.03, 0.0)
    N = 20000
    i_true = (2.0, -1.5, -0.5)
    x = run(CurrentSensor(noise_std=sigma, offset=offset, seed=3), N, i_true)
    for ph in range(3):
        e = x[:, ph] - i_true[ph]
        assert abs(e.std(ddof=1) - sigma) <= 0.03 * sigma
        assert abs(e.mean() - offset[ph]) <= 4 * sigma / math.sqrt(N)
    # phases uncorrelated
    r = np.corrcoef((x - np.asarray(i_true)).T)
    assert np.all(np.abs(r[np.triu_indices(3, 1)]) < 0.05)


def test_sensor_offset_only():
    s = CurrentSensor(offset=(0.1, -0.2, 0.3))
    np.testing.assert_allclose(s.measure((1.0, 2.0, 3.0)), (1.1, 1.8, 3.3), rtol=0, atol=1e-15)


@pytest.mark.parametrize("q", [0.01, 0.025, 1.0 / 3.0])
def test_sensor_quantisation(q):
    s = CurrentSensor(quantum=q)
    rng = np.random.default_rng(11)
    for i in rng.uniform(-12.0, 12.0, (500, 3)):
        m = s.measure(tuple(i))
        for mx, ix in zip(m, i):
            k = round(mx / q)
            assert abs(mx - k * q) <= 1e-12
            assert abs(mx - ix) <= q / 2 + 1e-12


def test_sensor_quantisation_with_noise_stays_on_grid():
    q = 0.02
    s = CurrentSensor(noise_std=0.05, quantum=q, seed=5)
    for m in run(s, 1000, (1.234, -0.6, -0.634)):
        for mx in m:
            assert abs(mx - round(mx / q) * q) <= 1e-12


def test_ideal_sensor_returns_input():
    s = CurrentSensor()
    for i in [(1.234567, -0.5, -0.734567), (0.0, 0.0, 0.0), (1e-9, -11.0, 3.3)]:
        assert tuple(s.measure(i)) == i


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(noise_std=-0.1), "sensor.noise_std"),
        (dict(noise_std=math.nan), "sensor.noise_std"),
        (dict(offset=(0.1, 0.2)), "sensor.offset"),
        (dict(offset=(0.1, math.nan, 0.0)), "sensor.offset"),
        (dict(quantum=-0.01), "sensor.quantum"),
    ],
)
def test_sensor_bad_parameters(kw, name):
    with pytest.raises(ParameterError) as ei:
        CurrentSensor(**kw)
    assert name in str(ei.value)


def test_nan_measured_current_is_refused_by_the_inverter():
    from imdrive_ros.core.errors import SignalError
    from imdrive_ros.core.inverter import Inverter
    from imdrive_ros.core.params import load_params

    inv = Inverter(load_params({"inverter.t_d": 2.0e-6}).inverter, 1e-4)
    with pytest.raises(SignalError, match="phase_currents"):
        inv.step((10.0, -5.0, -5.0), (math.nan, 1.0, -1.0))


def test_scalar_sensor_offset_is_a_parameter_error():
    from imdrive_ros.core.errors import ParameterError
    from imdrive_ros.core.inverter import CurrentSensor

    with pytest.raises(ParameterError, match="sensor.offset"):
        CurrentSensor(offset=0.1)


# ----------------------------------------------------------------- over-current trip


def test_over_current_trip_latches_zero_voltage_and_names_current_and_level():
    par = InverterParams(V_dc=V_DC, t_d=T_D, V_on=0.0, i_band=I_BAND, trip_ratio=1.3)
    inv = Inverter(par, T_S, I_max=10.0)  # trip level 13 A of |i_s|
    assert inv.i_trip == pytest.approx(13.0)
    below = balanced(12.9, 0.4)  # |i_s| = 12.9 A (Clarke: own helper)
    assert abs(clarke(below)) == pytest.approx(12.9)
    v = inv.step(V_CMD, below)
    assert not inv.tripped and any(abs(x) > 1.0 for x in v)
    # a zero-sequence part does not count: |i_s| is the Clarke vector's magnitude
    inv.step(V_CMD, tuple(x + 5.0 for x in below))
    assert not inv.tripped
    over = balanced(13.1, 2.0)
    assert inv.step(V_CMD, over) == (0.0, 0.0, 0.0)
    assert inv.tripped
    msg = inv.trip_message
    assert "over-current trip" in msg and "13.100 A" in msg and "13.000 A" in msg, msg
    assert "trip_ratio = 1.3" in msg and "I_max = 10 A" in msg, msg
    for _ in range(3):  # latched: zero even at zero current
        assert inv.step(V_CMD, (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    assert inv.tripped


def test_no_trip_without_a_current_limit():
    inv = make_inv()
    inv.step(V_CMD, balanced(1e4, 0.0))
    assert not inv.tripped and inv.i_trip == math.inf


HARD_STEP = """scenario:
  name: hard_step
  description: "hard speed step 0 -> 1440 rpm at 15 ms (short magnetisation)"
  t_end: 0.05
  speed_reference: [[0.0, 0.0], [0.015, 0.0], [0.015, 1440.0]]
  load_torque: [[0.0, 0.0]]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
"""
FAST = {"controller.t_magnetise": 0.01, "controller.psi_ramp": 0.005, "estimator.gate_hold": 0.005}


def test_offline_run_ends_with_the_fault_when_the_inverter_trips(tmp_path):
    from imdrive_ros.core.params import load_params
    from imdrive_ros.core.scenario import load_scenario
    from imdrive_ros.sim import simulate

    (tmp_path / "step.yaml").write_text(HARD_STEP)
    p = load_params({**FAST, "inverter.trip_ratio": 1.02})
    sc = load_scenario(tmp_path / "step.yaml", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    r = simulate(p, sc, sensored=False)
    assert r.error is not None and "over-current trip" in r.error, r.error
    k = r.n - 1  # samples kept up to the one that tripped
    assert r.error.startswith(f"sample {k} (t = ")
    i = np.abs([clarke(x) for x in zip(r["i_a"], r["i_b"], r["i_c"])])
    level = 1.02 * p.controller.I_max
    assert i[k] > level and np.all(i[:k] <= level) and 100 < k < sc.n_samples(p.drive.T_s) - 1
    # with the default trip level the same step runs to the end
    r = simulate(load_params(FAST), sc, sensored=False)
    assert r.error is None and r.n == sc.n_samples(p.drive.T_s)


def test_s1_rated_load_step_does_not_trip_at_the_default_level():
    from imdrive_ros.core.params import load_params
    from imdrive_ros.core.scenario import load_scenario
    from imdrive_ros.sim import simulate

    p = load_params()
    assert p.inverter.trip_ratio == 1.3
    sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    assert sc.load_torque_samples(p.drive.T_s).max() >= p.motor.T_rated  # a rated load step
    r = simulate(p, sc, sensored=False)
    assert r.error is None and r.n == sc.n_samples(p.drive.T_s)
    i = np.abs([clarke(x) for x in zip(r["i_a"], r["i_b"], r["i_c"])])
    assert i.max() < p.inverter.trip_ratio * p.controller.I_max

"""Scenario format: loading, sampling on the integer-ns grid, validation messages."""

import math
import textwrap

import numpy as np
import pytest

from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.scenario import list_scenarios, load_scenario, parse_scenario

RATED = dict(n_rated_rpm=1440.0, T_rated=7.2)
RPM = 2.0 * math.pi / 60.0
TS = 1.0e-4

GOOD = """\
scenario:
  name: T
  t_end: 1.0
  speed_reference: [[0.0, 0.0], [0.2, 0.0], [0.4, 100.0]]
  load_torque: [[0.0, 0.0], [0.5, 0.0], [0.5, 2.0]]
  plant_events: [{t: 0.2, param: R_r, scale: 1.5, ramp: 0.4}]
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows: [{name: w, t0: 0.6, t1: 1.0}]
"""


def parse(text):
    return parse_scenario(textwrap.dedent(text), **RATED)


def k_of(t):
    return int(round(t / TS))


def test_every_shipped_scenario_loads():
    ids = list_scenarios()
    for want in (
        "S1",
        "S1pu",
        "S2",
        "S3",
        "S4",
        "S5a",
        "S5b",
        "S5c",
        "S5d",
        "S5e",
        "S5f",
        "S5g",
        "S6",
    ):
        assert want in ids
    for i in ids:
        s = load_scenario(i, **RATED)
        assert s.name == i and s.description and s.windows and s.text
        assert len(s.speed_reference_samples(1.0e-3)) == s.n_samples(1.0e-3)
        assert np.all(np.isfinite(s.load_torque_samples(1.0e-3)))
    assert load_scenario("s5A", **RATED).name == "S5a"  # case-insensitive id


def test_s1_samples():
    s = load_scenario("S1", **RATED)
    assert s.n_samples(TS) == 30001
    ns = s.sample_times_ns(TS)
    assert ns.dtype == np.int64 and np.array_equal(ns, np.arange(30001, dtype=np.int64) * 100000)
    w = s.speed_reference_samples(TS)
    assert w[k_of(0.3)] == 0.0
    assert abs(w[k_of(0.55)] - 720.0 * RPM) < 1e-9
    assert abs(w[k_of(0.8)] - 1440.0 * RPM) < 1e-12 and abs(w[-1] - 1440.0 * RPM) < 1e-12
    T = s.load_torque_samples(TS)
    k = k_of(1.5)
    assert T[k] == 7.2 and T[k - 1] == 0.0
    k = k_of(2.5)
    assert T[k] == 0.0 and T[k - 1] == 7.2
    assert s.load_steps == (1.5,)
    assert [w.name for w in s.windows] == ["noload_1440rpm", "loaded_1440rpm"]
    assert s.plant_scale_samples("R_r", TS) is None


def test_per_unit_equals_si():
    a, b = load_scenario("S1", **RATED), load_scenario("S1pu", **RATED)
    assert np.allclose(a.speed_reference_samples(TS), b.speed_reference_samples(TS), atol=1e-12)
    assert np.array_equal(a.load_torque_samples(TS), b.load_torque_samples(TS))
    c = load_scenario("S1pu", n_rated_rpm=1430.0, T_rated=14.6)
    assert abs(c.speed_reference_samples(TS)[-1] - 1430.0 * RPM) < 1e-12
    assert c.load_torque_samples(TS).max() == 14.6


def test_ramped_plant_event_and_chaining():
    s = parse(GOOD)
    sc = s.plant_scale_samples("R_r", TS)
    t = s.sample_times_ns(TS) * 1e-9
    want = np.interp(t, [0.0, 0.2, 0.6, 1.0], [1.0, 1.0, 1.5, 1.5])
    assert np.allclose(sc, want, atol=1e-12)
    assert sc[k_of(0.4)] == pytest.approx(1.25, abs=1e-12)
    assert s.plant_scale_samples("R_s", TS) is None
    s2 = parse(GOOD.replace("ramp: 0.4}]", "ramp: 0.4}, {t: 0.4, param: R_r, scale: 0.5}]"))
    sc = s2.plant_scale_samples("R_r", TS)
    assert sc[k_of(0.4) - 1] < 1.25 and sc[k_of(0.4)] == 0.5 and sc[-1] == 0.5


def test_defaults_and_detected_load_steps():
    s = parse("""\
    scenario:
      t_end: 2
      speed_reference: [[0, 0]]
      load_torque: [[0, 0], [0.5, 0], [0.5, 3], [1.0, 3], [1.0, 0], [1.5, 0], [1.5, -3]]
    """)
    assert s.load_steps == (0.5, 1.5) and s.sensor.seed == 1 and s.windows == ()
    assert s.t_end == 2.0 and isinstance(s.t_end, float)


def test_step_is_right_continuous_in_speed():
    s = parse(GOOD.replace("[0.4, 100.0]]", "[0.4, 100.0], [0.7, 100.0], [0.7, -50.0]]"))
    w = s.speed_reference_samples(TS)
    assert w[k_of(0.7)] == -50.0 * RPM and w[k_of(0.7) - 1] == 100.0 * RPM


BAD = [
    ("  t_end: 1.0", "  t_end: -1.0", "scenario.t_end"),
    ("  t_end: 1.0", "  t_end: .nan", "scenario.t_end"),
    ("  t_end: 1.0", "  t_end: 1e-4", "write floats with a dot"),
    (
        "[[0.0, 0.0], [0.2, 0.0], [0.4, 100.0]]",
        "[[0.1, 0.0], [0.4, 100.0]]",
        "scenario.speed_reference[0]",
    ),
    (
        "[[0.0, 0.0], [0.2, 0.0], [0.4, 100.0]]",
        "[[0.0, 0.0], [0.4, 0.0], [0.2, 100.0]]",
        "scenario.speed_reference[2] = [0.2, 100.0]: breakpoint times must not decrease",
    ),
    (
        "[[0.0, 0.0], [0.5, 0.0], [0.5, 2.0]]",
        "[[0.0, 0.0], [0.5, 0.0], [0.5, 2.0], [0.5, 3.0]]",
        "scenario.load_torque[3]",
    ),
    ("[[0.0, 0.0], [0.5, 0.0], [0.5, 2.0]]", "[[0.0, 0.0], [0.5]]", "scenario.load_torque[1]"),
    (
        "[[0.0, 0.0], [0.5, 0.0], [0.5, 2.0]]",
        "[[0.0, 0.0], [0.5, .inf]]",
        "scenario.load_torque[1]",
    ),
    ("[[0.0, 0.0], [0.5, 0.0], [0.5, 2.0]]", "[[0.0, 0.0], [0.5, abc]]", "scenario.load_torque[1]"),
    ("  t_end: 1.0", "  t_end: 1.0\n  units: {speed: rmp}", "scenario.units.speed"),
    ("  t_end: 1.0", "  t_end: 1.0\n  units: {torque: Nm}", "scenario.units.torque"),
    ("param: R_r", "param: R_x", "scenario.plant_events[0].param"),
    ("scale: 1.5", "scale: 0.0", "scenario.plant_events[0].scale"),
    ("ramp: 0.4", "ramp: -0.1", "scenario.plant_events[0].ramp"),
    ("{t: 0.2, param", "{t: 1.2, param", "scenario.plant_events[0].t"),
    ("ramp: 0.4}", "ramp: 0.4, rampe: 1.0}", "scenario.plant_events[0].rampe"),
    ("noise_std: 0.0", "noise_std: -0.1", "scenario.sensor.noise_std"),
    ("quantum: 0.0", "quantum: -1.0", "scenario.sensor.quantum"),
    ("offset: [0.0, 0.0, 0.0]", "offset: [0.0, 0.0]", "scenario.sensor.offset"),
    ("offset: [0.0, 0.0, 0.0]", "offset: [0.0, .nan, 0.0]", "scenario.sensor.offset[1]"),
    ("seed: 1", "seed: -1", "scenario.sensor.seed"),
    ("seed: 1", "seed: 1.5", "scenario.sensor.seed"),
    ("t0: 0.6, t1: 1.0", "t0: 0.6, t1: 0.5", "scenario.windows[0]"),
    ("t0: 0.6, t1: 1.0", "t0: 0.6, t1: 1.5", "scenario.windows[0].t1"),
    ("t0: 0.6, t1: 1.0", "t0: -0.1, t1: 1.0", "scenario.windows[0].t0"),
    (
        "[{name: w, t0: 0.6, t1: 1.0}]",
        "[{name: w, t0: 0.6, t1: 1.0}, {name: w, t0: 0.1, t1: 0.2}]",
        "scenario.windows[1].name",
    ),
    ("  t_end: 1.0", "  t_end: 1.0\n  load_step: [0.5]", "scenario.load_step"),
    ("  t_end: 1.0", "  t_end: 1.0\n  load_steps: [1.5]", "scenario.load_steps[0]"),
    ("  t_end: 1.0\n", "", "scenario.t_end"),
]


@pytest.mark.parametrize("old,new,needle", BAD)
def test_validation(tmp_path, old, new, needle):
    assert old in GOOD
    p = tmp_path / "bad.yaml"
    p.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(ParameterError) as e:
        load_scenario(p, **RATED)
    assert needle in str(e.value)


def test_unknown_key_lists_known_keys():
    with pytest.raises(
        ParameterError, match=r"scenario\.t_ned = .*known keys: name, description, t_end"
    ):
        parse(GOOD.replace("t_end", "t_ned"))


def test_yaml_error_names_file(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("scenario: {name: [unclosed\n")
    with pytest.raises(ParameterError, match="broken.yaml"):
        load_scenario(str(p), **RATED)


def test_unknown_id_lists_available(tmp_path):
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "Foo.yaml").write_text(GOOD)
    (tmp_path / "scenarios" / "Bar.yaml").write_text(GOOD)
    assert list_scenarios(tmp_path) == ["Bar", "Foo"]
    assert load_scenario("foo", config_dir=tmp_path, **RATED).source.endswith("Foo.yaml")
    with pytest.raises(ParameterError, match=r"'S9'.*Bar, Foo"):
        load_scenario("S9", config_dir=tmp_path, **RATED)
    with pytest.raises(ParameterError, match="S1, S1pu"):
        load_scenario("S99", **RATED)


def test_config_dir_env(tmp_path, monkeypatch):
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "X1.yaml").write_text(GOOD)
    monkeypatch.setenv("IMDRIVE_CONFIG_DIR", str(tmp_path))
    assert list_scenarios() == ["X1"]

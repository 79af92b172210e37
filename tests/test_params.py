"""Tests of the parameter files, their validation and the derived motor constants.

Expected values come from design note §5.1 and the parameter table of docs/design.md §7.3; the
derived constants are recomputed here from the raw T-model values.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.params import (
    SPECS,
    MotorParams,
    Params,
    check_value,
    load_params,
    params_from_text,
    parse_params_text,
)

CONFIG = Path(__file__).parents[1] / "config"
SEED_FILE = CONFIG / "seed_motor.yaml"
P2K2_FILE = CONFIG / "motor_2p2kw.yaml"


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def ros(body: str) -> str:
    """Wrap an indented (4 spaces) body into a ROS 2 params file."""
    return "/**:\n  ros__parameters:\n" + body


def flatten(tree, prefix=""):
    """Independent flattener of nested / dotted YAML keys."""
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def assert_names(exc: BaseException, *parts: str) -> None:
    msg = str(exc)
    for part in parts:
        assert part in msg, f"{part!r} not in message {msg!r}"


# --------------------------------------------------------------------------- seed motor


def test_seed_values_match_design_note():
    p = load_params()
    m = p.motor
    assert m.R_s == 1.54
    assert m.R_r == 1.294
    assert m.L_s == 0.1004
    assert m.L_r == 0.0969
    assert m.L_m == 0.0915
    assert m.n_p == 2 and isinstance(m.n_p, int)
    assert m.J == 0.015
    assert m.B == 0.002
    assert p.drive.T_s == 1e-4
    assert p.inverter.V_dc == 320.0
    assert p.controller.psi_s_nom == 0.55
    assert p.controller.I_max == 11.2
    assert isinstance(p.drive.T_s, float) and isinstance(p.inverter.V_dc, float)


def test_seed_derived_constants():
    m = load_params().motor
    sigma = 1.0 - 0.0915**2 / (0.1004 * 0.0969)
    assert m.sigma == pytest.approx(sigma, rel=1e-12)
    assert m.sigma == pytest.approx(0.1394, abs=5e-5)  # note's rounding
    assert m.sigma_L_s == pytest.approx(0.0140, abs=5e-5)  # 14.0 mH
    assert m.k_T == pytest.approx(1.5 * 2 * 0.0915 / 0.0969, rel=1e-12)
    assert m.k_T == pytest.approx(2.833, abs=5e-4)
    assert m.eta == pytest.approx(1.294 / 0.0969, rel=1e-12)
    assert m.eta == pytest.approx(13.35, abs=5e-3)
    # inverse-Gamma equivalent of §5.1: L_M 86.4 mH, L_sigma 14.0 mH, R_R 1.154 ohm
    g = m.L_m / m.L_r
    assert g * m.L_m == pytest.approx(0.0864, abs=5e-5)
    assert m.L_s - g * m.L_m == pytest.approx(0.0140, abs=5e-5)
    assert g**2 * m.R_r == pytest.approx(1.154, abs=5e-4)


def test_seed_psi_r_nom():
    p = load_params()
    assert p.psi_r_nom == pytest.approx(0.0915 / 0.1004 * 0.55, rel=1e-12)
    assert p.psi_r_nom == pytest.approx(0.50, abs=0.005)


def test_seed_drive_helpers():
    p = load_params()
    assert p.drive.T_s_ns == 100_000
    assert p.inverter.V_max == pytest.approx(320.0 / math.sqrt(3.0), rel=1e-12)
    assert p.motor.w_m_rated == pytest.approx(1440.0 * 2 * math.pi / 60.0, rel=1e-12)


# --------------------------------------------------------------------------- 2.2 kW motor


def test_motor_2p2kw_values_and_inverse_gamma():
    p = load_params(P2K2_FILE)
    m = p.motor
    assert m.L_r == m.L_m == 0.224
    assert m.L_s == 0.245
    assert m.R_r == 2.1
    assert m.R_s == 3.7
    assert p.inverter.V_dc == 540.0
    assert p.controller.I_max == 10.6
    assert p.controller.psi_s_nom == 1.04
    # inverse-Gamma transform of the T-model gives back motulator's data
    L_M = m.L_m**2 / m.L_r
    L_sig = m.L_s - m.L_m**2 / m.L_r
    R_R = (m.L_m / m.L_r) ** 2 * m.R_r
    assert L_M == pytest.approx(0.224, rel=1e-12)
    assert L_sig == pytest.approx(0.021, rel=1e-9)
    assert R_R == pytest.approx(2.1, rel=1e-12)
    # what the overlay does not set comes from the seed defaults
    seed = load_params()
    assert p.drive == seed.drive
    assert p.estimator == seed.estimator
    assert p.controller.alpha_s == seed.controller.alpha_s
    assert p.inverter.t_d == seed.inverter.t_d


# --------------------------------------------------------------------------- overlays


OVERRIDE = {
    "motor.R_s": 2.0,
    "motor.L_m": 0.09,
    "controller.I_max": 9.5,
    "inverter.t_d": 2.0e-6,
    "estimator.voltage_source": "applied",
    "controller.dead_time_comp": True,
    "motor.n_p": 3,
}

NESTED = ros(
    "    motor:\n"
    "      R_s: 2.0\n"
    "      L_m: 0.09\n"
    "      n_p: 3\n"
    "    controller:\n"
    "      I_max: 9.5\n"
    "      dead_time_comp: true\n"
    "    inverter:\n"
    "      t_d: 2.0e-6\n"
    "    estimator:\n"
    "      voltage_source: applied\n"
)

DOTTED = ros(
    "    motor.R_s: 2.0\n"
    "    motor.L_m: 0.09\n"
    "    motor.n_p: 3\n"
    "    controller.I_max: 9.5\n"
    "    controller.dead_time_comp: true\n"
    "    inverter.t_d: 2.0e-6\n"
    "    estimator.voltage_source: applied\n"
)

MIXED = ros(
    "    motor:\n"
    "      R_s: 2.0\n"
    "    motor.L_m: 0.09\n"
    "    motor.n_p: 3\n"
    "    controller:\n"
    "      I_max: 9.5\n"
    "    controller.dead_time_comp: true\n"
    "    inverter.t_d: 2.0e-6\n"
    "    estimator:\n"
    "      voltage_source: applied\n"
)


def test_nested_dotted_and_dict_overlays_agree(tmp_path):
    p_nested = load_params(write(tmp_path, "nested.yaml", NESTED))
    p_dotted = load_params(write(tmp_path, "dotted.yaml", DOTTED))
    p_mixed = load_params(write(tmp_path, "mixed.yaml", MIXED))
    p_dict = load_params(OVERRIDE)
    p_ndict = load_params(
        {
            "motor": {"R_s": 2.0, "L_m": 0.09, "n_p": 3},
            "controller": {"I_max": 9.5, "dead_time_comp": True},
            "inverter": {"t_d": 2.0e-6},
            "estimator": {"voltage_source": "applied"},
        }
    )
    assert p_nested == p_dotted == p_mixed == p_dict == p_ndict
    p = p_nested
    assert p.motor.R_s == 2.0 and p.motor.L_m == 0.09 and p.motor.n_p == 3
    assert p.controller.I_max == 9.5 and p.controller.dead_time_comp is True
    assert p.inverter.t_d == 2e-6
    assert p.estimator.voltage_source == "applied"
    # the rest is the seed
    seed = load_params()
    assert p != seed
    for name, value in seed.flat().items():
        if name not in OVERRIDE:
            assert p.flat()[name] == value, name


def test_overlays_apply_in_order(tmp_path):
    f = write(tmp_path, "a.yaml", ros("    motor:\n      R_s: 2.5\n      R_r: 1.5\n"))
    p = load_params(f, {"motor.R_s": 3.0}, None)
    assert p.motor.R_s == 3.0
    assert p.motor.R_r == 1.5
    p = load_params({"motor.R_s": 3.0}, f)
    assert p.motor.R_s == 2.5


def test_node_sections_merge(tmp_path):
    text = (
        "/**:\n  ros__parameters:\n    motor.R_s: 2.0\n"
        "plant:\n  ros__parameters:\n    motor:\n      R_r: 1.7\n"
    )
    p = load_params(write(tmp_path, "n.yaml", text))
    assert p.motor.R_s == 2.0 and p.motor.R_r == 1.7


def test_int_given_for_float_is_accepted():
    p = load_params({"inverter.V_dc": 400})
    assert p.inverter.V_dc == 400.0 and isinstance(p.inverter.V_dc, float)
    assert load_params({"motor.n_p": 4.0}).motor.n_p == 4
    assert isinstance(load_params({"motor.n_p": 4.0}).motor.n_p, int)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "name, value, rule",
    [
        ("motor.R_s", -1.0, "> 0"),
        ("motor.R_s", 0.0, "> 0"),
        ("motor.R_r", -0.5, "> 0"),
        ("motor.R_r", 0.0, "> 0"),
        ("motor.L_s", -0.1, "> 0"),
        ("motor.L_s", 0.0, "> 0"),
        ("motor.L_r", 0.0, "> 0"),
        ("motor.L_m", -0.09, "> 0"),
        ("motor.L_m", 0.0, "> 0"),
        ("motor.n_p", 2.5, "integer"),
        ("motor.n_p", 0, ">= 1"),
        ("motor.J", 0.0, "> 0"),
        ("motor.B", -0.1, ">= 0"),
        ("drive.T_s", 0.0, ">="),
        ("drive.T_s", -1e-4, ">="),
        ("inverter.V_dc", -320.0, "> 0"),
        ("controller.I_max", 0.0, "> 0"),
    ],
)
def test_range_rules_named(name, value, rule):
    with pytest.raises(ParameterError) as ei:
        load_params({name: value})
    assert_names(ei.value, name, repr(value), "must be", rule)


@pytest.mark.parametrize(
    "name, value, rule",
    [
        ("motor.R_s", -1.0, "> 0"),
        ("motor.n_p", 2.5, "integer"),
        ("motor.J", 0.0, "> 0"),
        ("drive.T_s", -1e-4, ">="),
    ],
)
def test_range_rules_from_file(tmp_path, name, value, rule):
    g, f = name.split(".")
    path = write(tmp_path, "bad.yaml", ros(f"    {g}:\n      {f}: {value!r}\n"))
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, name, repr(value), rule)


def test_check_value_direct():
    assert check_value("motor.R_s", 2) == 2.0
    with pytest.raises(ParameterError) as ei:
        check_value("drive.T_s", 0.0)
    assert_names(ei.value, "drive.T_s", "0.0", ">=")


def test_lm_not_below_ls():
    with pytest.raises(ParameterError) as ei:
        load_params({"motor.L_m": 0.1004, "motor.L_r": 0.12})
    assert_names(ei.value, "motor.L_m", "0.1004", "motor.L_s", "<")
    with pytest.raises(ParameterError) as ei:
        load_params({"motor.L_m": 0.11, "motor.L_r": 0.12})
    assert_names(ei.value, "motor.L_m", "0.11", "motor.L_s")


def test_lm_above_lr():
    with pytest.raises(ParameterError) as ei:
        load_params({"motor.L_m": 0.098})  # < L_s = 0.1004 but > L_r = 0.0969
    assert_names(ei.value, "motor.L_m", "0.098", "motor.L_r", "<=")
    # L_m == L_r (the inverse-Gamma-as-T convention) is allowed
    assert load_params({"motor.L_m": 0.0969}).motor.L_m == 0.0969


def test_motor_params_direct_validation():
    base = load_params().motor
    kw = {
        f: getattr(base, f)
        for f in ("R_s", "R_r", "L_s", "L_r", "L_m", "n_p", "J", "B", "n_rated", "T_rated")
    }
    assert MotorParams(**kw) == base
    with pytest.raises(ParameterError) as ei:
        MotorParams(**{**kw, "J": -1.0})
    assert_names(ei.value, "motor.J", "-1.0")


def test_yaml_exponent_without_dot_hints(tmp_path):
    path = write(tmp_path, "ts.yaml", ros("    drive:\n      T_s: 1e-4\n"))
    assert parse_params_text(path.read_text())["drive.T_s"] == "1e-4"  # YAML 1.1: a string
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, "drive.T_s", "1e-4", "dot")


@pytest.mark.parametrize(
    "name, yaml_value, shown",
    [
        ("motor.R_s", ".nan", "nan"),
        ("motor.R_r", ".inf", "inf"),
        ("motor.J", "-.inf", "-inf"),
        ("inverter.V_dc", ".nan", "nan"),
        ("motor.n_p", ".nan", "nan"),
        ("motor.B", ".inf", "inf"),
    ],
)
def test_non_finite_values(tmp_path, name, yaml_value, shown):
    g, f = name.split(".")
    path = write(tmp_path, "nf.yaml", ros(f"    {g}:\n      {f}: {yaml_value}\n"))
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, name, shown, "must be")
    with pytest.raises(ParameterError) as ei:
        load_params({name: float(shown)})
    assert_names(ei.value, name, shown)


def test_unknown_key_named(tmp_path):
    with pytest.raises(ParameterError) as ei:
        load_params({"motor.R_x": 1.0})
    assert_names(ei.value, "motor.R_x", "unknown")
    path = write(tmp_path, "u.yaml", ros("    motor:\n      R_x: 1.0\n"))
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, "motor.R_x", "unknown")
    with pytest.raises(ParameterError) as ei:
        load_params({"nosuchgroup.x": 1})
    assert_names(ei.value, "nosuchgroup.x", "unknown")


def test_invalid_choice(tmp_path):
    path = write(tmp_path, "c.yaml", ros("    estimator:\n      voltage_source: foo\n"))
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, "estimator.voltage_source", "foo", "command", "applied")
    with pytest.raises(ParameterError) as ei:
        load_params({"controller.flux_source": 1.0})
    assert_names(ei.value, "controller.flux_source", "estimator", "internal")


@pytest.mark.parametrize(
    "name, value",
    [
        ("motor.R_s", True),
        ("motor.n_p", True),
        ("drive.T_s", False),
        ("controller.delay", True),
    ],
)
def test_booleans_rejected_for_numbers(tmp_path, name, value):
    with pytest.raises(ParameterError) as ei:
        load_params({name: value})
    assert_names(ei.value, name, repr(value), "must be")
    g, f = name.split(".")
    path = write(tmp_path, "b.yaml", ros(f"    {g}:\n      {f}: {str(value).lower()}\n"))
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, name, repr(value))


@pytest.mark.parametrize("value", [1, 0, "yes_please", 1.0])
def test_numbers_rejected_for_booleans(value):
    with pytest.raises(ParameterError) as ei:
        load_params({"controller.dead_time_comp": value})
    assert_names(ei.value, "controller.dead_time_comp", repr(value), "true or false")


def test_malformed_yaml_names_file(tmp_path):
    path = write(tmp_path, "broken.yaml", "/**:\n  ros__parameters:\n    motor: {R_s: [1.0\n")
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, str(path), "YAML")


@pytest.mark.parametrize(
    "text",
    [
        "motor:\n  R_s: 1.54\n",  # no ros__parameters
        "/**:\n  motor:\n    R_s: 1.54\n",  # section without ros__parameters
        "",  # empty file
        "- 1\n- 2\n",  # not a mapping
        "/**:\n  ros__parameters: [1, 2]\n",  # body not a mapping
    ],
)
def test_not_a_ros_params_file_names_file(tmp_path, text):
    path = write(tmp_path, "noros.yaml", text)
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, str(path))


def test_missing_file(tmp_path):
    path = tmp_path / "does_not_exist.yaml"
    with pytest.raises(ParameterError) as ei:
        load_params(path)
    assert_names(ei.value, str(path))


def test_incomplete_defaults_name_missing():
    with pytest.raises(ParameterError) as ei:
        load_params(defaults_text=ros("    motor:\n      R_s: 1.54\n"))
    assert_names(ei.value, "missing", "motor.R_r", "drive.T_s")


def test_errors_are_value_errors():
    with pytest.raises(ValueError):
        load_params({"motor.R_s": -1.0})


# --------------------------------------------------------------------------- round trips


def test_to_yaml_round_trip_seed():
    p = load_params()
    text = p.to_yaml()
    doc = yaml.safe_load(text)
    assert "ros__parameters" in doc["/**"]
    assert Params.from_flat(parse_params_text(text)) == p


def test_to_yaml_round_trip_modified(tmp_path):
    p = load_params(
        P2K2_FILE,
        {
            "inverter.t_d": 2.0e-6,
            "drive.T_s": 5.0e-5,
            "controller.alpha_c": 2 * math.pi * 173.3,
            "estimator.voltage_source": "applied",
            "controller.dead_time_comp": True,
        },
    )
    text = p.to_yaml()
    q = Params.from_flat(parse_params_text(text))
    assert q == p
    # it is a complete params file: loading it over the defaults changes nothing
    assert load_params(write(tmp_path, "rt.yaml", text)) == p
    # and every value has the exact same type after the round trip
    for name, value in q.flat().items():
        assert type(value) is type(p.flat()[name]), name


def test_params_from_minimal_bag_text():
    text = ros(
        "    motor:\n"
        "      R_s: 3.7\n      R_r: 2.1\n      L_s: 0.245\n      L_r: 0.224\n"
        "      L_m: 0.224\n      n_p: 2\n      J: 0.02\n      B: 0.001\n"
        "    drive.T_s: 5.0e-5\n"
        "    inverter.V_dc: 540.0\n"
    )
    p = params_from_text(text)
    seed = load_params()
    m = p.motor
    assert (m.R_s, m.R_r, m.L_s, m.L_r, m.L_m, m.n_p, m.J, m.B) == (
        3.7,
        2.1,
        0.245,
        0.224,
        0.224,
        2,
        0.02,
        0.001,
    )
    assert p.drive.T_s == 5e-5
    assert p.inverter.V_dc == 540.0
    # everything else from the defaults
    assert m.n_rated == seed.motor.n_rated and m.T_rated == seed.motor.T_rated
    assert p.controller == seed.controller
    assert p.estimator == seed.estimator
    assert p.drive.plant_substeps == seed.drive.plant_substeps
    assert (p.inverter.t_d, p.inverter.V_on, p.inverter.i_band, p.inverter.trip_ratio) == (
        seed.inverter.t_d,
        seed.inverter.V_on,
        seed.inverter.i_band,
        seed.inverter.trip_ratio,
    )


def test_params_from_text_bad_text_names_source():
    with pytest.raises(ParameterError) as ei:
        params_from_text("just: [text", source="bag:imdrive.params")
    assert_names(ei.value, "bag:imdrive.params")


# --------------------------------------------------------------------------- defaults file


def seed_keys() -> set[str]:
    doc = yaml.safe_load(SEED_FILE.read_text(encoding="utf-8"))
    keys: set[str] = set()
    for section in doc.values():
        keys |= set(flatten(section["ros__parameters"]))
    return keys


def test_every_spec_in_seed_file():
    missing = sorted(set(SPECS) - seed_keys())
    assert not missing, f"SPECS keys absent from seed_motor.yaml: {missing}"


def test_every_seed_key_in_specs():
    extra = sorted(seed_keys() - set(SPECS))
    assert not extra, f"seed_motor.yaml keys absent from SPECS: {extra}"


def test_seed_file_values_valid_and_typed():
    doc = yaml.safe_load(SEED_FILE.read_text(encoding="utf-8"))
    flat = flatten(doc["/**"]["ros__parameters"])
    for name, value in flat.items():
        assert check_value(name, value) == value, name
        assert not isinstance(value, str) or SPECS[name].kind is str, name


def test_specs_have_descriptions_and_rules():
    for name, spec in SPECS.items():
        assert name.count(".") == 1, name
        assert spec.description.strip(), name
        assert spec.rule(), name


# --------------------------------------------------------------------------- declarations


def test_specs_come_from_the_group_fields():
    """One declaration per parameter: SPECS is the groups' fields under their flat names,
    and the flat names in files and bags map to the right group field."""
    import dataclasses
    import typing

    p = load_params()
    flat = p.flat()
    seen = []
    for group in dataclasses.fields(Params):
        obj = getattr(p, group.name)
        hints = typing.get_type_hints(type(obj))
        for f in dataclasses.fields(obj):
            name = type(obj).prefix + f.name
            seen.append(name)
            assert SPECS[name].kind is hints[f.name], name
            assert SPECS[name].description == f.metadata["description"], name
            assert flat[name] is getattr(obj, f.name), name
    assert sorted(seen) == sorted(SPECS) == sorted(flat)
    # the contract's flat names, per observer group
    assert p.asmo.K1 == flat["estimator.K1"] and p.asmo.psi_min == flat["estimator.psi_min"]
    assert p.mras.w_c == flat["estimator.mras_w_c"]
    assert p.luenberger.k == flat["estimator.luen_k"]
    assert p.ekf.a_noise == flat["estimator.ekf_a_noise"]
    assert p.smo.g == flat["estimator.smo_g"]
    assert p.estimator.type == flat["estimator.type"]


def test_flat_order_is_the_seed_file_order():
    """Params.flat() and to_yaml() list the names as config/seed_motor.yaml does."""
    doc = yaml.safe_load(SEED_FILE.read_text(encoding="utf-8"))
    assert list(flatten(doc["/**"]["ros__parameters"])) == list(SPECS) == list(load_params().flat())


def _without(text: str, drop) -> str:
    """A params text (to_yaml layout: group at 4 spaces, fields at 6) without the lines of
    the flat names for which ``drop(name)`` is true."""
    out, group = [], ""
    for line in text.splitlines(keepends=True):
        if line.startswith("    ") and not line.startswith("     "):
            group = line.strip().rstrip(":")
        elif line.startswith("      ") and drop(f"{group}.{line.split(':')[0].strip()}"):
            continue
        out.append(line)
    return "".join(out)


def test_to_yaml_equals_the_sample_bags_params_text():
    """The text stored as imdrive.params in the sample bags is what to_yaml() writes for
    its values, byte for byte. The bags were recorded before the ASMO's speed law of issue
    9 (docs/asmo_ripple.md) and the baselines' normalised gains of issue 12: the names of
    the old law and the baselines' 8 absolute gains, which this version no longer knows
    (compare ignores them with a note), and the names the bags cannot have are left out of
    the comparison; every other line is compared."""
    bags = sorted((Path(__file__).parents[1] / "bags").glob("*/metadata.yaml"))
    assert bags
    for meta in bags:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        text = info["custom_data"]["imdrive.params"]
        flat = parse_params_text(text)
        known = _without(text, lambda n: n not in SPECS)
        assert len(flat) - len(parse_params_text(known)) <= 10 + 8, meta  # only the old names
        written = params_from_text(known).to_yaml()
        assert _without(written, lambda n, f=flat: n not in f) == known, meta


def test_cross_rules_in_one_step():
    """Gain condition 2 and the noise averaging time are checked whenever a Params is made
    (from files, from_flat or dataclasses.replace), whatever the estimator type."""
    import dataclasses

    for over in ({}, {"estimator.type": "mras"}):
        with pytest.raises(ParameterError) as ei:
            load_params({**over, "estimator.tau_noise": 5.0e-5})
        assert_names(ei.value, "estimator.tau_noise = 5e-05: must be >= drive.T_s = 0.0001")
    assert load_params({"estimator.tau_noise": 1.0e-4}).asmo.tau_noise == 1.0e-4  # = T_s
    p = load_params()
    with pytest.raises(ParameterError) as ei:
        dataclasses.replace(p, asmo=dataclasses.replace(p.asmo, Phi=0.5))
    assert_names(ei.value, "estimator.K1", "estimator.Phi", "condition 2")
    with pytest.raises(ParameterError) as ei:
        dataclasses.replace(p, drive=dataclasses.replace(p.drive, T_s=2.0e-4))  # 1.0
    assert_names(ei.value, "condition 2", "drive.T_s = 0.0002")


# ------------------------------------------- node sections per block (issue 19 item 5)
NODE_R_S = (
    "/**:\n  ros__parameters:\n    controller: {t_magnetise: 0.01, psi_ramp: 0.005}\n"
    "/controller:\n  ros__parameters:\n    motor.R_s: 3.0\n"
)


def test_a_node_section_is_that_nodes_alone_as_ros_gives_it(tmp_path):
    from imdrive_ros.core.params import BLOCKS, load_node_params, run_params

    f = write(tmp_path, "ctl.yaml", NODE_R_S)
    seed = load_params().motor.R_s
    blocks = load_node_params(BLOCKS, f)
    assert blocks["controller"].motor.R_s == 3.0 and seed != 3.0
    assert all(blocks[n].motor.R_s == seed for n in BLOCKS if n != "controller")
    assert all(blocks[n].controller.t_magnetise == 0.01 for n in BLOCKS)  # /** for all
    # the sections of a later file replace an earlier file's value of the same key;
    # a wildcard section of a later file does not undo a node's own (first-seen order)
    g = write(tmp_path, "later.yaml", "/**:\n  ros__parameters:\n    motor.R_s: 2.0\n")
    b2 = load_node_params(BLOCKS, f, g)
    assert b2["controller"].motor.R_s == 3.0 and b2["plant"].motor.R_s == 2.0
    h = write(tmp_path, "ctl2.yaml", "controller:\n  ros__parameters:\n    motor.R_s: 2.5\n")
    assert load_node_params(BLOCKS, f, h)["controller"].motor.R_s == 2.5  # '/' added
    assert load_node_params(BLOCKS, f, {"motor.R_s": 1.9})["controller"].motor.R_s == 1.9
    p = run_params(blocks)  # the run's set: the true motor is the plant's
    assert p.motor.R_s == seed and p.controller == blocks["controller"].controller
    bad = write(tmp_path, "ts.yaml", "/plant:\n  ros__parameters:\n    drive.T_s: 5.0e-5\n")
    with pytest.raises(ParameterError) as e:
        run_params(load_node_params(BLOCKS, bad))
    assert_names(e.value, "drive.T_s differs", "5e-05 for /plant", "/** section")
    worse = write(tmp_path, "rs.yaml", "/estimator:\n  ros__parameters:\n    motor.R_s: -1.0\n")
    with pytest.raises(ParameterError) as e:
        load_node_params(BLOCKS, worse)
    assert_names(e.value, "section /estimator", "motor.R_s", "-1.0")


def test_simulate_gives_a_node_section_to_its_block_only(tmp_path):
    """Offline, per block: the controller's model has R_s = 3.0, the plant's machine and
    the estimator the seed R_s; fused = stepwise bit for bit; and it is not the run the
    old merge gave (R_s = 3.0 in every block)."""
    import dataclasses

    import numpy as np

    from imdrive_ros.core.lockstep import Drive
    from imdrive_ros.core.params import BLOCKS, load_node_params, run_params
    from imdrive_ros.core.scenario import load_scenario
    from imdrive_ros.sim import simulate

    f = write(tmp_path, "ctl.yaml", NODE_R_S)
    blocks = load_node_params(BLOCKS, f)
    p = run_params(blocks)
    drive = Drive(p, True, blocks=blocks)
    seed = load_params()
    assert drive.plant.machine.nominal.R_s == seed.motor.R_s
    assert drive.controller.dsfoc.k_ic == Drive(load_params(f), True).controller.dsfoc.k_ic
    assert drive.controller.dsfoc.k_ic != Drive(seed, True).controller.dsfoc.k_ic
    est = Drive(p, True).estimator.estimator
    assert np.array_equal(
        drive.estimator.estimator.vectors().c, est.vectors().c
    )  # the estimator: seed motor
    sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    sc = dataclasses.replace(sc, t_end=0.05)
    fused = simulate(p, sc, sensored=True, blocks=blocks)
    step = simulate(p, sc, sensored=True, blocks=blocks, stepwise=True)
    merged = simulate(load_params(f), sc, sensored=True)
    assert fused.error is None and fused.n == 501
    for name, v in fused.signals.items():
        assert np.array_equal(v.view(np.int64), step.signals[name].view(np.int64)), name
    assert not np.array_equal(fused["v_a"], merged["v_a"])

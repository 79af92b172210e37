"""Plausibility before scoring (issue 14; rules in ``analysis/inputs.py``): a bag whose
values no drive of its parameters can produce is refused by ``imdrive compare`` and
``imdrive replay`` naming the rule, or with ``--accept-partial`` scored and flagged in
every output — never scored with status "ok".

The bags here carry every CRC, so the values are what the writer was given: this tests
the rules themselves (a bag without CRCs, where a flipped bit reaches them, is in
tests/test_fuzz.py).
"""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest

from imdrive_ros import topics as T
from imdrive_ros.analysis.compare import compare
from imdrive_ros.analysis.inputs import CompareError, load_inputs
from imdrive_ros.analysis.replay import plan
from imdrive_ros.bag import BagWriter, read_bag
from imdrive_ros.cli import main
from imdrive_ros.wire import cdr_joint_state, cdr_vector3_stamped

DT = 100_000
N = 400
MOTOR = (
    "    motor: {R_s: 1.54, R_r: 1.294, L_s: 0.1004, L_r: 0.0969, L_m: 0.0915, n_p: 2,"
    " J: 0.015, B: 0.002}\n    drive: {T_s: 1.0e-4}\n"
)
PARAMS = (
    "/**:\n  ros__parameters:\n"
    + MOTOR
    + ("    inverter: {V_dc: 320.0, trip_ratio: 1.3}\n    controller: {I_max: 11.2}\n")
)
NO_I_MAX = "/**:\n  ros__parameters:\n" + MOTOR + "    inverter: {V_dc: 320.0}\n"
I_TRIP = 1.3 * 11.2  # A
I_STATOR = 320.0 / 1.54  # A, V_dc / R_s


def signals(n=N, amp=3.0):
    """A 50 Hz rotating current and voltage, a speed and a rotor flux: plausible."""
    th = 2 * math.pi * 50.0 * np.arange(n) * DT * 1e-9
    ph = np.array([0.0, -2 * math.pi / 3, 2 * math.pi / 3])
    return {
        "i": amp * np.cos(th[:, None] + ph),
        "v": 100.0 * np.cos(th[:, None] + 0.3 + ph),
        "w": np.full(n, 150.0),
        "psi": np.column_stack([0.5 * np.cos(th), 0.5 * np.sin(th), np.zeros(n)]),
    }


def write(path, s, params=PARAMS):
    with BagWriter(path, params) as w:
        for k in range(len(s["i"])):
            t = k * DT
            w.write(T.PHASE_CURRENTS, t, cdr_vector3_stamped(t, T.FRAME_ABC, *s["i"][k]))
            w.write(T.VOLTAGE_COMMAND, t, cdr_vector3_stamped(t, T.FRAME_ABC, *s["v"][k]))
            w.write(T.MOTOR_JOINT_STATE, t, cdr_joint_state(t, "rotor", 0.0, s["w"][k], 0.0))
            w.write(T.MOTOR_ROTOR_FLUX, t, cdr_vector3_stamped(t, T.FRAME_AB, *s["psi"][k]))
    return path


def flip(x: float, mask: int) -> float:
    """``x`` with the bits of ``mask`` flipped (of its IEEE-754 binary64 pattern)."""
    (u,) = struct.unpack("<Q", struct.pack("<d", x))
    return struct.unpack("<d", struct.pack("<Q", u ^ mask))[0]


def refused(bag, *parts):
    """load_inputs and replay's plan both refuse with one line holding ``parts``; with
    accept_partial both read it and list the same first problem."""
    msgs = []
    for fn in (load_inputs, plan):
        with pytest.raises(CompareError) as ei:
            fn(bag)
        msgs.append(str(ei.value))
    msg = msgs[0]
    assert msgs[1] == msg and "\n" not in msg and "implausible input" in msg, msg
    assert "--accept-partial" in msg
    for p in parts:
        assert p in msg, (p, msg)
    inp = load_inputs(bag, accept_partial=True)
    assert inp.problems and all(p.startswith("implausible: ") for p in inp.problems)
    assert plan(bag, accept_partial=True).problems == inp.problems
    return msg, inp


def test_a_sound_bag_states_what_was_checked(tmp_path):
    inp = load_inputs(write(tmp_path / "ok", signals()))
    assert inp.problems == []
    text = "\n".join(inp.checks)
    assert f"at most {I_TRIP:.6g} A (inverter.trip_ratio × controller.I_max = 1.3 × 11.2 A" in text
    assert "largest 3 A" in text
    assert "at most 320 V (inverter.V_dc = 320 V" in text
    assert f"at most {math.pi / 2e-4:.6g} rad/s" in text and "largest 150 rad/s" in text
    assert f"at most {0.0915 * I_TRIP:.6g} Wb" in text and "largest 0.5 Wb" in text
    assert "median step within 1 % of drive.T_s" in text and "(clean_stamps)" in text


def test_issue_14_reproduction_6_a_flipped_bit_current_is_refused(tmp_path, capsys):
    """One flipped bit made a current -5.7e154 A; compare exited 0 with an ASMO RMSE of
    5e151 rpm and status "ok"."""
    s = signals()
    s["i"][100, 0] = flip(s["i"][100, 0], 0x3F << 56)  # exponent bits of the top byte
    assert abs(s["i"][100, 0]) > 1e150, s["i"][100, 0]
    bag = write(tmp_path / "flip", s)
    msg, inp = refused(
        bag, T.PHASE_CURRENTS, "1 message(s) with current magnitude above 14.56 A",
        f"first at stamp {100 * DT} ns", "the inverter trips above it",
    )  # fmt: skip
    assert main(["compare", str(bag), "--observers", "asmo", "--out", str(tmp_path / "c")]) == 2
    assert "implausible input" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_non_finite_current_is_refused_not_stopped_at_sample_100(tmp_path, capsys, value):
    s = signals()
    s["i"][100, 1] = value
    bag = write(tmp_path / "nan", s)
    refused(bag, "1 message(s) with a non-finite current magnitude", f"y = {value!r}")
    out = tmp_path / "cmp"
    code = main(["compare", str(bag), "--observers", "asmo", "--out", str(out), "--accept-partial"])
    cap = capsys.readouterr()
    assert code == 1
    assert "FLAGGED" in cap.err and "non-finite" in cap.err
    assert "**FLAGGED: 1 problem(s)" in cap.out and "**PROBLEM:** implausible" in cap.out
    b = json.loads((out / "metrics.json").read_text())["bags"][0]
    assert b["problems"] and "non-finite" in b["problems"][0]
    st = b["observers"]["asmo"]["status"]
    assert st != "ok" and "FLAGGED: 1 problem(s) of the bag" in st
    assert "**PROBLEM:**" in (out / "metrics.md").read_text()


def test_the_current_bound_is_the_trip_level_or_V_dc_over_R_s(tmp_path):
    """20 A: above the trip level of a drive with I_max = 11.2 A, plausible for a bag that
    does not say I_max (below V_dc/R_s = 208 A); 250 A is above both."""
    s = signals()
    s["i"][50] = (20.0, -10.0, -10.0)
    refused(write(tmp_path / "trip", s), "above 14.56 A", "first at stamp 5000000 ns")
    assert load_inputs(write(tmp_path / "free", s, NO_I_MAX)).problems == []
    # I_max given by a --params file counts too
    pf = tmp_path / "imax.yaml"
    pf.write_text("/**:\n  ros__parameters:\n    controller: {I_max: 11.2}\n")
    with pytest.raises(CompareError, match="above 14.56 A"):
        load_inputs(tmp_path / "free", [pf])
    s["i"][60] = (250.0, -125.0, -125.0)
    msg, _ = refused(write(tmp_path / "huge", s, NO_I_MAX), f"above {I_STATOR:.6g} A")
    assert "inverter.V_dc / motor.R_s = 320 V / 1.54 Ω" in msg and "6000000 ns" in msg


def test_a_run_that_tripped_is_scored_only_flagged(tmp_path):
    """A run that tripped ends with the sample above the trip level (sim.simulate keeps
    it): refused by default, scored and flagged with --accept-partial."""
    s = signals(amp=3.0)
    s["i"][-1] = (15.0, -7.5, -7.5)
    bag = write(tmp_path / "tripped", s)
    refused(bag, f"first at stamp {(N - 1) * DT} ns")
    res = compare([bag], tmp_path / "cmp", ["asmo"], accept_partial=True, plots=False)
    (b,) = res.bags
    assert b.problems and b.observers["asmo"].status.startswith("FLAGGED")
    assert b.observers["asmo"].samples == N


def test_phase_voltages_above_V_dc_are_refused(tmp_path):
    s = signals()
    s["v"][7, 2] = 321.0
    refused(write(tmp_path / "v", s), T.VOLTAGE_COMMAND, "phase voltage above 320 V", "(321 V")


@pytest.mark.parametrize(
    "what,index,value,parts",
    [
        ("w", 20, math.nan, (T.MOTOR_JOINT_STATE, "non-finite true speed", "velocity = nan")),
        ("w", 20, 2.0e4, (T.MOTOR_JOINT_STATE, "true speed above 15708 rad/s", "Nyquist")),
        ("psi", 30, math.inf, (T.MOTOR_ROTOR_FLUX, "non-finite true |psi_r|")),
        ("psi", 30, 1.5, (T.MOTOR_ROTOR_FLUX, "true |psi_r| above 1.33224 Wb", "by (2)")),
    ],
)
def test_implausible_truth_is_refused_not_left_unscored(tmp_path, what, index, value, parts):
    """A NaN in the truth used to become a sample "without truth" (not scored): silently."""
    s = signals()
    s[what][index, ...] = value if what == "w" else (value, 0.0, 0.0)
    refused(write(tmp_path / "t", s), *parts)


def test_every_broken_rule_is_listed_when_accepted(tmp_path):
    s = signals()
    s["i"][10, 0] = math.nan
    s["v"][11, 0] = 1e6
    s["w"][12] = math.inf
    bag = write(tmp_path / "many", s)
    with pytest.raises(CompareError, match=r"\(and 2 more rule\(s\) broken\)"):
        load_inputs(bag)
    inp = load_inputs(bag, accept_partial=True)
    assert [p.split(":")[1].strip() for p in inp.problems] == [
        T.PHASE_CURRENTS,
        T.VOLTAGE_COMMAND,
        T.MOTOR_JOINT_STATE,
    ]


def test_reader_problems_are_flagged_in_every_output_of_compare(tmp_path, capsys):
    """--accept-partial: a count that disagrees with metadata.yaml is read, listed and
    flagged in the table, metrics.md and metrics.json (and the exit status is 1)."""
    import yaml

    bag = write(tmp_path / "short", signals())
    meta = bag / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    info = doc["rosbag2_bagfile_information"]
    for t in info["topics_with_message_count"]:
        if t["topic_metadata"]["name"] == T.PHASE_CURRENTS:
            t["message_count"] += 5
    meta.write_text(yaml.safe_dump(doc))
    out = tmp_path / "cmp"
    argv = ["compare", str(bag), "--observers", "asmo", "--out", str(out)]
    assert main(argv) == 2
    assert "--accept-partial reads the rest" in capsys.readouterr().err
    assert main(argv + ["--accept-partial"]) == 1
    cap = capsys.readouterr()
    want = f"{T.PHASE_CURRENTS}: {N} messages in the .mcap files, metadata.yaml says {N + 5}"
    assert want in cap.out and want in cap.err and "FLAGGED" in cap.out
    data = json.loads((out / "metrics.json").read_text())
    assert want in data["bags"][0]["problems"][0]
    assert data["bags"][0]["observers"]["asmo"]["status"].startswith("FLAGGED")
    assert want in (out / "metrics.md").read_text()
    assert read_bag(bag, accept_partial=True).problems  # the reader's own list


def test_accept_partial_reaches_the_replay_plan_and_the_output_metadata(tmp_path):
    """The replayed bag carries the input's problems in its custom_data (the ROS part is
    tests/test_replay.py; here the writer's side of it)."""
    s = signals()
    s["w"][3] = math.nan
    p = plan(write(tmp_path / "r", s), accept_partial=True)
    assert len(p.problems) == 1 and "non-finite true speed" in p.problems[0]
    assert len(p.samples) == N  # every sample still played

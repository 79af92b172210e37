"""Bad input for ``imdrive compare`` (and ``imdrive replay``): each case a clear error or a
documented, counted handling, and the input bag is never changed.

Handling (``analysis/inputs.py`` docstring, ``clean_stamps``): not a bag / truncated / corrupted /
no currents / no voltage / no or malformed imdrive.params / a rule broken / a sample time
other than drive.T_s / a gap / conflicting duplicates: refused with the reason;
out-of-order stamps: sorted and counted; exact duplicates: dropped and counted.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from imdrive_ros import topics as T
from imdrive_ros.analysis.inputs import CompareError, load_inputs
from imdrive_ros.analysis.run import run_observer
from imdrive_ros.bag import BagWriter
from imdrive_ros.cli import main
from imdrive_ros.wire import cdr_joint_state, cdr_vector3_stamped

DT = 100_000
N = 400
PARAMS = """/**:
  ros__parameters:
    motor: {R_s: 1.54, R_r: 1.294, L_s: 0.1004, L_r: 0.0969, L_m: 0.0915, n_p: 2,
            J: 0.015, B: 0.002}
    drive: {T_s: 1.0e-4}
    inverter: {V_dc: 320.0}
"""


def _signals(n=N):
    """A rotating current and voltage (50 Hz), enough for the observers to run."""
    k = np.arange(n)
    th = 2 * math.pi * 50.0 * k * DT * 1e-9
    cur = [
        (
            3.0 * math.cos(a),
            3.0 * math.cos(a - 2.094395102393195),
            3.0 * math.cos(a + 2.094395102393195),
        )
        for a in th
    ]
    vol = [
        (
            100.0 * math.cos(a + 0.3),
            100.0 * math.cos(a + 0.3 - 2.094395102393195),
            100.0 * math.cos(a + 0.3 + 2.094395102393195),
        )
        for a in th
    ]
    return cur, vol


def write_bag(
    path,
    params=PARAMS,
    stamps=None,
    cur_topic=T.PHASE_CURRENTS,
    volt_topic=T.VOLTAGE_COMMAND,
    cur=None,
    vol=None,
    log=None,
):
    """A bag of currents + one voltage topic; ``stamps`` header stamps, ``log`` log times
    (default: the stamps)."""
    c0, v0 = _signals()
    cur = c0 if cur is None else cur
    vol = v0 if vol is None else vol
    stamps = [k * DT for k in range(len(cur))] if stamps is None else stamps
    with BagWriter(path, params) as w:
        hc = w.add_topic(cur_topic, T.VECTOR3_STAMPED) if cur_topic else None
        hv = w.add_topic(volt_topic, T.VECTOR3_STAMPED) if volt_topic else None
        for t, lt, c, v in zip(stamps, stamps if log is None else log, cur, vol):
            if hc is not None:
                w.write(hc, lt, cdr_vector3_stamped(t, T.FRAME_ABC, *c))
            if hv is not None:
                w.write(hv, lt, cdr_vector3_stamped(t, T.FRAME_ABC, *v))
    return Path(path)


def snapshot(path: Path) -> dict:
    """Bytes (sha256) and mtime of every file under ``path``."""
    out = {}
    for f in sorted(Path(path).rglob("*")):
        if f.is_file():
            out[str(f)] = (hashlib.sha256(f.read_bytes()).hexdigest(), os.stat(f).st_mtime_ns)
    return out


@pytest.fixture
def unchanged():
    """Call with a bag path before the tool runs; checks after the test that it is unchanged."""
    seen = []

    def watch(path):
        seen.append((Path(path), snapshot(path)))
        return path

    yield watch
    for path, snap in seen:
        assert snapshot(path) == snap, f"{path} was changed"


def refused(path, *match, params_files=()):
    """load_inputs and `imdrive compare` both refuse with every string of ``match``."""
    with pytest.raises(CompareError) as ei:
        load_inputs(path, params_files)
    for m in match:
        assert m in str(ei.value), str(ei.value)
    return str(ei.value)


def cli_refuses(path, tmp_path, capsys, *match):
    code = main(["compare", str(path), "--observers", "asmo", "--out", str(tmp_path / "cmp")])
    err = capsys.readouterr().err
    assert code == 2
    for m in match:
        assert m in err, err


@pytest.fixture
def good(tmp_path):
    return write_bag(tmp_path / "good")


def test_good_bag_runs_without_notes(good, unchanged):
    unchanged(good)
    inp = load_inputs(good)
    assert inp.n == N and inp.notes[-1].startswith("no /motor/joint_state")
    assert run_observer("asmo", inp).error is None


def test_truncated_mcap_is_refused(good, tmp_path, capsys, unchanged):
    bad = tmp_path / "trunc"
    shutil.copytree(good, bad)
    f = next(bad.glob("*.mcap"))
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    unchanged(bad)
    refused(bad, "truncated or corrupted MCAP", "reindex")
    cli_refuses(bad, tmp_path, capsys, "truncated or corrupted")


def test_corrupted_mcap_is_refused(good, tmp_path, unchanged):
    bad = tmp_path / "corrupt"
    shutil.copytree(good, bad)
    f = next(bad.glob("*.mcap"))
    data = bytearray(f.read_bytes())
    mid = len(data) // 4  # inside the (only) chunk
    data[mid : mid + 64] = bytes(b ^ 0x5A for b in data[mid : mid + 64])
    f.write_bytes(bytes(data))
    unchanged(bad)
    # rosbags writes no chunk CRC and zstd frames without checksum: a flipped byte inside
    # a chunk surfaces as an undecodable MCAP record, a bad CDR payload or wrong stamps;
    # each is refused with its reason, never run.
    with pytest.raises(CompareError) as ei:
        load_inputs(bad)
    assert any(
        m in str(ei.value)
        for m in (
            "truncated or corrupted MCAP",
            "not a valid",
            "irregular step",
            "duplicated stamp",
        )
    ), str(ei.value)


def test_a_folder_that_is_not_a_bag_is_refused(tmp_path, capsys, unchanged):
    d = tmp_path / "notabag"
    d.mkdir()
    (d / "readme.txt").write_text("hello")
    unchanged(d)
    refused(d, "not a rosbag2 folder")
    refused(tmp_path / "missing", "not a rosbag2 folder")
    cli_refuses(d, tmp_path, capsys, "not a rosbag2 folder")


def test_bag_without_phase_currents_is_refused(tmp_path, unchanged):
    b = unchanged(write_bag(tmp_path / "nocur", cur_topic=None))
    refused(b, f"no {T.PHASE_CURRENTS}", "nothing to replay")


def test_bag_without_either_voltage_topic_is_refused(tmp_path, unchanged):
    b = unchanged(write_bag(tmp_path / "novolt", volt_topic=None))
    refused(b, T.VOLTAGE_COMMAND, T.PHASE_VOLTAGES, "need the voltage")


def test_applied_voltage_alone_is_used_with_a_note(tmp_path, unchanged):
    b = unchanged(write_bag(tmp_path / "applied", volt_topic=T.PHASE_VOLTAGES))
    inp = load_inputs(b)
    assert inp.voltage_topic == T.PHASE_VOLTAGES
    assert any("used /inverter/phase_voltages" in n for n in inp.notes)


def _strip_params(bag: Path):
    """Remove imdrive.params everywhere: metadata.yaml custom_data, imdrive.yaml and the
    MCAP metadata records (the .mcap rewritten by the mcap package's writer with the same
    schemas, channels and messages and no metadata record), as a bag from elsewhere."""
    import yaml
    from mcap.reader import make_reader
    from mcap.writer import Writer

    meta = bag / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    doc["rosbag2_bagfile_information"].pop("custom_data", None)
    meta.write_text(yaml.safe_dump(doc))
    (bag / "imdrive.yaml").unlink(missing_ok=True)
    f = next(bag.glob("*.mcap"))
    with open(f, "rb") as fh:
        msgs = list(make_reader(fh).iter_messages(log_time_order=False))
    with open(f, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test_bad_bags")
        ids = {}
        for schema, ch, msg in msgs:
            if ch.id not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[ch.id] = w.register_channel(ch.topic, ch.message_encoding, sid, ch.metadata)
            w.add_message(ids[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        w.finish()


def test_missing_params_are_refused_unless_given_with_params(tmp_path, unchanged):
    from imdrive_ros.bag import read_bag

    b = write_bag(tmp_path / "noparams")
    before = read_bag(b)
    _strip_params(b)
    after = read_bag(b)  # the same messages, no copy of the texts anywhere
    assert after.params_text is None and after.integrity.copies == []
    assert after.topics.keys() == before.topics.keys()
    for k, td in before.topics.items():
        assert np.array_equal(td.t_ns, after.topics[k].t_ns)
        assert all(np.array_equal(v, after.topics[k].fields[n]) for n, v in td.fields.items())
    unchanged(b)
    refused(b, "no imdrive.params", "motor.R_s", "--params")
    pf = tmp_path / "motor.yaml"
    pf.write_text(PARAMS)
    inp = load_inputs(b, [pf])
    assert any("no imdrive.params in the bag" in n for n in inp.notes)


def test_params_without_motor_data_are_refused(tmp_path, unchanged):
    b = unchanged(
        write_bag(
            tmp_path / "partial", params="/**:\n  ros__parameters:\n    drive: {T_s: 1.0e-4}\n"
        )
    )
    refused(b, "imdrive.params lacks", "motor.R_s", "motor.L_m")


def test_malformed_params_are_refused(tmp_path, unchanged):
    b = unchanged(write_bag(tmp_path / "yaml", params="/**: [ros__parameters: {motor: }"))
    refused(b, "parameters", "imdrive.params")
    b2 = unchanged(write_bag(tmp_path / "shape", params="just a string\n"))
    refused(b2, "not a ROS 2 params file")


def test_a_params_value_breaking_a_rule_is_refused_with_name_and_rule(tmp_path, unchanged):
    b = unchanged(write_bag(tmp_path / "rule", params=PARAMS.replace("L_m: 0.0915", "L_m: 0.2")))
    refused(b, "motor.L_m = 0.2", "motor.L_s")


def test_out_of_order_stamps_are_sorted_and_counted(tmp_path, unchanged):
    cur, vol = _signals()
    stamps = [k * DT for k in range(N)]
    idx = list(range(N))
    idx[10], idx[11] = idx[11], idx[10]
    idx[200], idx[203] = idx[203], idx[200]
    # arrival (log time) in order, header stamps not: messages overtook each other
    b = unchanged(
        write_bag(
            tmp_path / "order",
            stamps=[stamps[i] for i in idx],
            cur=[cur[i] for i in idx],
            vol=[vol[i] for i in idx],
            log=stamps,
        )
    )
    inp = load_inputs(b)
    good = load_inputs(write_bag(tmp_path / "ref"))
    assert np.array_equal(inp.t_ns, good.t_ns) and np.array_equal(inp.i_ab, good.i_ab)
    assert np.array_equal(inp.v_ab, good.v_ab)
    assert f"{T.PHASE_CURRENTS}: 3 message(s) out of stamp order: sorted by stamp" in inp.notes
    assert f"{T.VOLTAGE_COMMAND}: 3 message(s) out of stamp order: sorted by stamp" in inp.notes


def _with_truth(path, truth):
    """A good bag plus /motor/joint_state messages ``truth``: [(stamp, velocity)] in order."""
    cur, vol = _signals()
    with BagWriter(path, PARAMS) as w:
        for k in range(N):
            t = k * DT
            w.write(T.PHASE_CURRENTS, t, cdr_vector3_stamped(t, T.FRAME_ABC, *cur[k]))
            w.write(T.VOLTAGE_COMMAND, t, cdr_vector3_stamped(t, T.FRAME_ABC, *vol[k]))
        for i, (t, v) in enumerate(truth):
            w.write(T.MOTOR_JOINT_STATE, i * DT, cdr_joint_state(t, "rotor", 0.0, v, 0.0))
    return path


def test_truth_gets_the_stamp_rules_of_the_voltage(tmp_path, unchanged):
    """A truth message whose stamp moved (reordered, or a flipped bit in a bag without
    CRCs): sorted and the current stamps without truth of their own counted; conflicting
    duplicates refused (which is the true speed is unknown)."""
    truth = [(k * DT, 10.0 + k) for k in range(N)]
    good = load_inputs(unchanged(_with_truth(tmp_path / "t0", truth)))
    assert not any(T.MOTOR_JOINT_STATE in n for n in good.notes)
    moved = list(truth)
    moved[77] = (244 * DT + 77, 10.0 + 77)  # now between samples 244 and 245
    inp = load_inputs(unchanged(_with_truth(tmp_path / "t1", moved)))
    assert f"{T.MOTOR_JOINT_STATE}: 1 message(s) out of stamp order: sorted by stamp" in inp.notes
    assert (
        f"{T.MOTOR_JOINT_STATE}: 1 of {N} current stamps without a message of the same stamp "
        "(held the last earlier one)" in inp.notes
    )
    assert inp.w_m[77] == good.w_m[76] and inp.w_m[245] == good.w_m[245]
    dup = truth + [(300 * DT, 99.0)]
    refused(unchanged(_with_truth(tmp_path / "t2", dup)), T.MOTOR_JOINT_STATE, "different values")


def test_exact_duplicates_are_dropped_and_counted(tmp_path, unchanged):
    cur, vol = _signals()
    stamps = [k * DT for k in range(N)]
    idx = list(range(N))
    for j in (50, 51, 300):
        idx.insert(idx.index(j) + 1, j)
    b = unchanged(
        write_bag(
            tmp_path / "dup",
            stamps=[stamps[i] for i in idx],
            cur=[cur[i] for i in idx],
            vol=[vol[i] for i in idx],
        )
    )
    inp = load_inputs(b)
    assert inp.n == N
    assert any(f"{T.PHASE_CURRENTS}: 3 duplicated message(s)" in n for n in inp.notes), inp.notes


def test_duplicates_with_different_values_are_refused(tmp_path, unchanged):
    cur, vol = _signals()
    stamps = [k * DT for k in range(N)] + [77 * DT]
    cur = cur + [(9.0, -4.5, -4.5)]
    vol = vol + [vol[77]]
    b = unchanged(write_bag(tmp_path / "dupdiff", stamps=stamps, cur=cur, vol=vol))
    refused(b, "duplicated stamp(s) with different values", f"{77 * DT} ns")


def test_a_gap_is_refused_naming_the_first(tmp_path, capsys, unchanged):
    cur, vol = _signals()
    keep = [k for k in range(N) if not (120 <= k < 125 or 250 <= k < 252)]
    b = unchanged(
        write_bag(
            tmp_path / "gap",
            stamps=[k * DT for k in keep],
            cur=[cur[k] for k in keep],
            vol=[vol[k] for k in keep],
        )
    )
    msg = refused(
        b,
        "2 irregular step(s)",
        f"gap from stamp {119 * DT} ns to {125 * DT} ns",
        "5 sample(s) missing",
    )
    assert "t = 0.0119 s" in msg
    cli_refuses(b, tmp_path, capsys, "gap from stamp")


def test_a_sample_time_other_than_drive_T_s_is_refused(tmp_path, unchanged):
    b = unchanged(write_bag(tmp_path / "ts", stamps=[k * 2 * DT for k in range(N)]))
    refused(b, "0.0002 s apart", "drive.T_s = 0.0001 s", "--params")
    pf = tmp_path / "ts.yaml"
    pf.write_text(
        "/**:\n  ros__parameters:\n    drive: {T_s: 2.0e-4}\n    estimator: {K1: 5000.0, smo_K1: 5000.0}\n"
    )
    assert load_inputs(b, [pf]).n == N


def test_small_jitter_is_accepted_and_counted(tmp_path, unchanged):
    stamps = [k * DT + (300 if k % 7 == 3 else 0) for k in range(N)]
    b = unchanged(write_bag(tmp_path / "jitter", stamps=stamps))
    inp = load_inputs(b)
    assert any("step(s) differ from drive.T_s (max |error| 300 ns)" in n for n in inp.notes)


# ------------------------------------------------------------------ imdrive replay
def test_replay_refuses_what_compare_refuses(tmp_path, capsys, unchanged):
    from imdrive_ros.analysis.replay import plan

    cur, vol = _signals()
    keep = [k for k in range(N) if not 120 <= k < 125]
    cases = {
        "gap": (
            write_bag(
                tmp_path / "gap",
                stamps=[k * DT for k in keep],
                cur=[cur[k] for k in keep],
                vol=[vol[k] for k in keep],
            ),
            "gap from stamp",
        ),
        "novolt": (write_bag(tmp_path / "novolt", volt_topic=None), "need the voltage"),
        "partial": (
            write_bag(
                tmp_path / "partial", params="/**:\n  ros__parameters:\n    drive: {T_s: 1.0e-4}\n"
            ),
            "imdrive.params lacks",
        ),
        "notabag": (tmp_path, "not a rosbag2 folder"),
        "ts": (
            write_bag(tmp_path / "ts", stamps=[k * 2 * DT for k in range(N)]),
            "drive.T_s = 0.0001 s",
        ),
        "rule": (
            write_bag(tmp_path / "rule", params=PARAMS.replace("L_m: 0.0915", "L_m: 0.2")),
            "motor.L_m = 0.2",
        ),
        "dupdiff": (
            write_bag(
                tmp_path / "dupdiff",
                stamps=[k * DT for k in range(N)] + [7 * DT],
                cur=cur + [(9.0, -4.5, -4.5)],
                vol=vol + [vol[7]],
            ),
            "different values",
        ),
    }
    trunc = tmp_path / "trunc"
    shutil.copytree(cases["gap"][0], trunc)
    f = next(trunc.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[:2000])
    cases["trunc"] = (trunc, "truncated or corrupted MCAP")
    for name, (bag, msg) in cases.items():
        if name != "notabag":
            unchanged(bag)
        with pytest.raises(CompareError, match=msg.replace("(", r"\(")):
            plan(bag)
        assert main(["replay", str(bag), "--out", str(tmp_path / f"out_{name}")]) == 2
        assert msg in capsys.readouterr().err
        assert not (tmp_path / f"out_{name}").exists()


def test_replay_refuses_stamps_off_the_grid_that_compare_accepts(tmp_path, unchanged):
    from imdrive_ros.analysis.replay import ReplayError, plan

    b = unchanged(write_bag(tmp_path / "offgrid", stamps=[k * DT + 37_000 for k in range(N)]))
    assert load_inputs(b).n == N  # every step is T_s: compare runs it
    with pytest.raises(ReplayError, match="off the grid k\\*T_s .* first 37000 ns"):
        plan(b)


def test_replay_plays_sorted_deduplicated_samples_with_counted_held_voltages(tmp_path, unchanged):
    from imdrive_ros.analysis.replay import plan
    from imdrive_ros.wire import uncdr_vector3_stamped

    cur, vol = _signals()
    stamps = [k * DT for k in range(N)]
    idx = list(range(N))
    idx[10], idx[11] = idx[11], idx[10]
    idx.insert(100, 99)  # an exact duplicate
    b = unchanged(
        write_bag(
            tmp_path / "messy",
            stamps=[stamps[i] for i in idx],
            cur=[cur[i] for i in idx],
            vol=[vol[i] for i in idx],
            log=[k * DT for k in range(len(idx))],
        )
    )
    # and a bag whose voltage misses 3 stamps: held, counted, the same values as compare
    vkeep = [k for k in range(N) if k not in (30, 31, 200)]
    with BagWriter(tmp_path / "vgap", PARAMS) as w:
        for k in range(N):
            w.write(
                w.add_topic(T.PHASE_CURRENTS), k * DT, cdr_vector3_stamped(k * DT, "abc", *cur[k])
            )
            if k in vkeep:
                w.write(
                    w.add_topic(T.VOLTAGE_COMMAND),
                    k * DT,
                    cdr_vector3_stamped(k * DT, "abc", *vol[k]),
                )
    unchanged(tmp_path / "vgap")
    p = plan(b)
    assert [k for k, _, _ in p.samples] == list(range(N))
    assert any("out of stamp order" in n for n in p.notes)
    assert any("1 duplicated message(s)" in n for n in p.notes)
    q = plan(tmp_path / "vgap")
    assert q.synthesised == 3 and any("3 voltage(s) synthesised" in n for n in q.notes)
    assert uncdr_vector3_stamped(q.samples[31][2]) == (31 * DT, *vol[29])
    assert any("3 of 400 current stamps without a voltage" in n for n in q.notes)


def test_one_bad_bag_among_good_ones_is_named_and_the_good_ones_are_written(
    good, tmp_path, capsys, unchanged
):
    """Before the fix `imdrive compare A B C` stopped at the bad bag and wrote nothing."""
    other = write_bag(tmp_path / "other")
    bad = tmp_path / "trunc"
    shutil.copytree(good, bad)
    f = next(bad.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[:2000])
    for b in (good, bad, other):
        unchanged(b)
    out = tmp_path / "cmp"
    code = main(
        ["compare", str(good), str(bad), str(other), "--observers", "asmo", "--out", str(out)]
    )
    cap = capsys.readouterr()
    assert code == 2
    assert "not compared" in cap.err and str(bad) in cap.err and "truncated or corrupted" in cap.err
    data = json.loads((out / "metrics.json").read_text())
    assert [b["name"] for b in data["bags"]] == ["good", "other"]
    assert [f["path"] for f in data["failed"]] == [str(bad)]
    assert "truncated or corrupted" in data["failed"][0]["reason"]
    assert all(b["observers"]["asmo"]["samples"] == N for b in data["bags"])
    md = (out / "metrics.md").read_text()
    assert "## Not compared" in md and str(bad) in md
    assert "| ASMO" in cap.out  # the table of the good ones is printed
    # every bag bad: nothing written, exit 2
    assert main(["compare", str(bad), "--out", str(tmp_path / "none")]) == 2
    assert not (tmp_path / "none").exists()


# ------------------------------------------------------- the last line of defence
@pytest.mark.parametrize(
    "argv,target",
    [
        (["simulate", "--scenario", "S1"], "imdrive_ros.core.params.load_params"),
        (["scenarios"], "imdrive_ros.core.params.load_params"),
        (["launch"], "imdrive_ros.core.params.load_params"),
        (["report", "--quick"], "imdrive_ros.analysis.report.run_report"),
        (["compare", "B", "--out", "O"], "imdrive_ros.analysis.compare.compare"),
        (["replay", "B", "--out", "O"], "imdrive_ros.analysis.replay.replay"),
        (["bag", "info", "B"], "imdrive_ros.bag.reader.read_bag"),
        (["bag", "reindex", "B"], "imdrive_ros.bag.reindex.reindex"),
        (["sweep", "S.yaml", "--out", "O"], "imdrive_ros.analysis.sweep.spec.load_spec"),
    ],
)
def test_an_unexpected_exception_is_one_line_and_exit_3(argv, target, capsys, monkeypatch):
    """Any command: a bug (here injected where the command does its work) is one line
    'imdrive <cmd>: internal error: <type>: <msg> (please report)', exit status 3."""
    import importlib

    mod, name = target.rsplit(".", 1)

    def boom(*a, **k):
        raise ZeroDivisionError("injected\nfailure")

    monkeypatch.setattr(importlib.import_module(mod), name, boom)
    cmd = " ".join(argv[:2] if argv[0] == "bag" else argv[:1])
    assert main(argv) == 3
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert lines[-1].startswith(
        f"imdrive {cmd}: internal error: ZeroDivisionError: injected failure"
    )
    assert lines[-1].endswith("(please report)") and "Traceback" not in cap.err + cap.out
    monkeypatch.setenv("IMDRIVE_TRACEBACK", "1")  # for a bug report: the traceback
    if argv[:2] != ["bag", "info"]:  # (bag info has its own guard, the same line)
        with pytest.raises(ZeroDivisionError):
            main(argv)


def test_a_bug_deep_inside_is_not_passed_off_as_a_refusal(good, tmp_path, capsys, monkeypatch):
    """compare and replay refuse bad options and input with exit 2; a ValueError from
    inside the work (a bug) is an internal error (exit 3), not "imdrive compare: <msg>"."""
    import imdrive_ros.analysis.compare as cmp
    import imdrive_ros.analysis.replay as rp

    def boom(*a, **k):
        raise ValueError("math domain error")

    monkeypatch.setattr(cmp, "run_observer", boom)
    monkeypatch.setattr(rp, "read_inputs", boom)
    for argv in (
        ["compare", str(good), "--observers", "asmo", "--out", str(tmp_path / "c")],
        ["replay", str(good), "--out", str(tmp_path / "r")],
    ):
        assert main(argv) == 3
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert (
            err
            == f"imdrive {argv[0]}: internal error: ValueError: math domain error (please report)"
        )
    assert main(["compare", str(good), "--observers", "nope", "--out", str(tmp_path / "c")]) == 2
    assert "--observers nope: unknown" in capsys.readouterr().err
    assert main(["replay", str(good), "--rate", "0", "--out", str(tmp_path / "r")]) == 2

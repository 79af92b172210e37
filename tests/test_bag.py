"""imdrive_ros.bag: CDR packers against the rosbags typestore, bag round trips through three
independent readers (ours, rosbags AnyReader, mcap + mcap_ros2) and the shared checker,
recovery texts, and the errors for bad bags."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from imdrive_ros import bag, wire
from imdrive_ros import topics as T

TS = wire.typestore()
M = TS.types
CHECK_BAG = next(  # ../shared/tools of the repository (or of the folder holding worktrees)
    (
        p / "shared" / "tools" / "check_bag.py"
        for p in Path(__file__).resolve().parents[1:]
        if (p / "shared" / "tools" / "check_bag.py").is_file()
    ),
    Path(__file__).resolve().parents[2] / "shared" / "tools" / "check_bag.py",
)
PARAMS = (
    "/**:\n  ros__parameters:\n"
    "    motor: {R_s: 1.54, R_r: 1.294, L_s: 0.1004, L_r: 0.0969, L_m: 0.0915, n_p: 2,"
    " J: 0.015, B: 0.002}\n    drive: {T_s: 1.0e-4}\n    inverter: {V_dc: 320.0}\n"
)
SCENARIO = "speed:\n  - {t: 0.0, w_m_ref: 100.0}\nload: []\nseed: 7\n"

FRAMES = [
    "",
    "a",
    "ab",
    "abc",
    "abcd",
    "abcde",
    "abcdef",
    "abcdefg",
    "abcdefgh",
    T.FRAME_ABC,
    T.FRAME_AB,
    "é",
]
STAMPS = [
    0,
    1,
    999_999_999,
    1_000_000_000,
    100_000 * 12345,
    1_700_000_000_123_456_789,
    (2**31 - 1) * 10**9 + 999_999_999,
]
VALUES = [
    (0.0, -0.0, 1.0),
    (-1.5, 2.25e-300, -3.0e300),
    (math.pi, -math.e, 1e-12),
    (math.inf, -math.inf, 12345.678),
]


# ------------------------------------------------------------------ typestore helpers
def header(t_ns, frame_id=""):
    return M["std_msgs/msg/Header"](
        stamp=M["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9),
        frame_id=frame_id,
    )


def ser(msg, typ):
    return bytes(TS.serialize_cdr(msg, typ))


def ts_vector3(t_ns, frame_id, x, y, z):
    return ser(
        M[T.VECTOR3_STAMPED](
            header=header(t_ns, frame_id), vector=M["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)
        ),
        T.VECTOR3_STAMPED,
    )


def ts_wrench(t_ns, frame_id, f, tq):
    V = M["geometry_msgs/msg/Vector3"]
    return ser(
        M[T.WRENCH_STAMPED](
            header=header(t_ns, frame_id),
            wrench=M["geometry_msgs/msg/Wrench"](force=V(*f), torque=V(*tq)),
        ),
        T.WRENCH_STAMPED,
    )


def ts_joint(t_ns, names, pos, vel, eff, frame_id=""):
    a = lambda v: np.array(v, dtype=np.float64)  # noqa: E731
    return ser(
        M[T.JOINT_STATE](
            header=header(t_ns, frame_id),
            name=list(names),
            position=a(pos),
            velocity=a(vel),
            effort=a(eff),
        ),
        T.JOINT_STATE,
    )


def same(a, b):
    """Float equality that also accepts NaN == NaN."""
    return a == b or (math.isnan(a) and math.isnan(b))


# --------------------------------------------------------------------------- packers
@pytest.mark.parametrize("frame_id", FRAMES)
def test_vector3_stamped_packer_matches_typestore(frame_id):
    for t in STAMPS:
        for v in VALUES:
            raw = wire.cdr_vector3_stamped(t, frame_id, *v)
            assert isinstance(raw, bytes)
            assert raw == ts_vector3(t, frame_id, *v)
            assert wire.uncdr_vector3_stamped(raw) == (t, *v)


@pytest.mark.parametrize("frame_id", FRAMES)
def test_wrench_stamped_packers_match_typestore(frame_id):
    for t in STAMPS:
        for f, tq in [(VALUES[0], VALUES[1]), (VALUES[2], VALUES[3])]:
            raw = wire.cdr_wrench_stamped(t, frame_id, *f, *tq)
            assert raw == ts_wrench(t, frame_id, f, tq)
            assert wire.uncdr_wrench_stamped_all(raw) == (t, *f, *tq)
            assert wire.uncdr_wrench_stamped(raw) == (t, tq[2])
        raw = wire.cdr_wrench_torque_z(t, frame_id, -7.5)
        assert raw == ts_wrench(t, frame_id, (0.0, 0.0, 0.0), (0.0, 0.0, -7.5))


@pytest.mark.parametrize("name", ["rotor", "", "a", "ab", "abc", "abcd", "abcdefgh", "wheel_1"])
def test_joint_state_packer_matches_typestore(name):
    for t in STAMPS:
        for v in VALUES:
            raw = wire.cdr_joint_state(t, name, *v)
            assert raw == ts_joint(t, [name], [v[0]], [v[1]], [v[2]])
            assert wire.uncdr_joint_state(raw) == (t, *v)


def test_clock_packer_matches_typestore():
    for t in STAMPS:
        want = ser(M[T.CLOCK_TYPE](clock=header(t).stamp), T.CLOCK_TYPE)
        assert wire.cdr_clock(t) == want


@pytest.mark.parametrize(
    "level, values, hw",
    [(0, {}, ""), (1, {"gate": "closed", "w_m_hat": "12.5"}, "imdrive_ros"), (2, {"k": ""}, "x")],
)
def test_diagnostic_array_packer_matches_typestore(level, values, hw):
    for t in STAMPS:
        for name, message in (("estimator", "R_r adaptation gated"), ("a", ""), ("plänt", "µ")):
            st = M["diagnostic_msgs/msg/DiagnosticStatus"](
                level=level,
                name=name,
                message=message,
                hardware_id=hw,
                values=[
                    M["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values.items()
                ],
            )
            want = ser(M[T.DIAGNOSTIC_ARRAY](header=header(t), status=[st]), T.DIAGNOSTIC_ARRAY)
            assert wire.cdr_diagnostic_array(t, name, level, message, values, hw) == want


def test_diagnostic_levels_and_schemas_are_the_typestores():
    """wire's level constants and bag/schemas.py (what the writer embeds without loading
    the typestore) equal rosbags' ROS 2 Jazzy typestore; every contract type is there."""
    from imdrive_ros.bag.schemas import SCHEMAS

    status = M["diagnostic_msgs/msg/DiagnosticStatus"]
    assert (wire.DIAG_OK, wire.DIAG_WARN, wire.DIAG_ERROR, wire.DIAG_STALE) == (
        status.OK,
        status.WARN,
        status.ERROR,
        status.STALE,
    )
    assert set(SCHEMAS) == set(T.TYPES.values())
    for msgtype, (enc, msgdef, digest) in SCHEMAS.items():
        assert (enc, msgdef) == ("ros2msg", TS.generate_msgdef(msgtype, ros_version=2)[0])
        assert digest == TS.hash_rihs01(msgtype)


def test_diagnostic_array_round_trips_through_typestore():
    raw = wire.cdr_diagnostic_array(
        1_234_500_000, "estimator", 1, "R_r adaptation gated", {"gate": "closed", "w_m_hat": "12.5"}
    )
    msg = TS.deserialize_cdr(raw, T.DIAGNOSTIC_ARRAY)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 234_500_000)
    (st,) = msg.status
    assert (st.name, st.level, st.message) == ("estimator", 1, "R_r adaptation gated")
    assert {kv.key: kv.value for kv in st.values} == {"gate": "closed", "w_m_hat": "12.5"}


# ------------------------------------------------------- unpackers on foreign layouts
@pytest.mark.parametrize("frame_id", FRAMES)
def test_joint_state_unpacker_generic_layouts(frame_id):
    cases = [  # names, position, velocity, effort
        (["rotor"], [1.0], [2.0], [3.0]),
        (["a", "bcdef", "xy"], [1.0, 9.0, 9.0], [-2.0, 9.0, 9.0], [3.5, 9.0, 9.0]),
        ([], [], [], []),
        (["rotor"], [], [4.0], []),  # only velocity, as a speed reference may be
        (["j"], [0.5], [], [6.0]),
        (["abcdefg", "h"], [], [], [1e300, 2.0]),
    ]
    for t in STAMPS[:4] + STAMPS[-1:]:
        for names, p, v, e in cases:
            raw = ts_joint(t, names, p, v, e, frame_id)
            msg = TS.deserialize_cdr(raw, T.JOINT_STATE)
            first = lambda a: float(a[0]) if len(a) else math.nan  # noqa: E731
            want = (
                msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                first(msg.position),
                first(msg.velocity),
                first(msg.effort),
            )
            got = wire.uncdr_joint_state(raw)
            assert got[0] == want[0] == t
            assert all(same(a, b) for a, b in zip(got[1:], want[1:])), (names, p, v, e, got)


def test_unpackers_refuse_big_endian():
    raw = bytearray(wire.cdr_vector3_stamped(5, "abc", 1.0, 2.0, 3.0))
    raw[1] = 0
    with pytest.raises(ValueError, match="CDR_LE"):
        wire.uncdr_vector3_stamped(bytes(raw))


# ---------------------------------------------------------------------------- bags
N = 200
STEP = 100_000


def sample_values(k):
    i = (10.0 * math.sin(0.1 * k), -1e6 * k, 1e-300 * (k - 100))
    v = (-320.0 + 3.2 * k, 320.0 - 3.2 * k, 0.0)  # sums to 0 exactly
    j = (0.01 * k - math.pi, -1e3 * k, 1e308 / (k + 1))
    return i, v, j


def write_run(path, scenario=SCENARIO, n=N, fail_at=None):
    """A small run in sample order: currents, voltage command, joint state, load torque,
    plus a health message now and then and the clock (a type without a header)."""
    with bag.BagWriter(path, PARAMS, scenario) as w:
        hi = w.add_topic(T.PHASE_CURRENTS)
        hv = w.add_topic(T.VOLTAGE_COMMAND)
        hj = w.add_topic(T.MOTOR_JOINT_STATE)
        for k in range(n):
            if k == fail_at:
                raise RuntimeError("simulated failure")
            t = k * STEP
            i, v, j = sample_values(k)
            w.write(hi, t, wire.cdr_vector3_stamped(t, T.FRAME_ABC, *i))
            w.write(hv, t, wire.cdr_vector3_stamped(t, T.FRAME_ABC, *v))
            w.write(hj, t, wire.cdr_joint_state(t, "rotor", *j))
            w.write(T.LOAD_TORQUE, t, wire.cdr_wrench_torque_z(t, "", 0.5 * k))  # by name
            w.write(T.CLOCK, t, wire.cdr_clock(t))
            if k % 50 == 0:
                w.write(
                    T.EST_HEALTH, t, wire.cdr_diagnostic_array(t, "est", 0, "ok", {"k": str(k)})
                )
    return w


def test_round_trip_read_bag(tmp_path):
    w = write_run(tmp_path / "run")
    assert w.closed
    assert w.counts == {
        T.PHASE_CURRENTS: N,
        T.VOLTAGE_COMMAND: N,
        T.MOTOR_JOINT_STATE: N,
        T.LOAD_TORQUE: N,
        T.CLOCK: N,
        T.EST_HEALTH: 4,
    }
    d = bag.read_bag(tmp_path / "run")
    assert d.params_text == PARAMS and d.scenario_text == SCENARIO
    assert set(d.topics) == set(w.counts)
    t = np.arange(N, dtype=np.int64) * STEP
    rows = [sample_values(k) for k in range(N)]
    for topic, idx, keys in [
        (T.PHASE_CURRENTS, 0, "xyz"),
        (T.VOLTAGE_COMMAND, 1, "xyz"),
        (T.MOTOR_JOINT_STATE, 2, ("position", "velocity", "effort")),
    ]:
        td = d.topics[topic]
        assert td.msgtype == T.TYPES[topic] and td.count == N
        assert td.t_ns.dtype == np.int64 and np.array_equal(td.t_ns, t)
        assert np.array_equal(td.log_ns, t)
        assert list(td.fields) == list(keys)
        for c, key in enumerate(keys):
            assert td.fields[key].dtype == np.float64
            assert td.fields[key].tolist() == [r[idx][c] for r in rows]  # exact
    lt = d.topics[T.LOAD_TORQUE]
    assert lt.fields["torque_z"].tolist() == [0.5 * k for k in range(N)]
    assert not lt.fields["force_x"].any()
    # types without a fixed decoder: stamps from the header (health) or the clock value
    assert d.topics[T.EST_HEALTH].fields == {}
    assert d.topics[T.EST_HEALTH].t_ns.tolist() == [0, 50 * STEP, 100 * STEP, 150 * STEP]
    assert np.array_equal(d.topics[T.CLOCK].t_ns, t)
    # topic filter
    only = bag.read_bag(tmp_path / "run", topics=[T.PHASE_CURRENTS])
    assert list(only.topics) == [T.PHASE_CURRENTS]


def test_round_trip_rosbags_anyreader(tmp_path):
    from rosbags.highlevel import AnyReader

    w = write_run(tmp_path / "run")
    with AnyReader([tmp_path / "run"], default_typestore=TS) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        assert counts == w.counts
        assert {c.topic: c.msgtype for c in r.connections} == {t: T.TYPES[t] for t in counts}
        assert r.readers[0].storage.metadata.custom == {
            "imdrive.params": PARAMS,
            "imdrive.scenario": SCENARIO,
        }
        conns = [c for c in r.connections if c.topic in (T.PHASE_CURRENTS, T.MOTOR_JOINT_STATE)]
        seen = {T.PHASE_CURRENTS: [], T.MOTOR_JOINT_STATE: []}
        for c, log_ns, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, c.msgtype)
            st = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            assert st == log_ns
            seen[c.topic].append((st, msg))
    k = 137
    i, _, j = sample_values(k)
    st, msg = seen[T.PHASE_CURRENTS][k]
    assert st == k * STEP and msg.header.frame_id == T.FRAME_ABC
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == i
    st, msg = seen[T.MOTOR_JOINT_STATE][k]
    assert msg.name == ["rotor"] and msg.header.frame_id == ""
    assert (msg.position[0], msg.velocity[0], msg.effort[0]) == j


def test_round_trip_mcap_ros2_decoder(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    write_run(tmp_path / "run")
    (f,) = (tmp_path / "run").glob("*.mcap")
    got = {}
    with open(f, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for _schema, channel, message, msg in reader.iter_decoded_messages(
            topics=[T.VOLTAGE_COMMAND, T.MOTOR_JOINT_STATE, T.LOAD_TORQUE]
        ):
            got.setdefault(channel.topic, []).append((message.log_time, msg))
    assert [len(v) for v in got.values()] == [N, N, N]
    for k in (0, 1, 99, N - 1):
        _, v, j = sample_values(k)
        log, msg = got[T.VOLTAGE_COMMAND][k]
        assert log == k * STEP == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert (msg.vector.x, msg.vector.y, msg.vector.z) == v
        _, msg = got[T.MOTOR_JOINT_STATE][k]
        assert list(msg.name) == ["rotor"]
        assert (msg.position[0], msg.velocity[0], msg.effort[0]) == j
        _, msg = got[T.LOAD_TORQUE][k]
        assert msg.wrench.torque.z == 0.5 * k and msg.wrench.force.x == 0.0


@pytest.mark.skipif(not CHECK_BAG.is_file(), reason="no ../shared/tools/check_bag.py here")
def test_shared_check_bag_accepts_it(tmp_path):
    write_run(tmp_path / "run")
    res = subprocess.run(
        [sys.executable, str(CHECK_BAG), str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 error(s)" in res.stdout
    assert "WARN" not in res.stdout, res.stdout


def test_recovery_file_written_at_open_and_metadata(tmp_path):
    path = tmp_path / "run"
    w = bag.BagWriter(path, PARAMS, SCENARIO)
    try:
        assert sorted(p.name for p in path.iterdir()) == ["imdrive.yaml", "run.mcap"]
        assert yaml.safe_load((path / "imdrive.yaml").read_text()) == {
            "imdrive.params": PARAMS,
            "imdrive.scenario": SCENARIO,
        }
        assert not (path / "metadata.yaml").exists()
        w.write(T.PHASE_CURRENTS, 0, wire.cdr_vector3_stamped(0, T.FRAME_ABC, 1.0, 2.0, 3.0))
    finally:
        w.close()
    w.close()  # idempotent
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["compression_format"] == "" and info["compression_mode"] == ""  # chunk zstd
    assert info["custom_data"] == {"imdrive.params": PARAMS, "imdrive.scenario": SCENARIO}
    # without a scenario only the params are stored
    with bag.BagWriter(tmp_path / "p", PARAMS):
        assert yaml.safe_load((tmp_path / "p" / "imdrive.yaml").read_text()) == {
            "imdrive.params": PARAMS
        }
    assert bag.read_bag(tmp_path / "p").scenario_text is None


def test_existing_path_refused(tmp_path):
    write_run(tmp_path / "run", n=3)
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "run").iterdir()}
    with pytest.raises(FileExistsError, match=str(tmp_path / "run")):
        bag.BagWriter(tmp_path / "run", PARAMS)
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "run").iterdir()} == before
    (tmp_path / "afile").write_text("x")
    with pytest.raises(FileExistsError, match="afile"):
        bag.BagWriter(tmp_path / "afile", PARAMS)
    assert (tmp_path / "afile").read_text() == "x"


def test_add_topic_rules(tmp_path):
    with bag.BagWriter(tmp_path / "b", PARAMS) as w:
        h = w.add_topic(T.PHASE_CURRENTS)
        assert w.add_topic(T.PHASE_CURRENTS) is h
        with pytest.raises(ValueError, match="already added"):
            w.add_topic(T.PHASE_CURRENTS, T.JOINT_STATE)
        with pytest.raises(ValueError, match="/not/known"):
            w.add_topic("/not/known")
        w.add_topic("/not/known", T.VECTOR3_STAMPED)
        w.write("/not/known", 7, wire.cdr_vector3_stamped(7, "", 1.0, 2.0, 3.0))
    d = bag.read_bag(tmp_path / "b")
    empty = d.topics[T.PHASE_CURRENTS]  # registered, never written: present and empty
    assert empty.count == 0 and empty.msgtype == T.VECTOR3_STAMPED
    assert empty.t_ns.dtype == np.int64 and empty.fields["x"].shape == (0,)
    assert d.topics["/not/known"].fields["y"].tolist() == [2.0]


def test_exception_inside_with_keeps_written_samples(tmp_path):
    with pytest.raises(RuntimeError, match="simulated failure"):
        write_run(tmp_path / "run", fail_at=120)
    assert (tmp_path / "run" / "metadata.yaml").is_file()
    d = bag.read_bag(tmp_path / "run")
    td = d.topics[T.PHASE_CURRENTS]
    assert td.count == 120 and td.t_ns[-1] == 119 * STEP
    assert td.fields["x"][-1] == sample_values(119)[0][0]
    assert d.params_text == PARAMS


def test_params_fall_back_to_imdrive_yaml(tmp_path):
    write_run(tmp_path / "run", n=5)
    meta = tmp_path / "run" / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    doc["rosbag2_bagfile_information"]["custom_data"] = None  # e.g. a reindexed bag
    meta.write_text(yaml.safe_dump(doc))
    d = bag.read_bag(tmp_path / "run")
    assert (d.params_text, d.scenario_text) == (PARAMS, SCENARIO)


def test_foreign_bag_with_mcap_metadata_record(tmp_path):
    """A bag written by another writer (mcap package): other frame ids, several joints,
    unsorted file order, the texts only in an MCAP metadata record named 'imdrive'."""
    from mcap.writer import Writer

    path = tmp_path / "foreign"
    path.mkdir()
    with open(path / "foreign_0.mcap", "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="elsewhere")
        w.add_metadata("imdrive", {"imdrive.params": PARAMS})
        sid = {}
        for typ in (T.VECTOR3_STAMPED, T.JOINT_STATE):
            sid[typ] = w.register_schema(
                typ, "ros2msg", TS.generate_msgdef(typ, ros_version=2)[0].encode()
            )
        ci = w.register_channel(T.PHASE_CURRENTS, "cdr", sid[T.VECTOR3_STAMPED])
        cj = w.register_channel(T.MOTOR_JOINT_STATE, "cdr", sid[T.JOINT_STATE])
        for k in (2, 0, 1):  # out of log-time order in the file
            t = 1_700_000_000_000_000_000 + k * STEP
            w.add_message(
                ci,
                log_time=t,
                publish_time=t,
                data=ts_vector3(t, "drive_frame_long", k, -k, 0.5 * k),
            )
            w.add_message(
                cj,
                log_time=t,
                publish_time=t,
                data=ts_joint(t, ["shaft", "rotor"], [k, 9.0], [], [2.0 * k, 9.0], frame_id="x"),
            )
        w.finish()
    (path / "metadata.yaml").write_text(
        yaml.safe_dump(
            {"rosbag2_bagfile_information": {"version": 9, "storage_identifier": "mcap"}}
        )
    )
    d = bag.read_bag(path)
    assert d.params_text == PARAMS and d.scenario_text is None
    t0 = 1_700_000_000_000_000_000
    td = d.topics[T.PHASE_CURRENTS]
    assert td.t_ns.tolist() == td.log_ns.tolist() == [t0, t0 + STEP, t0 + 2 * STEP]
    assert td.fields["x"].tolist() == [0.0, 1.0, 2.0]
    assert td.fields["z"].tolist() == [0.0, 0.5, 1.0]
    js = d.topics[T.MOTOR_JOINT_STATE]
    assert js.fields["position"].tolist() == [0.0, 1.0, 2.0]
    assert np.isnan(js.fields["velocity"]).all()
    assert js.fields["effort"].tolist() == [0.0, 2.0, 4.0]


# -------------------------------------------------------------------------- errors
def test_truncated_mcap_is_a_clear_error(tmp_path):
    write_run(tmp_path / "run", n=N)
    (f,) = (tmp_path / "run").glob("*.mcap")
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(bag.BagError, match=r"(truncated|corrupted)") as ei:
        bag.read_bag(tmp_path / "run")
    assert f.name in str(ei.value) and "reindex" in str(ei.value)
    assert f.stat().st_size == len(data) // 2  # the reader wrote nothing


def test_corrupted_chunk_is_a_clear_error(tmp_path):
    write_run(tmp_path / "run", n=N)
    (f,) = (tmp_path / "run").glob("*.mcap")
    data = bytearray(f.read_bytes())
    mid = len(data) // 3
    data[mid : mid + 64] = bytes(64)
    f.write_bytes(bytes(data))
    with pytest.raises(bag.BagError, match=r"corrupted") as ei:
        bag.read_bag(tmp_path / "run")
    assert str(f) in str(ei.value) and "\n" not in str(ei.value)


def test_not_a_bag_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("hi")
    for p in (tmp_path / "empty", tmp_path / "missing"):
        with pytest.raises(bag.BagError, match="not a rosbag2 folder") as ei:
            bag.read_bag(p)
        assert str(p) in str(ei.value)


def test_killed_recorder_without_metadata_suggests_reindex(tmp_path):
    write_run(tmp_path / "run", n=5)
    os.remove(tmp_path / "run" / "metadata.yaml")
    with pytest.raises(bag.BagError, match="no metadata.yaml.*reindex"):
        bag.read_bag(tmp_path / "run")


def test_metadata_without_mcap(tmp_path):
    write_run(tmp_path / "run", n=5)
    for f in (tmp_path / "run").glob("*.mcap"):
        os.remove(f)
    with pytest.raises(bag.BagError, match="no .mcap"):
        bag.read_bag(tmp_path / "run")


def test_module_imports_without_ros():
    code = (
        "import sys; import imdrive_ros.bag; "
        "assert 'rclpy' not in sys.modules and 'rosbags.rosbag2' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[1])


@pytest.mark.parametrize("name", ["rotor", "r", "joint_12345"])
def test_joint_velocity_packer_matches_typestore(name):
    """JointState with only velocity (the speed reference): position and effort empty."""
    ts = wire.typestore()
    JS = ts.types["sensor_msgs/msg/JointState"]
    H = ts.types["std_msgs/msg/Header"]
    Tm = ts.types["builtin_interfaces/msg/Time"]
    for t_ns, v in [(0, 0.0), (1_500_000_000, 150.79644737231007), (12_345_678_901, -1e300)]:
        msg = JS(
            header=H(stamp=Tm(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=""),
            name=[name],
            position=np.array([], dtype=np.float64),
            velocity=np.array([v]),
            effort=np.array([], dtype=np.float64),
        )
        want = bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
        got = wire.cdr_joint_velocity(t_ns, name, v)
        assert got == want
        t, pos, vel, eff = wire.uncdr_joint_state(got)
        assert t == t_ns and vel == v and math.isnan(pos) and math.isnan(eff)

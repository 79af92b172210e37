"""The bag writer and reader of imdrive_ros.bag against the first round's rosbags writer and
independent readers.

* Equal bags: S1 through ``write_sim_bag`` (bulk) and a hand-made run with a late topic,
  health messages, a clock, QoS, an extra type and a topic without messages (per message)
  hold exactly what the rosbags writer wrote for the same messages: per topic the same CDR
  payloads, log and publish times, sequence numbers, in the same order; the same schemas,
  encodings, QoS, custom_data and metadata.yaml fields (all but ``ros_distro``, which
  rosbags sets to "rosbags"). The bulk and the per-message path write the same file.
* The bags read back with rosbags ``AnyReader``, ``mcap`` + ``mcap_ros2`` and
  ``shared/tools/check_bag.py`` (skipped with a reason where there is no ``shared``).
* A file cut after any complete chunk (and a writer SIGKILLed) is recovered by reindex to
  exactly the messages of the complete chunks.
* The fast reader equals the general one bit for bit on the sample bags and on bags of
  other writers (rosbags, the mcap package with other chunking, no compression, no
  chunks, other frames, JointState of two joints, position only, messages out of order).
"""

from __future__ import annotations

import math
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from imdrive_ros import topics as T
from imdrive_ros import wire
from imdrive_ros.bag import BagError, BagWriter, Qos, mcapio, read_bag
from imdrive_ros.bag.reindex import reindex

ROOT = Path(__file__).resolve().parents[1]
TS = wire.typestore()
CHECK_BAG = next(
    (
        p / "shared" / "tools" / "check_bag.py"
        for p in ROOT.parents
        if (p / "shared" / "tools" / "check_bag.py").is_file()
    ),
    None,
)
PARAMS = (
    "/**:\n  ros__parameters:\n"
    "    motor: {R_s: 1.54, R_r: 1.294, L_s: 0.1004, L_r: 0.0969, L_m: 0.0915, n_p: 2,"
    " J: 0.015, B: 0.002}\n    drive: {T_s: 1.0e-4}\n    inverter: {V_dc: 320.0}\n"
)
SCENARIO = "speed:\n  - {t: 0.0, w_m_ref: 100.0}\nload: []\nseed: 7\n"
STEP = 100_000


# --------------------------------------------------------------- the reference writer
def _rosbags_qos(q: Qos):
    from rosbags.interfaces import (
        Qos as RQos,
    )
    from rosbags.interfaces import (
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    return RQos(
        QosHistory[q.history.upper()],
        q.depth,
        QosReliability[q.reliability.upper()],
        QosDurability[q.durability.upper()],
        QosTime(*q.deadline),
        QosTime(*q.lifespan),
        QosLiveliness[q.liveliness.upper()],
        QosTime(*q.liveliness_lease_duration),
        q.avoid_ros_namespace_conventions,
    )


class RosbagsWriter:
    """The first round's BagWriter (rosbags, rosbag2 v9, MCAP, zstd chunks): the reference."""

    def __init__(self, path, params_text, scenario_text=None):
        from rosbags.rosbag2 import Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

        self.w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.w.set_custom_data("imdrive.params", params_text)
        if scenario_text is not None:
            self.w.set_custom_data("imdrive.scenario", scenario_text)
        self.w.open()
        self.handles = {}

    def add_topic(self, topic, msgtype=None, offered_qos_profiles=()):
        if topic not in self.handles:
            self.handles[topic] = self.w.add_connection(
                topic,
                msgtype or T.TYPES[topic],
                typestore=TS,
                offered_qos_profiles=[_rosbags_qos(q) for q in offered_qos_profiles],
            )
        return self.handles[topic]

    def write(self, h, t_ns, raw):
        if isinstance(h, str):
            h = self.add_topic(h)
        self.w.write(h, t_ns, raw)

    def close(self):
        self.w.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def reference_sim_bag(result, path) -> None:
    """The first round's write_sim_bag: per message, the scalar packers, rosbags."""
    s = result.signals
    names = (
        "i_a i_b i_c theta_m w_m T_e psi_r_a psi_r_b w_m_ref T_L v_ref_a v_ref_b v_ref_c "
        "v_a v_b v_c w_m_hat theta_m_hat T_e_hat psi_r_hat_a psi_r_hat_b i_s_hat_a i_s_hat_b "
        "psi_s_hat_a psi_s_hat_b R_r_hat i_r_hat_a i_r_hat_b"
    ).split()
    cols = [s[n].tolist() for n in names]
    health = {k: (g, r) for k, g, r in result.health}
    abc, ab, hyp = T.FRAME_ABC, T.FRAME_AB, math.hypot
    v3, js = wire.cdr_vector3_stamped, wire.cdr_joint_state
    with RosbagsWriter(path, result.params.to_yaml(), result.scenario.text) as w:
        from imdrive_ros.recording import TOPICS

        h = {t: w.add_topic(t) for t in TOPICS}
        for k, (t, *v) in enumerate(zip(result.t_ns.tolist(), *cols)):
            ia, ib, ic, th, wm, te, pa, pb, wr, tl, ra, rb, rc, va, vb, vc = v[:16]
            wh, thh, teh, pha, phb, isa, isb, psa, psb, rr, ira, irb = v[16:]
            w.write(h[T.PHASE_CURRENTS], t, v3(t, abc, ia, ib, ic))
            w.write(h[T.MOTOR_JOINT_STATE], t, js(t, wire.JOINT, th, wm, te))
            w.write(h[T.MOTOR_ROTOR_FLUX], t, v3(t, ab, pa, pb, hyp(pa, pb)))
            w.write(h[T.SPEED_REFERENCE], t, wire.cdr_joint_velocity(t, wire.JOINT, wr))
            w.write(h[T.LOAD_TORQUE], t, wire.cdr_wrench_torque_z(t, wire.LOAD_FRAME, tl))
            w.write(h[T.EST_JOINT_STATE], t, js(t, wire.JOINT, thh, wh, teh))
            w.write(h[T.EST_ROTOR_FLUX], t, v3(t, ab, pha, phb, hyp(pha, phb)))
            w.write(h[T.EST_ROTOR_RESISTANCE], t, v3(t, "", rr, 0.0, 0.0))
            w.write(h[T.EST_STATOR_CURRENT], t, v3(t, ab, isa, isb, hyp(isa, isb)))
            w.write(h[T.EST_STATOR_FLUX], t, v3(t, ab, psa, psb, hyp(psa, psb)))
            w.write(h[T.EST_ROTOR_CURRENT], t, v3(t, ab, ira, irb, hyp(ira, irb)))
            if k in health:
                w.write(h[T.EST_HEALTH], t, wire.health_message(t, *health[k]))
            w.write(h[T.VOLTAGE_COMMAND], t, v3(t, abc, ra, rb, rc))
            w.write(h[T.PHASE_VOLTAGES], t, v3(t, abc, va, vb, vc))


# ------------------------------------------------------------------ what a bag holds
def content(path: Path) -> dict:
    """What 'equal bags' compares, read with the mcap package and PyYAML only."""
    from mcap.reader import make_reader

    (f,) = path.glob("*.mcap")
    with open(f, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        channels = {}
        for ch in summary.channels.values():
            sch = summary.schemas[ch.schema_id]
            channels[ch.topic] = (
                ch.id,
                sch.name,
                sch.encoding,
                sch.data,
                ch.message_encoding,
                yaml.safe_load(ch.metadata["offered_qos_profiles"]),
                sorted(ch.metadata),
            )
        messages: dict[str, list] = {}
        for _s, ch, m in reader.iter_messages(log_time_order=False):
            messages.setdefault(ch.topic, []).append(
                (m.log_time, m.publish_time, m.sequence, bytes(m.data))
            )
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    info.pop("ros_distro")  # "rosbags" there
    return {"channels": channels, "messages": messages, "metadata": info}


def assert_equal_bags(a: Path, b: Path) -> None:
    ca, cb = content(a), content(b)
    assert list(ca["channels"]) == list(cb["channels"])
    for topic in ca["channels"]:
        assert ca["channels"][topic] == cb["channels"][topic], topic
    assert list(ca["messages"]) == list(cb["messages"])
    for topic, msgs in ca["messages"].items():
        assert len(msgs) == len(cb["messages"][topic]), topic
        assert msgs == cb["messages"][topic], topic
    assert ca["metadata"] == cb["metadata"]


# ----------------------------------------------------------------------- S1, bulk
@pytest.fixture(scope="module")
def s1():
    from imdrive_ros.core.params import load_params
    from imdrive_ros.core.scenario import load_scenario
    from imdrive_ros.sim import simulate

    p = load_params()
    sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    r = simulate(p, sc, sensored=False)
    assert r.error is None and r.n == 30001 and len(r.health) >= 2
    return r


@pytest.fixture(scope="module")
def s1_bags(s1, tmp_path_factory):
    from imdrive_ros.recording import write_sim_bag

    root = tmp_path_factory.mktemp("s1")
    (root / "new").mkdir()
    (root / "old").mkdir()
    counts = write_sim_bag(s1, root / "new" / "S1")
    reference_sim_bag(s1, root / "old" / "S1")
    return root / "new" / "S1", root / "old" / "S1", counts


def test_s1_bag_equals_the_rosbags_writers(s1, s1_bags):
    new, old, counts = s1_bags
    assert_equal_bags(new, old)
    assert counts[T.PHASE_CURRENTS] == s1.n and counts[T.EST_HEALTH] == len(s1.health)
    assert sum(counts.values()) == 13 * s1.n + len(s1.health)
    assert yaml.safe_load((new / "imdrive.yaml").read_text()) == {
        "imdrive.params": s1.params.to_yaml(),
        "imdrive.scenario": s1.scenario.text,
    }


def test_s1_bag_has_every_crc_and_the_contract_chunking(s1_bags):
    new, _, _ = s1_bags
    data = (new / "S1.mcap").read_bytes()
    sc = mcapio.scan(data)
    assert len(sc.chunks) > 20 and all(c.crc for c in sc.chunks)
    assert {c.compression for c in sc.chunks} == {"zstd"}
    assert all(c.usize > mcapio.CHUNK_SIZE for c in sc.chunks[:-1])  # closed past 1 MiB
    assert all(c.usize < mcapio.CHUNK_SIZE + 4096 for c in sc.chunks)  # after one message
    assert sc.data_crc_ok(data) is True and sc.summary_crc_ok(data) is True
    assert [name for name, _ in sc.metadata] == ["imdrive", "rosbag2"]


def test_bulk_and_per_message_paths_write_the_same_file(s1, s1_bags, tmp_path):
    """The same messages through BagWriter.write, one by one, give the same bytes."""
    from mcap.reader import make_reader

    new, _, _ = s1_bags
    with open(new / "S1.mcap", "rb") as fh:
        msgs = [
            (ch.topic, m.log_time, bytes(m.data))
            for _, ch, m in make_reader(fh).iter_messages(log_time_order=False)
        ]
    from imdrive_ros.recording import TOPICS

    with BagWriter(tmp_path / "S1", s1.params.to_yaml(), s1.scenario.text) as w:
        h = {t: w.add_topic(t) for t in TOPICS}
        for topic, t, raw in msgs:
            w.write(h[topic], t, raw)
    assert (tmp_path / "S1" / "S1.mcap").read_bytes() == (new / "S1.mcap").read_bytes()
    assert (tmp_path / "S1" / "metadata.yaml").read_text() == (new / "metadata.yaml").read_text()


def test_s1_bag_reads_back_everywhere(s1, s1_bags):
    """Our reader (fast path), rosbags AnyReader, mcap + mcap_ros2, and check_bag.py."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    new, _, _ = s1_bags
    s = s1.signals
    d = read_bag(new)
    assert d.integrity.files[0].reader == "fast" and d.integrity.ok
    assert d.topics[T.PHASE_CURRENTS].fields["x"].tobytes() == s["i_a"].tobytes()
    assert d.topics[T.SPEED_REFERENCE].fields["velocity"].tobytes() == s["w_m_ref"].tobytes()
    assert np.isnan(d.topics[T.SPEED_REFERENCE].fields["position"]).all()
    assert d.topics[T.LOAD_TORQUE].fields["torque_z"].tobytes() == s["T_L"].tobytes()
    flux = d.topics[T.EST_ROTOR_FLUX].fields
    assert flux["z"].tolist() == [math.hypot(a, b) for a, b in zip(flux["x"], flux["y"])]
    np.testing.assert_array_equal(d.topics[T.EST_HEALTH].t_ns, s1.t_ns[[k for k, *_ in s1.health]])
    ks = (0, 1, 577, 12345, s1.n - 1)
    with AnyReader([new], default_typestore=TS) as r:
        assert r.readers[0].storage.metadata.custom["imdrive.params"] == s1.params.to_yaml()
        conns = [c for c in r.connections if c.topic == T.MOTOR_JOINT_STATE]
        got = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages(connections=conns)]
    assert len(got) == s1.n
    for k in ks:
        assert (got[k].position[0], got[k].velocity[0]) == (s["theta_m"][k], s["w_m"][k])
    with open(new / "S1.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()], validate_crcs=True)
        volt = [m for _, _, _, m in reader.iter_decoded_messages(topics=[T.PHASE_VOLTAGES])]
    assert len(volt) == s1.n
    for k in ks:
        assert volt[k].vector.y == s["v_b"][k] and volt[k].header.frame_id == T.FRAME_ABC
    run_check_bag(new)


def run_check_bag(path: Path) -> None:
    if CHECK_BAG is None:
        pytest.skip("no shared/tools/check_bag.py beside this checkout (a user's clone)")
    res = subprocess.run(
        [sys.executable, str(CHECK_BAG), str(path)], capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "ERROR" not in res.stdout, res.stdout


# ---------------------------------------------------------------- per message, mixed
def write_mixed(w, n: int = 6000) -> None:
    """Currents and joint state from the start, the clock, health now and then, applied
    the true rotor flux added late (mid-chunk), a String topic, a topic without messages, QoS."""
    q1 = Qos("keep_all", 0, "reliable", "volatile", (9223372036, 854775807))
    q2 = Qos("keep_last", 10, "best_effort", "transient_local", liveliness="manual_by_topic")
    hi = w.add_topic(T.PHASE_CURRENTS, offered_qos_profiles=[q1, q2])
    hj = w.add_topic(T.MOTOR_JOINT_STATE, offered_qos_profiles=[q1])
    w.add_topic(T.EST_ROTOR_RESISTANCE)  # never written
    for k in range(n):
        t = k * STEP
        w.write(hi, t, wire.cdr_vector3_stamped(t, T.FRAME_ABC, math.sin(k), -1e-300 * k, k))
        w.write(hj, t, wire.cdr_joint_state(t, "rotor", 0.01 * k, -1.5 * k, 1e300 / (k + 1)))
        w.write(T.CLOCK, t, wire.cdr_clock(t))
        w.write(T.VOLTAGE_COMMAND, t, wire.cdr_vector3_stamped(t, T.FRAME_ABC, k, -k, 0.0))
        if k >= 1234:
            w.write(T.MOTOR_ROTOR_FLUX, t, wire.cdr_vector3_stamped(t, T.FRAME_AB, k, -k, 0.0))
        if k % 997 == 5:
            w.write(T.EST_HEALTH, t, wire.health_message(t, k % 2 == 0, f"reason {k} é"))
        if k % 1500 == 7:
            text = TS.types["std_msgs/msg/String"](data=f"note {k} ∂")
            raw = bytes(TS.serialize_cdr(text, "std_msgs/msg/String"))
            w.add_topic("/test/notes", "std_msgs/msg/String")
            w.write("/test/notes", t, raw)


def test_per_message_bag_equals_the_rosbags_writers(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    with BagWriter(tmp_path / "a" / "run", PARAMS, SCENARIO) as w:
        write_mixed(w)
        assert w.counts[T.MOTOR_ROTOR_FLUX] == 6000 - 1234
    with RosbagsWriter(tmp_path / "b" / "run", PARAMS, SCENARIO) as r:
        write_mixed(r)
    assert_equal_bags(tmp_path / "a" / "run", tmp_path / "b" / "run")
    assert w.counts == {
        T.PHASE_CURRENTS: 6000,
        T.MOTOR_JOINT_STATE: 6000,
        T.EST_ROTOR_RESISTANCE: 0,
        T.CLOCK: 6000,
        T.VOLTAGE_COMMAND: 6000,
        T.EST_HEALTH: 7,
        "/test/notes": 4,
        T.MOTOR_ROTOR_FLUX: 6000 - 1234,
    }
    d = read_bag(tmp_path / "a" / "run")
    assert d.integrity.ok and d.integrity.files[0].reader == "fast"
    assert d.topics[T.MOTOR_ROTOR_FLUX].t_ns[0] == 1234 * STEP
    assert d.topics["/test/notes"].fields == {} and d.topics["/test/notes"].count == 4
    run_check_bag(tmp_path / "a" / "run")


def test_qos_is_stored_in_the_rosbag2_v9_form_of_rosbags():
    from rosbags.rosbag2.metadata import dump_qos_v9

    for q in (Qos(), Qos("keep_all", 7, "best_effort", "transient_local", (1, 2), (3, 4))):
        assert dump_qos_v9([_rosbags_qos(q)]) == [q.to_dict()]

    class Duration:
        def __init__(self, ns):
            self.nanoseconds = ns

    class Profile:  # what rclpy's QoSProfile offers (policies as rmw numbers)
        history, depth, reliability, durability, liveliness = 2, 0, 1, 2, 1
        deadline = lifespan = liveliness_lease_duration = Duration(9223372036854775807)
        avoid_ros_namespace_conventions = False

    q = Qos.from_profile(Profile())
    assert (q.history, q.reliability, q.durability, q.liveliness) == (
        "keep_all",
        "reliable",
        "volatile",
        "automatic",
    )
    assert q.deadline == (9223372036, 854775807)
    Profile.history = 42
    assert Qos.from_profile(Profile()).history == "unknown"


def test_write_samples_refuses_bad_columns(tmp_path):
    lay = wire.vector3_stamped_layout("abc")
    t = np.arange(10) * STEP
    with BagWriter(tmp_path / "b", PARAMS) as w:
        with pytest.raises(ValueError, match="no values for field 'z'"):
            w.write_samples(t, [(T.PHASE_CURRENTS, lay, {"x": t * 1.0, "y": t * 1.0})])
        with pytest.raises(ValueError, match="shape"):
            w.write_samples(t, [(T.PHASE_CURRENTS, lay, dict.fromkeys("xyz", np.zeros(3)))])
        with pytest.raises(ValueError, match="the layout is"):
            w.write_samples(t, [(T.MOTOR_JOINT_STATE, lay, dict.fromkeys("xyz", t * 1.0))])
        with pytest.raises(ValueError, match="stamps"):
            w.write_samples(-t - 1, [(T.PHASE_CURRENTS, lay, dict.fromkeys("xyz", t * 1.0))])
    with pytest.raises(ValueError, match="closed"):
        w.write(T.PHASE_CURRENTS, 0, b"")


# ----------------------------------------------------------------- killed recordings
def _one_topic_bag(path: Path, n: int, chunk_size: int) -> None:
    with BagWriter(path, PARAMS, SCENARIO, chunk_size=chunk_size) as w:
        h = w.add_topic(T.PHASE_CURRENTS)
        hj = w.add_topic(T.MOTOR_JOINT_STATE)
        for k in range(n):
            t = k * STEP
            w.write(h, t, wire.cdr_vector3_stamped(t, T.FRAME_ABC, k, 2.0 * k, -3.0 * k))
            w.write(hj, t, wire.cdr_joint_state(t, "rotor", k, 0.5, -k))


def _complete_chunks(mcap_file: Path) -> dict[str, list[int]]:
    """Independent of reindex: the mcap package's non-seeking reader until EndOfFile."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader

    out: dict[str, list[int]] = {}
    with open(mcap_file, "rb") as fh:
        try:
            for _s, ch, m in NonSeekingReader(fh).iter_messages(log_time_order=False):
                out.setdefault(ch.topic, []).append(m.log_time)
        except EndOfFile:
            pass
    return out


def test_a_file_cut_after_any_complete_chunk_recovers_exactly_those(tmp_path):
    full = tmp_path / "full"
    _one_topic_bag(full, 3000, 16384)
    data = (full / "full.mcap").read_bytes()
    sc = mcapio.scan(data)
    assert len(sc.chunks) >= 10
    per_chunk = [sum(n // 16 for _, _, n in c.indexes) for c in sc.chunks]
    for i, c in enumerate(sc.chunks[:-1]):
        mi_end = sc.chunks[i + 1].pos
        nxt = sc.chunks[i + 1]
        for cut in (mi_end, mi_end + 9 + 10, nxt.pos + nxt.length - 1, c.pos + c.length + 3):
            bag = tmp_path / f"cut_{i}_{cut}"
            bag.mkdir()
            shutil.copy(full / "imdrive.yaml", bag)
            (bag / "cut.mcap").write_bytes(data[:cut])
            with pytest.raises(BagError, match="reindex"):
                read_bag(bag)
            res = reindex(bag)
            complete = sum(per_chunk[: i + 1]) if cut < nxt.pos + nxt.length else 0
            assert res["recovered"] and res["message_count"] == complete, (i, cut)
            d = read_bag(bag)
            assert d.integrity.ok and d.params_text == PARAMS and d.scenario_text == SCENARIO
            cur = d.topics[T.PHASE_CURRENTS]
            np.testing.assert_array_equal(cur.t_ns, np.arange(cur.count) * STEP)
            np.testing.assert_array_equal(cur.fields["y"], 2.0 * np.arange(cur.count))
            assert sum(td.count for td in d.topics.values()) == complete
            assert all(f.chunk_crcs == f.chunks and f.data_crc for f in d.integrity.files)
            shutil.rmtree(bag)


def test_reindex_ignores_an_old_metadata_yaml_that_is_not_a_mapping(tmp_path):
    """A damaged old metadata.yaml whose rosbag2_bagfile_information is a text, a list or
    a number counts as none (its custom_data and ros_distro unread) and is kept as the
    backup; it was an AttributeError (a traceback) on its ros_distro."""
    for bad in ("a text", ["a", "list"], 7):
        bag = tmp_path / f"bag_{type(bad).__name__}"
        _one_topic_bag(bag, 50, 16384)
        (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": bad}))
        res = reindex(bag)
        assert res["message_count"] == 100 and res["metadata_backup"] == "metadata.yaml.orig"
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["ros_distro"] == "jazzy" and info["message_count"] == 100
        d = read_bag(bag)
        assert d.integrity.ok and (d.params_text, d.scenario_text) == (PARAMS, SCENARIO)


CHILD = """
import sys, time
from imdrive_ros.bag import BagWriter
from imdrive_ros import topics as T, wire
w = BagWriter(sys.argv[1], "p: 1\\n", "s: 2\\n")
h = w.add_topic(T.PHASE_CURRENTS)
k = 0
while True:
    t = k * 100000
    w.write(h, t, wire.cdr_vector3_stamped(t, "abc", float(k), 1.0, -1.0))
    k += 1
    if k % 2000 == 0:
        w.flush()
        if k == 40000:
            print("ready", flush=True)
"""


def test_sigkill_mid_write_then_reindex_recovers_the_complete_chunks(tmp_path):
    bag = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(bag)], stdout=subprocess.PIPE, text=True, cwd=ROOT
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
    closed = _complete_chunks(bag / "killed.mcap")[T.PHASE_CURRENTS]
    assert len(closed) >= 30000
    res = reindex(bag)
    assert res["recovered"] and res["message_count"] == len(closed)
    d = read_bag(bag)
    cur = d.topics[T.PHASE_CURRENTS]
    assert cur.log_ns.tolist() == closed == list(range(0, len(closed) * STEP, STEP))
    np.testing.assert_array_equal(cur.fields["x"], np.arange(len(closed), dtype=float))
    assert (d.params_text, d.scenario_text) == ("p: 1\n", "s: 2\n")


# --------------------------------------------------------------- fast == general
def assert_same_data(a, b) -> None:
    assert (a.params_text, a.scenario_text) == (b.params_text, b.scenario_text)
    assert list(a.topics) == list(b.topics)
    for k, x in a.topics.items():
        y = b.topics[k]
        assert x.msgtype == y.msgtype, k
        assert x.t_ns.dtype == y.t_ns.dtype == np.int64 and np.array_equal(x.t_ns, y.t_ns), k
        assert x.log_ns.dtype == np.int64 and np.array_equal(x.log_ns, y.log_ns), k
        assert list(x.fields) == list(y.fields), k
        for f in x.fields:
            assert x.fields[f].dtype == np.float64
            assert x.fields[f].tobytes() == y.fields[f].tobytes(), (k, f)  # NaN bits too


def fast_and_general(path, expect_fast=True, **kw):
    f = read_bag(path, **kw)
    g = read_bag(path, fast=False, **kw)
    assert_same_data(f, g)
    assert all((r.reader == "fast") == expect_fast for r in f.integrity.files), [
        r.reader for r in f.integrity.files
    ]
    return f


@pytest.mark.parametrize("name", ["S1short", "S2short", "S3short", "S4short"])
def test_fast_reader_equals_general_on_the_sample_bags(name):
    d = fast_and_general(ROOT / "bags" / name)
    assert d.integrity.ok and d.topics[T.PHASE_CURRENTS].count > 15000
    f = d.integrity.files[0]
    assert f.chunk_crcs == 0 and f.data_crc is None and f.summary_crc is None  # rosbags
    only = fast_and_general(ROOT / "bags" / name, topics=[T.PHASE_CURRENTS, T.VOLTAGE_COMMAND])
    assert list(only.topics) == [T.PHASE_CURRENTS, T.VOLTAGE_COMMAND]


def test_fast_reader_equals_general_on_rosbags_and_our_bags(tmp_path):
    with RosbagsWriter(tmp_path / "rb", PARAMS, SCENARIO) as w:
        write_mixed(w, 3000)
    fast_and_general(tmp_path / "rb")
    with BagWriter(tmp_path / "plain", PARAMS, compression="", chunk_size=5000) as w:
        write_mixed(w, 3000)
    fast_and_general(tmp_path / "plain")


def ts_joint(t_ns, names, pos, vel, eff, frame_id=""):
    a = lambda v: np.array(v, dtype=np.float64)  # noqa: E731
    M = TS.types
    msg = M[T.JOINT_STATE](
        header=M["std_msgs/msg/Header"](
            stamp=M["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9),
            frame_id=frame_id,
        ),
        name=list(names),
        position=a(pos),
        velocity=a(vel),
        effort=a(eff),
    )
    return bytes(TS.serialize_cdr(msg, T.JOINT_STATE))


def mcap_bag(path: Path, messages, **writer_kw) -> Path:
    """A bag written by the mcap package: ``messages`` [(topic, type, log_time, raw)]."""
    from mcap.writer import Writer

    path.mkdir()
    with open(path / "other.mcap", "wb") as fh:
        w = Writer(fh, **writer_kw)
        w.start(profile="ros2", library="elsewhere")
        w.add_metadata("imdrive", {"imdrive.params": PARAMS})
        sid, cid = {}, {}
        for topic, typ, _, _ in messages:
            if typ not in sid:
                text = TS.generate_msgdef(typ, ros_version=2)[0].encode()
                sid[typ] = w.register_schema(typ, "ros2msg", text)
            if topic not in cid:
                cid[topic] = w.register_channel(topic, "cdr", sid[typ])
        for topic, _, t, raw in messages:
            w.add_message(cid[topic], log_time=t, publish_time=t + 1, data=raw, sequence=3)
        w.finish()
    (path / "metadata.yaml").write_text(
        yaml.safe_dump(
            {"rosbag2_bagfile_information": {"version": 9, "storage_identifier": "mcap"}}
        )
    )
    return path


def foreign_messages(n: int = 2000, joints=("rotor",), shuffle=False):
    rng = np.random.default_rng(3)
    out = []
    for k in rng.permutation(n) if shuffle else range(n):
        t = 1_700_000_000_000_000_000 + int(k) * STEP
        v = rng.standard_normal(3)
        out.append((T.PHASE_CURRENTS, T.VECTOR3_STAMPED, t, ts_vector3(t, "a_long_frame", *v)))
        out.append(
            (
                T.MOTOR_JOINT_STATE,
                T.JOINT_STATE,
                t,
                ts_joint(t, joints, v[: len(joints)], v[: len(joints)], v[: len(joints)]),
            )
        )
        out.append((T.SPEED_REFERENCE, T.JOINT_STATE, t, ts_joint(t, ["r"], [], [v[0]], [])))
        out.append((T.LOAD_TORQUE, T.WRENCH_STAMPED, t, wire.cdr_wrench_stamped(t, "x", *v, *v)))
    return out


def ts_vector3(t_ns, frame_id, x, y, z):
    return wire.cdr_vector3_stamped(t_ns, frame_id, float(x), float(y), float(z))


@pytest.mark.parametrize(
    "case,kw,expect_fast",
    [
        ("default", {}, True),
        ("small chunks, uncompressed", {"chunk_size": 4096, "compression": "NONE"}, True),
        ("no message index", {"index_types": "CHUNK"}, False),
        ("no chunks", {"use_chunking": False}, False),
        ("data CRCs", {"enable_data_crcs": True}, True),
    ],
)
def test_fast_reader_on_mcap_package_bags(tmp_path, case, kw, expect_fast):
    from mcap.writer import CompressionType, IndexType

    if "compression" in kw:
        kw["compression"] = CompressionType[kw["compression"]]
    if "index_types" in kw:
        kw["index_types"] = IndexType[kw["index_types"]]
    d = fast_and_general(mcap_bag(tmp_path / "b", foreign_messages(), **kw), expect_fast)
    assert d.params_text == PARAMS and d.integrity.ok
    js = d.topics[T.MOTOR_JOINT_STATE]
    assert js.count == 2000 and np.isfinite(js.fields["effort"]).all()
    ref = d.topics[T.SPEED_REFERENCE].fields
    assert np.isnan(ref["position"]).all() and np.isfinite(ref["velocity"]).all()


def test_other_layouts_go_to_the_general_path(tmp_path):
    two = mcap_bag(tmp_path / "two", foreign_messages(500, joints=("shaft", "rotor")))
    d = fast_and_general(two, expect_fast=False)
    assert "fixed layout" in d.integrity.files[0].reader
    assert d.topics[T.MOTOR_JOINT_STATE].count == 500
    shuffled = fast_and_general(mcap_bag(tmp_path / "shuf", foreign_messages(500, shuffle=True)))
    assert np.all(np.diff(shuffled.topics[T.PHASE_CURRENTS].log_ns) > 0)  # sorted by log time
    pos = [  # a JointState with the position alone
        (T.SPEED_REFERENCE, T.JOINT_STATE, k * STEP, ts_joint(k * STEP, ["r"], [1.0], [], []))
        for k in range(100)
    ]
    d = fast_and_general(mcap_bag(tmp_path / "pos", pos), expect_fast=False)
    ref = d.topics[T.SPEED_REFERENCE].fields
    assert (ref["position"] == 1.0).all() and np.isnan(ref["velocity"]).all()
    mixed = foreign_messages(300) + [  # one payload of another frame in the same channel
        (T.PHASE_CURRENTS, T.VECTOR3_STAMPED, 5, ts_vector3(5, "other_frame_1", 1, 2, 3))
    ]
    d = fast_and_general(mcap_bag(tmp_path / "mixed", mixed), expect_fast=False)
    assert d.topics[T.PHASE_CURRENTS].t_ns[0] == 5


def test_reindex_keeps_publish_times_and_sequences_of_other_writers(tmp_path):
    from mcap.reader import make_reader

    bag = mcap_bag(tmp_path / "b", foreign_messages(400), chunk_size=4096)
    (bag / "metadata.yaml").unlink()
    f = bag / "other.mcap"
    data = f.read_bytes()
    sc = mcapio.scan(data)
    f.write_bytes(data[: sc.chunks[5].pos])  # killed: five complete chunks
    res = reindex(bag)
    assert res["recovered"] and res["message_count"] > 0
    with open(f, "rb") as fh:
        msgs = [m for _, _, m in make_reader(fh, validate_crcs=True).iter_messages()]
    assert len(msgs) == res["message_count"]
    assert all(m.publish_time == m.log_time + 1 and m.sequence == 3 for m in msgs)
    d = read_bag(bag)
    assert d.integrity.ok and all(r.chunk_crcs == r.chunks for r in d.integrity.files)

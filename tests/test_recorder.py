"""The recorder node (raw subscriptions -> BagWriter) and ``imdrive bag reindex``.

A publisher in the test sends N messages per contract topic at full speed (one per topic
per sample, stamps k·100000 ns) while the recorder runs, in-process on one executor or as
a subprocess; the bag must hold exactly N per topic, log time = stamp, and read back with
``read_bag``, rosbags ``AnyReader`` and ``mcap`` + ``mcap_ros2``. A SIGKILLed recorder is
recovered by reindex: every message of the complete chunks comes back.

Isolation: every ROS test has a ROS_DOMAIN_ID no other process uses meanwhile
(``ros_domain`` of conftest.py), ROS_LOG_DIR under tmp_path and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; every loop and subprocess has a wall-time limit.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from imdrive_ros import bag as B
from imdrive_ros import topics as T
from imdrive_ros import wire
from imdrive_ros.bag.mcapio import CHUNK_SIZE as ROSBAGS_CHUNK
from imdrive_ros.bag.reindex import reindex

ROOT = Path(__file__).resolve().parents[1]
CHECK_BAG = ROOT.parent / "shared" / "tools" / "check_bag.py"
STEP = 100_000  # ns: stamps k * 100 us
TOPICS = (T.PHASE_CURRENTS, T.VOLTAGE_COMMAND, T.MOTOR_JOINT_STATE)
N = 5000
PARAMS_OVERLAY = "/**:\n  ros__parameters:\n    motor:\n      R_s: 1.6\n"


# ------------------------------------------------------------------------- helpers
def value(topic: str, k: int) -> float:
    return float(k) * (1.0, -2.0, 0.5)[TOPICS.index(topic)]


def make_msg(topic: str, k: int):
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import JointState

    sec, nsec = divmod(k * STEP, wire.NS)
    if T.TYPES[topic] == T.JOINT_STATE:
        m = JointState()
        m.name = ["rotor"]
        m.position, m.velocity, m.effort = [value(topic, k)], [2.0], [3.0]
    else:
        m = Vector3Stamped()
        m.header.frame_id = T.FRAME_ABC
        m.vector.x, m.vector.y, m.vector.z = value(topic, k), 1.0, -1.0
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    return m


@pytest.fixture
def ros_env(ros_domain):
    """(domain id, env for subprocesses): conftest's ``ros_domain``, as set in the env."""
    return ros_domain, dict(os.environ)


class RosContext:
    """A private rclpy context on ``domain``, shut down on exit."""

    def __init__(self, domain: int):
        import rclpy

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.ctx.try_shutdown()


def publisher_node(ctx, topics=TOPICS, name="test_publisher"):
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    node = Node(name, context=ctx)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    cls = {T.VECTOR3_STAMPED: Vector3Stamped, T.JOINT_STATE: JointState}
    return node, {t: node.create_publisher(cls[T.TYPES[t]], t, qos) for t in topics}


def publish(pub, msg, deadline: float, spin=None) -> int:
    """Publish; a KEEP_ALL writer whose reader lags fails after its blocking time: spin
    (in-process) and send again. Returns the number of retries."""
    from rclpy._rclpy_pybind11 import RCLError

    retries = 0
    while True:
        try:
            pub.publish(msg)
            return retries
        except RCLError:
            retries += 1
            assert time.monotonic() < deadline, "publisher blocked: the recorder stopped reading"
            if spin is not None:
                spin()


def wait_matched(pubs: dict, deadline: float, spin=lambda: time.sleep(0.02), n=1) -> None:
    while any(p.get_subscription_count() < n for p in pubs.values()):
        assert time.monotonic() < deadline, {t: p.get_subscription_count() for t, p in pubs.items()}
        spin()
    counts = {t: p.get_subscription_count() for t, p in pubs.items()}
    assert all(c == n for c in counts.values()), f"foreign subscribers in the domain: {counts}"


def publish_all(pubs: dict, n: int, deadline: float, spin=None, every: int = 20) -> int:
    retries = 0
    for k in range(n):
        for t, p in pubs.items():
            retries += publish(p, make_msg(t, k), deadline, spin)
        if spin is not None and k % every == every - 1:
            for _ in range(3 * every):
                spin()
    return retries


def wait_acked(pubs: dict, seconds: float = 30.0) -> None:
    from rclpy.duration import Duration

    for t, p in pubs.items():
        assert p.wait_for_all_acked(Duration(seconds=seconds)), f"{t}: not acknowledged"


def start_recorder(bag: Path, env: dict, *extra: str, log=None) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "imdrive_ros.nodes.recorder",
        "--ros-args",
        "-p",
        f"bag:={bag}",
        *extra,
    ]
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT if log else None)


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 30.0) -> int:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
        raise


def params_file(tmp_path: Path) -> Path:
    f = tmp_path / "overlay.yaml"
    f.write_text(PARAMS_OVERLAY)
    return f


# ----------------------------------------------------------------------- the checks
def check_topic_values(data, counts: dict[str, int], prefix_only: bool = False) -> None:
    """Per topic: counts, stamps 0..n-1 in order, log time = stamp, values."""
    for topic in TOPICS:
        td = data.topics[topic]
        n = counts[topic]
        assert td.count == n, (topic, td.count, n)
        k = np.arange(n, dtype=np.int64)
        np.testing.assert_array_equal(td.t_ns, k * STEP)
        np.testing.assert_array_equal(td.log_ns, td.t_ns)
        col = td.fields["position" if td.msgtype == T.JOINT_STATE else "x"]
        np.testing.assert_array_equal(col, [value(topic, int(i)) for i in k])


def check_bag_complete(path: Path, counts: dict[str, int], with_scenario=True) -> None:
    """read_bag, AnyReader, mcap + mcap_ros2, metadata.yaml v9 with custom_data."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    data = B.read_bag(path)
    check_topic_values(data, counts)
    assert "R_s: 1.6" in data.params_text  # the overlay, inside the complete set
    assert "L_m:" in data.params_text
    if with_scenario:
        assert data.scenario_text == (ROOT / "config" / "scenarios" / "S1.yaml").read_text()

    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["custom_data"]["imdrive.params"] == data.params_text
    assert ("imdrive.scenario" in info["custom_data"]) == with_scenario
    mc = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    for t in TOPICS:
        assert mc[t] == counts[t]
    assert (path / "imdrive.yaml").is_file()

    seen: dict[str, int] = {}
    with AnyReader([path]) as reader:
        for conn, t_log, raw in reader.messages(
            [c for c in reader.connections if c.topic in TOPICS]
        ):
            msg = reader.deserialize(raw, conn.msgtype)
            assert msg.header.stamp.sec * wire.NS + msg.header.stamp.nanosec == t_log
            seen[conn.topic] = seen.get(conn.topic, 0) + 1
    assert {t: seen.get(t, 0) for t in TOPICS} == {t: counts[t] for t in TOPICS}

    seen = {}
    for f in sorted(path.glob("*.mcap")):
        with open(f, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _s, ch, m, msg in reader.iter_decoded_messages(
                topics=list(TOPICS), log_time_order=False
            ):
                st = msg.header.stamp.sec * wire.NS + msg.header.stamp.nanosec
                assert st == m.log_time
                seen[ch.topic] = seen.get(ch.topic, 0) + 1
    assert {t: seen.get(t, 0) for t in TOPICS} == {t: counts[t] for t in TOPICS}


def run_check_bag(path: Path) -> None:
    """The independent contract check of shared/tools; skips (visibly, with the reason)
    where that tool is not beside the repository. Called last in a test: every check
    before it has run when it skips."""
    if not CHECK_BAG.is_file():
        pytest.skip(f"{CHECK_BAG} is absent: the bag was not checked by the independent reader")
    r = subprocess.run(
        [sys.executable, str(CHECK_BAG), str(path), "--replay-only", "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr


# ---------------------------------------------------------------------- unit checks
def test_stamp_kinds_and_message_classes():
    from imdrive_ros.nodes.recorder import message_class, normalize_type, stamp_kind

    for ty in (
        T.VECTOR3_STAMPED,
        T.JOINT_STATE,
        T.WRENCH_STAMPED,
        T.DIAGNOSTIC_ARRAY,
        T.CLOCK_TYPE,
    ):
        assert stamp_kind(ty) == "header", ty
    assert stamp_kind("std_msgs/msg/String") is None
    assert stamp_kind("no_such/msg/Type") is None
    assert message_class("geometry_msgs/msg/Vector3Stamped").__name__ == "Vector3Stamped"
    assert normalize_type("std_msgs/String") == "std_msgs/msg/String"
    with pytest.raises(ValueError):
        message_class("nonsense")


# -------------------------------------------------------------- in-process recorder
@pytest.mark.parametrize("executor,n", [("events", N), ("single", 1000)])
def test_record_in_process(tmp_path, ros_env, executor, n):
    """Publisher and recorder nodes on one executor: exactly n per topic, nothing lost."""
    from imdrive_ros.nodes.recorder import Recorder, spin

    domain, _ = ros_env
    path = tmp_path / "bag"
    with RosContext(domain) as rc:
        if executor == "events":
            from rclpy.experimental import EventsExecutor

            ex = EventsExecutor(context=rc.ctx)
        else:
            ex = rc.rclpy.executors.SingleThreadedExecutor(context=rc.ctx)
        rec = Recorder(
            context=rc.ctx, bag=str(path), params_file=[str(params_file(tmp_path))], scenario="S1"
        )
        pub_node, pubs = publisher_node(rc.ctx)
        ex.add_node(rec)
        ex.add_node(pub_node)
        try:
            step = lambda: (ex.spin_once(timeout_sec=0), rec.housekeeping())  # noqa: E731
            deadline = time.monotonic() + 120
            wait_matched(pubs, time.monotonic() + 20, lambda: ex.spin_once(timeout_sec=0.02))
            t0 = time.monotonic()
            publish_all(pubs, n, deadline, spin=step)
            while rec.received < len(TOPICS) * n:
                assert time.monotonic() < deadline, rec.counts
                ex.spin_once(timeout_sec=0.01)
            rate = rec.received / (time.monotonic() - t0)
            spin(ex, rec, stop=lambda: True)  # the drain: nothing more may come
            rec.close()
            print(
                f"in-process {executor}: {rec.received} messages, {rate:.0f} msg/s "
                "published and recorded in one thread"
            )
        finally:
            rec.close()
            ex.remove_node(rec)
            ex.remove_node(pub_node)
            rec.destroy_node()
            pub_node.destroy_node()
            ex.shutdown()
    check_bag_complete(path, dict.fromkeys(TOPICS, n))
    run_check_bag(path)


def test_recorder_refuses_an_existing_bag(tmp_path, ros_env):
    from imdrive_ros.nodes.recorder import Recorder

    domain, _ = ros_env
    (tmp_path / "bag").mkdir()
    with RosContext(domain) as rc:
        with pytest.raises(FileExistsError):
            Recorder(context=rc.ctx, bag=str(tmp_path / "bag"))
        with pytest.raises(ValueError, match="bag"):
            Recorder(context=rc.ctx)


# ------------------------------------------------------------- subprocess recorder
def test_record_subprocess_sigint(tmp_path, ros_env):
    """`python -m imdrive_ros.nodes.recorder`: N per topic at full speed from another
    process, an extra topic (type discovered) and one with a given type; SIGINT -> 0 and
    a complete bag."""
    from std_msgs.msg import String

    domain, env = ros_env
    path = tmp_path / "bag"
    log = open(tmp_path / "recorder.log", "w+")
    proc = start_recorder(
        path,
        env,
        "-p",
        f"params_file:={params_file(tmp_path)}",
        "-p",
        "scenario:=S1",
        "-p",
        "topics:=[/test/discovered, /test/typed]",
        "-p",
        "topic_types:=['', std_msgs/msg/String]",
        log=log,
    )
    try:
        with RosContext(domain) as rc:
            node, pubs = publisher_node(rc.ctx)
            from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

            q = QoSProfile(
                history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE
            )
            extra = {
                "/test/discovered": node.create_publisher(String, "/test/discovered", q),
                "/test/typed": node.create_publisher(String, "/test/typed", q),
            }
            deadline = time.monotonic() + 120
            wait_matched({**pubs, **extra}, time.monotonic() + 30)
            t0 = time.monotonic()
            retries = publish_all(pubs, N, deadline)
            t_pub = time.monotonic() - t0
            for t, p in extra.items():
                for i in range(10):
                    publish(p, String(data=f"{t} {i}"), deadline)
            wait_acked({**pubs, **extra})
            t_ack = time.monotonic() - t0
            print(
                f"subprocess: {len(TOPICS) * N} messages published in {t_pub:.2f} s, all "
                f"acknowledged after {t_ack:.2f} s ({len(TOPICS) * N / t_ack:.0f} msg/s), "
                f"{retries} publish retries"
            )
            rc_code = stop(proc, signal.SIGINT)
            node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        log.seek(0)
        out = log.read()
        log.close()
        print(out[-2000:])
    assert rc_code == 0, out
    assert "closed" in out
    check_bag_complete(path, dict.fromkeys(TOPICS, N))
    data = B.read_bag(path)
    for t in ("/test/discovered", "/test/typed"):
        assert data.topics[t].count == 10 and data.topics[t].msgtype == "std_msgs/msg/String"
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in info["topics_with_message_count"]
    }
    assert qos[T.PHASE_CURRENTS][0]["reliability"] == "reliable"
    run_check_bag(path)


SLOW_RECORDER = """
import sys, time
from imdrive_ros.nodes import recorder
texts = recorder.Recorder._texts
def slow(self, *args):  # a start as slow as the params, scenario and node under load
    print("starting", flush=True)
    time.sleep(60)
    return texts(self, *args)
recorder.Recorder._texts = slow
sys.exit(recorder.main(["recorder", "--ros-args", "-p", "bag:=" + sys.argv[1]]))
"""


def test_a_recorder_stopped_before_its_bag_ends_at_once(tmp_path, ros_env):
    """A stop that comes while the recorder starts, before its bag folder is made, ends it
    at once (killed by SIGTERM, no bag): it waited for the end of the start, however long
    (issue 19's orphan race: a recorder whose launcher was killed then outlived it). Once
    the bag is made a stop still drains and closes it (the test below)."""
    _, env = ros_env
    path = tmp_path / "bag"
    proc = subprocess.Popen(
        [sys.executable, "-c", SLOW_RECORDER, str(path)], env=env, stdout=subprocess.PIPE
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"starting"
        proc.send_signal(signal.SIGTERM)
        try:
            rc = proc.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            pytest.fail("the recorder was still starting 3 s after SIGTERM")
        assert rc == -signal.SIGTERM and not path.exists(), rc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)


def test_record_subprocess_sigterm_without_messages(tmp_path, ros_env):
    """SIGTERM also closes the bag cleanly (exit 0), even with nothing recorded."""
    _, env = ros_env
    path = tmp_path / "bag"
    proc = start_recorder(path, env, log=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        while not (path / "imdrive.yaml").is_file():
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        assert stop(proc, signal.SIGTERM) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    data = B.read_bag(path)
    assert sum(td.count for td in data.topics.values()) == 0
    assert "motor:" in data.params_text and data.scenario_text is None


def test_recorder_exits_2_on_an_existing_bag(tmp_path, ros_env):
    _, env = ros_env
    (tmp_path / "bag").mkdir()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "imdrive_ros.nodes.recorder",
            "--ros-args",
            "-p",
            f"bag:={tmp_path / 'bag'}",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "already exists" in r.stderr


# ------------------------------------------------------------------ kill recovery
def complete_chunk_messages(mcap_file: Path) -> dict[str, list[int]]:
    """Independent of reindex: the NonSeekingReader recipe (log_time_order=False, catch
    EndOfFile) -> per topic the log times of every message in a complete chunk."""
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


def _cpu_s(pid: int) -> float | None:
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def wait_idle(pid: int, mcap_file: Path, deadline: float, window: float = 1.0) -> None:
    """Until the recorder used < 10 % CPU and its file did not grow over ``window``
    seconds (without /proc: the file alone, over a longer window)."""
    if _cpu_s(pid) is None:
        window *= 3
    while True:
        size0, cpu0 = (mcap_file.stat().st_size if mcap_file.exists() else 0), _cpu_s(pid)
        time.sleep(window)
        assert time.monotonic() < deadline, "the recorder did not settle"
        size1, cpu1 = (mcap_file.stat().st_size if mcap_file.exists() else 0), _cpu_s(pid)
        if size1 == size0 and (cpu0 is None or cpu1 - cpu0 < 0.1 * window):
            return


def test_kill_recovery(tmp_path, ros_env):
    """SIGKILL mid-recording: no metadata.yaml, imdrive.yaml there; reindex recovers every
    message of the complete chunks (at most one chunk, the open one, is lost)."""
    domain, env = ros_env
    path = tmp_path / "bag"
    n = 20000  # 3 x 20000 messages of ~75-100 bytes: about 5 chunks of 1 MiB
    proc = start_recorder(
        path,
        env,
        "-p",
        f"params_file:={params_file(tmp_path)}",
        "-p",
        "scenario:=S1",
        "-p",
        "flush_period:=0.2",
        log=subprocess.DEVNULL,
    )
    mcap_file = path / "bag.mcap"
    try:
        with RosContext(domain) as rc:
            node, pubs = publisher_node(rc.ctx)
            deadline = time.monotonic() + 120
            wait_matched(pubs, time.monotonic() + 30)
            publish_all(pubs, n, deadline)
            wait_acked(pubs)
            # the recorder has everything in its reader queue; wait until it has written
            # it (idle CPU, file size steady over several flush periods), then kill it
            wait_idle(proc.pid, mcap_file, deadline)
            proc.send_signal(signal.SIGKILL)
            assert proc.wait(10) == -signal.SIGKILL
            node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)

    assert not (path / "metadata.yaml").exists()
    texts = yaml.safe_load((path / "imdrive.yaml").read_text())
    assert "R_s: 1.6" in texts["imdrive.params"] and "imdrive.scenario" in texts
    with pytest.raises(B.BagError, match="reindex"):
        B.read_bag(path)
    closed = complete_chunk_messages(mcap_file)
    n_closed = sum(len(v) for v in closed.values())
    record_min = 9 + 22 + len(wire.cdr_vector3_stamped(0, T.FRAME_ABC, 0.0, 0.0, 0.0))
    assert n_closed >= len(TOPICS) * n - ROSBAGS_CHUNK // record_min, n_closed  # one chunk lost
    assert n_closed < len(TOPICS) * n  # the open chunk was lost indeed

    r = subprocess.run(
        [sys.executable, "-m", "imdrive_ros.cli", "bag", "reindex", str(path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    print(r.stdout, r.stderr)
    assert r.returncode == 0, r.stderr
    assert "RECOVERED" in r.stdout and "bag.mcap.orig" in r.stdout and "open" in r.stdout
    assert (path / "bag.mcap.orig").is_file() and (path / "metadata.yaml").is_file()

    counts = {t: len(closed.get(t, [])) for t in TOPICS}
    data = B.read_bag(path)
    check_topic_values(data, counts)  # a gap-free prefix per topic, values and stamps right
    for t in TOPICS:
        assert data.topics[t].log_ns.tolist() == sorted(closed[t])
    check_bag_complete(path, counts)
    info = subprocess.run(
        [sys.executable, "-m", "imdrive_ros.cli", "bag", "info", str(path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert info.returncode == 0, info.stderr
    assert f"messages: {n_closed}" in info.stdout
    run_check_bag(path)  # last: it may skip


# ------------------------------------------------------------- reindex without ROS
def _write_bag(path: Path, n: int, params="p: 1\n", scenario="s: 2\n"):
    """A BagWriter bag left open (like a killed recorder): returns the writer."""
    w = B.BagWriter(path, params, scenario)
    h = {t: w.add_topic(t) for t in TOPICS}
    for k in range(n):
        t = k * STEP
        w.write(
            h[T.PHASE_CURRENTS],
            t,
            wire.cdr_vector3_stamped(t, T.FRAME_ABC, value(T.PHASE_CURRENTS, k), 1, -1),
        )
        w.write(
            h[T.VOLTAGE_COMMAND],
            t,
            wire.cdr_vector3_stamped(t, T.FRAME_ABC, value(T.VOLTAGE_COMMAND, k), 1, -1),
        )
        w.write(
            h[T.MOTOR_JOINT_STATE],
            t,
            wire.cdr_joint_state(t, "rotor", value(T.MOTOR_JOINT_STATE, k), 2, 3),
        )
    return w


def _killed_copy(tmp_path: Path, n: int) -> tuple[Path, Path]:
    """(killed bag, complete bag): the .mcap copied while its writer was still open."""
    full = tmp_path / "full"
    w = _write_bag(full, n)
    w.flush()
    killed = tmp_path / "killed"
    killed.mkdir()
    shutil.copy(full / "imdrive.yaml", killed)
    shutil.copy(full / "full.mcap", killed / "killed.mcap")
    w.close()
    return killed, full


def test_reindex_killed_copy_and_idempotent(tmp_path):
    killed, full = _killed_copy(tmp_path, 20000)
    closed = complete_chunk_messages(killed / "killed.mcap")
    counts = {t: len(closed[t]) for t in TOPICS}
    assert 0 < sum(counts.values()) < 60000
    res = reindex(killed)
    assert res["recovered"] and res["message_count"] == sum(counts.values())
    assert res["files"][0]["original"] == "killed.mcap.orig"
    assert any("open" in note for note in res["notes"])
    data = B.read_bag(killed)
    check_topic_values(data, counts)
    assert data.params_text == "p: 1\n" and data.scenario_text == "s: 2\n"
    meta1 = (killed / "metadata.yaml").read_text()

    res2 = reindex(killed)  # again: the file is complete now, nothing changes
    assert not res2["recovered"] and res2["files"][0]["state"] == "complete"
    assert (killed / "metadata.yaml").read_text() == meta1
    assert sorted(p.name for p in killed.iterdir()) == [
        "imdrive.yaml",
        "killed.mcap",
        "killed.mcap.orig",
        "metadata.yaml",
    ]

    # a complete bag that lost its metadata.yaml: rebuilt like the writer wrote it
    ref = yaml.safe_load((full / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (full / "metadata.yaml").rename(full / "metadata.yaml.writer")
    res3 = reindex(full)
    assert not res3["recovered"] and not list(full.glob("*.orig"))
    new = yaml.safe_load((full / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for key in (
        "version",
        "storage_identifier",
        "relative_file_paths",
        "duration",
        "starting_time",
        "message_count",
        "custom_data",
        "files",
    ):
        assert new[key] == ref[key], key
    strip = lambda ts: [
        (
            t["topic_metadata"]["name"],
            t["topic_metadata"]["type"],  # noqa: E731
            t["topic_metadata"]["type_description_hash"],
            t["message_count"],
        )
        for t in ts
    ]
    assert strip(new["topics_with_message_count"]) == strip(ref["topics_with_message_count"])


def test_reindex_truncated_and_empty_files(tmp_path):
    killed, _ = _killed_copy(tmp_path, 20000)
    f = killed / "killed.mcap"
    closed = complete_chunk_messages(f)
    # cut into the last chunk (top-level records: opcode u8, length u64, body)
    import struct

    chunks = []  # (offset, message_start_time)
    with open(f, "rb") as fh:
        data = fh.read()
    pos = 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunks.append((pos, struct.unpack_from("<Q", data, pos + 9)[0]))
        pos += 9 + length
    assert len(chunks) >= 3
    cut, last_start = chunks[-1][0] + 1000, chunks[-1][1]
    with open(f, "r+b") as fh:
        fh.truncate(cut)
    res = reindex(killed)
    assert res["files"][0]["tail_bytes_lost"] == cut - chunks[-1][0]
    assert res["files"][0]["chunks"] == len(chunks) - 1
    assert any("incomplete record" in note for note in res["notes"])
    data = B.read_bag(killed)
    for t in TOPICS:
        n_t = data.topics[t].count
        assert 0 < n_t < len(closed[t])
        assert data.topics[t].log_ns.max() <= last_start
        np.testing.assert_array_equal(data.topics[t].log_ns, np.arange(n_t) * STEP)

    # killed before anything reached the file: an empty .mcap
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "empty.mcap").write_bytes(b"")
    (empty / "imdrive.yaml").write_text(yaml.safe_dump({"imdrive.params": "p: 1\n"}))
    res = reindex(empty)
    assert res["message_count"] == 0 and res["recovered"]
    data = B.read_bag(empty)
    assert data.topics == {} and data.params_text == "p: 1\n"
    from rosbags.highlevel import AnyReader

    with AnyReader([empty]) as r:
        assert list(r.messages()) == []

    with pytest.raises(B.BagError, match="no .mcap"):
        reindex(tmp_path / "full" / "..")

"""``imdrive launch --live``: a drive commanded from topics, paced to the wall clock.

One launch (one process, ``--rate 0.2``, recorded, with the viewer) covers the issue's
tests: a ROS publisher commands 300 rpm, then a Foxglove client (the WebSocket client of
test_viewer.py, advertising a channel and publishing on it: the Publish panel's way)
commands 600 rpm mid-run, which the drive follows (within 12 rpm after 1 s simulated);
the pacing holds 0.2x real time within 5 % over 2 s of wall time (from /clock as this
process receives it); Ctrl-C ends the run in order (exit code 0, the bag closed and
readable); and the bag's recorded references, run through the offline simulator, give the
offline bag bit for bit. The reference shaping (clamp, ramp) is checked without ROS.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import signal
import struct
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("foxglove")
pytest.importorskip("websockets")

from test_viewer import Client, connect  # noqa: E402

from imdrive_ros import topics as T  # noqa: E402
from imdrive_ros.bag import read_bag  # noqa: E402
from imdrive_ros.core.live import LiveReferences  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import Scenario, load_scenario  # noqa: E402
from imdrive_ros.recording import write_sim_bag  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402

DT = 100_000
RPM = math.pi / 30.0
RATE = 0.2


def test_references_are_clamped_and_ramp_limited_from_the_drive_data():
    p = load_params()
    r = LiveReferences(p)
    m = p.motor
    assert r.w_max == 1.5 * m.w_m_rated and r.a_max == r.T_max / (2 * m.J)
    assert 0 < r.T_max <= p.controller.T_max_pu * m.T_rated  # the controller's limit
    w = [r.step(1e6, -1e6) for _ in range(20000)]
    dw = np.diff([0.0] + [x for x, _ in w])
    assert dw.max() == pytest.approx(r.a_max * p.drive.T_s, rel=1e-12)
    assert w[-1] == (r.w_max, -r.T_max)  # clamped, reached exactly
    assert r.step(10.0, 1.0)[0] == pytest.approx(r.w_max - r.a_max * p.drive.T_s)
    assert LiveReferences.check("x", math.nan) and LiveReferences.check("x", 1.0) is None


def _float64(x: float) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<d", x)


class _Ros(threading.Thread):
    """This process's ROS side: a speed-command publisher (while ``command`` is set) and
    /clock received best effort, the newest only, as (wall time, stamp)."""

    def __init__(self, domain: int):
        super().__init__(daemon=True)
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.node.Node("live_test", context=self.ctx)
        self.pub = self.node.create_publisher(Float64, T.CMD_SPEED, 10)
        self.msg = Float64
        self.clock: list[tuple[float, int]] = []
        # keep last 1: the newest stamp whenever this (slow) executor takes one
        be = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(Clock, T.CLOCK, self._on_clock, be)
        self.command: float | None = None
        self.stop = False

    def _on_clock(self, m) -> None:
        self.clock.append((time.perf_counter(), m.clock.sec * 1_000_000_000 + m.clock.nanosec))

    def sim_time(self) -> float:
        return self.clock[-1][1] * 1e-9 if self.clock else 0.0

    def run(self) -> None:
        ex = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        ex.add_node(self.node)
        t_pub = 0.0
        while not self.stop:
            ex.spin_once(timeout_sec=0.01)
            if self.command is not None and time.monotonic() - t_pub > 0.1:
                self.pub.publish(self.msg(data=self.command))
                t_pub = time.monotonic()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _wait(cond, what: str, timeout: float, run) -> None:
    t_end = time.monotonic() + timeout
    while not cond():
        assert run.proc.poll() is None, f"launcher exited before {what}:\n{run.text()[-3000:]}"
        assert time.monotonic() < t_end, f"no {what} within {timeout} s:\n{run.text()[-3000:]}"
        time.sleep(0.02)


def _recorded_references(sc: Scenario, w: np.ndarray, T_L: np.ndarray, T_s: float):
    """``sc`` with the references of a bag (its sensor and plant events kept)."""

    class Recorded(Scenario):
        def speed_reference_samples(self, T_s):
            return w.copy()

        def load_torque_samples(self, T_s):
            return T_L.copy()

    fields = {f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)}
    return Recorded(**(fields | {"t_end": (len(w) - 1) * T_s}))


def test_a_live_run_follows_commands_from_ros_and_foxglove_paced_and_stops_in_order(
    launch, ros_domain, tmp_path, short_run
):
    scen, fast = short_run("live_short", 1.0)  # its sensor errors; references not used
    bag = tmp_path / "bag"
    run = launch(
        "--live", "--rate", RATE, "--single-process", "--scenario", scen, "--params", fast,
        "--record", bag, "--view", "--view-port", "0",
    )  # fmt: skip
    ros = _Ros(ros_domain)
    ros.command = 300 * RPM
    ros.start()
    try:
        url = run.wait_for(r"Foxglove WebSocket server at (ws://\S+)").group(1)
        run.wait_for(r"run live: 0 samples")
        _wait(lambda: ros.sim_time() > 0.3, "0.3 s simulated", 60, run)
        # the pacing, over 2 s of wall time
        t_a = time.perf_counter()
        time.sleep(2.0)
        window = [(w, s) for w, s in ros.clock if w >= t_a]
        (w0, s0), (w1, s1) = window[0], window[-1]
        rate = (s1 - s0) * 1e-9 / (w1 - w0)

        async def command() -> Client:  # as Foxglove's Publish panel does it
            async with connect(url) as ws:
                c = Client(ws)
                await c.handshake()
                assert "clientPublish" in c.info["capabilities"]
                chans = [
                    {"id": 1, "topic": T.CMD_SPEED, "encoding": "cdr", "schemaName": T.FLOAT64},
                    {"id": 2, "topic": "/motor/joint_state", "encoding": "cdr",
                     "schemaName": T.FLOAT64},  # refused: not a command topic
                ]  # fmt: skip
                await ws.send(json.dumps({"op": "advertise", "channels": chans}))
                ros.command = None  # from now on, Foxglove commands
                await asyncio.sleep(0.3)
                for _ in range(3):
                    await ws.send(b"\x01" + struct.pack("<I", 1) + _float64(600 * RPM))
                    await ws.send(b"\x01" + struct.pack("<I", 2) + _float64(0.0))
                    await asyncio.sleep(0.1)
                return c

        asyncio.run(command())
        t_cmd = ros.sim_time()
        _wait(lambda: ros.sim_time() > t_cmd + 1.3, "1.3 s simulated more", 60, run)
        run.proc.send_signal(signal.SIGINT)  # Ctrl-C
        code = run.wait(timeout=60)
    finally:
        ros.stop = True
        ros.join(10)
    text = run.text()
    assert code == 0, text[-4000:]
    assert "the live run ended in order" in text and "Traceback" not in text, text[-3000:]
    assert "the live run was stopped; all nodes exited cleanly" in text, text[-3000:]
    assert "the scenario ended" not in text, text[-3000:]  # a live run has none to end
    assert "refused: clients may publish" in text, text[-3000:]
    slipped = "behind the wall-clock schedule" in text
    print(
        f"\npacing: {rate:.4f}x real time over {w1 - w0:.2f} s wall (asked {RATE})"
        + ("; the network fell behind (machine loaded): the lower bound not asserted" * slipped)
    )
    assert rate < RATE * 1.05  # never faster than asked
    # as fast as asked, unless the network itself could not keep up (then it says so:
    # a deficit of 5 % over 2 s is 0.1 s behind, the re-anchoring threshold)
    assert slipped or rate > RATE * 0.95

    # the bag: closed (metadata, summary), every topic every sample up to the end
    a = read_bag(bag)
    n = len(a.topics[T.PHASE_CURRENTS].t_ns)
    for topic in set(T.TYPES) - {T.EST_HEALTH}:
        assert np.array_equal(a.topics[topic].t_ns, np.arange(n) * DT), topic
    w_ref = a.topics[T.SPEED_REFERENCE].fields["velocity"]
    T_L = a.topics[T.LOAD_TORQUE].fields["torque_z"]
    assert np.all(T_L == 0.0)
    # the command 300 -> 600 rpm, ramp-limited, followed within 12 rpm after 1 s
    params = load_params(fast)
    a_max = LiveReferences(params).a_max
    k_c = int(np.argmax(w_ref > 300 * RPM))
    assert w_ref[k_c - 1] == 300 * RPM and w_ref[-1] == 600 * RPM
    assert np.diff(w_ref).max() <= a_max * 1e-4 * (1 + 1e-12)
    k1 = k_c + 10_000
    assert n > k1 + 1000, (n, k1)
    w_m = a.topics[T.MOTOR_JOINT_STATE].fields["velocity"]
    w_hat = a.topics[T.EST_JOINT_STATE].fields["velocity"]
    e = (w_m[k1:] - 600 * RPM) / RPM
    e_hat = (w_hat[k1:] - 600 * RPM) / RPM
    print(
        f"after 1 s: w_m - 600 rpm mean {e.mean():+.3f} RMS {np.sqrt((e**2).mean()):.3f} rpm, "
        f"w_m_hat - 600 rpm mean {e_hat.mean():+.3f} RMS {np.sqrt((e_hat**2).mean()):.3f} rpm "
        f"({n - k1} samples)"
    )
    assert np.abs(e).max() < 12.0 and np.abs(e_hat).max() < 12.0

    # re-simulated offline from the recorded references: the same bag, bit for bit
    sc = load_scenario(scen, n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated)
    res = simulate(params, _recorded_references(sc, w_ref, T_L, params.drive.T_s), sensored=False)
    assert res.error is None and res.n == n
    off = tmp_path / "off_bag"
    write_sim_bag(res, off)
    b = read_bag(off)
    assert a.params_text == b.params_text
    for topic, want in b.topics.items():
        got = a.topics[topic]
        assert np.array_equal(got.t_ns, want.t_ns), topic
        for f, v in want.fields.items():
            assert np.array_equal(got.fields[f].view(np.int64), v.view(np.int64)), (topic, f)

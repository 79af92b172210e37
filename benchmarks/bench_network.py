"""Lock-step speed of the rclpy node network, beside baselines measured in the same run.

Prints steps (samples) per second of

* the drive network, one process per node (scenario, plant, inverter, controller,
  estimator; ``python -m imdrive_ros.nodes.<node>``; the rate the scenario node logs
  between the start and the end of the run);
* the drive network, all nodes in one process on one EventsExecutor;
* the offline simulator (``imdrive_ros.sim.simulate``, same scenario and parameters);
* a bare message ring: 4 processes passing one stamped Vector3Stamped around (one lap =
  one step; the same QoS as the lock-step topics, raw CDR), and the same 4 nodes in one
  process;
* with ``--viewer`` (foxglove-sdk and websockets installed): the one-process-per-node
  network again, with and without the ``viewer`` node and a Foxglove WebSocket client
  subscribed to every channel, alternating (``--viewer`` pairs), so the ratio says what
  the live view costs.

Short runs (``--samples``, default 2000), sensorless, T_s = 100 us. Not a test. Every row
runs in one ROS domain, one after the other: ``--domain-id``, else ``ROS_DOMAIN_ID``, else
150 + pid % 50.
Run: .venv/bin/python benchmarks/bench_network.py [--samples N] [--executor events|single]
     [--viewer PAIRS]
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NODES = ("scenario", "plant", "inverter", "controller", "estimator")
RING = 4
SCENARIO = """scenario:
  name: bench
  description: "network benchmark: magnetise, ramp to 300 rpm, 2 N*m load step"
  t_end: {t_end}
  speed_reference: [[0.0, 0.0], [0.01, 0.0], [{t_end}, 300.0]]
  load_torque: [[0.0, 0.0], [{t_load}, 0.0], [{t_load}, 2.0]]
  plant_events: []
  sensor: {{noise_std: 0.02, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 3}}
"""
FAST = """/**:
  ros__parameters:
    controller: {t_magnetise: 0.01, psi_ramp: 0.005}
    estimator: {gate_hold: 0.005}
"""


def _env(domain: int) -> dict:
    from imdrive_ros.nodes.runtime import use_dds_profile

    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    use_dds_profile(env)
    return env


def _kill_all(procs) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=10)


# ----------------------------------------------------------------------- drive network
class _FoxgloveClient:
    """A Foxglove WebSocket client in a thread: subscribes to every advertised channel
    and counts the messages it gets."""

    def __init__(self, url: str):
        import threading

        self.url, self.count, self.stop = url, 0, False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        import json

        from websockets.sync.client import connect

        with connect(self.url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
            channels = []
            while not channels:
                m = json.loads(ws.recv())
                if m["op"] == "advertise":
                    channels = m["channels"]
            subs = [{"id": i, "channelId": c["id"]} for i, c in enumerate(channels)]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            while not self.stop:
                try:
                    m = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(m, bytes) and m[0] == 1:
                    self.count += 1

    def close(self) -> int:
        self.stop = True
        self.thread.join(5)
        return self.count


def _start_viewer(env: dict, tmp: Path):
    err = tmp / "viewer.err"
    with open(err, "w") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "imdrive_ros.nodes.viewer", "--ros-args", "-p", "port:=0"],
            env=env,
            stderr=fh,
            start_new_session=True,
        )
    t_end = time.monotonic() + 60
    while not (m := re.search(r"(ws://\S+)", err.read_text())):
        if time.monotonic() > t_end or proc.poll() is not None:
            raise RuntimeError("viewer did not start:\n" + err.read_text())
        time.sleep(0.05)
    return proc, _FoxgloveClient(m.group(1))


def per_node(
    files, domain: int, executor: str, timeout: float = 120.0, viewer: bool = False
) -> tuple[float, int]:
    """Steps/s of the one-process-per-node network (and the messages a Foxglove client
    got through a viewer, with ``viewer``)."""
    scen, fast = files
    args = [
        "--ros-args",
        "--params-file",
        str(fast),
        "-p",
        f"scenario:={scen}",
        "-p",
        "mode:=sensorless",
    ]
    env = _env(domain)
    tmp = Path(scen).parent
    procs = []
    client = None
    try:
        if viewer:
            v, client = _start_viewer(env, tmp)
            procs.append(v)
            time.sleep(1.0)  # the client has subscribed before the run starts
        for name in NODES:
            err = open(tmp / f"{name}.err", "w")
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        f"imdrive_ros.nodes.{name}",
                        "--executor",
                        executor,
                        *args,
                    ],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=err,
                    start_new_session=True,
                )
            )
        t_end = time.monotonic() + timeout
        drive = procs[1:] if viewer else procs
        while time.monotonic() < t_end and any(p.poll() is None for p in drive):
            time.sleep(0.05)
    finally:
        got = client.close() if client else 0
        if viewer and procs[0].poll() is None:  # a clean end: no stale reader in the domain
            procs[0].send_signal(signal.SIGINT)
            procs[0].wait(10)
        _kill_all(procs)
    text = (tmp / "scenario.err").read_text()
    m = re.search(r"ended: \d+ samples in [\d.]+ s wall \((\d+) steps/s\)", text)
    if not m:
        raise RuntimeError("one process per node: no end of run in the scenario log:\n" + text)
    return float(m.group(1)), got


def one_process(files, domain: int, executor: str) -> float:
    import rclpy

    from imdrive_ros.nodes.container import NODE_CLASSES
    from imdrive_ros.nodes.runtime import make_executor, spin_nodes, use_dds_profile

    scen, fast = files
    use_dds_profile()
    ctx = rclpy.Context()
    rclpy.init(
        args=[
            "bench",
            "--ros-args",
            "--params-file",
            str(fast),
            "-p",
            f"scenario:={scen}",
            "-p",
            "mode:=sensorless",
        ],
        context=ctx,
        domain_id=domain,
    )
    nodes = []
    try:
        nodes = [cls(context=ctx) for cls in NODE_CLASSES]
        ex = make_executor(executor, ctx)
        code = spin_nodes(nodes, ex, wall_limit=120)
        if code != 0:
            raise RuntimeError(f"one process: {[n.error for n in nodes]}")
        s = nodes[0]
        return s.run_samples / (s.t_end - s.t_go)
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def offline(files) -> tuple[float, int]:
    from imdrive_ros.core.params import load_params
    from imdrive_ros.core.scenario import load_scenario
    from imdrive_ros.sim import simulate

    scen, fast = files
    p = load_params(fast)
    sc = load_scenario(scen, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    simulate(p, sc, sensored=False)  # warm-up
    r = min((simulate(p, sc, sensored=False) for _ in range(3)), key=lambda r: r.wall_s)
    return r.n / r.wall_s, r.n


# ------------------------------------------------------------------------- bare ring
class RingMember:
    """Member i of the ring: /bench_ring/m<i> -> /bench_ring/m<(i+1) % RING>. Member 0 starts
    lap 0 and stamps each new lap; every member forwards what it gets (holding it until
    its writer has matched the next reader)."""

    def __init__(self, i: int, laps: int, context):
        from geometry_msgs.msg import Vector3Stamped
        from rclpy.node import Node

        from imdrive_ros.nodes.ports import lockstep_qos

        self.i, self.laps = i, laps
        self.node = Node(f"ring_{i}", context=context)
        qos = lockstep_qos()
        self.pub = self.node.create_publisher(Vector3Stamped, f"/bench_ring/m{(i + 1) % RING}", qos)
        self.sub = self.node.create_subscription(
            Vector3Stamped, f"/bench_ring/m{i}", self._on_msg, qos, raw=True
        )
        self.publish = getattr(self.pub.handle, "publish_raw", None) or self.pub.publish
        self.held: list = []
        self.done = False
        self.t_go = self.t_end = None
        self.wake = None

    def _send(self, k: int) -> None:
        from imdrive_ros.wire import cdr_vector3_stamped

        raw = cdr_vector3_stamped(k * 100_000, "abc", float(k), 0.0, 0.0)
        if self.pub.get_subscription_count() < 1:
            self.held.append(raw)
        else:
            self.publish(raw)

    def _on_msg(self, raw) -> None:
        import struct

        sec, nsec = struct.unpack_from("<iI", raw, 4)
        k = (sec * 1_000_000_000 + nsec) // 100_000
        if self.i == 0:
            if k + 1 >= self.laps:
                self.t_end = time.monotonic()
                self.done = True
                self._wake()
                return
            self._send(k + 1)
        else:
            if self.held or self.pub.get_subscription_count() < 1:
                self.held.append(raw)
            else:
                self.publish(raw)
            if k + 1 >= self.laps:
                self.done = True
                self._wake()

    def _wake(self) -> None:
        if self.wake is not None and not self.wake.done() and self.done:
            self.wake.set_result(True)

    def matched(self) -> bool:
        return self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1

    def poll(self) -> None:
        if self.held and self.pub.get_subscription_count() >= 1:
            held, self.held = self.held, []
            for raw in held:
                self.publish(raw)

    def start(self) -> None:
        self.t_go = time.monotonic()
        self._send(0)


def _spin_ring(members, ex, wall: float = 60.0, leader: bool = True) -> None:
    """Spin like ``spin_nodes`` does (many callbacks per call, back every 5 ms)."""
    from rclpy.task import Future

    t_limit = time.monotonic() + wall
    started = not leader
    t_matched = None
    wake = Future()
    for m in members:
        m.wake = wake
    while time.monotonic() < t_limit and not all(m.done for m in members):
        if wake.done():  # a member is done: wait for the others
            wake = Future()
            for m in members:
                m.wake = None if m.done else wake
        ex.spin_until_future_complete(wake, timeout_sec=0.005)
        for m in members:
            m.poll()
        if not started and all(m.matched() for m in members):
            t_matched = t_matched or time.monotonic()
            if time.monotonic() - t_matched > 0.5:  # let the other side match as well
                next(m for m in members if m.i == 0).start()
                started = True
    if not all(m.done for m in members):
        raise RuntimeError("ring: not finished within the wall-time limit")


def ring_member_main(i: int, laps: int) -> int:
    """``bench_network.py --ring-member I --laps N`` (a process of the 4-process ring)."""
    import rclpy

    from imdrive_ros.nodes.runtime import make_executor

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    m = RingMember(i, laps, ctx)
    ex = make_executor("events", ctx)
    ex.add_node(m.node)
    try:
        _spin_ring([m], ex, leader=(i == 0))
        from rclpy.duration import Duration

        m.pub.wait_for_all_acked(Duration(seconds=2.0))
        if i == 0:
            print(f"ring laps/s {laps / (m.t_end - m.t_go):.1f}", flush=True)
        return 0
    finally:
        ex.shutdown()
        m.node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def ring_processes(laps: int, domain: int) -> float:
    env = _env(domain)
    procs = [
        subprocess.Popen(
            [sys.executable, __file__, "--ring-member", str(i), "--laps", str(laps)],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        for i in range(RING)
    ]
    try:
        out, _ = procs[0].communicate(timeout=90)
        for p in procs[1:]:
            p.wait(timeout=10)
    finally:
        _kill_all(procs)
    m = re.search(r"ring laps/s ([\d.]+)", out or "")
    if not m:
        raise RuntimeError(f"ring: no result ({out!r})")
    return float(m.group(1))


def ring_one_process(laps: int, domain: int) -> float:
    import rclpy

    from imdrive_ros.nodes.runtime import make_executor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    members = [RingMember(i, laps, ctx) for i in range(RING)]
    ex = make_executor("events", ctx)
    for m in members:
        ex.add_node(m.node)
    try:
        _spin_ring(members, ex)
        return laps / (members[0].t_end - members[0].t_go)
    finally:
        ex.shutdown()
        for m in members:
            m.node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000, help="samples per run (default 2000)")
    ap.add_argument("--executor", choices=("events", "single"), default="events")
    ap.add_argument(
        "--domain-id",
        type=int,
        default=int(os.environ.get("ROS_DOMAIN_ID") or 150 + os.getpid() % 50),
        help="ROS domain of every row (default: ROS_DOMAIN_ID, else 150 + pid %% 50)",
    )
    ap.add_argument(
        "--viewer",
        type=int,
        default=0,
        metavar="PAIRS",
        help="also measure the network with the viewer and a Foxglove client (pairs of runs)",
    )
    ap.add_argument("--ring-member", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--laps", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.ring_member is not None:
        return ring_member_main(a.ring_member, a.laps)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    n = a.samples
    with tempfile.TemporaryDirectory() as tmp:
        scen, fast = Path(tmp) / "bench.yaml", Path(tmp) / "fast.yaml"
        t_end = (n - 1) * 1e-4
        scen.write_text(SCENARIO.format(t_end=f"{t_end:.4f}", t_load=f"{0.6 * t_end:.4f}"))
        fast.write_text(FAST)
        files = (scen, fast)
        rows = []
        rate, n_off = offline(files)
        rows.append(("offline simulator (sim.simulate, best of 3)", rate))
        rows.append(
            (
                f"drive network, all {len(NODES)} nodes in one process ({a.executor})",
                one_process(files, a.domain_id, a.executor),
            )
        )
        rows.append(
            (
                f"drive network, one process per node ({len(NODES)} processes, {a.executor})",
                per_node(files, a.domain_id, a.executor)[0],
            )
        )
        rows.append((f"bare ring, {RING} nodes in one process", ring_one_process(n, a.domain_id)))
        rows.append((f"bare ring, {RING} processes", ring_processes(n, a.domain_id)))
        pairs = []
        for _ in range(a.viewer):
            without = per_node(files, a.domain_id, a.executor)[0]
            with_, got = per_node(files, a.domain_id, a.executor, viewer=True)
            pairs.append((without, with_, got))
        if pairs:
            w0, w1, got = (np.median([p[i] for p in pairs]) for i in range(3))
            rows.append(("  the same, median of the runs alternating with the ones below", w0))
            rows.append(
                (
                    f"  + viewer, a Foxglove client on every channel ({got:.0f} messages "
                    f"forwarded of ~{15 * n}; ratio {w1 / w0:.2f})",
                    w1,
                )
            )
    print(
        f"lock-step steps/s, {n_off} samples per run (T_s = 100 us; ring: one lap of {RING} "
        "messages = one step), measured in this run:"
    )
    w = max(len(r[0]) for r in rows)
    print(f"  {'what':<{w}}  {'steps/s':>9}  {'x real time':>11}")
    for name, rate in rows:
        print(f"  {name:<{w}}  {rate:9.0f}  {rate * 1e-4:11.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

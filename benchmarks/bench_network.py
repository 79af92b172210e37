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
Every network run is measured beside the bare ring of the same run, run just before and
just after it (their geometric mean; ``--runs``, default 3; the medians and the ratios are
printed), the load average before and after stated.
``--profile``: then one run of each mode with :class:`Profile` (publish, decode, step,
buffer work per node, us/sample), and the lock-step's Python alone (:func:`python_only`:
the nodes joined by a queue instead of DDS) beside the process CPU a step of the
one-process network and of its ring: what the rest takes (DDS, rcl, the executor; and
the nodes' Python runs slower between them than alone, so the rest is an upper bound),
so what cutting the nodes' Python could reach at least; and what one delivered message
and one publish with no reader cost (:func:`delivery_cost`).
Run: .venv/bin/python benchmarks/bench_network.py [--samples N] [--runs R] [--profile]
     [--telemetry-every N] [--only one|per-node] [--executor events|single] [--viewer PAIRS]
"""

from __future__ import annotations

import argparse
import math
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
EXTRA: list[str] = []  # ROS arguments of every network node (--telemetry-every)
CPU: dict[str, float] = {}  # process CPU us per step of the last one-process run: net, ring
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
    files,
    domain: int,
    executor: str,
    timeout: float = 120.0,
    viewer: bool = False,
    profile: list | None = None,
) -> tuple[float, int]:
    """Steps/s of the one-process-per-node network (and the messages a Foxglove client
    got through a viewer, with ``viewer``); with ``profile`` (a list), every node's
    :class:`Profile` lines appended to it."""
    scen, fast = files
    args = [
        "--ros-args",
        "--params-file",
        str(fast),
        "-p",
        f"scenario:={scen}",
        "-p",
        "mode:=sensorless",
        *EXTRA,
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
                        *(
                            [__file__, "--profiled-node", name]
                            if profile is not None
                            else ["-m", f"imdrive_ros.nodes.{name}"]
                        ),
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
    if profile is not None:
        for name in NODES:
            profile += [
                line
                for line in (tmp / f"{name}.err").read_text().splitlines()
                if "us/sample" in line
            ]
    return float(m.group(1)), got


def one_process(files, domain: int, executor: str, profile: list | None = None) -> float:
    """Steps/s of the network in one process; with ``profile`` (a list), the
    :class:`Profile` lines appended to it."""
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
            *EXTRA,
        ],
        context=ctx,
        domain_id=domain,
    )
    nodes = []
    prof = None
    if profile is not None:
        from imdrive_ros.nodes.base import DriveNode

        saved = DriveNode.output, DriveNode._on_msg, DriveNode.begin
        prof = Profile()
        prof.install()
    try:
        nodes = [cls(context=ctx) for cls in NODE_CLASSES]
        s = nodes[0]
        cpu = [0.0, 0.0]  # process CPU at the start and at the end of the run

        def at(i, f):
            def g(*a):
                cpu[i] = time.process_time()
                return f(*a)

            return g

        s.begin, s._finish = at(0, s.begin), at(1, s._finish)
        ex = make_executor(executor, ctx)
        code = spin_nodes(nodes, ex, wall_limit=120)
        if code != 0:
            raise RuntimeError(f"one process: {[n.error for n in nodes]}")
        CPU["net"] = (cpu[1] - cpu[0]) / s.run_samples * 1e6
        if prof is not None:
            profile += prof.lines(s.run_samples, "")
        return s.run_samples / (s.t_end - s.t_go)
    finally:
        if prof is not None:
            DriveNode.output, DriveNode._on_msg, DriveNode.begin = saved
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


def python_only(files, domain: int, reps: int = 3) -> float:
    """CPU us per sample of the lock-step's Python alone (``--profile``): the five nodes
    in one context, each publication handed to the subscribing ports' ``_on_msg``
    through a queue in this thread instead of DDS (no publish, take or executor; the
    publishers are made, so the nodes are the same); the least of ``reps`` runs."""
    import collections

    import rclpy

    from imdrive_ros.nodes.base import DriveNode
    from imdrive_ros.nodes.container import NODE_CLASSES

    scen, fast = files
    queue: collections.deque = collections.deque()
    readers: dict[str, list] = collections.defaultdict(list)
    output = DriveNode.output

    def queued_output(node, topic):
        output(node, topic)
        subs = readers[topic]

        def publish(b):
            for reader, port in subs:
                queue.append((reader, port, b))

        return publish

    best = math.inf
    DriveNode.output = queued_output
    try:
        for _ in range(reps):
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
                    *EXTRA,
                ],
                context=ctx,
                domain_id=domain,
            )
            readers.clear()
            nodes = [cls(context=ctx) for cls in NODE_CLASSES]
            try:
                for node in nodes:
                    for port in node.ports:
                        readers[port.topic].append((node, port))
                n = nodes[0].run_samples
                c0 = time.process_time()
                for node in nodes:
                    node.begin(n)
                while queue:
                    node, port, b = queue.popleft()
                    node._on_msg(port, b)
                cpu = time.process_time() - c0
                if any(node.state != "done" for node in nodes):
                    raise RuntimeError(f"python only: {[node.error for node in nodes]}")
                best = min(best, cpu / n * 1e6)
            finally:
                for node in nodes:
                    node.destroy_node()
                rclpy.try_shutdown(context=ctx)
    finally:
        DriveNode.output = output
    return best


def delivery_cost(domain: int, batch: int = 1000, batches: int = 10, reps: int = 5):
    """(CPU us a message the EventsExecutor delivers to a lock-step subscription, CPU us a
    publish with no reader) in one process (``--profile``): the least of ``reps`` runs of
    ``batches`` x ``batch`` messages published first, then taken by spinning."""
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node
    from rclpy.task import Future

    from imdrive_ros.nodes.ports import LockstepSubscription, lockstep_qos
    from imdrive_ros.nodes.runtime import make_executor
    from imdrive_ros.wire import cdr_vector3_stamped

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    raw = cdr_vector3_stamped(0, "abc", 1.0, 2.0, 3.0)
    take = publish = math.inf
    try:
        for r in range(reps):
            node = Node(f"bench_delivery_{r}", context=ctx)
            got, done = [0], [Future()]

            def on_msg(b, info=None, got=got, done=done):
                got[0] += 1
                if got[0] == batch:
                    done[0].set_result(True)

            topic = f"/bench_delivery/m{r}"
            LockstepSubscription.of(
                node.create_subscription(Vector3Stamped, topic, on_msg, lockstep_qos(), raw=True)
            )
            pub = node.create_publisher(Vector3Stamped, topic, lockstep_qos())
            lone = node.create_publisher(Vector3Stamped, f"{topic}_unread", lockstep_qos())
            ex = make_executor("events", ctx)
            ex.add_node(node)
            t_end = time.monotonic() + 10.0
            while pub.get_subscription_count() < 1 and time.monotonic() < t_end:
                time.sleep(0.01)
            cpu = 0.0
            for _ in range(batches):
                got[0], done[0] = 0, Future()
                for _ in range(batch):
                    pub.handle.publish_raw(raw)
                c0 = time.process_time()
                ex.spin_until_future_complete(done[0], timeout_sec=30.0)
                cpu += time.process_time() - c0
            take = min(take, cpu / (batch * batches) * 1e6)
            c0 = time.process_time()
            for _ in range(batch):
                lone.handle.publish_raw(raw)
            publish = min(publish, (time.process_time() - c0) / batch * 1e6)
            ex.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return take, publish


# ---------------------------------------------------------------------------- profile
CATEGORIES = ("publish", "decode", "step", "buffer")


class Profile:
    """Where a node's CPU time goes, per sample (``--profile``; thread CPU time, so that
    a process waiting for the CPU on a loaded machine does not count): ``publish`` (the rcl
    publish of its CDR bytes), ``decode`` (reading a taken message's CDR), ``step`` (the
    block and the packing of its outputs, publish excluded), ``buffer`` (the lock-step's
    own work: stamps, limits, buffers, the advance; decode and step excluded); and, for
    the whole process, the CPU time from the start of the run outside these callbacks (the
    executor, rcl take and DDS). Installed by patching :class:`DriveNode` before the nodes are made."""

    def __init__(self):
        self.acc: dict[str, dict[str, float]] = {}
        self.cpu0 = time.process_time()
        self.started = False

    def install(self) -> None:
        from imdrive_ros.nodes.base import DriveNode

        pc, acc = time.thread_time, self.acc
        output, on_msg, begin = DriveNode.output, DriveNode._on_msg, DriveNode.begin

        def node_acc(node) -> dict[str, float]:
            return acc.setdefault(node.get_name(), dict.fromkeys(CATEGORIES, 0.0))

        def timed_output(node, topic):
            f, a = output(node, topic), node_acc(node)

            def publish(b):
                t = pc()
                f(b)
                a["publish"] += pc() - t

            return publish

        def timed_on_msg(node, port, raw):
            a = node_acc(node)
            t = pc()
            d0, s0 = a["decode"], a["step"] + a["publish"]
            on_msg(node, port, raw)
            a["buffer"] += pc() - t - (a["decode"] - d0) - (a["step"] + a["publish"] - s0)

        def timed_begin(node, n):
            if not self.started:  # the run starts: CPU from here (not imports, matching)
                self.started, self.cpu0 = True, time.process_time()
            a = node_acc(node)
            for p in node.ports:
                p.decode = _timed(p.decode, a, "decode")
            step = node.step

            def timed_step(k, *vals):
                t, p0 = pc(), a["publish"]
                step(k, *vals)
                a["step"] += pc() - t - (a["publish"] - p0)

            node.step = timed_step
            begin(node, n)

        DriveNode.output, DriveNode._on_msg, DriveNode.begin = (
            timed_output,
            timed_on_msg,
            timed_begin,
        )

    def lines(self, samples: int, where: str) -> list[str]:
        cpu = time.process_time() - self.cpu0
        inside = sum(sum(a.values()) for a in self.acc.values())
        out = []
        for name, a in self.acc.items():
            cells = "  ".join(f"{c} {a[c] / samples * 1e6:6.1f}" for c in CATEGORIES)
            out.append(
                f"  {where}{name:<11} us/sample: {cells}  (sum {sum(a.values()) / samples * 1e6:6.1f})"
            )
        out.append(
            f"  {where}process CPU {cpu / samples * 1e6:6.1f} us/sample, of which outside the "
            f"callbacks (executor, rcl take, DDS) "
            f"{(cpu - inside) / samples * 1e6:6.1f}"
        )
        return out


def _timed(f, a: dict, cat: str):
    pc = time.thread_time

    def g(b):
        t = pc()
        r = f(b)
        a[cat] += pc() - t
        return r

    return g


def profiled_node_main(name: str, argv: list[str]) -> int:
    """``bench_network.py --profiled-node NAME ...``: the node's console-script body with
    :class:`Profile` installed; prints its profile when the run ended."""
    import importlib

    prof = Profile()
    prof.install()
    mod = importlib.import_module(f"imdrive_ros.nodes.{name}")
    cls = next(v for v in vars(mod).values() if getattr(v, "NAME", None) == name)
    from imdrive_ros.nodes.runtime import node_main

    made = []
    orig_init = cls.__init__

    def init(self, *a, **kw):
        orig_init(self, *a, **kw)
        made.append(self)

    cls.__init__ = init
    code = node_main([cls], [name, *argv])
    n = made[0].n if made and made[0].n else 1
    print("\n".join(prof.lines(n, "")), file=sys.stderr, flush=True)
    return code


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
        self.cpu_go = self.cpu_end = 0.0  # process CPU at the start and the end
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
                self.t_end, self.cpu_end = time.monotonic(), time.process_time()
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
        self.t_go, self.cpu_go = time.monotonic(), time.process_time()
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
        m = members[0]
        CPU["ring"] = (m.cpu_end - m.cpu_go) / laps * 1e6
        return laps / (m.t_end - m.t_go)
    finally:
        ex.shutdown()
        for m in members:
            m.node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000, help="samples per run (default 2000)")
    ap.add_argument("--runs", type=int, default=3, help="runs of each row (default 3: median)")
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
    ap.add_argument(
        "--telemetry-every", type=int, default=1, metavar="N", help="telemetry.every of the nodes"
    )
    ap.add_argument(
        "--profile",
        action="store_true",
        help="then one profiled run per mode: publish, decode, step, buffer work per node",
    )
    ap.add_argument("--only", choices=("one", "per-node"), help="measure one mode only")
    ap.add_argument("--ring-member", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--laps", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--profiled-node", help=argparse.SUPPRESS)
    a, rest = ap.parse_known_args(argv)
    if a.profiled_node is not None:
        return profiled_node_main(a.profiled_node, rest)
    if rest:
        ap.error(f"unrecognized arguments: {' '.join(rest)}")
    if a.ring_member is not None:
        return ring_member_main(a.ring_member, a.laps)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if a.telemetry_every != 1:
        EXTRA.extend(["-p", f"telemetry.every:={a.telemetry_every}"])
    n = a.samples
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        scen, fast = Path(tmp) / "bench.yaml", Path(tmp) / "fast.yaml"
        t_end = (n - 1) * 1e-4
        scen.write_text(SCENARIO.format(t_end=f"{t_end:.4f}", t_load=f"{0.6 * t_end:.4f}"))
        fast.write_text(FAST)
        files = (scen, fast)
        rate, n_off = offline(files)
        print(f"offline simulator (sim.simulate, best of 3): {rate:.0f} steps/s")
        one, per = [], []  # (network, ring) per run
        cpus = []  # one process: (network CPU us a step, ring CPU us a lap) per run
        for r in range(a.runs):
            # the ring just before and just after each network run (geometric mean): this
            # machine's speed drifts within seconds
            if a.only != "per-node":
                ring = ring_one_process(n, a.domain_id)
                ring_cpu = CPU["ring"]
                net = one_process(files, a.domain_id, a.executor)
                net_cpu = CPU["net"]
                ring = math.sqrt(ring * ring_one_process(n, a.domain_id))
                one.append((net, ring))
                cpus.append((net_cpu, math.sqrt(ring_cpu * CPU["ring"])))
                print(
                    f"run {r + 1}: all {len(NODES)} nodes in one process {net:7.0f} steps/s, "
                    f"bare ring of {RING} in one process {ring:7.0f}: ratio {net / ring:.2f}",
                    flush=True,
                )
            if a.only != "one":
                ring = ring_processes(n, a.domain_id)
                net = per_node(files, a.domain_id, a.executor)[0]
                ring = math.sqrt(ring * ring_processes(n, a.domain_id))
                per.append((net, ring))
                print(
                    f"run {r + 1}: one process per node      {net:7.0f} steps/s, "
                    f"bare ring of {RING} processes      {ring:7.0f}: ratio {net / ring:.2f}",
                    flush=True,
                )
        pairs = []
        for _ in range(a.viewer):
            without = per_node(files, a.domain_id, a.executor)[0]
            with_, got = per_node(files, a.domain_id, a.executor, viewer=True)
            pairs.append((without, with_, got))
        prof_one: list[str] = []
        prof_per: list[str] = []
        alone = python_only(files, a.domain_id) if a.profile and a.only != "per-node" else None
        cost = delivery_cost(a.domain_id) if a.profile and a.only != "per-node" else None
        if a.profile:
            if a.only != "per-node":
                one_process(files, a.domain_id, a.executor, profile=prof_one)
            if a.only != "one":
                per_node(files, a.domain_id, a.executor, profile=prof_per)
    load1 = os.getloadavg()[0]
    print(
        f"\nlock-step steps/s, {n_off} samples per run (T_s = 100 us; ring: one lap of {RING} "
        f"messages = one step; telemetry.every = {a.telemetry_every}), load average "
        f"{load0:.1f} -> {load1:.1f}; median of {a.runs} run(s), each network run beside the "
        "ring of the same run:"
    )
    for what, rows in (("all nodes in one process", one), ("one process per node", per)):
        if rows:
            net, ring = (float(np.median([x[i] for x in rows])) for i in (0, 1))
            ratio = float(np.median([x[0] / x[1] for x in rows]))
            print(
                f"  {what:<26} {net:7.0f} steps/s ({net * 1e-4:.2f}x real time), ring "
                f"{ring:7.0f}; ratio to the ring {ratio:.2f} (runs: "
                + ", ".join(f"{x[0] / x[1]:.2f}" for x in rows)
                + ")"
            )
    if cpus:
        net_cpu, ring_cpu = (float(np.median([c[i] for c in cpus])) for i in (0, 1))
        print(
            f"  one process, CPU: network {net_cpu:.1f} us a step, ring {ring_cpu:.1f} us a lap "
            f"(ratio {ring_cpu / net_cpu:.2f})"
            + (
                f"; the lock-step's Python alone (no DDS, python_only) {alone:.1f} us a step, "
                f"the rest (DDS, rcl, the executor, and the Python slowed by running between "
                f"them) {net_cpu - alone:.1f}: were that Python free, the ratio would be at least "
                f"{ring_cpu / (net_cpu - alone):.2f}"
                if alone is not None
                else ""
            )
        )
    if cost is not None:
        print(
            f"  one process, one message: {cost[0]:.2f} us CPU a message the EventsExecutor "
            f"delivers (a step of the network needs 11, a lap of the ring 4), {cost[1]:.2f} us "
            "a publish with no reader (the network makes 7 a step at telemetry.every = 1)"
        )
    if pairs:
        w0, w1, got = (np.median([p[i] for p in pairs]) for i in range(3))
        print(
            f"  one process per node {w0:.0f} steps/s; + viewer and a Foxglove client on every "
            f"channel {w1:.0f} ({got:.0f} messages forwarded of ~{15 * n}; ratio {w1 / w0:.2f})"
        )
    if prof_one:
        print("\nprofile, all nodes in one process (one run):")
        print("\n".join(prof_one))
    if prof_per:
        print("\nprofile, one process per node (one run):")
        print("\n".join(prof_per))
    return 0


if __name__ == "__main__":
    sys.exit(main())

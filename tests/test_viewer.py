"""The ``viewer`` node (Foxglove WebSocket server) with a real client, and the layout.

A WebSocket client (``websockets``) speaks the server's subprotocol (``foxglove.sdk.v1``):
it sees the channels advertised with the bags' schemas, subscribes, and decodes the CDR
messages with :mod:`imdrive_ros.wire`; their values equal the offline run's at the same
stamps (the viewer forwards what the nodes sent). Killing the viewer (SIGKILL) mid-run
changes nothing: every node exits 0 and the bag equals the offline one. Subscriptions in
ROS exist only while a client subscribes, best effort and keep-last (checked in the
graph), and ``decimation`` keeps every N-th sample. The Foxglove layout's message paths
name contract topics and fields of their message definitions.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from imdrive_ros import topics as T  # noqa: E402
from imdrive_ros.bag import BagWriter, read_bag  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import load_scenario  # noqa: E402
from imdrive_ros.nodes import viewer as V  # noqa: E402
from imdrive_ros.recording import write_sim_bag  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402
from imdrive_ros.wire import cdr_vector3_stamped, uncdr_joint_state, uncdr_vector3_stamped  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / "config" / "foxglove" / "imdrive_drive.json"
SUBPROTOCOL = "foxglove.sdk.v1"
DT = 100_000


class Client:
    """A Foxglove WebSocket protocol client: serverInfo, advertise, subscribe, MessageData
    (binary: opcode 1, u32 subscription id, u64 log time, CDR payload)."""

    def __init__(self, ws):
        self.ws = ws
        self.info: dict = {}
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        self.subs: dict[int, str] = {}  # subscription id -> topic
        self.msgs: dict[str, list[tuple[int, bytes]]] = {}  # topic -> [(log time, cdr)]

    async def handshake(self, timeout: float = 10.0) -> None:
        t_end = time.monotonic() + timeout
        while not (self.info and self.channels):
            m = json.loads(await asyncio.wait_for(self.ws.recv(), t_end - time.monotonic()))
            if m["op"] == "serverInfo":
                self.info = m
            elif m["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in m["channels"]})

    async def subscribe(self, *topics: str) -> None:
        subs = []
        for i, t in enumerate(topics, start=len(self.subs) + 1):
            self.subs[i] = t
            self.msgs.setdefault(t, [])
            subs.append({"id": i, "channelId": self.channels[t]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def unsubscribe(self, *topics: str) -> None:
        ids = [i for i, t in self.subs.items() if t in topics]
        await self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": ids}))

    async def receive(self, until, timeout: float) -> None:
        """Read frames until ``until(self)`` or ``timeout`` s."""
        t_end = time.monotonic() + timeout
        while not until(self) and time.monotonic() < t_end:
            try:
                m = await asyncio.wait_for(self.ws.recv(), max(0.01, t_end - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(m, bytes) and m[0] == 1:
                sub, log_time = struct.unpack_from("<IQ", m, 1)
                self.msgs[self.subs[sub]].append((log_time, m[13:]))


def connect(url: str):
    return websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)


# ---------------------------------------------------------------- schemas and layout
def test_the_advertised_schemas_are_the_ones_the_bags_embed(tmp_path):
    """Every served type's ros2msg schema equals what BagWriter writes into a bag."""
    from mcap.reader import make_reader

    w = BagWriter(tmp_path / "b", "p: 1\n")
    for t, ty in {**T.TYPES, **T.COMMANDS}.items():  # (a bag of the commands too)
        w.write(w.add_topic(t, ty), 0, cdr_vector3_stamped(0, "", 0.0, 0.0, 0.0))
    w.close()
    with open(next((tmp_path / "b").glob("*.mcap")), "rb") as fh:
        schemas = {s.name: s for s in make_reader(fh).get_summary().schemas.values()}
    assert set(V.KNOWN.values()) == set(T.TYPES.values()) | {T.FLOAT64}
    for ty in set(V.KNOWN.values()):
        assert schemas[ty].encoding == "ros2msg", ty
        assert schemas[ty].data.decode() == V.schema_text(ty), ty


def _fields(msgtype: str) -> dict[str, str]:
    """Field name -> type of a message definition (the ros2msg text, first section)."""
    text = V.schema_text(msgtype).split("=" * 80)[0]
    out = {}
    for line in text.splitlines():
        parts = line.split("#")[0].split()
        if len(parts) >= 2 and "=" not in parts[1]:
            out[parts[1]] = parts[0]
    return out


def _resolve(msgtype: str, path: str) -> str:
    """The type at a Foxglove message path below a message (``.a.b[0].c``)."""
    ty = msgtype
    for part in re.findall(r"\.(\w+)(?:\[\d+\])?", path):
        pkg = ty.split("/")[0]
        fields = _fields(ty if "/msg/" in ty else f"{pkg}/msg/{ty.split('/')[-1]}")
        assert part in fields, f"{path}: no field {part!r} in {ty} ({sorted(fields)})"
        ty = fields[part].split("[")[0]
        if "/" not in ty and ty[0].isupper():  # a type of the same package
            ty = f"{pkg}/msg/{ty}"
        elif "/" in ty and "/msg/" not in ty:
            ty = ty.replace("/", "/msg/")
    return ty


def test_the_layout_plots_contract_topics_by_their_stamps():
    layout = json.loads(LAYOUT.read_text())
    config = layout["configById"]
    script = layout["userNodes"]["speed_error"]["sourceCode"]
    out = re.search(r'export const output = "([^"]+)"', script).group(1)
    inputs = json.loads(re.search(r"export const inputs = (\[[^\]]*\])", script).group(1))
    assert out.startswith("/studio_script/") and set(inputs) <= set(T.TYPES)
    assert "error_rpm" in script and "velocity[0]" in script
    paths, publish = [], set()
    for pid, cfg in config.items():
        kind = pid.split("!")[0]
        if kind in ("Plot", "StateTransitions"):
            for s in cfg["paths"]:
                assert s["timestampMethod"] == "headerStamp", (pid, s)  # live and bag alike
                paths.append(s["value"])
        elif kind == "DiagnosticSummary":
            assert V.KNOWN[cfg["topicToRender"]] == T.DIAGNOSTIC_ARRAY
        elif kind == "RawMessages":
            paths.append(cfg["topicPath"])
        elif kind == "Publish":  # the live run's commands, which the viewer forwards
            assert T.COMMANDS[cfg["topicName"]] == cfg["datatype"] == V.KNOWN[cfg["topicName"]]
            assert set(json.loads(cfg["value"])) == {"data"}, cfg["value"]
            publish.add(cfg["topicName"])
    wanted = {  # what the layout is for (issue 13): truth vs estimate, error, flux, torque...
        "/motor/joint_state.velocity[0]",
        "/estimator/joint_state.velocity[0]",
        f"{out}.error_rpm",
        "/motor/rotor_flux.vector.z",
        "/estimator/rotor_flux.vector.z",
        "/motor/joint_state.effort[0]",
        "/motor/phase_currents.vector.x",
        "/estimator/health.status[0].level",
    }
    assert wanted <= set(paths), wanted - set(paths)
    assert publish == set(T.COMMANDS)  # both commands of a live run have a control
    for p in paths:
        topic = re.match(r"(/[\w/]+?)(?=\.|$)", p).group(1)
        if topic == out:
            continue
        leaf = _resolve(V.KNOWN[topic], p[len(topic) :])
        assert leaf in ("float64", "byte", "diagnostic_msgs/msg/DiagnosticStatus"), (p, leaf)
    ids = set(re.findall(r'"(\w+![\w]+)"', json.dumps(layout["layout"])))
    assert ids == set(config), (ids, set(config))  # every panel placed, none missing


# -------------------------------------------------------------- the viewer, in a run
def offline(files, n):
    p = load_params(files[1])
    sc = load_scenario(files[0], n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    res = simulate(p, sc, sensored=False)
    assert res.error is None and res.n == n
    return res


def test_a_foxglove_client_follows_the_run_and_killing_the_viewer_stops_nothing(
    launch, tmp_path, short_run
):
    t_end, n = 0.5, 5001
    scen, fast = short_run("view_short", t_end)
    bag = tmp_path / "bag"
    run = launch(
        "--scenario", scen, "--params", fast, "--record", bag, "--view", "--view-port", "0"
    )
    url = run.wait_for(r"Foxglove WebSocket server at (ws://\S+)").group(1)
    joint = (T.MOTOR_JOINT_STATE, T.EST_JOINT_STATE)

    async def watch() -> Client:
        async with connect(url) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            c = Client(ws)
            await c.handshake()
            await c.subscribe(*joint)
            await c.receive(lambda c: all(len(c.msgs[t]) >= 100 for t in joint), timeout=120)
            run.children()
            os.kill(run.seen["viewer"], signal.SIGKILL)  # mid-run (checked below)
            return c

    c = asyncio.run(watch())
    assert "time" in c.info["capabilities"] and c.info["supportedEncodings"] == ["cdr"]
    assert set(T.TYPES) | {"/diagnostics", "/drive/run"} <= set(c.channels)
    for topic, ch in c.channels.items():
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
        assert ch["schemaName"] == V.KNOWN[topic] and ch["schema"] == V.schema_text(
            ch["schemaName"]
        )

    res = offline((scen, fast), n)
    want = {T.MOTOR_JOINT_STATE: res["w_m"], T.EST_JOINT_STATE: res["w_m_hat"]}
    for t in joint:
        got = [(log, uncdr_joint_state(cdr)) for log, cdr in c.msgs[t]]
        stamps = [s[0] for _, s in got]
        assert all(log == s[0] for log, s in got), t  # log time = header stamp (sample time)
        assert all(s % DT == 0 for s in stamps) and stamps == sorted(set(stamps)), t
        assert len(stamps) >= 100 and stamps[-1] < (n - 1) * DT  # the viewer died mid-run
        for s, (_, _, w, _) in zip(stamps, (g for _, g in got)):
            assert w == want[t][s // DT], (t, s)  # forwarded unchanged
    assert run.wait(timeout=180) == 0, run.text()[-4000:]
    text = run.text()
    assert "viewer was killed by SIGKILL; the run goes on" in text, text[-3000:]
    assert "all nodes exited cleanly" in text and "Traceback" not in text, text[-3000:]
    # the run and its bag are those of a run without a viewer: the offline one
    off = tmp_path / "off_bag"
    write_sim_bag(res, off)
    a, b = read_bag(bag), read_bag(off)
    assert set(a.topics) == set(b.topics) | {T.CLOCK} == set(T.TYPES)  # no /diagnostics
    assert np.array_equal(a.topics[T.CLOCK].t_ns, np.arange(n) * DT)  # (not in offline bags)
    for topic, w in b.topics.items():
        g = a.topics[topic]
        assert np.array_equal(g.t_ns, w.t_ns) and np.array_equal(g.log_ns, w.log_ns), topic
        for f, v in w.fields.items():
            assert np.array_equal(g.fields[f].view(np.int64), v.view(np.int64)), (topic, f)
    m = re.search(r"ended: \d+ samples in [\d.]+ s wall \((\d+) steps/s\)", text)
    print(f"\nrun with the viewer killed mid-run: {m.group(1)} steps/s")


# ------------------------------------------------- lazy best-effort subscriptions
def test_subscriptions_follow_the_clients_best_effort_and_decimated(ros_domain, tmp_path):
    """No client: no ROS subscription of the topic; subscribed: one, best effort;
    decimation 5 forwards samples 0, 5, 10, ...; unsubscribed: gone."""
    from rclpy.qos import ReliabilityPolicy

    from imdrive_ros.nodes.ports import lockstep_qos

    err = open(tmp_path / "viewer.err", "w")
    viewer = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "imdrive_ros.nodes.viewer",
            "--ros-args",
            "-p",
            "port:=0",
            "-p",
            "decimation:=5",
        ],
        stderr=err,
        start_new_session=True,
    )
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    from geometry_msgs.msg import Vector3Stamped

    node = rclpy.node.Node("test_publisher", context=ctx)
    pub = node.create_publisher(Vector3Stamped, T.PHASE_CURRENTS, lockstep_qos())

    def viewer_subs():
        return [
            i
            for i in node.get_subscriptions_info_by_topic(T.PHASE_CURRENTS)
            if i.node_name == "viewer"
        ]

    def wait(cond, what, timeout=30.0):
        t_end = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < t_end, what
            time.sleep(0.05)

    try:
        t_end = time.monotonic() + 60
        while not (m := re.search(r"(ws://\S+)", (tmp_path / "viewer.err").read_text())):
            assert time.monotonic() < t_end and viewer.poll() is None, (
                tmp_path / "viewer.err"
            ).read_text()
            time.sleep(0.05)
        url = m.group(1)

        async def session():
            async with connect(url) as ws:
                c = Client(ws)
                await c.handshake()
                await asyncio.sleep(1.0)
                assert not viewer_subs()  # nobody watches: nothing subscribed
                await c.subscribe(T.PHASE_CURRENTS)
                await asyncio.to_thread(wait, lambda: viewer_subs(), "in the graph")
                await asyncio.to_thread(wait, lambda: pub.get_subscription_count() >= 1, "match")
                (info,) = viewer_subs()
                # (the graph shows the reliability; the history is not in discovery)
                assert info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                raw = pub.handle.publish_raw if hasattr(pub.handle, "publish_raw") else None
                for k in range(60):
                    b = cdr_vector3_stamped(k * DT, T.FRAME_ABC, float(k), 0.0, 0.0)
                    raw(b) if raw else pub.publish(b)
                    await asyncio.sleep(0.005)
                await c.receive(lambda c: len(c.msgs[T.PHASE_CURRENTS]) >= 12, timeout=10)
                await c.unsubscribe(T.PHASE_CURRENTS)
                await asyncio.to_thread(wait, lambda: not viewer_subs(), "unsubscribed")
                return c

        c = asyncio.run(session())
    finally:
        viewer.send_signal(signal.SIGINT)
        code = viewer.wait(20)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    got = [uncdr_vector3_stamped(b) for _, b in c.msgs[T.PHASE_CURRENTS]]
    assert [int(x) for _, x, _, _ in got] == list(range(0, 60, 5))
    assert [t for t, *_ in got] == [k * DT for k in range(0, 60, 5)]
    assert code == 0, (tmp_path / "viewer.err").read_text()


def test_the_viewer_refuses_bad_parameters_in_one_line(ros_domain):
    for arg, words in [
        ("decimation:=0", "decimation"),
        ("port:=fast", "port"),
        ("topics:=[/no/such/topic]", "/no/such/topic"),
    ]:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "imdrive_ros.nodes.viewer",
                "--ros-args",
                "-p",
                arg,
                *([] if arg.startswith("port") else ["-p", "port:=0"]),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert out.returncode == 2 and words in out.stderr, out.stderr
        assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1, (
            out.stderr
        )

"""``viewer``: the running network served live to Foxglove over its WebSocket protocol.

    viewer --ros-args [-p host:=localhost] [-p port:=8765] [-p decimation:=1]
    imdrive launch --view [--view-port 8765]

Then in Foxglove: *Open connection* -> *Foxglove WebSocket* -> ``ws://localhost:8765``,
and import the layout ``config/foxglove/imdrive_drive.json`` (it works on a bag opened in
Foxglove too). The server is the ``foxglove-sdk`` package's (protocol subprotocol
``foxglove.sdk.v1``).

**Channels.** Every topic of ``topics`` (default: the contract topics of
:data:`imdrive_ros.topics.TYPES`, ``/diagnostics`` and ``/drive/run``) is advertised with
its ROS 2 type as the schema, encoding ``ros2msg``: the text that
``typestore().generate_msgdef`` gives, the one the bags embed (:func:`schema_text`), and
message encoding ``cdr``. Messages are forwarded as received: the raw CDR bytes of a raw
subscription (``create_subscription(..., raw=True)``), never decoded or re-encoded.

**Never in the way of the lock-step.** A topic is subscribed in ROS only while a Foxglove
client subscribes to its channel (as ``foxglove_bridge`` does), best effort, keep last
``depth``: a reliable keep-all writer never waits for a best-effort reader, so a slow
viewer loses messages instead of slowing the run, and a dead one stops nothing (it is in
no node's ``lockstep.nodes``). ``/drive/run`` is the exception: reliable and transient
local (a few messages per run), so a client that connects late still sees the run state.
``decimation`` N forwards every N-th message of each per-sample topic (1 = full rate);
``/estimator/health`` (sent on change), ``/diagnostics`` and ``/drive/run`` always go through.

**Commands** (client publish, for Foxglove's Publish panel): the server advertises the
``clientPublish`` capability; a client may advertise channels on the two command topics of
a live run only, ``/drive/cmd/speed`` and ``/drive/cmd/load_torque`` (``std_msgs/msg/Float64``,
encoding ``cdr``), and their messages are published in ROS as received (raw CDR, reliable)
for the ``live`` run owner (``nodes/live.py``), which validates and shapes them. A channel
on any other topic, type or encoding is refused (logged once, its messages dropped and
counted in ``refused``). The two topics are also served (advertised with their schema),
so the panel knows the type and a client sees what anyone commands.

**Time.** A message's log time is its header stamp (the sample time, as the bags' log
time); ``/diagnostics`` and ``/drive/run`` get the latest sample time seen, and the server
broadcasts that as its current time (the *time* capability), so a live view and a recorded
bag share one time axis.

Exit codes: 0 stopped by SIGINT / SIGTERM, 2 bad parameters or the port is taken.
"""

from __future__ import annotations

import collections
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import rclpy
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.task import Future

from .. import topics as T
from ..wire import stamp_ns, typestore
from . import diagnostics as D
from . import run_protocol as rp
from .ports import MSG_CLASSES, raw_publisher
from .recorder import normalize_type
from .runtime import StopFlag, make_executor, use_dds_profile

if TYPE_CHECKING:  # foxglove is imported when a viewer starts (ImportError: one line)
    from foxglove.websocket import ChannelView, Client, ClientChannel, ServerListener

    _ListenerBase = ServerListener  # its callbacks not overridden here do nothing
else:
    _ListenerBase = object

# what the viewer can serve: the contract topics and the drive's diagnostics
KNOWN = {**T.TYPES, D.TOPIC: T.DIAGNOSTIC_ARRAY, rp.RUN: T.DIAGNOSTIC_ARRAY, **T.COMMANDS}
SAMPLED = frozenset(t for t in T.TYPES if t != T.EST_HEALTH)  # one message per sample


def schema_text(msgtype: str) -> str:
    """The ``ros2msg`` schema of a type: the message definition with its dependencies, as
    rosbags writes it into a bag (``generate_msgdef(msgtype, ros_version=2)``)."""
    return typestore().generate_msgdef(msgtype, ros_version=2)[0]


def _qos(topic: str, depth: int) -> QoSProfile:
    if topic == rp.RUN:
        return rp.CONTROL_READER_QOS
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


class _Listener(_ListenerBase):
    """Foxglove server callbacks (on the server's threads): queue the (un)subscriptions
    for the ROS thread, which alone touches the node."""

    def __init__(self) -> None:
        self.queue: collections.deque[tuple[int, str]] = collections.deque()
        self.published: collections.deque[tuple[str | None, Any]] = (
            collections.deque()
        )  # (topic, cdr) to publish
        self.client_channels: dict[tuple[int, int], str | None] = {}  # -> topic or refused

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.queue.append((+1, channel.topic))

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.queue.append((-1, channel.topic))

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        ok = (
            channel.topic in T.COMMANDS
            and channel.encoding == "cdr"
            and normalize_type(channel.schema_name) == T.COMMANDS[channel.topic]
        )
        self.client_channels[(client.id, channel.id)] = channel.topic if ok else None
        if not ok:
            self.published.append((None, channel))

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self.client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        self.published.append((self.client_channels.get((client.id, client_channel_id)), data))


class ViewerNode(Node):
    """Foxglove WebSocket server of the drive's topics (see the module docstring)."""

    def __init__(
        self,
        name: str = "viewer",
        *,
        context: Context | None = None,
        parameter_overrides: list[Parameter] | None = None,
    ) -> None:
        super().__init__(name, context=context, parameter_overrides=parameter_overrides)
        import foxglove
        from foxglove.websocket import Capability

        def declare(
            pname: str, default: Any, description: str, lo: int | None = None, hi: int | None = None
        ) -> Any:
            d = ParameterDescriptor(description=description)
            if lo is not None:
                d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
            try:
                return self.declare_parameter(pname, default, d).value
            except InvalidParameterValueException as exc:
                raise ValueError(f"{pname}: refused, must be in [{lo}, {hi}] ({exc})") from None
            except InvalidParameterTypeException as exc:
                kind = type(default).__name__
                raise ValueError(f"{pname}: refused, must be of type {kind} ({exc})") from None

        host = declare("host", "localhost", "address the WebSocket server binds to")
        port = declare("port", 8765, "WebSocket port (0: any free port)", 0, 65535)
        self.decimation = declare(
            "decimation", 1, "forward every N-th message of a per-sample topic", 1, 1_000_000
        )
        self.depth = declare("depth", 10, "keep-last depth of the subscriptions", 1, 10_000)
        topics = declare(
            "topics",
            list(KNOWN),
            "topics to serve (contract topics, /diagnostics, /drive/run)",
        )
        unknown = [t for t in topics if t not in KNOWN]
        if unknown:
            raise ValueError(f"topics: {', '.join(unknown)} not served (known: {', '.join(KNOWN)})")
        self.fox = foxglove.Context()
        self.listener = _Listener()
        self.channels = {
            t: foxglove.Channel(
                t,
                schema=foxglove.Schema(
                    name=KNOWN[t], encoding="ros2msg", data=schema_text(KNOWN[t]).encode()
                ),
                message_encoding="cdr",
                context=self.fox,
            )
            for t in topics
        }
        try:
            self.server = foxglove.start_server(
                name="imdrive_ros",
                host=host,
                port=port,
                capabilities=[Capability.Time, Capability.ClientPublish],
                supported_encodings=["cdr"],
                server_listener=self.listener,
                context=self.fox,
            )
        except Exception as exc:  # noqa: BLE001 - the SDK's error type is not public
            raise OSError(f"cannot serve on {host}:{port}: {exc}") from None
        self.url = f"ws://{host}:{self.server.port}"
        self.subs: dict[str, Subscription] = {}
        self.refs: collections.Counter = collections.Counter()
        self.counts: collections.Counter = collections.Counter()  # messages received per topic
        self.forwarded: collections.Counter = collections.Counter()
        self.now_ns = 0  # the latest sample time seen
        self._time_sent = -1
        self.commands = {  # publishers of the client-published commands (raw CDR)
            t: raw_publisher(self.create_publisher(MSG_CLASSES[ty], t, 10))
            for t, ty in T.COMMANDS.items()
        }
        self.relayed: collections.Counter = collections.Counter()  # client messages published
        self.refused = 0  # client messages (and channels) refused
        self.get_logger().info(
            f"Foxglove WebSocket server at {self.url} ({len(self.channels)} channels, "
            f"decimation {self.decimation}); layout: config/foxglove/imdrive_drive.json"
        )

    def _callback(self, topic: str) -> Callable[[bytes], None]:
        channel = self.channels[topic]
        counts, forwarded = self.counts, self.forwarded
        every = self.decimation if topic in SAMPLED else 1
        stamped = topic in T.TYPES

        def cb(raw: bytes) -> None:
            n = counts[topic]
            counts[topic] = n + 1
            if n % every:
                return
            if stamped:
                t = stamp_ns(raw)
                if t > self.now_ns:
                    self.now_ns = t
            else:
                t = self.now_ns
            channel.log(raw, log_time=t)
            forwarded[topic] += 1

        return cb

    def housekeeping(self) -> None:
        """Apply the clients' (un)subscriptions; broadcast the latest sample time."""
        q = self.listener.queue
        while q:
            delta, topic = q.popleft()
            self.refs[topic] += delta
            if self.refs[topic] > 0 and topic not in self.subs:
                self.subs[topic] = self.create_subscription(
                    MSG_CLASSES[KNOWN[topic]],
                    topic,
                    self._callback(topic),
                    _qos(topic, self.depth),
                    raw=True,
                )
            elif self.refs[topic] <= 0 and topic in self.subs:
                self.destroy_subscription(self.subs.pop(topic))
        p = self.listener.published
        while p:
            to, data = p.popleft()
            if to is not None:
                self.commands[to](bytes(data))
                self.relayed[to] += 1
                continue
            self.refused += 1
            if hasattr(data, "topic"):  # a refused channel
                self.get_logger().warning(
                    f"client channel {data.topic!r} ({data.schema_name}, {data.encoding}) "
                    "refused: clients may publish std_msgs/msg/Float64 (cdr) on "
                    f"{' and '.join(T.COMMANDS)} only"
                )
        if self.now_ns != self._time_sent:
            self._time_sent = self.now_ns
            self.server.broadcast_time(self.now_ns)

    def close(self) -> None:
        self.server.stop()


def main(args: list[str] | None = None) -> int:
    stop = StopFlag().install()
    args = sys.argv if args is None else args
    use_dds_profile()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - malformed --ros-args
        print(f"viewer: {exc}", file=sys.stderr)
        return 2
    node = None
    try:
        try:
            node = ViewerNode()
        except (ValueError, OSError, ImportError) as exc:
            print(f"viewer: {exc}", file=sys.stderr)
            return 2
        executor = make_executor("events")
        executor.add_node(node)
        # the housekeeping runs on a timer: a busy executor does not come back to this loop
        node.create_timer(0.05, node.housekeeping, clock=Clock(clock_type=ClockType.STEADY_TIME))
        stopped = stop.wakes(Future())
        while not stop():
            executor.spin_until_future_complete(stopped, timeout_sec=1.0)
        node.close()
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())

"""``recorder``: record the contract topics into a rosbag2 MCAP bag (docs/design.md §7.4).

    recorder --ros-args -p bag:=runs/my_run [-p params_file:=config/seed_motor.yaml]
             [-p scenario:=S1] [-p topics:="['/extra/topic']"] [-p topic_types:="['']"]
    python -m imdrive_ros.nodes.recorder --ros-args -p bag:=...

Raw subscriptions (the callback gets the CDR bytes, nothing is deserialized) feed
``imdrive_ros.bag.BagWriter`` (rosbag2 v9, MCAP, zstd chunks with CRCs). The log
time of each message is its header stamp read from the CDR (sec, nanosec at bytes 4..12,
after the 4-byte encapsulation, for every type that starts with a ``std_msgs/Header``, and
the clock value of ``/clock``), so a bag's log time equals its stamps; a type without a
stamp is logged at its receive time on the node's clock.

Parameters:

* ``bag`` (string, required): the bag folder to create; it must not exist.
* ``params_file`` (string or string array): ROS 2 params files of the run, overlaid on the
  defaults in order; the complete set (``load_params(*files).to_yaml()``) is stored as
  ``custom_data`` ``imdrive.params``. Empty: the project's defaults.
* ``scenario`` (string): scenario id (``S1``) or file; its text is stored as
  ``imdrive.scenario``. Empty: none.
* ``contract_topics`` (bool, true): record every topic of ``topics.TYPES``.
* ``topics`` (string array): extra topics; ``topic_types`` (string array, same order):
  their types (``pkg/msg/Name``), an empty or missing entry is discovered from the graph
  (the topic is subscribed once exactly one type is seen for it).
* ``qos_depth`` (int, 0): 0 = reliable KEEP_ALL (nothing is lost while the recorder keeps
  up; a reliable publisher then waits for it), > 0 = reliable KEEP_LAST of that depth.
* ``drain_timeout`` (double, 10 s): on shutdown, keep reading (what the publishers have
  already delivered, e.g. the last samples of a run) until the topics have been quiet for
  0.2 s or this much time has passed, then close the bag.
* ``flush_period`` (double, 0.5 s): how often closed chunks are pushed to the OS.
* ``executor`` (string, ``events``): the executor of ``main()``, ``events``
  (``rclpy.experimental.EventsExecutor``, driven by ``spin_once``: its ``spin()`` runs no
  callbacks) or ``single`` (``SingleThreadedExecutor``, about 5x the overhead per message).

SIGINT / SIGTERM: drain, close the bag (MCAP summary and ``metadata.yaml``), exit 0. A
second signal skips the drain. Before the bag folder is made (the start) a stop ends the
process at once (killed by the signal; nothing was recorded). A hard kill (SIGKILL, power loss) leaves no
``metadata.yaml`` and loses the open chunk (up to ~1 MiB uncompressed of the newest
messages); ``imdrive bag reindex BAG`` recovers the rest.
"""

from __future__ import annotations

import importlib
import signal
import sys
import time
from collections.abc import Callable, Iterable
from types import FrameType
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription

from .. import topics as T
from ..bag import BagWriter, Qos, Topic
from ..core.errors import ParameterError
from ..wire import stamp_ns, typestore
from .ports import lockstep_qos
from .runtime import end_on_signals, make_executor

# first field types that put a stamp at CDR bytes 4..12 (rosidl's names of the field types)
_STAMP_FIELDS = ("std_msgs/Header", "builtin_interfaces/Time")


def message_class(msgtype: str) -> Any:
    """``pkg/msg/Name`` -> the rclpy message class (``pkg.msg.Name``)."""
    parts = msgtype.split("/")
    if len(parts) == 2:  # pkg/Name (ROS 1 style) -> pkg/msg/Name
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"message type {msgtype!r} is not of the form pkg/msg/Name")
    mod = importlib.import_module(f"{parts[0]}.{parts[1]}")
    return getattr(mod, parts[2])


def normalize_type(msgtype: str) -> str:
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def stamp_kind(msgtype: str) -> str | None:
    """'header' if the type starts with a std_msgs/Header (or is a Clock-like type whose
    first field is a builtin Time): the stamp is then at CDR bytes 4..12; else None.
    Read from the rclpy message class (``get_fields_and_field_types``)."""
    try:
        fields = message_class(msgtype).get_fields_and_field_types()
    except (ImportError, AttributeError, ValueError):
        return None
    first = next(iter(fields.values()), None)
    return "header" if first in _STAMP_FIELDS else None


def _as_list(value: str | Iterable[object] | None) -> list[str]:
    if value is None or value == "":
        return []
    if isinstance(value, str):
        return [value]
    return [str(v) for v in value]


class Recorder(Node):
    """The recording node: raw subscriptions -> BagWriter. ``close()`` closes the bag.

    Keyword arguments override the ROS parameters (for in-process use and tests):
    ``Recorder(bag=..., params_file=[...], scenario=..., topics=[...], ...)``; drive it with
    :func:`spin` (or call :meth:`housekeeping` from your own spin loop), then :meth:`close`.
    """

    def __init__(
        self,
        node_name: str = "recorder",
        *,
        context: Context | None = None,
        before_bag: Callable[[], None] | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__(
            node_name,
            context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        dyn = ParameterDescriptor(dynamic_typing=True)
        self.declare_parameter(
            "bag", "", ParameterDescriptor(description="bag folder to create (must not exist)")
        )
        self.declare_parameter(
            "params_file",
            [],
            ParameterDescriptor(
                dynamic_typing=True, description="ROS 2 params files of the run (imdrive.params)"
            ),
        )
        self.declare_parameter(
            "scenario",
            "",
            ParameterDescriptor(description="scenario id or file (imdrive.scenario)"),
        )
        self.declare_parameter("contract_topics", True)
        self.declare_parameter("topics", [], dyn)
        self.declare_parameter("topic_types", [], dyn)
        self.declare_parameter("qos_depth", 0)
        self.declare_parameter("drain_timeout", 10.0)
        self.declare_parameter("flush_period", 0.5)
        self.declare_parameter(
            "executor",
            "events",
            ParameterDescriptor(
                description="executor of main(): events (rclpy.experimental.EventsExecutor, "
                "~5x less overhead per message) or single (SingleThreadedExecutor)"
            ),
        )
        gp = lambda n: self.get_parameter(n).value  # noqa: E731

        bag = gp("bag")
        if not bag:
            raise ValueError(
                "parameter 'bag' (the bag folder to create) is required: "
                "--ros-args -p bag:=runs/NAME"
            )
        params_text, scenario_text = self._texts(_as_list(gp("params_file")), gp("scenario"))
        depth = int(gp("qos_depth"))
        if depth < 0:
            raise ValueError(f"qos_depth = {depth}: must be >= 0 (0 = keep all)")
        self.qos = lockstep_qos(depth)
        self.drain_timeout = float(gp("drain_timeout"))
        self.flush_period = float(gp("flush_period"))
        self.executor_kind = gp("executor")
        if self.executor_kind not in ("events", "single"):
            raise ValueError(f"executor = {self.executor_kind!r}: must be events or single")

        wanted: dict[str, str] = {}
        if gp("contract_topics"):
            wanted.update(T.TYPES)
        extra, extra_types = _as_list(gp("topics")), _as_list(gp("topic_types"))
        if len(extra_types) > len(extra):
            raise ValueError(f"topic_types has {len(extra_types)} entries for {len(extra)} topics")
        self._pending: list[str] = []
        for i, name in enumerate(extra):
            name = name if name.startswith("/") else "/" + name
            ty = extra_types[i] if i < len(extra_types) else ""
            if ty:
                wanted[name] = normalize_type(ty)
            elif name not in wanted:
                self._pending.append(name)

        if before_bag is not None:  # main(): from here on a stop closes the bag
            before_bag()
        self.writer = BagWriter(bag, params_text, scenario_text)
        self.bag = self.writer.path
        self._subs: dict[str, Subscription] = {}
        self._handles: dict[str, Topic] = {}
        self.received = 0
        self.t_first: float | None = None
        self.t_last: float | None = None  # time.monotonic() of the first and last message
        for name, ty in wanted.items():
            self._subscribe(name, ty)
        self._last_flush = time.monotonic()
        self._last_discovery = 0.0
        self.get_logger().info(
            f"recording {len(self._subs)} topics into {self.bag}"
            + (f"; waiting for the types of {', '.join(self._pending)}" if self._pending else "")
        )

    # ---------------------------------------------------------------- setup
    def _texts(self, files: list[str], scenario: str) -> tuple[str, str | None]:
        from ..core.params import load_params
        from ..core.scenario import load_scenario

        params = load_params(*files)
        if not files:
            self.get_logger().warning("no params_file: imdrive.params holds the project's defaults")
        scenario_text = None
        if scenario:
            scenario_text = load_scenario(
                scenario, n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated
            ).text
        return params.to_yaml(), scenario_text

    def _subscribe(self, topic: str, msgtype: str) -> None:
        try:
            cls = message_class(msgtype)
            typestore().types[msgtype]  # the bag's schema comes from the typestore
        except (ImportError, AttributeError, ValueError, KeyError) as exc:
            self.get_logger().error(f"{topic}: cannot record type {msgtype} ({exc!r}); skipped")
            return
        self._subs[topic] = self.create_subscription(
            cls, topic, self._callback(topic, msgtype), self.qos, raw=True
        )

    def _callback(self, topic: str, msgtype: str) -> Callable[[bytes], None]:
        stamped = stamp_kind(msgtype) == "header"
        writer = self.writer
        handles = self._handles
        now = self.get_clock().now
        mono = time.monotonic

        def cb(raw: bytes) -> None:
            if writer.closed:
                return
            t = stamp_ns(raw) if stamped and len(raw) >= 12 else now().nanoseconds
            h = handles.get(topic)
            if h is None:
                h = handles[topic] = writer.add_topic(topic, msgtype, self._offered_qos(topic))
            writer.write(h, t, raw)
            self.received += 1
            self.t_last = mono()
            if self.t_first is None:
                self.t_first = self.t_last

        return cb

    def _offered_qos(self, topic: str) -> list[Qos]:
        try:
            return [
                Qos.from_profile(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)
            ]
        except Exception as exc:  # noqa: BLE001 - metadata only: never lose a message over it
            self.get_logger().warning(f"{topic}: publisher QoS unknown ({exc!r})")
            return []

    def _discover(self) -> None:
        graph = dict(self.get_topic_names_and_types())
        for name in list(self._pending):
            types = graph.get(name)
            if not types:
                continue
            if len(types) > 1:
                self.get_logger().error(f"{name}: several types {types}; give topic_types")
                self._pending.remove(name)
                continue
            self._pending.remove(name)
            self.get_logger().info(f"{name}: discovered type {types[0]}")
            self._subscribe(name, types[0])

    # ---------------------------------------------------------------- running
    def housekeeping(self) -> None:
        """Flush closed chunks and discover pending topic types (call from the spin loop)."""
        t = time.monotonic()
        if t - self._last_flush >= self.flush_period:
            self._last_flush = t
            if not self.writer.closed:
                self.writer.flush()
        if self._pending and t - self._last_discovery >= 0.5:
            self._last_discovery = t
            self._discover()

    @property
    def counts(self) -> dict[str, int]:
        return dict(self.writer.counts)

    def close(self) -> None:
        """Close the bag (MCAP summary, metadata.yaml); safe to call twice."""
        if not self.writer.closed:
            self.writer.close()
            n = sum(self.writer.counts.values())
            rate = ""
            t_first, t_last = self.t_first, self.t_last
            if n > 1 and t_first is not None and t_last is not None and t_last > t_first:
                rate = f" ({(n - 1) / (t_last - t_first):.0f} msg/s first to last)"
            self.get_logger().info(
                f"closed {self.bag}: {n} messages on {len(self.writer.counts)} topics{rate}"
            )


def spin(
    executor: Executor,
    recorder: Recorder,
    stop: Callable[[], bool],
    period: float = 0.05,
    drain: bool = True,
) -> None:
    """Drive ``executor`` with spin_once until ``stop()`` is true, then drain: keep reading
    until no message came for 0.2 s (or ``recorder.drain_timeout``). Does not close."""
    while not stop():
        executor.spin_once(timeout_sec=period)
        recorder.housekeeping()
    if not drain:
        return
    t_end = time.monotonic() + recorder.drain_timeout
    last_n, quiet_since = recorder.received, time.monotonic()
    while time.monotonic() < t_end and not getattr(stop, "hard", False):
        executor.spin_once(timeout_sec=0.02)
        if recorder.received != last_n:
            last_n, quiet_since = recorder.received, time.monotonic()
        elif time.monotonic() - quiet_since >= 0.2:
            break


class _StopFlag:
    """Set by SIGINT/SIGTERM; a second signal also sets ``hard`` (skip the drain)."""

    def __init__(self) -> None:
        self.set = False
        self.hard = False

    def __call__(self) -> bool:
        return self.set

    def handler(self, signum: int, frame: FrameType | None) -> None:
        self.hard = self.set
        self.set = True


def main(args: list[str] | None = None) -> int:
    # Until the bag is made a stop ends the process at once (SIGINT's and SIGTERM's default
    # action): nothing is recorded yet, and the start (rclpy.init, the node, the params and
    # scenario files) can be slow or block in C, where a signal only recorded would wait
    # for it (a recorder whose launcher was killed then outlived it). From the bag on, a
    # stop drains and closes it (_StopFlag).
    end_on_signals()
    args = sys.argv if args is None else args
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - malformed --ros-args, unreadable params file
        print(f"recorder: {exc}", file=sys.stderr)
        return 2
    stop = _StopFlag()

    def take_signals() -> None:
        signal.signal(signal.SIGINT, stop.handler)
        signal.signal(signal.SIGTERM, stop.handler)

    rec = None
    try:
        try:
            rec = Recorder(before_bag=take_signals)
        except (ValueError, FileExistsError, OSError, ParameterError) as exc:
            print(f"recorder: {exc}", file=sys.stderr)  # one line, no traceback
            return 2
        executor = make_executor(rec.executor_kind)
        executor.add_node(rec)
        try:
            spin(executor, rec, stop)
        finally:
            rec.close()
            executor.remove_node(rec)
        return 0
    finally:
        if rec is not None:
            rec.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main())

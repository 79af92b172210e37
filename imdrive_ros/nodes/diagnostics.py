"""``/diagnostics``: each node's health, as ``diagnostic_updater`` publishes it.

A ``diagnostic_msgs/DiagnosticArray`` per node about once a second of **wall time on a
steady clock** (a ROS timer on ``ClockType.STEADY_TIME``, whatever ``use_sim_time`` says;
a timer, not the spin loop's housekeeping, because an executor busy with the lock-step
of one process does not come back to that loop until the run ends; period
``diagnostic_updater.period`` s, the parameter name of ``diagnostic_updater``), header
stamp from the node's clock (ROS time: the simulated time with ``use_sim_time``), one
``DiagnosticStatus`` named ``<node>: lock-step`` with ``hardware_id`` :data:`HARDWARE_ID`,
a level from the message's byte constants (``OK`` / ``WARN`` / ``ERROR``) and key/values.
That is the form ``diagnostic_aggregator``, ``rqt_robot_monitor`` and Foxglove's
diagnostics panels read.

``/diagnostics`` is not a contract topic (``topics.TYPES``): the recorder never records it,
so runs and bags stay equal to the offline ones. Reliable, keep-last 10, volatile (as
``diagnostic_updater``: a slow reader never makes a node wait).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

TOPIC = "/diagnostics"
HARDWARE_ID = "imdrive_ros"  # the (simulated) drive the statuses are about
QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
OK, WARN, ERROR, STALE = (
    DiagnosticStatus.OK,
    DiagnosticStatus.WARN,
    DiagnosticStatus.ERROR,
    DiagnosticStatus.STALE,
)


def worst(*levels: bytes) -> bytes:
    """The most severe of OK < WARN < ERROR (byte constants compare by their value)."""
    return max(levels, key=lambda b: b[0])


def status(
    name: str, level: bytes, message: str, values: Iterable[tuple[object, object]]
) -> DiagnosticStatus:
    """A DiagnosticStatus of this drive: ``values`` are (key, value) pairs, stringified."""
    return DiagnosticStatus(
        level=level,
        name=name,
        message=message,
        hardware_id=HARDWARE_ID,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values],
    )


def parse(st: DiagnosticStatus) -> dict[str, str]:
    """The key/values of a status as a dict."""
    return {kv.key: kv.value for kv in st.values}


class Diagnostics:
    """Publishes ``statuses()`` (a list of DiagnosticStatus, e.g. the node's
    ``diagnostic_status``) on /diagnostics every ``period`` s of a steady clock (a timer
    of ``node``)."""

    def __init__(
        self, node: Node, statuses: Callable[[], list[DiagnosticStatus]], period: float = 1.0
    ) -> None:
        self.node, self.statuses, self.period = node, statuses, period
        self.pub = node.create_publisher(DiagnosticArray, TOPIC, QOS)
        self.timer = node.create_timer(
            period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def publish(self) -> None:
        msg = DiagnosticArray(status=self.statuses())
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)

"""The start and end of a run on the wire: ``/drive/ready`` and ``/drive/run`` (docs/design.md §7).

Both are ``diagnostic_msgs/DiagnosticArray``, reliable and transient local (a late joiner
gets the last message), with levels from the message's byte constants
(``DiagnosticStatus.OK`` / ``WARN`` / ``ERROR``), never plain ints.

``/drive/ready``: one status per node (name = the node), level OK when every subscription
of the node has a publisher, WARN with the reason otherwise; the values are
``sub:<topic>`` = publishers matched and ``pub:<topic>`` = subscribers matched.
:class:`ReadyReporter` publishes a node's report whenever it changes, :func:`parse_report`
reads one back.

``/drive/run``: one status ``run`` from the run owner (or from a node that aborts the run
on a drive fault): ``state`` (``running`` / ``stopping`` / ``ended``, level OK; ``aborted``,
level ERROR), ``samples`` (0 while a live run goes: until stopped; ``stopping`` gives the
run's final count, the owner's next sample + 2, so that every node ends at its own last
sample of it, in order), ``T_s_ns``, ``last_stamp_ns``, ``scenario``, ``reason``, ``by``; the header
stamp is the last sample's stamp. :func:`run_message` builds one, :func:`parse_run` reads
one.
"""

from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

READY = "/drive/ready"  # one status per node: its matching
RUN = "/drive/run"  # from the run owner: running / ended / aborted


def _control_qos(depth: int) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


CONTROL_WRITER_QOS = _control_qos(1)  # a late joiner gets the last report / run state
CONTROL_READER_QOS = _control_qos(100)


# ------------------------------------------------------------------------- /drive/ready
@dataclass
class Report:
    """A node's matching: ready when every subscription has a publisher (else ``why``)."""

    ready: bool
    why: str
    subs: dict[str, int]  # topic -> publishers matched
    pubs: dict[str, int]  # topic -> subscribers matched


def report_message(name: str, r: Report) -> DiagnosticArray:
    values = [KeyValue(key="sub:" + t, value=str(c)) for t, c in r.subs.items()]
    values += [KeyValue(key="pub:" + t, value=str(c)) for t, c in r.pubs.items()]
    st = DiagnosticStatus(
        level=DiagnosticStatus.OK if r.ready else DiagnosticStatus.WARN,
        name=name,
        message=r.why or "ready",
        values=values,
    )
    return DiagnosticArray(status=[st])


def parse_report(st: DiagnosticStatus) -> Report:
    """The :class:`Report` of one status of a /drive/ready message."""
    subs: dict[str, int] = {}
    pubs: dict[str, int] = {}
    for kv in st.values:
        kind, _, topic = kv.key.partition(":")
        (subs if kind == "sub" else pubs)[topic] = int(kv.value)
    ready = st.level == DiagnosticStatus.OK
    return Report(ready, "" if ready else st.message, subs, pubs)


class ReadyReporter:
    """Publishes a node's matching state on /drive/ready whenever it changes.

    Any node that must be waited for (a recorder, a test collector) can use it: give the
    subscriptions and publishers as ``{topic: handle}``; call :meth:`poll` while waiting.
    """

    def __init__(
        self, node: Node, subs: dict[str, Subscription], pubs: dict[str, Publisher]
    ) -> None:
        self.node, self.subs, self.pubs = node, subs, pubs
        self._pub = node.create_publisher(DiagnosticArray, READY, CONTROL_WRITER_QOS)
        self._last: tuple[bool, tuple[tuple[str, int], ...], tuple[tuple[str, int], ...]] | None
        self._last = None

    def report(self) -> Report:
        subs = {t: s.get_publisher_count() for t, s in self.subs.items()}
        pubs = {t: p.get_subscription_count() for t, p in self.pubs.items()}
        missing = [t for t, c in subs.items() if c < 1]
        why = f"no publisher on {', '.join(missing)}" if missing else ""
        return Report(not missing, why, subs, pubs)

    def poll(self) -> Report:
        r = self.report()
        key = (r.ready, tuple(r.subs.items()), tuple(r.pubs.items()))
        if key != self._last:
            self._last = key
            self._pub.publish(report_message(self.node.get_name(), r))
        return r


# --------------------------------------------------------------------------- /drive/run
RUNNING, STOPPING, ENDED, ABORTED = "running", "stopping", "ended", "aborted"
LIVE = 0  # the samples of a live run while it goes: until stopped
_LEVELS = {RUNNING: DiagnosticStatus.OK, STOPPING: DiagnosticStatus.OK, ENDED: DiagnosticStatus.OK}


@dataclass(frozen=True)
class Run:
    """The content of a /drive/run message."""

    state: str  # running / stopping / ended / aborted
    samples: int
    T_s_ns: int
    scenario: str = ""
    reason: str = ""
    by: str = "scenario"  # the node that sent it


def run_message(
    state: str, samples: int, dt_ns: int, scenario: str, reason: str = "", by: str = "scenario"
) -> DiagnosticArray:
    """A /drive/run message; ``by`` names the node that sends it (the run owner, or a node
    that aborts the run on a drive fault such as the inverter's over-current trip)."""
    msg = DiagnosticArray()
    last = (max(samples, 1) - 1) * dt_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(last, 1_000_000_000)
    values = {
        "state": state,
        "samples": str(samples),
        "T_s_ns": str(dt_ns),
        "last_stamp_ns": str(last),
        "scenario": scenario,
        "reason": reason,
        "by": by,
    }
    msg.status = [
        DiagnosticStatus(
            level=_LEVELS.get(state, DiagnosticStatus.ERROR),
            name="run",
            message=f"{state}: {reason}" if reason else state,
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
    ]
    return msg


def parse_run(msg: DiagnosticArray) -> Run | None:
    """The :class:`Run` of a /drive/run message; None for one without a status or with
    a count that is not an integer (ignored, as a message of no run)."""
    if not msg.status:
        return None
    v = {kv.key: kv.value for kv in msg.status[0].values}
    try:
        samples, dt = int(v.get("samples", 0)), int(v.get("T_s_ns", -1))
    except ValueError:
        return None
    return Run(
        v.get("state", ""),
        samples,
        dt,
        v.get("scenario", ""),
        v.get("reason", ""),
        v.get("by", "scenario"),
    )

"""``player``: plays input samples into a live ``estimator`` node and records its outputs.

``imdrive replay`` (``imdrive_ros/replay.py``) reads and checks a bag, builds the samples
and runs a :class:`PlayerNode` with an :class:`~imdrive_ros.nodes.estimator.EstimatorNode`
(started at the first sample of the bag or of a window,
:meth:`~imdrive_ros.nodes.estimator.EstimatorNode.start_at`) in one process on one
executor, like ``nodes/container.py``. The node reads no bag: it gets the samples as raw
CDR and writes to any object with ``write(topic, t_ns, raw)``.

The player publishes, per sample k, the bag's raw CDR of ``/motor/phase_currents`` and of
the voltage topic stamped t_k, with their original stamps (a voltage missing at t_k is
synthesised from the held value, as ``imdrive compare`` holds it; counted). It starts the
run on ``/drive/run`` (like the scenario node) once the estimator's subscriptions and its
own are matched. Pacing (``rate``): ``lockstep`` publishes sample k+1 when the estimator's
``/estimator/joint_state`` for sample k arrives; a number F > 0 publishes sample k at
wall time (t_k - t_first)/F after the start (the estimator buffers what comes early;
reliable keep-all QoS, nothing is lost). Every estimator output and every played input
is written to a BagWriter (log time = header stamp).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.task import Future

from .. import topics as T
from ..wire import NS, stamp_ns
from . import run_protocol as rp
from .base import FAILED
from .estimator import EstimatorNode
from .ports import MSG_CLASSES, lockstep_qos, raw_publisher
from .run_protocol import CONTROL_WRITER_QOS, ReadyReporter

if TYPE_CHECKING:
    from ..bag import BagWriter

EST_TOPICS = EstimatorNode.OUTPUTS  # what the player records
PER_SAMPLE = tuple(t for t in EST_TOPICS if t != T.EST_HEALTH)  # the health: on change only


class PlayerNode(Node):
    """Publishes ``samples`` [(k, current_raw, voltage_raw)] and records the estimator.

    ``writer``: a BagWriter (or None); ``rate``: "lockstep" or a real-time factor > 0.
    """

    def __init__(
        self,
        samples: Sequence[tuple[int, bytes, bytes]],
        voltage_topic: str,
        dt_ns: int,
        rate: str | float = "lockstep",
        writer: BagWriter | None = None,
        name: str = "player",
        context: Context | None = None,
        run_name: str = "replay",
    ) -> None:
        super().__init__(name, context=context)
        self.samples = samples
        self.dt = dt_ns
        self.rate = rate
        self.writer = writer
        self.run_name = run_name
        self.voltage_topic = voltage_topic
        qos = lockstep_qos()
        self.pub_i = self.create_publisher(MSG_CLASSES[T.VECTOR3_STAMPED], T.PHASE_CURRENTS, qos)
        self.pub_v = self.create_publisher(MSG_CLASSES[T.VECTOR3_STAMPED], voltage_topic, qos)
        self._pi, self._pv = raw_publisher(self.pub_i), raw_publisher(self.pub_v)
        self.subs = {
            t: self.create_subscription(
                MSG_CLASSES[T.TYPES[t]], t, functools.partial(self._on_output, t), qos, raw=True
            )
            for t in EST_TOPICS
        }
        self.ready = ReadyReporter(
            self,
            {t: self.subs[t] for t in PER_SAMPLE},
            {T.PHASE_CURRENTS: self.pub_i, voltage_topic: self.pub_v},
        )
        self._run_pub = self.create_publisher(DiagnosticArray, rp.RUN, CONTROL_WRITER_QOS)
        self.k_first = samples[0][0]
        self.k_last = samples[-1][0]
        self.counts = dict.fromkeys(EST_TOPICS, 0)
        self.next = 0  # index into samples of the next one to publish
        self.got = self.k_first - 1  # last sample index whose joint state arrived
        self.started = False
        self.t_go: float | None = None
        self.t_end: float | None = None
        self.done = Future()
        self.error: str | None = None

    # ------------------------------------------------------------------ publishing
    def _publish(self, j: int) -> None:
        k, ci, cv = self.samples[j]
        t = k * self.dt
        self._pi(ci)
        self._pv(cv)
        if self.writer is not None:
            self.writer.write(T.PHASE_CURRENTS, t, ci)
            self.writer.write(self.voltage_topic, t, cv)

    def _publish_due(self, now: float) -> None:
        if self.rate == "lockstep":
            # one sample ahead of the estimator's output
            while self.next < len(self.samples) and self.next <= self.got - self.k_first + 1:
                self._publish(self.next)
                self.next += 1
        elif self.t_go is not None:  # started
            due = (now - self.t_go) * float(self.rate) * NS / self.dt
            while self.next < len(self.samples) and self.next <= due:
                self._publish(self.next)
                self.next += 1

    def _on_output(self, topic: str, raw: bytes) -> None:
        self.counts[topic] += 1
        t = stamp_ns(raw)
        if self.writer is not None:
            self.writer.write(topic, t, bytes(raw))
        if topic == T.EST_JOINT_STATE:
            self.got = t // self.dt
            if self.started:
                self._publish_due(time.monotonic())
        if self.complete() and not self.done.done():
            self.t_end = time.monotonic()
            self.done.set_result(True)

    def complete(self) -> bool:
        n = len(self.samples)
        return all(self.counts[t] >= n for t in PER_SAMPLE)

    # ------------------------------------------------------------------ start
    def matched(self, estimator: EstimatorNode) -> str | None:
        """None when the estimator and the player are matched both ways."""
        r = self.ready.report()
        if not r.ready:
            return f"player: {r.why}"
        e = estimator.ready.report()
        if not e.ready:
            return f"estimator: {e.why}"
        for topic, c in r.pubs.items():
            if c < 1:
                return f"player: no subscriber on {topic}"
        return None

    def start(self) -> None:
        self.started = True
        self.t_go = time.monotonic()
        self._run_pub.publish(rp.run_message(rp.RUNNING, self.k_last + 1, self.dt, self.run_name))
        self._publish_due(self.t_go)

    def poll(self, now: float) -> None:
        self.ready.poll()
        if self.started and self.rate != "lockstep":
            self._publish_due(now)

    def end(self, ok: bool, reason: str = "") -> None:
        self._run_pub.publish(
            rp.run_message(
                rp.ENDED if ok else rp.ABORTED, self.k_last + 1, self.dt, self.run_name, reason
            )
        )


def spin_replay(
    player: PlayerNode,
    estimator: EstimatorNode,
    executor: Executor,
    start_timeout: float = 30.0,
    wall_limit: float | None = None,
) -> str | None:
    """Spin until every output of every sample is in; None, or the reason it stopped."""
    for n in (estimator, player):
        executor.add_node(n)
    t0 = time.monotonic()
    deadline = math.inf if wall_limit is None else t0 + wall_limit
    why: str | None = "not started"
    while True:
        executor.spin_until_future_complete(player.done, timeout_sec=0.005)
        now = time.monotonic()
        if player.done.done():
            return None
        player.poll(now)
        estimator.poll(now)
        if not player.started:
            why = player.matched(estimator)
            if why is None:
                player.start()
            elif now - t0 > start_timeout:
                return f"the replay did not start within {start_timeout} s: {why}"
        if estimator.state is FAILED:
            return f"estimator: {estimator.error}"
        if now > deadline:
            return (
                f"wall-time limit of {wall_limit} s reached: {player.got - player.k_first + 1}"
                f" of {len(player.samples)} samples estimated"
            )
        if not estimator.context.ok():
            return "interrupted"

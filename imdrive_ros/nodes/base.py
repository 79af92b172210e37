"""The drive node's state machine: lock-step by stamp, the start and end of a run, faults.

**Lock-step** (docs/design.md §7.1). A node processes samples k = first, first + 1, ...
Each input :class:`~imdrive_ros.nodes.ports.Port` buffers messages by
``k = stamp_ns // T_s_ns - offset`` (integer ns; ``offset`` = 1 for an input that is
stamped one sample ahead, e.g. the inverter's command v*_{k+1}); sample k is stepped when
every port holds k, never by arrival order. A value that is not finite or beyond the sanity
range (``lockstep.limit_factor`` times the nominal current, DC-link voltage, rated speed
and torque, flux) is rejected, counted (``port.rejected``), logged once per burst, and
replaced by the last valid value of that port (never propagated). Late, duplicate and
off-grid stamps are dropped and counted (``port.dropped``). If sample k does not complete
within ``lockstep.timeout`` seconds the node stops with an error naming the missing
topic(s) and the sample.

**Start of a run** (:mod:`~imdrive_ros.nodes.run_protocol`). Every node reports on
``/drive/ready`` how many publishers each of its subscriptions and how many subscribers
each of its publishers have matched. The run owner (the scenario node, :class:`RunOwner`)
waits for the reports of ``lockstep.nodes`` (a listed node that does not report, e.g. the
recorder, counts once its subscriptions show in the graph), until every subscription has
a publisher and every publisher has matched every reported reader of its topic; then it
publishes ``/drive/run`` ``running`` and every node makes its sample-0 publications (zero
command, v_0, the scenario's inputs, i_0). Each node knows the last sample from that
message, stops publishing there and ends by itself; the owner publishes ``ended`` (or
``aborted`` with the reason) when it is done. A drive fault of any node (the inverter's
over-current trip) aborts the run for all (:meth:`DriveNode.fault`), and so does a node
stopped by SIGINT / SIGTERM while the run goes or while others wait for it
(:meth:`DriveNode.stop_by_signal`): the others stop at once, naming it.

**Runs that cannot mix** (docs/design.md §7.1). Each lock-step input has one publisher
in the network. A node checks the publishers of its inputs (``get_publishers_info_by_topic``)
when their count changes (polled every ``GRAPH_POLL_S``) and at each diagnostics tick,
and a second message for a sample it already has is no late message: either aborts the
run naming the topic, the count and the publishers (another network in this ROS domain).
The references (``/drive/speed_reference``, ``/drive/load_torque``) and the commands
(``/drive/cmd/*``) may come from other participants (a player, a live command):
:func:`shared` topics, duplicates there are dropped and counted as before.

**Health** (:mod:`~imdrive_ros.nodes.diagnostics`): every node publishes its state on
``/diagnostics`` about once a second of wall time (:meth:`DriveNode.diagnostic_status`:
samples done, steps/s, inputs rejected and dropped per topic, timeouts, plus what a
subclass adds in :meth:`DriveNode.health`, e.g. the estimator's gate, the inverter's trip).
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Callable, Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.task import Future
from rclpy.topic_endpoint_info import TopicEndpointInfo

from .. import topics as T
from ..core.errors import ParameterError
from ..core.params import SPECS, Spec
from . import run_protocol as rp
from .diagnostics import ERROR, OK, WARN, Diagnostics, status, worst
from .params import check, declare, declare_drive_params, node_spec
from .ports import (
    KINDS,
    MSG_CLASSES,
    Limits,
    LockstepSubscription,
    Port,
    lockstep_qos,
    raw_publisher,
)
from .run_protocol import CONTROL_READER_QOS, CONTROL_WRITER_QOS, ReadyReporter, Report

DRIVE_NODES = ("plant", "inverter", "controller", "estimator")
WAITING, RUNNING, DONE, FAILED = "waiting", "running", "done", "failed"
GRAPH_POLL_S = 0.1  # s between two counts of the publishers of the lock-step inputs
START_SAY_S = 1.0  # s of waiting for the start after which a node says what it waits for


def shared(topic: str) -> bool:
    """Whether other participants may publish ``topic`` besides the network: the
    references and the commands (``/drive/cmd/*``)."""
    return topic in (T.SPEED_REFERENCE, T.LOAD_TORQUE) or topic.startswith("/drive/cmd/")


def _pids(info: TopicEndpointInfo) -> list[int] | None:
    """The processes of this machine that may hold the publisher ``info``: a Fast DDS GUID
    holds the low 16 bits of its process id (bytes 4-5, little endian; discovery is
    LOCALHOST). None (unknown) for another layout."""
    g = bytes(info.endpoint_gid)
    if g[:2] != b"\x01\x0f":  # not Fast DDS
        return None
    tag = g[4] | g[5] << 8
    try:
        return [int(d) for d in os.listdir("/proc") if d.isdigit() and int(d) & 0xFFFF == tag]
    except OSError:
        return None


def _gone(info: TopicEndpointInfo) -> bool:
    """Whether the publisher ``info`` is a killed process's (DDS keeps it for its lease,
    20 s): no process here has its process id."""
    return _pids(info) == []


def _publishers(info: Iterable[TopicEndpointInfo]) -> str:
    """``/plant (pid 123), /plant (pid 456, this process)``: the node and its process (or
    its DDS participant, when that is not known): tells two nodes of one name apart."""
    out = []
    for i in info:
        pids = _pids(i)
        if pids is not None and len(pids) == 1:
            who = f"pid {pids[0]}" + (", this process" if pids[0] == os.getpid() else "")
        else:
            who = f"participant {bytes(i.endpoint_gid)[2:8].hex()}"
        out.append(f"{i.node_namespace.rstrip('/')}/{i.node_name} ({who})")
    return ", ".join(out)


class DriveNode(Node):
    """Base of the drive nodes: parameters, ports, the lock-step state machine.

    A subclass creates its block, calls :meth:`input` / :meth:`output`, and implements
    ``on_start()`` (sample-0 publications), ``step(k, *values)`` (one per input port, in
    the order of the ``input`` calls) and, if needed, ``last_sample(n)``.
    """

    NAME = "drive"

    def __init__(
        self,
        name: str | None = None,
        *,
        context: Context | None = None,
        parameter_overrides: list[Parameter] | None = None,
    ) -> None:
        super().__init__(
            name or self.NAME, context=context, parameter_overrides=parameter_overrides
        )
        self._specs: dict[str, Spec | None] = {}  # the node's own parameters
        self._running_params = False
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.params = declare_drive_params(self)
        self.timeout = self.node_param(
            "lockstep.timeout",
            5.0,
            "input timeout: a sample that does not complete within this time stops the "
            "node with an error, s",
            lo=0.0,
            lo_open=True,
        )
        self.start_timeout = self.node_param(
            "lockstep.start_timeout",
            60.0,
            "time allowed for matching and the start of the run, s",
            lo=0.0,
            lo_open=True,
        )
        factor = self.node_param(
            "lockstep.limit_factor",
            100.0,
            "sanity range of incoming values, multiple of I_max, V_dc, rated speed and "
            "torque, psi_s_nom",
            lo=1.0,
        )
        self.max_invalid = self.node_param(
            "lockstep.max_invalid",
            10,
            "consecutive rejected samples of an input before the controller goes to zero voltage",
            lo=1,
        )
        depth = self.node_param(
            "lockstep.depth",
            0,
            "history of the contract topics: 0 = keep all (reliable, a slow reader slows "
            "the writer), > 0 = keep last",
            lo=0,
        )
        period = self.node_param(
            "diagnostic_updater.period",
            1.0,
            "period of /diagnostics, s of wall time (steady clock, whatever use_sim_time says)",
            lo=0.0,
            lo_open=True,
        )
        self.limits = Limits.of(self.params, factor)
        self.qos = lockstep_qos(depth)
        self.dt = self.params.drive.T_s_ns
        self.state = WAITING
        self.error: str | None = None
        self.faulted = False  # failed on a drive fault (exit code 3), see fault()
        self.timeouts = 0  # inputs that did not come within lockstep.timeout
        # /drive/run of this node (transient local): an abort (fault, stop by a signal)
        # reaches the others; made now, so that it is matched before it is needed
        self.run_pub = self.create_publisher(DiagnosticArray, rp.RUN, CONTROL_WRITER_QOS)
        self.ports: list[Port] = []
        self._pubs: dict[str, Publisher] = {}
        self.k = self._k_first = 0
        self.last: float | None = None  # the last sample to step (inf: a live run)
        self.n: int | None = None
        self._t0 = self._t_seen = time.monotonic()
        self._k_seen = self.k
        self.t_go: float | None = None
        self.t_end: float | None = None
        self.wake: Future | None = (
            None  # a Future the spin loop waits on: completed on done / failed
        )
        self.ready = ReadyReporter(self, {}, self._pubs)
        self._run_sub = self.create_subscription(
            DiagnosticArray, rp.RUN, self._on_run, CONTROL_READER_QOS
        )
        self.diagnostics = Diagnostics(self, self.diagnostic_status, period)
        self._rate = (self.k, self._t0, 0.0)  # (k, time, steps/s) of the last status
        self._graph: dict[str, int] = {}  # lock-step input -> publishers counted
        self._t_graph = 0.0
        self._said_wait = False

    # ---------------------------------------------------------------- parameters
    def node_param(self, name: str, default: Any, description: str, **rule: Any) -> Any:
        """Declare a node parameter (not part of Params) with a descriptor; return its value."""
        spec = self._specs[name] = node_spec(default, description, **rule)
        return check(name, declare(self, name, default, spec, description), spec)

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Every value set (at start and while running) is validated by its rule; after
        the start a valid change is refused too: the node reads its parameters once."""
        for p in params:
            if p.name not in SPECS and p.name not in self._specs:
                continue  # ROS's own (use_sim_time)
            try:
                check(p.name, p.value, self._specs.get(p.name))
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            if self._running_params:
                return SetParametersResult(
                    successful=False,
                    reason=(
                        f"{p.name} = {p.value!r}: valid, but not applied: this node reads its "
                        "parameters at start only (change them in the params file)"
                    ),
                )
        return SetParametersResult(successful=True)

    # ---------------------------------------------------------------- wiring
    def input(self, topic: str, kind: str, limit: float, offset: int = 0) -> Port:
        """A lock-step input of ``kind`` (``xyz``, ``xy``, ``velocity``, ``torque_z``)."""
        port = Port.of(topic, kind, limit, offset)
        msgtype = T.TYPES.get(topic) or KINDS[kind].msgtype  # contract type, else by kind
        port.sub = LockstepSubscription.of(
            self.create_subscription(
                MSG_CLASSES[msgtype],
                topic,
                functools.partial(self._on_msg, port),
                self.qos,
                raw=True,
            )
        )
        self.ports.append(port)
        self.ready.subs[topic] = port.sub
        return port

    def output(self, topic: str) -> Callable[[bytes], None]:
        """A publisher of a contract topic; returns a function that publishes CDR bytes
        (:func:`~imdrive_ros.nodes.ports.raw_publisher`)."""
        msgtype = T.TYPES.get(topic) or T.VECTOR3_STAMPED  # else a truth topic (T.TRUTH)
        pub = self.create_publisher(MSG_CLASSES[msgtype], topic, self.qos)
        self._pubs[topic] = pub
        return raw_publisher(pub)

    def telemetry_every(self) -> int:
        """Declare ``telemetry.every`` (docs/design.md §7.2): the topics that feed nothing in
        the loop go out every N-th sample (k = 0, N, 2N, ...)."""
        return self.node_param(
            "telemetry.every",
            1,
            "publish the topics that feed nothing in the loop (estimator R_r, stator "
            "current, stator flux, rotor current; the plant's true rotor flux) every N-th "
            "sample; 1 = every sample",
            lo=1,
        )

    def first_sample(self, k: int) -> None:
        """Start stepping at sample k instead of 0 (before the run starts)."""
        self.k = self._k_seen = self._k_first = k

    # ---------------------------------------------------------------- subclass hooks
    def last_sample(self, n: int) -> int:
        """Index of the last sample this node steps (n samples in the run)."""
        return n - 1

    def on_start(self) -> None:
        pass

    def on_done(self) -> None:
        pass

    def step(self, k: int, *values: Any) -> None:
        raise NotImplementedError

    # ---------------------------------------------------------------- lock-step
    def _on_msg(self, port: Port, raw: bytes, info: object = None) -> None:
        """A message of ``port``'s topic (CDR bytes; ``info``, the message info, is not
        read: :class:`~.ports.LockstepSubscription`)."""
        state = self.state
        if state is not RUNNING and state is not WAITING:
            return
        try:
            t, vals = port.decode(raw)
        except Exception as exc:  # noqa: BLE001 - a malformed message is dropped, not fatal
            self._drop(port, f"undecodable message ({exc})")
            return
        k, r = divmod(t, self.dt)
        k -= port.offset
        buf = port.buf
        if r or k < self.k or k in buf:
            if not r and k >= self._k_first and not shared(port.topic):
                self.mixed(port.topic, f"a second message for sample {k}")
                return
            self._drop(
                port,
                f"stamp {t} ns is off the T_s grid"
                if r
                else f"late or duplicate message for sample {k} (now at {self.k})",
            )
            return
        lim = port.limit
        for v in vals:
            if not -lim <= v <= lim:  # |v| <= lim; NaN fails this too
                self._reject(port, k, vals)
                vals = port.hold
                break
        else:
            if k > port.hold_k:  # the latest valid sample, whatever the arrival
                port.hold, port.hold_k = vals, k
            if port.burst:
                self.get_logger().info(
                    f"{port.topic}: valid again at sample {k} after "
                    f"{port.burst} rejected message(s)"
                )
                port.burst = 0
        buf[k] = vals
        if k == self.k and state is RUNNING:
            for p in self.ports:  # step only a complete sample (saves the call otherwise)
                if k not in p.buf:
                    return
            self._advance()

    def check_publishers(self) -> None:
        """Abort (:meth:`mixed`) if a lock-step input has more than one publisher (not
        counting one of a process that is gone, :func:`_gone`); the publishers are
        counted on each call and read when their number changed."""
        if self.state is not WAITING and self.state is not RUNNING:
            return
        for p in self.ports:
            if shared(p.topic):
                continue
            n = self.count_publishers(p.topic)
            if n != self._graph.get(p.topic):
                self._graph[p.topic] = n
                if n > 1:
                    info = [i for i in self.get_publishers_info_by_topic(p.topic) if not _gone(i)]
                    if len(info) > 1:
                        self.mixed(p.topic, "", info)
                        return

    def mixed(self, topic: str, what: str, info: list[TopicEndpointInfo] | None = None) -> None:
        """Another network publishes into this one: abort the run naming ``topic``, the
        number of its publishers and who they are."""
        if info is None:
            info = self.get_publishers_info_by_topic(topic)
        where = f"{what}: " if what else ""
        self.abort(
            f"{topic}: {where}{len(info)} publishers where the network has 1: "
            f"{_publishers(info)}; another run in this ROS domain? (give each run a domain "
            "of its own: imdrive launch picks a free one)"
        )

    def _reject(self, port: Port, k: int, vals: object) -> None:
        port.rejected += 1
        port.bad.add(k)
        if not port.burst:
            self.get_logger().warning(
                f"{port.topic}: rejected sample {k} (t = {k * self.dt * 1e-9:.4f} s), value "
                f"{vals} is not finite or beyond +-{port.limit:g}; holding the last valid "
                f"value {port.hold} (rejected so far: {port.rejected})"
            )
        port.burst += 1

    def _drop(self, port: Port, why: str) -> None:
        port.dropped += 1
        if port.dropped in (1, 10, 100, 1000) or port.dropped % 10000 == 0:
            self.get_logger().warning(
                f"{port.topic}: dropped: {why} (dropped so far: {port.dropped})"
            )

    def _advance(self) -> None:
        """Step every complete sample from ``self.k`` on (docs/design.md §7.1). The lean
        path of the lock-step: whether sample k is complete is asked port by port (no
        KeyError raised and caught per message: measured ~0.7 us a time, 8 a sample)."""
        ports = self.ports
        while self.state is RUNNING:
            k, last = self.k, self.last
            if last is not None and k > last:
                self._finish()
                return
            for p in ports:
                if k not in p.buf:
                    return  # sample k is not complete yet
            vals = []
            for p in ports:
                vals.append(p.buf.pop(k))
                if p.bad and k in p.bad:
                    p.bad.discard(k)
                    p.held_run += 1
                elif p.held_run:
                    p.held_run = 0
            try:
                self.step(k, *vals)
            except Exception as exc:  # noqa: BLE001 - any failure of the block ends the run
                at = f"sample {k} (t = {k * self.dt * 1e-9:.4f} s)"
                if "cannot publish" in str(exc):  # rcl's publish error: a reader is gone
                    self.fail(
                        f"{at}: cannot publish: a subscriber stopped acknowledging (e.g. a "
                        "killed recorder; lockstep.depth = 0 keeps every sample until all "
                        "readers have it, lockstep.depth > 0 lets a slow reader lose samples "
                        "instead)"
                    )
                else:
                    self.fail(f"{at}: {type(exc).__name__}: {exc}")
                return
            self.k = k + 1

    def _on_run(self, msg: DiagnosticArray) -> None:
        run = rp.parse_run(msg)
        if run is None:
            return
        if run.state == rp.RUNNING and self.state is WAITING:
            if run.T_s_ns != self.dt:
                self.fail(
                    f"drive.T_s differs: the run has T_s = {run.T_s_ns} ns, this "
                    f"node {self.dt} ns (give every node the same params files)"
                )
                return
            self.begin(run.samples)
        elif run.state == rp.STOPPING and self.state is RUNNING and self.n == rp.LIVE:
            self.end_at(run.samples)
        elif run.state == rp.ABORTED and self.state in (WAITING, RUNNING):
            if run.by == self.get_name():
                return
            self.fail(
                f"run aborted by node {run.by} ({run.reason}); this node was {self.waiting_for()}"
            )

    def begin(self, n: int) -> None:
        """The run starts: n samples (:data:`~.run_protocol.LIVE`: until stopped). Publish
        sample 0, then step what is complete."""
        self.n = n
        self.last = math.inf if n == rp.LIVE else self.last_sample(n)
        self.state = RUNNING
        self.t_go = time.monotonic()
        self._k_seen, self._t_seen = self.k, self.t_go
        try:
            self.on_start()
        except Exception as exc:  # noqa: BLE001
            self.fail(f"start: {type(exc).__name__}: {exc}")
            return
        self._advance()

    def end_at(self, n: int) -> None:
        """A live run stops: it has n samples; step up to this node's last one, then end."""
        self.n = n
        self.last = self.last_sample(n)
        self._advance()

    def end_on_stop(self) -> bool:
        """Stopped by a signal: True if this node ends the run in order instead of
        aborting it (the owner of a live run, :mod:`~imdrive_ros.nodes.live`)."""
        return False

    def _finish(self) -> None:
        self.state = DONE
        self.t_end = time.monotonic()
        self.on_done()
        self._wake()

    def _wake(self) -> None:
        if self.wake is not None and not self.wake.done():
            self.wake.set_result(self.state)

    def control_publisher(self):
        """The node's publisher of /drive/run (transient local), flushed when the process
        ends (:meth:`flush_control`)."""
        return self.run_pub

    def abort(self, why: str, log: bool = True) -> None:
        """Abort the run for every node on /drive/run (state ``aborted``, ``by`` this node,
        the reason ``<node>: why``), then fail with ``why``."""
        if self.state in (DONE, FAILED):
            return
        self.run_pub.publish(
            rp.run_message(
                rp.ABORTED,
                self.n or 0,
                self.dt,
                "",
                f"{self.get_name()}: {why}",
                by=self.get_name(),
            )
        )
        self.fail(why, log)

    def fault(self, why: str) -> None:
        """A drive fault (e.g. the inverter's over-current trip): :meth:`abort` the run,
        exit code 3 (``faulted``)."""
        if self.state in (DONE, FAILED):
            return
        self.faulted = True
        self.abort(why)

    def stop_by_signal(self, signame: str) -> bool:
        """Stopped by ``signame`` (SIGINT / SIGTERM): abort the run if that cuts it short,
        i.e. while it runs, or while it waits for the start (the caller tells whether
        other nodes could wait for this one). True if it aborted, False if nothing was
        cut (done, failed)."""
        if self.state is RUNNING:
            where = f"at sample {self.k} (t = {self.k * self.dt * 1e-9:.4f} s)"
        elif self.state is WAITING:
            where = "before the start of the run"
        else:
            return False
        self.abort(f"stopped by {signame} {where}", log=False)
        return True

    def flush_control(self, timeout: float = 1.0) -> None:
        """Wait (bounded) until every reader has the /drive/run messages of this node, so
        an abort reaches the others before this process exits."""
        self.run_pub.wait_for_all_acked(Duration(seconds=timeout))

    def fail(self, why: str, log: bool = True) -> None:
        if self.state in (DONE, FAILED):
            return
        self.state = FAILED
        self.error = why
        if log:
            self.get_logger().error(why)
        self.on_done()
        self._wake()

    def poll(self, now: float) -> None:
        """Housekeeping from the spin loop (``now``: time.monotonic): readiness while
        waiting, the input timeout."""
        self._running_params = True  # construction is over: parameters are fixed
        if now - self._t_graph >= GRAPH_POLL_S:
            self._t_graph = now
            self.check_publishers()
        if self.state is WAITING:
            r = self.ready.poll()
            if not self._said_wait and now - self._t0 > START_SAY_S:
                self._said_wait = True
                self.get_logger().info(
                    f"waiting for the start of the run: {self.wait_reason(r)} (the run owner, "
                    f"the scenario node, starts it on {rp.RUN} once every node has reported "
                    f"ready on {rp.READY}; lockstep.start_timeout = {self.start_timeout} s)"
                )
            if now - self._t0 > self.start_timeout:
                self.fail(
                    f"the run did not start within lockstep.start_timeout = "
                    f"{self.start_timeout} s: {self.wait_reason(r)}"
                )
        elif self.state is RUNNING:
            if self.k != self._k_seen:
                self._k_seen, self._t_seen = self.k, now
            elif now - self._t_seen > self.timeout:
                self.timeouts += 1
                self.fail(
                    f"{self.waiting_for()}: nothing within lockstep.timeout = {self.timeout} s"
                )

    # ---------------------------------------------------------------- health
    def health(self) -> tuple[bytes, str, list]:
        """What a subclass adds to its /diagnostics status: (level, message, values)."""
        return OK, "", []

    def diagnostic_status(self) -> list[DiagnosticStatus]:
        """The node's /diagnostics status ``<node>: lock-step``: ERROR when failed, WARN
        while inputs were rejected or dropped, else OK (or what :meth:`health` says);
        values: state, sample, samples, samples done, steps/s (since the last status),
        inputs rejected / dropped (total and per topic), timeouts, then :meth:`health`'s."""
        self.check_publishers()  # the diagnostics tick
        now = time.monotonic()
        k0, t0, rate = self._rate
        if self.state is RUNNING and now > t0:
            rate = (self.k - k0) / (now - t0)
        elif self.state is not RUNNING:
            rate = 0.0
        self._rate = (self.k, now, rate)
        rejected = sum(p.rejected for p in self.ports)
        dropped = sum(p.dropped for p in self.ports)
        n = self.n or 0
        level, message = (
            OK,
            {
                WAITING: "waiting for the start of the run",
                RUNNING: f"running: sample {self.k} of {n}",
                DONE: f"done: {n} samples",
                FAILED: f"failed: {self.error}",
            }[self.state],
        )
        if self.state is FAILED:
            level = ERROR
        if rejected or dropped:
            level = worst(level, WARN)
            message += f"; {rejected} input value(s) rejected, {dropped} message(s) dropped"
        extra_level, extra_message, extra = self.health()
        level = worst(level, extra_level)
        if extra_message:
            message += "; " + extra_message
        values = [
            ("state", self.state),
            ("sample", self.k),
            ("samples", n),
            ("samples done", max(0, self.k - self._k_first)),
            ("steps/s", f"{rate:.0f}"),
            ("inputs rejected", rejected),
            ("inputs dropped", dropped),
            ("timeouts", self.timeouts),
        ]
        values += [(f"rejected {p.topic}", p.rejected) for p in self.ports]
        values += [(f"dropped {p.topic}", p.dropped) for p in self.ports]
        return [status(f"{self.get_name()}: lock-step", level, message, values + extra)]

    def waiting_for(self) -> str:
        """What the node waits for: the missing topics of its current sample."""
        if self.state is WAITING:
            return "waiting for the start of the run"
        k = self.k
        missing = [p.topic for p in self.ports if k not in p.buf]
        return f"waiting for {', '.join(missing)} of sample {k} (t = {k * self.dt * 1e-9:.4f} s)"

    def wait_reason(self, r: Report) -> str:
        return r.why or "no /drive/run from the scenario node (is it running?)"

    def flush(self, timeout: float = 2.0) -> None:
        """Wait until every reader has acknowledged what this node published."""
        for pub in self._pubs.values():
            pub.wait_for_all_acked(Duration(seconds=timeout))

    @property
    def rejected(self) -> dict[str, int]:
        return {p.topic: p.rejected for p in self.ports}


class RunOwner(DriveNode):
    """The node that starts the run (when every node is matched) and ends it.

    A subclass sets ``run_samples`` and ``run_name`` in its constructor."""

    def __init__(self, name: str | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.wait_nodes = self.node_param(
            "lockstep.nodes",
            list(DRIVE_NODES),
            "nodes the run waits for before it starts (besides this one)",
        )
        self.reports: dict[str, Report] = {}
        self._graph_seen: dict[str, tuple] = {}
        self._go_why: str | None = "waiting for the first report"
        self._ready_sub = self.create_subscription(
            DiagnosticArray, rp.READY, self._on_ready, CONTROL_READER_QOS
        )
        self._run_pub = self.run_pub
        self.run_samples = 0
        self.run_name = ""

    def _on_ready(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.reports[st.name] = rp.parse_report(st)

    def _graph_report(self, name: str) -> Report | None:
        """A listed node that does not report (e.g. the recorder): its contract
        subscriptions from the graph, once they have not changed for 0.5 s (discovery
        may show them one by one)."""
        for n, ns in self.get_node_names_and_namespaces():
            if n == name:
                subs = frozenset(
                    t for t, _ in self.get_subscriber_names_and_types_by_node(n, ns) if t in T.TYPES
                )
                seen = self._graph_seen.get(name)
                now = time.monotonic()
                if seen is None or seen[0] != subs:
                    self._graph_seen[name] = (subs, now)
                    return None
                if subs and now - seen[1] >= 0.5:
                    return Report(True, "", dict.fromkeys(subs, 1), {})
        return None

    def go_check(self) -> str | None:
        """None when the run can start, else what it waits for."""
        reports = dict(self.reports)
        reports[self.get_name()] = self.ready.report()
        for name in self.wait_nodes:
            if name not in reports:
                r = self._graph_report(name)
                if r is None:
                    return f"no ready report from node {name!r}"
                reports[name] = r
        readers: dict[str, int] = {}
        for name, r in reports.items():
            if not r.ready:
                return f"node {name!r}: {r.why}"
            for t in r.subs:
                readers[t] = readers.get(t, 0) + 1
        for name, r in reports.items():
            for t, c in r.pubs.items():
                if c < readers.get(t, 0):
                    return f"node {name!r}: {t} matched {c} of {readers[t]} subscriber(s)"
        return None

    def poll(self, now: float) -> None:
        if self.state is WAITING:
            self._go_why = self.go_check()
            if self._go_why is None:
                self._run_pub.publish(
                    rp.run_message(rp.RUNNING, self.run_samples, self.dt, self.run_name)
                )
                self.get_logger().info(
                    f"run {self.run_name}: {self.run_samples} samples, T_s = {self.dt} ns"
                )
                self.begin(self.run_samples)
                return
        super().poll(now)

    def wait_reason(self, r: Report) -> str:
        return self._go_why or r.why

    def abort(self, why: str, log: bool = True) -> None:
        self.fail(why, log)  # on_done publishes the abort (by this node, the reason)

    def on_done(self) -> None:
        if self.state is DONE and self.t_end is not None and self.t_go is not None:
            wall = self.t_end - self.t_go
            rate = self.run_samples / wall if wall > 0 else float("inf")
            self.get_logger().info(
                f"run {self.run_name} ended: {self.run_samples} samples in "
                f"{wall:.3f} s wall ({rate:.0f} steps/s)"
            )
            self._run_pub.publish(
                rp.run_message(rp.ENDED, self.run_samples, self.dt, self.run_name)
            )
        else:
            self._run_pub.publish(
                rp.run_message(
                    rp.ABORTED,
                    self.run_samples,
                    self.dt,
                    self.run_name,
                    f"{self.get_name()}: {self.error or ''}",
                    by=self.get_name(),
                )
            )

"""What every drive node shares: parameters, sample matching by stamp, start and end of a run.

**Parameters.** :func:`declare_drive_params` declares every name of
:data:`imdrive_ros.core.params.SPECS` with a ``ParameterDescriptor`` (description, the rule
as ``additional_constraints``, ``FloatingPointRange`` / ``IntegerRange`` from the bounds;
an open bound ``> lo`` becomes ``nextafter(lo)``), defaults from ``config/seed_motor.yaml``,
and builds the validated :class:`~imdrive_ros.core.params.Params`. So
``--ros-args --params-file config/X.yaml`` works and a bad value stops the node at start
with ``name = value: must be <rule>`` (exit code 2).

**Lock-step** (interfaces.md, Time). A node processes samples k = first, first + 1, ...
Each input :class:`Port` buffers messages by ``k = stamp_ns // T_s_ns - offset`` (integer
ns; ``offset`` = 1 for an input that is stamped one sample ahead, e.g. the inverter's
command v*_{k+1}); sample k is stepped when every port holds k, never by arrival order.
A value that is not finite or beyond the sanity range (``lockstep.limit_factor`` times the
nominal current, DC-link voltage, rated speed and torque, flux) is rejected, counted
(``port.rejected``), logged once per burst, and replaced by the last valid value of that
port (never propagated). Late, duplicate and off-grid stamps are dropped and counted
(``port.dropped``). If sample k does not complete within ``lockstep.timeout`` seconds the
node stops with an error naming the missing topic(s) and the sample.

**Start of a run.** Every node reports on ``/drive/ready`` (transient local) how many
publishers each of its subscriptions and how many subscribers each of its publishers have
matched. The run owner (the scenario node, :class:`RunOwner`) waits for the reports of
``lockstep.nodes`` (a listed node that does not report, e.g. the recorder, counts once its
subscriptions show in the graph), until every subscription has a publisher and every
publisher has matched every reported reader of its topic; then it publishes ``/drive/run``
(transient local: state ``running``, the number of samples, T_s in ns) and every node
makes its sample-0 publications (zero command, v_0, the scenario's inputs, i_0). Each node
knows the last sample from that message, stops publishing there and ends by itself; the
owner publishes ``ended`` (or ``aborted`` with the reason) when it is done.
"""

from __future__ import annotations

import functools
import math
import os
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .. import topics as T
from ..core.errors import ParameterError
from ..core.params import SPECS, Params, Spec, check_value, read_params_file
from ..wire import (
    cdr_joint_state,
    cdr_joint_velocity,
    uncdr_joint_state,
    uncdr_vector3_stamped,
    uncdr_wrench_stamped,
)

READY = "/drive/ready"  # diagnostic_msgs/DiagnosticArray, one status per node (its matching)
RUN = "/drive/run"  # diagnostic_msgs/DiagnosticArray from the run owner (running/ended/aborted)
DRIVE_NODES = ("plant", "inverter", "controller", "estimator")
WAITING, RUNNING, DONE, FAILED = "waiting", "running", "done", "failed"

MSG_CLASSES = {
    T.VECTOR3_STAMPED: Vector3Stamped,
    T.JOINT_STATE: JointState,
    T.WRENCH_STAMPED: WrenchStamped,
    T.DIAGNOSTIC_ARRAY: DiagnosticArray,
    T.CLOCK_TYPE: Clock,
}


def lockstep_qos(depth: int = 0) -> QoSProfile:
    """Contract topics: reliable, volatile; depth 0 = KEEP_ALL (a slow reader such as the
    recorder makes the writer wait instead of losing samples), else KEEP_LAST(depth)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if depth == 0 else HistoryPolicy.KEEP_LAST,
        depth=max(depth, 1),
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def _control_qos(depth: int) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


CONTROL_WRITER_QOS = _control_qos(1)  # a late joiner gets the last report / run state
CONTROL_READER_QOS = _control_qos(100)

# ----------------------------------------------------------------------------- parameters
_BIG = sys.float_info.max
_I64 = 2**63 - 1


def descriptor(spec: Spec) -> ParameterDescriptor:
    """ROS parameter descriptor of a rule: description, rule text and the range."""
    d = ParameterDescriptor(description=spec.description, additional_constraints=spec.rule())
    if spec.lo is None and spec.hi is None or spec.kind not in (int, float):
        return d
    if spec.kind is float:
        lo = -_BIG if spec.lo is None else float(spec.lo)
        hi = _BIG if spec.hi is None else float(spec.hi)
        lo = math.nextafter(lo, math.inf) if spec.lo_open else lo
        hi = math.nextafter(hi, -math.inf) if spec.hi_open else hi
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    else:
        lo = -_I64 if spec.lo is None else int(spec.lo) + int(spec.lo_open)
        hi = _I64 if spec.hi is None else int(spec.hi) - int(spec.hi_open)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


def check_spec(name: str, spec: Spec, value):
    """Validate a node-local parameter like :func:`check_value` does for SPECS names."""
    if name in SPECS:
        return check_value(name, value)
    if spec.kind is list:
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{name} = {value!r}: must be a list")
        return list(value)
    bad = ParameterError(f"{name} = {value!r}: must be {spec.rule()}")
    if spec.kind in (str, bool):
        if not isinstance(value, spec.kind) or (spec.choices and value not in spec.choices):
            raise bad
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise bad
    if spec.kind is int and isinstance(value, float):
        raise bad
    lo, hi = spec.lo, spec.hi
    if lo is not None and (value <= lo if spec.lo_open else value < lo):
        raise bad
    if hi is not None and (value >= hi if spec.hi_open else value > hi):
        raise bad
    return value


def _declare(node: Node, name: str, default, spec: Spec):
    """Declare one parameter; a refused override becomes ``ParameterError(name = value: rule)``."""
    try:
        return node.declare_parameter(name, default, descriptor(spec)).value
    except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
        over = getattr(node, "_parameter_overrides", {}).get(name)
        value = over.value if over is not None else default
        check_spec(name, spec, value)  # raises the rule's message when it applies
        kind = spec.kind.__name__
        hint = " (write floats with a dot, e.g. 320.0)" if spec.kind is float else ""
        raise ParameterError(
            f"{name} = {value!r}: refused, must be {spec.rule()} (type {kind}{hint}; {exc})"
        ) from None


def declare_drive_params(node: Node) -> Params:
    """Declare every SPECS parameter (defaults: config/seed_motor.yaml) and build Params."""
    from ..core.scenario import default_config_dir

    defaults = read_params_file(default_config_dir() / "seed_motor.yaml")
    flat = {}
    for name, spec in SPECS.items():
        if name not in defaults:  # no default: only a params file can set it
            over = getattr(node, "_parameter_overrides", {}).get(name)
            if over is None:
                continue
            defaults[name] = over.value
        flat[name] = _declare(node, name, check_value(name, defaults[name]), spec)
    return Params.from_flat(flat)


@dataclass(frozen=True)
class Limits:
    """Sanity ranges of incoming values: |x| <= these (beyond: rejected as out of range)."""

    current: float
    voltage: float
    speed: float
    torque: float
    flux: float

    @classmethod
    def of(cls, p: Params, factor: float) -> "Limits":
        return cls(
            factor * p.controller.I_max,
            factor * p.inverter.V_dc,
            factor * p.motor.w_m_rated,
            factor * p.motor.T_rated,
            factor * p.controller.psi_s_nom,
        )


# ------------------------------------------------------------------------ decoding inputs
def _xyz(b):
    t, x, y, z = uncdr_vector3_stamped(b)
    return t, (x, y, z)


def _xy(b):
    t, x, y, _ = uncdr_vector3_stamped(b)
    return t, (x, y)


def _fixed_velocity(ref: bytes, values_from_end: int, velocity_from_end: int):
    """Fast path for the JointState layout our nodes write (frame "", one joint "rotor"):
    header strings and counts equal those of ``ref``, the velocity at a fixed offset;
    anything else is parsed in full."""
    size = len(ref)
    fixed_end, at = size - values_from_end, size - velocity_from_end
    prefix = ref[12:fixed_end]
    stamp, dbl = struct.Struct("<iI").unpack_from, struct.Struct("<d").unpack_from

    def decode(b):
        if len(b) == size and b[1] == 1 and b[12:fixed_end] == prefix:
            sec, nsec = stamp(b, 4)
            return sec * 1_000_000_000 + nsec, dbl(b, at)
        t, _, v, _ = uncdr_joint_state(b)
        return t, (v,)

    return decode


# position, velocity, effort: [pos][count+pad][vel][count+pad][eff] = 40 bytes, velocity
# 24 before the end; the speed reference: [vel][effort count 0] = 12 bytes.
_velocity = _fixed_velocity(cdr_joint_state(0, "rotor", 0.0, 0.0, 0.0), 40, 24)
_velocity_only = _fixed_velocity(cdr_joint_velocity(0, "rotor", 0.0), 12, 12)


def _any_velocity(b):
    return (_velocity if len(b) > 60 else _velocity_only)(b)


def _torque_z(b):
    t, tz = uncdr_wrench_stamped(b)
    return t, (tz,)


DECODERS = {"xyz": _xyz, "xy": _xy, "velocity": _any_velocity, "torque_z": _torque_z}
_KIND_TYPES = {
    "xyz": T.VECTOR3_STAMPED,
    "xy": T.VECTOR3_STAMPED,
    "velocity": T.JOINT_STATE,
    "torque_z": T.WRENCH_STAMPED,
}


@dataclass(eq=False)
class Port:
    """One lock-step input: messages buffered by sample index, with its fault counters."""

    topic: str
    decode: object
    limit: float
    offset: int = 0
    buf: dict = field(default_factory=dict)  # k -> values tuple
    bad: set = field(default_factory=set)  # k whose value was rejected (held)
    hold: tuple = ()  # value of the latest valid sample ...
    hold_k: int = -(2**62)  # ... and its index
    rejected: int = 0  # non-finite / out-of-range values
    dropped: int = 0  # late, duplicate, off-grid, undecodable
    held_run: int = 0  # consecutive stepped samples that were held
    burst: int = 0  # current burst of rejected messages
    sub: object = None

    def prefill(self, k: int, values: tuple) -> None:
        """Provide sample k without a message (e.g. the inverter's i_{-1} = 0)."""
        self.buf[k] = values


# ---------------------------------------------------------------------------- readiness
@dataclass
class Report:
    ready: bool
    why: str
    subs: dict
    pubs: dict


def _report_msg(name: str, r: Report) -> DiagnosticArray:
    values = [KeyValue(key="sub:" + t, value=str(c)) for t, c in r.subs.items()]
    values += [KeyValue(key="pub:" + t, value=str(c)) for t, c in r.pubs.items()]
    st = DiagnosticStatus(
        level=DiagnosticStatus.OK if r.ready else DiagnosticStatus.WARN,
        name=name,
        message=r.why or "ready",
        values=values,
    )
    return DiagnosticArray(status=[st])


def _parse_report(st: DiagnosticStatus) -> Report:
    subs, pubs = {}, {}
    for kv in st.values:
        kind, _, topic = kv.key.partition(":")
        (subs if kind == "sub" else pubs)[topic] = int(kv.value)
    return Report(st.level == DiagnosticStatus.OK, "" if st.level == 0 else st.message, subs, pubs)


class ReadyReporter:
    """Publishes a node's matching state on /drive/ready whenever it changes.

    Any node that must be waited for (a recorder, a test collector) can use it: give the
    subscriptions and publishers as ``{topic: handle}``; call :meth:`poll` while waiting.
    """

    def __init__(self, node: Node, subs: dict, pubs: dict):
        self.node, self.subs, self.pubs = node, subs, pubs
        self._pub = node.create_publisher(DiagnosticArray, READY, CONTROL_WRITER_QOS)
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
            self._pub.publish(_report_msg(self.node.get_name(), r))
        return r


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
    level = {"running": 0, "ended": 0}.get(state, 2)
    msg.status = [
        DiagnosticStatus(
            level=level,
            name="run",
            message=f"{state}: {reason}" if reason else state,
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
    ]
    return msg


# ------------------------------------------------------------------------------- the node
class DriveNode(Node):
    """Base of the drive nodes: parameters, ports, the lock-step state machine.

    A subclass creates its block, calls :meth:`input` / :meth:`output`, and implements
    ``on_start()`` (sample-0 publications), ``step(k, *values)`` (one per input port, in
    the order of the ``input`` calls) and, if needed, ``last_sample(n)``.
    """

    NAME = "drive"
    FIRST = 0  # first sample index stepped

    def __init__(self, name: str | None = None, *, context=None, parameter_overrides=None):
        super().__init__(
            name or self.NAME, context=context, parameter_overrides=parameter_overrides
        )
        self._specs: dict[str, Spec] = {}
        self._running_params = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.params = declare_drive_params(self)
        self.timeout = self.node_param(
            "lockstep.timeout",
            5.0,
            "input timeout: a sample "
            "that does not complete within this time stops the "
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
            "sanity range of incoming "
            "values, multiple of I_max, V_dc, rated speed and torque, "
            "psi_s_nom",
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
            "history of the contract topics: 0 = "
            "keep all (reliable, a slow reader slows the writer), > 0 = "
            "keep last",
            lo=0,
        )
        self.limits = Limits.of(self.params, factor)
        self.qos = lockstep_qos(depth)
        self.dt = self.params.drive.T_s_ns
        self.state = WAITING
        self.error: str | None = None
        self.faulted = False  # failed on a drive fault (exit code 3), see fault()
        self._control_pubs: list = []
        self.ports: list[Port] = []
        self._pubs: dict[str, object] = {}
        self.k = self.FIRST
        self.last: int | None = None
        self.n: int | None = None
        self._t0 = self._t_seen = time.monotonic()
        self._k_seen = self.k
        self.t_go = self.t_end = None
        self.wake = None  # a Future the spin loop waits on: completed on done / failed
        self.ready = ReadyReporter(self, {}, self._pubs)
        self._run_sub = self.create_subscription(
            DiagnosticArray, RUN, self._on_run, CONTROL_READER_QOS
        )

    # ---------------------------------------------------------------- parameters
    def node_param(self, name: str, default, description: str, **rule):
        """Declare a node parameter (not part of Params) with a descriptor; return its value."""
        kind = list if isinstance(default, (list, tuple)) else type(default)
        spec = Spec(kind, description, **rule)
        self._specs[name] = spec
        return check_spec(name, spec, _declare(self, name, default, spec))

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            spec = SPECS.get(p.name) or self._specs.get(p.name)
            if spec is None:
                continue
            try:
                check_spec(p.name, spec, p.value)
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
        port = Port(topic, DECODERS[kind], limit, offset)
        port.hold = (0.0,) * {"xyz": 3, "xy": 2}.get(kind, 1)
        msgtype = T.TYPES.get(topic) or _KIND_TYPES[kind]  # contract type, else by kind
        port.sub = self.create_subscription(
            MSG_CLASSES[msgtype], topic, functools.partial(self._on_msg, port), self.qos, raw=True
        )
        self.ports.append(port)
        self.ready.subs[topic] = port.sub
        return port

    def output(self, topic: str):
        """A publisher of a contract topic; returns a function that publishes CDR bytes
        (the rcl handle's ``publish_raw``: half the cost of ``Publisher.publish``)."""
        pub = self.create_publisher(MSG_CLASSES[T.TYPES[topic]], topic, self.qos)
        self._pubs[topic] = pub
        return getattr(pub.handle, "publish_raw", None) or pub.publish

    # ---------------------------------------------------------------- subclass hooks
    def last_sample(self, n: int) -> int:
        """Index of the last sample this node steps (n samples in the run)."""
        return n - 1

    def on_start(self) -> None:
        pass

    def on_done(self) -> None:
        pass

    def step(self, k: int, *values) -> None:
        raise NotImplementedError

    # ---------------------------------------------------------------- lock-step
    def _on_msg(self, port: Port, raw) -> None:
        if self.state is not RUNNING and self.state is not WAITING:
            return
        try:
            t, vals = port.decode(raw)
        except Exception as exc:  # noqa: BLE001 - a malformed message is dropped, not fatal
            self._drop(port, f"undecodable message ({exc})")
            return
        k, r = divmod(t, self.dt)
        k -= port.offset
        if r or k < self.k or k in port.buf:
            self._drop(
                port,
                f"stamp {t} ns is off the T_s grid"
                if r
                else f"late or duplicate message for sample {k} (now at {self.k})",
            )
            return
        lim = port.limit
        for v in vals:
            if not abs(v) <= lim:  # NaN fails this too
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
        port.buf[k] = vals
        if k == self.k and self.state is RUNNING:
            self._advance()

    def _reject(self, port: Port, k: int, vals) -> None:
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
        ports = self.ports
        while self.state is RUNNING:
            k = self.k
            if k > self.last:
                self._finish()
                return
            for p in ports:
                if k not in p.buf:
                    return
            vals = []
            for p in ports:
                vals.append(p.buf.pop(k))
                if p.bad and k in p.bad:
                    p.bad.discard(k)
                    p.held_run += 1
                else:
                    p.held_run = 0
            try:
                self.step(k, *vals)
            except Exception as exc:  # noqa: BLE001 - any failure of the block ends the run
                hint = ""
                if "cannot publish" in str(exc):
                    hint = (
                        " (a subscriber stopped acknowledging, e.g. a killed recorder: "
                        "lockstep.depth = 0 keeps every sample until all readers have it; "
                        "lockstep.depth > 0 lets a slow reader lose samples instead)"
                    )
                self.fail(
                    f"sample {k} (t = {k * self.dt * 1e-9:.4f} s): "
                    f"{type(exc).__name__}: {exc}{hint}"
                )
                return
            self.k = k + 1

    def _on_run(self, msg: DiagnosticArray) -> None:
        if not msg.status:
            return
        v = {kv.key: kv.value for kv in msg.status[0].values}
        state = v.get("state")
        if state == "running" and self.state is WAITING:
            if int(v.get("T_s_ns", -1)) != self.dt:
                self.fail(
                    f"drive.T_s differs: the run has T_s = {v.get('T_s_ns')} ns, this "
                    f"node {self.dt} ns (give every node the same params files)"
                )
                return
            self.begin(int(v["samples"]))
        elif state == "aborted" and self.state in (WAITING, RUNNING):
            by = v.get("by", "scenario")
            if by == self.get_name():
                return
            self.fail(
                f"run aborted by node {by} ({v.get('reason', '')}); this node "
                f"was {self.waiting_for()}"
            )

    def begin(self, n: int) -> None:
        """The run starts: n samples. Publish sample 0, then step what is complete."""
        self.n = n
        self.last = self.last_sample(n)
        self.state = RUNNING
        self.t_go = time.monotonic()
        self._k_seen, self._t_seen = self.k, self.t_go
        try:
            self.on_start()
        except Exception as exc:  # noqa: BLE001
            self.fail(f"start: {type(exc).__name__}: {exc}")
            return
        self._advance()

    def _finish(self) -> None:
        self.state = DONE
        self.t_end = time.monotonic()
        self.on_done()
        self._wake()

    def _wake(self) -> None:
        if self.wake is not None and not self.wake.done():
            self.wake.set_result(self.state)

    def control_publisher(self):
        """A publisher of /drive/run (transient local), flushed when the process ends."""
        pub = self.create_publisher(DiagnosticArray, RUN, CONTROL_WRITER_QOS)
        self._control_pubs.append(pub)
        return pub

    def fault(self, why: str) -> None:
        """A drive fault (e.g. the inverter's over-current trip): abort the run for every
        node on /drive/run (state ``aborted``, ``by`` this node), then fail with ``why``."""
        if self.state in (DONE, FAILED):
            return
        if not self._control_pubs:
            self.control_publisher()
        self._control_pubs[0].publish(
            run_message(
                "aborted", self.n or 0, self.dt, "", f"{self.get_name()}: {why}", by=self.get_name()
            )
        )
        self.faulted = True
        self.fail(why)

    def flush_control(self, timeout: float = 1.0) -> None:
        """Wait (bounded) until every reader has the /drive/run messages of this node, so
        an abort reaches the others before this process exits."""
        from rclpy.duration import Duration

        for pub in self._control_pubs:
            pub.wait_for_all_acked(Duration(seconds=timeout))

    def fail(self, why: str) -> None:
        if self.state in (DONE, FAILED):
            return
        self.state = FAILED
        self.error = why
        self.get_logger().error(why)
        self.on_done()
        self._wake()

    def poll(self, now: float) -> None:
        """Housekeeping from the spin loop: readiness while waiting, the input timeout."""
        self._running_params = True  # construction is over: parameters are fixed
        if self.state is WAITING:
            r = self.ready.poll()
            if now - self._t0 > self.start_timeout:
                self.fail(
                    f"the run did not start within lockstep.start_timeout = "
                    f"{self.start_timeout} s: {self.wait_reason(r)}"
                )
        elif self.state is RUNNING:
            if self.k != self._k_seen:
                self._k_seen, self._t_seen = self.k, now
            elif now - self._t_seen > self.timeout:
                self.fail(
                    f"{self.waiting_for()}: nothing within lockstep.timeout = {self.timeout} s"
                )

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
        from rclpy.duration import Duration

        for pub in self._pubs.values():
            pub.wait_for_all_acked(Duration(seconds=timeout))

    @property
    def rejected(self) -> dict[str, int]:
        return {p.topic: p.rejected for p in self.ports}


class RunOwner(DriveNode):
    """The node that starts the run (when every node is matched) and ends it."""

    def __init__(self, name=None, **kw):
        super().__init__(name, **kw)
        self.wait_nodes = self.node_param(
            "lockstep.nodes",
            list(DRIVE_NODES),
            "nodes the run waits for before it starts (besides this one)",
        )
        self.reports: dict[str, Report] = {}
        self._graph_seen: dict[str, tuple] = {}
        self._go_why = "waiting for the first report"
        self._ready_sub = self.create_subscription(
            DiagnosticArray, READY, self._on_ready, CONTROL_READER_QOS
        )
        self._run_pub = self.control_publisher()
        self.run_samples = 0
        self.run_name = ""

    def _on_ready(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.reports[st.name] = _parse_report(st)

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
                    run_message("running", self.run_samples, self.dt, self.run_name)
                )
                self.get_logger().info(
                    f"run {self.run_name}: {self.run_samples} samples, T_s = {self.dt} ns"
                )
                self.begin(self.run_samples)
                return
        super().poll(now)

    def wait_reason(self, r: Report) -> str:
        return self._go_why or r.why

    def on_done(self) -> None:
        if self.state is DONE:
            wall = self.t_end - self.t_go
            rate = self.run_samples / wall if wall > 0 else float("inf")
            self.get_logger().info(
                f"run {self.run_name} ended: {self.run_samples} samples in "
                f"{wall:.3f} s wall ({rate:.0f} steps/s)"
            )
            self._run_pub.publish(run_message("ended", self.run_samples, self.dt, self.run_name))
        else:
            self._run_pub.publish(
                run_message("aborted", self.run_samples, self.dt, self.run_name, self.error or "")
            )


def load_scenario_param(node: DriveNode):
    """Declare ``scenario`` (id of config/scenarios or a file) and load it."""
    from ..core.scenario import load_scenario

    name = node.node_param(
        "scenario", "", "scenario id of config/scenarios (S1, S5a, ...) or a scenario file path"
    )
    if not name:
        raise ParameterError(
            "scenario = '': required, a scenario id (S1) or a file path "
            "(--ros-args -p scenario:=S1)"
        )
    p = node.params
    return load_scenario(name, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)


# ------------------------------------------------------------------------------ spinning
def make_executor(kind: str = "events", context=None):
    """``events``: rclpy's EventsExecutor (driven by spin_once; its spin() runs nothing
    here); ``single``: SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor = {kind!r}: must be events or single")


def spin_nodes(nodes, executor, wall_limit: float | None = None, extra=()) -> int:
    """Spin until every node is done (0) or one failed (1); ``wall_limit`` s bounds it.

    ``extra`` nodes (a test collector, a recorder) are spun too but not waited for.
    Ctrl-C / SIGTERM (rclpy's handlers shut the context down) returns 130.
    """
    from rclpy.executors import ExternalShutdownException
    from rclpy.task import Future

    for n in (*nodes, *extra):
        executor.add_node(n)
    deadline = math.inf if wall_limit is None else time.monotonic() + wall_limit
    ctx = nodes[0].context
    wake = t_failed = None
    try:
        while ctx.ok():
            if wake is None or wake.done():
                wake = Future()
                for n in nodes:
                    n.wake = wake
            # Many callbacks per call (the EventsExecutor's C++ loop), back every 5 ms to poll.
            executor.spin_until_future_complete(wake, timeout_sec=0.005)
            now = time.monotonic()
            for n in (*nodes, *extra):
                if hasattr(n, "poll"):
                    n.poll(now)
            failed = [n.get_name() for n in nodes if n.state is FAILED]
            if failed and t_failed is None:  # the others get their own timeout to tell
                t_failed = now  # what they miss, then they are stopped
            if failed and (
                now - t_failed > max(n.timeout for n in nodes) + 1.0
                or all(n.state in (DONE, FAILED) for n in nodes)
            ):
                for n in nodes:
                    n.fail(f"stopped because node {failed[0]} failed")
                return 1
            if all(n.state is DONE for n in nodes):
                for n in nodes:
                    n.flush()
                return 0
            if now > deadline:
                for n in nodes:
                    n.fail(f"wall-time limit of {wall_limit} s reached at sample {n.k}")
                return 1
        return 130
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130


DDS_PROFILE = Path(__file__).with_name("fastdds.xml")


def use_dds_profile(env=None) -> None:
    """Use the project's Fast DDS profile (50 ms writer heartbeat instead of 3 s, so the
    final acknowledgements, and with them the end of a run, come quickly) unless the user
    gave one. Must run before the first ``rclpy.init`` of the process."""
    env = os.environ if env is None else env
    if DDS_PROFILE.is_file() and not env.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)


def node_main(classes, argv=None) -> int:
    """Console-script body: ``<node> [--executor events|single] --ros-args ...``.

    Exit codes: 0 the run ended, or the node was stopped by SIGINT / SIGTERM (as ROS 2
    nodes under ``ros2 launch`` do; it says so on stderr), 1 it failed (timeout, abort,
    block error), 2 bad parameters, 3 a drive fault of a node of this process (e.g. the
    inverter's over-current trip; it aborted the run for the others).
    """
    import argparse

    from rclpy.utilities import remove_ros_args

    argv = sys.argv if argv is None else argv
    names = "+".join(c.NAME for c in classes)
    ap = argparse.ArgumentParser(prog=names, description="imdrive lock-step node(s)")
    ap.add_argument("--executor", choices=("events", "single"), default="events")
    ap.add_argument("--wall-limit", type=float, default=None, help="stop after this many s")
    opts = ap.parse_args(remove_ros_args(args=argv)[1:])
    use_dds_profile()
    try:
        rclpy.init(args=argv)
    except Exception as exc:  # noqa: BLE001 - e.g. an unreadable params file
        print(f"{names}: {exc}", file=sys.stderr)
        return 2
    nodes = []
    try:
        try:
            for cls in classes:
                nodes.append(cls())
        except Exception as exc:  # noqa: BLE001 - bad parameters, scenario, ...
            print(f"{names}: {exc}", file=sys.stderr)
            return 2
        code = spin_nodes(nodes, make_executor(opts.executor), opts.wall_limit)
        for n in nodes:
            if n.state is FAILED:
                print(f"{n.get_name()}: {n.error}", file=sys.stderr)
        if code == 1:  # an abort must reach the others before we exit
            for n in nodes:
                n.flush_control()
        if code == 1 and any(n.faulted for n in nodes):
            return 3
        if code == 130:
            print(f"{names}: interrupted; stopped", file=sys.stderr)
            return 0
        return code
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()

"""The contract topics as a node sees them: QoS, message classes, lock-step input ports.

A :class:`Port` is one input of a drive node: its topic, how its CDR payload is read
(:data:`KINDS`, the codec in :mod:`imdrive_ros.wire`), the sanity limit of its values, the
sample offset of its stamps, and the buffer and fault counters the lock-step of
:class:`~imdrive_ros.nodes.base.DriveNode` fills (docs/design.md §7.1):
``k = stamp_ns // T_s_ns - offset``. :class:`Limits` are those sanity ranges, a multiple
(``lockstep.limit_factor``) of the drive's nominal values.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from .. import topics as T
from ..core.params import Params
from ..wire import NS, uncdr_joint_velocity, uncdr_vector3_stamped, uncdr_wrench_stamped

Values = tuple[float, ...]  # what one lock-step input decodes from a message:
Abc = tuple[float, float, float]  # of an "xyz" port (phase quantities a, b, c)
AlphaBeta = tuple[float, float]  # of an "xy" port (a space vector)
One = tuple[float]  # of a "velocity" or "torque_z" port
Decode = Callable[[bytes], tuple[int, Values]]  # CDR -> (t_ns, values)

MSG_CLASSES = {
    T.VECTOR3_STAMPED: Vector3Stamped,
    T.JOINT_STATE: JointState,
    T.WRENCH_STAMPED: WrenchStamped,
    T.DIAGNOSTIC_ARRAY: DiagnosticArray,
    T.CLOCK_TYPE: Clock,
    T.FLOAT64: Float64,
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


def raw_publisher(pub: Publisher) -> Callable[[bytes], None]:
    """The function that publishes CDR bytes on ``pub``: the rcl handle's ``publish_raw``.

    ``Publisher.publish(bytes)`` is the public way and calls the same ``publish_raw`` after
    taking the handle and two type checks. Measured here (one run, alternating, shared
    machine): 2.00 against 0.92 us per message with no reader, 14.6 against 8.7 us (median)
    with one reader process; in the one-process network (5 nodes, ~17 messages a sample)
    254 against 223 us CPU per sample (median of the 5 quietest of 10 runs each), best
    3990 against 4590 steps/s. That 13 % is kept; ``publish`` where the handle lacks it."""
    return getattr(pub.handle, "publish_raw", None) or pub.publish


class _Plain:
    """An rclpy enum member as the EventsExecutor reads it: a plain ``value``."""

    def __init__(self, value: int):
        self.value = value


class LockstepSubscription(Subscription):
    """A lock-step input's subscription, read cheaply by the executor.

    rclpy's EventsExecutor (C++) reads ``handle``, ``callback``, ``_callback_type.value``
    and ``CallbackType.MessageOnly.value`` of the subscription on every message it
    delivers; in rclpy the first two are Python properties and the last two Python enum
    descriptors. Here they are plain attributes (:meth:`of`: the class of a made
    subscription is switched to this one, its handle and callback copied). Measured
    (``bench_network.py``'s :func:`delivery_cost` way, 9 alternating runs, load 16.5):
    3.66 -> 3.26 us CPU a delivered message (min; median 3.77 -> 3.47), 11 a sample in
    the one-process network. The message-only callback type is a plain value, not rclpy's
    enum member, so the Python executors (``single``) take the callback as one that
    wants the message info too: the callback must accept ``(msg, info=None)``."""

    class CallbackType:  # the executor compares the two values
        MessageOnly = _Plain(Subscription.CallbackType.MessageOnly.value)

    handle = callback = None  # shadow rclpy's properties: the instance's values are read

    @classmethod
    def of(cls, sub: Subscription) -> Subscription:
        """Make ``sub`` (a message-only subscription) one of these; returns it."""
        handle, callback = sub.handle, sub.callback
        sub.__class__ = cls
        # this class shadows rclpy's read-only properties and its enum with plain values
        # (the point of it, above), which rclpy's declared types do not allow
        sub.handle, sub.callback = handle, callback  # type: ignore[misc]
        sub._callback_type = cls.CallbackType.MessageOnly  # type: ignore[assignment]
        return sub


@dataclass(frozen=True)
class Limits:
    """Sanity ranges of incoming values: |x| <= these (beyond: rejected as out of range)."""

    current: float
    voltage: float
    speed: float
    torque: float
    flux: float

    @classmethod
    def of(cls, p: Params, factor: float) -> Limits:
        return cls(
            factor * p.controller.I_max,
            factor * p.inverter.V_dc,
            factor * p.motor.w_m_rated,
            factor * p.motor.T_rated,
            factor * p.controller.psi_s_nom,
        )


_V3_HEAD = struct.Struct("<xBxxiII")  # CDR_LE flag (1), stamp sec, nanosec, frame_id length
_V3 = struct.Struct("<3d")


def _xyz(b: bytes) -> tuple[int, Values]:
    """Vector3Stamped CDR -> (t_ns, (x, y, z)): what :func:`~imdrive_ros.wire.uncdr_vector3_stamped`
    reads (tested), in one header unpack (the lock-step hot path: measured here 1.7 -> 0.4 us, best of 9
    on a loaded machine)."""
    le, sec, nsec, n = _V3_HEAD.unpack_from(b, 0)
    if le != 1:
        uncdr_vector3_stamped(b)  # raises the wire's error (not CDR_LE)
    off = 16 + n
    return sec * NS + nsec, _V3.unpack_from(b, off + (-(off - 4) % 8))


def _xy(b: bytes) -> tuple[int, Values]:
    t, v = _xyz(b)
    return t, v[:2]


def _velocity(b: bytes) -> tuple[int, Values]:
    t, v = uncdr_joint_velocity(b)
    return t, (v,)


def _torque_z(b: bytes) -> tuple[int, Values]:
    t, tz = uncdr_wrench_stamped(b)
    return t, (tz,)


@dataclass(frozen=True)
class Kind:
    """What an input reads from its messages: ``decode(cdr) -> (t_ns, values)``, the
    message type (for a topic outside the contract) and the number of values."""

    decode: Decode
    msgtype: str
    width: int


KINDS = {
    "xyz": Kind(_xyz, T.VECTOR3_STAMPED, 3),  # phase quantities a, b, c
    "xy": Kind(_xy, T.VECTOR3_STAMPED, 2),  # a space vector alpha, beta
    "velocity": Kind(_velocity, T.JOINT_STATE, 1),  # the rotor joint's velocity
    "torque_z": Kind(_torque_z, T.WRENCH_STAMPED, 1),  # a torque about the rotor axis
}


@dataclass(eq=False)
class Port:
    """One lock-step input: messages buffered by sample index, with its fault counters."""

    topic: str
    decode: Decode
    limit: float
    offset: int = 0
    buf: dict[int, Values] = field(default_factory=dict)  # k -> values tuple
    bad: set[int] = field(default_factory=set)  # k whose value was rejected (held)
    hold: Values = ()  # value of the latest valid sample ...
    hold_k: int = -(2**62)  # ... and its index
    rejected: int = 0  # non-finite / out-of-range values
    dropped: int = 0  # late, duplicate, off-grid, undecodable
    held_run: int = 0  # consecutive stepped samples that were held
    burst: int = 0  # current burst of rejected messages
    sub: Subscription | None = None

    @classmethod
    def of(cls, topic: str, kind: str, limit: float, offset: int = 0) -> Port:
        """A port reading ``kind`` (:data:`KINDS`), holding zeros until a valid value."""
        k = KINDS[kind]
        return cls(topic, k.decode, limit, offset, hold=(0.0,) * k.width)

    def prefill(self, k: int, values: Values) -> None:
        """Provide sample k without a message (e.g. the inverter's i_{-1} = 0)."""
        self.buf[k] = values

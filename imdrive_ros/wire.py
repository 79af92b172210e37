"""The wire format of the contract messages (docs/design.md §7): CDR packing and unpacking,
stamps, frame and joint names. One module for everything that puts a contract message
on the wire or reads one: the nodes, the recorder, the player and the bag writer/reader.

Why hand packing: ``typestore.serialize_cdr`` was measured at 7.6 µs per Vector3Stamped
(2.3 µs for the call alone and 4.4 µs with building the message objects on a later
machine), and one simulated run writes ~300 k messages (several topics at every 100 µs
sample), so the serializer would dominate the run. The types on the hot path have a
fixed layout once their strings are known, so each is one ``struct.Struct.pack`` call
(~0.4 µs) with the constant strings precomputed per frame_id (and joint name).

CDR layout (XCDR1, little endian, what ROS 2 Jazzy writes and the typestore produces):

* 4-byte encapsulation header ``00 01 00 00`` (CDR_LE). Alignment below is relative to
  the byte after it (offset 0).
* primitives are aligned to their own size (uint32 to 4, float64 to 8) with zero padding;
* a string is a uint32 length that counts the terminating NUL, the UTF-8 bytes, the NUL;
* a sequence is a uint32 element count, then the elements; the padding before the first
  element is only there if the sequence is non-empty.

So ``std_msgs/Header`` is ``int32 sec @0, uint32 nanosec @4, string frame_id @8``, and:

* ``Vector3Stamped``: header, pad to 8, ``float64 x, y, z``;
* ``WrenchStamped``: header, pad to 8, ``float64 force.xyz, torque.xyz``;
* ``JointState``: header, ``string[] name``, ``float64[] position, velocity, effort``
  (one joint: count 1, pad to 8, value; the count+pad between values is always 8 bytes);
* ``rosgraph_msgs/Clock``: ``int32 sec, uint32 nanosec``.

Stamps are integer nanoseconds: ``sec = t_ns // 10**9``, ``nanosec = t_ns % 10**9``.
The unpackers parse string and sequence lengths, so they read bags from other writers.

:class:`FixedLayout` describes the same layouts for arrays of messages (a template and
the offsets of the stamp and the values, derived from the packers): the bag writer packs
a whole run with numpy through it, and the bag reader's fast path proves a payload has
the layout (size and every constant byte) before it reads the values at their offsets.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from . import topics as T
from .core.observers.base import is_lost_track

JOINT = (
    "rotor"  # the one joint of /motor/joint_state, /estimator/joint_state, /drive/speed_reference
)
LOAD_FRAME = "rotor"  # frame_id of /drive/load_torque: the torque acts about the rotor axis

NS = 1_000_000_000
_ENC = b"\x00\x01\x00\x00"  # CDR little-endian encapsulation header
Buf = bytes | bytearray | memoryview  # a CDR payload (a bag reader hands out memoryviews)
_STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")
_U32 = struct.Struct("<I")
_I32 = struct.Struct("<i")
_D = struct.Struct("<d")
_D3 = struct.Struct("<3d")
_D6 = struct.Struct("<6d")
_NAN = math.nan


@functools.cache
def typestore():
    """The ROS 2 Jazzy typestore of rosbags (built once, ~0.1 s)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


# --------------------------------------------------------------------------- packers
class _Blob:
    """Constant CDR bytes, tracking their offset (after the encapsulation) for alignment."""

    def __init__(self, offset: int):
        self.off, self.buf = offset, bytearray()

    def align(self, n: int) -> _Blob:
        pad = -self.off % n
        self.buf += bytes(pad)
        self.off += pad
        return self

    def u32(self, v: int) -> _Blob:
        self.align(4)
        self.buf += _U32.pack(v)
        self.off += 4
        return self

    def i32(self, v: int) -> _Blob:
        self.align(4)
        self.buf += _I32.pack(v)
        self.off += 4
        return self

    def u8(self, v: int) -> _Blob:
        self.buf += bytes((v,))
        self.off += 1
        return self

    def string(self, s: str) -> _Blob:
        b = s.encode() + b"\0"
        self.u32(len(b))
        self.buf += b
        self.off += len(b)
        return self


@functools.cache
def _header_layout(frame_id: str, n_doubles: int) -> tuple[struct.Struct, bytes]:
    """Header then ``n_doubles`` float64 (Vector3Stamped: 3, WrenchStamped: 6)."""
    blob = bytes(_Blob(8).string(frame_id).align(8).buf)
    return struct.Struct(f"<4siI{len(blob)}s{n_doubles}d"), blob


@functools.cache
def _joint_layout(frame_id: str, name: str) -> tuple[struct.Struct, bytes]:
    """JointState with one joint: [enc, sec, nsec, blob, pos, sep, vel, sep, eff]."""
    blob = bytes(_Blob(8).string(frame_id).u32(1).string(name).u32(1).align(8).buf)
    return struct.Struct(f"<4siI{len(blob)}sd8sd8sd"), blob


_SEP = b"\x01\x00\x00\x00\x00\x00\x00\x00"  # count 1 + pad to 8, between the joint values
_CLOCK = struct.Struct("<4siI")


def cdr_vector3_stamped(t_ns: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    """geometry_msgs/msg/Vector3Stamped."""
    s, blob = _header_layout(frame_id, 3)
    sec, nsec = divmod(t_ns, NS)
    return s.pack(_ENC, sec, nsec, blob, x, y, z)


def cdr_wrench_stamped(
    t_ns: int, frame_id: str, fx: float, fy: float, fz: float, tx: float, ty: float, tz: float
) -> bytes:
    """geometry_msgs/msg/WrenchStamped (force xyz, torque xyz)."""
    s, blob = _header_layout(frame_id, 6)
    sec, nsec = divmod(t_ns, NS)
    return s.pack(_ENC, sec, nsec, blob, fx, fy, fz, tx, ty, tz)


def cdr_wrench_torque_z(t_ns: int, frame_id: str, torque_z: float) -> bytes:
    """geometry_msgs/msg/WrenchStamped with only ``wrench.torque.z`` (a load torque)."""
    s, blob = _header_layout(frame_id, 6)
    sec, nsec = divmod(t_ns, NS)
    return s.pack(_ENC, sec, nsec, blob, 0.0, 0.0, 0.0, 0.0, 0.0, torque_z)


def cdr_joint_state(t_ns: int, name: str, position: float, velocity: float, effort: float) -> bytes:
    """sensor_msgs/msg/JointState of one joint ``name``, frame_id ""."""
    s, blob = _joint_layout("", name)
    sec, nsec = divmod(t_ns, NS)
    return s.pack(_ENC, sec, nsec, blob, position, _SEP, velocity, _SEP, effort)


@functools.cache
def _joint_velocity_layout(frame_id: str, name: str) -> tuple[struct.Struct, bytes]:
    """JointState, one joint, velocity only: [enc, sec, nsec, blob, vel, effort count 0]."""
    blob = bytes(_Blob(8).string(frame_id).u32(1).string(name).u32(0).u32(1).align(8).buf)
    return struct.Struct(f"<4siI{len(blob)}sd4s"), blob


def cdr_joint_velocity(t_ns: int, name: str, velocity: float) -> bytes:
    """sensor_msgs/msg/JointState of one joint with only ``velocity`` (position, effort empty)."""
    s, blob = _joint_velocity_layout("", name)
    sec, nsec = divmod(t_ns, NS)
    return s.pack(_ENC, sec, nsec, blob, velocity, b"\0\0\0\0")


def cdr_clock(t_ns: int) -> bytes:
    """rosgraph_msgs/msg/Clock."""
    sec, nsec = divmod(t_ns, NS)
    return _CLOCK.pack(_ENC, sec, nsec)


# diagnostic_msgs/msg/DiagnosticStatus's level constants (tests/test_bag.py checks them
# against the typestore's), so writing a bag never needs rosbags' typestore (0.3 s to load)
DIAG_OK, DIAG_WARN, DIAG_ERROR, DIAG_STALE = 0, 1, 2, 3


def cdr_diagnostic_array(
    t_ns: int, name: str, level: int, message: str, values: dict[str, str], hardware_id: str = ""
) -> bytes:
    """diagnostic_msgs/msg/DiagnosticArray with one status: header, a sequence of one
    DiagnosticStatus (level byte, name, message, hardware_id, values as KeyValue strings),
    packed as CDR (byte-identical to rosbags' serializer, tested)."""
    sec, nsec = divmod(t_ns, NS)
    b = _Blob(0).i32(sec).u32(nsec).string("")  # header: stamp, frame_id
    b.u32(1).u8(int(level)).string(name).string(message).string(hardware_id)
    b.u32(len(values))
    for k, v in values.items():
        b.string(str(k)).string(str(v))
    return _ENC + bytes(b.buf)


# --------------------------------------------------------------------- fixed layouts
@dataclass(frozen=True)
class FixedLayout:
    """A CDR payload of fixed size whose bytes are constant except for some fields.

    ``template`` is the payload with every field zero; ``fields`` are (name, byte offset in
    the payload, numpy type). Derived from the packers above (the template *is* the packer's
    output for a zero stamp and zero values), so the scalar packers, the bag writer's bulk
    packing and the bag reader's fast path share one definition of each layout. Stamps are
    the fields ``sec`` (int32) and ``nanosec`` (uint32) at offsets 4 and 8.
    """

    msgtype: str
    template: bytes
    fields: tuple[tuple[str, int, str], ...]

    @property
    def size(self) -> int:
        return len(self.template)

    @functools.cached_property
    def dtype(self) -> np.dtype:
        """Structured dtype over the payload (the fields at their offsets)."""
        names, offsets, formats = zip(*self.fields)
        return np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size}
        )

    @functools.cached_property
    def constant_index(self) -> np.ndarray:
        """Byte positions that are the same in every payload of this layout."""
        free = np.zeros(self.size, bool)
        for _, off, fmt in self.fields:
            free[off : off + np.dtype(fmt).itemsize] = True
        return np.flatnonzero(~free)

    @functools.cached_property
    def constant_words(self) -> tuple[tuple[int, str, int], ...]:
        """The constant bytes as (offset, numpy type, value) words of 8, 4, 2 or 1 bytes:
        a payload has this layout's constants when each word at its offset has its value
        (one comparison per word and payload, what the bag reader's fast path does)."""
        out, idx = [], self.constant_index.tolist()
        i = 0
        while i < len(idx):
            a = idx[i]
            run = 1
            while i + run < len(idx) and idx[i + run] == a + run:
                run += 1
            b = a + run
            while a < b:
                w = next(w for w in (8, 4, 2, 1) if a + w <= b)
                out.append((a, f"<u{w}", int.from_bytes(self.template[a : a + w], "little")))
                a += w
            i += run
        return tuple(out)


_STAMP_FIELDS = (("sec", 4, "<i4"), ("nanosec", 8, "<u4"))
_VECTOR3 = ("x", "y", "z")
_WRENCH = ("force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z")


def _doubles(names: Iterable[str], first: int) -> tuple[tuple[str, int, str], ...]:
    return tuple((n, first + 8 * i, "<f8") for i, n in enumerate(names))


@functools.cache
def vector3_stamped_layout(frame_id: str) -> FixedLayout:
    """geometry_msgs/msg/Vector3Stamped of ``frame_id``: fields sec, nanosec, x, y, z."""
    raw = cdr_vector3_stamped(0, frame_id, 0.0, 0.0, 0.0)
    return FixedLayout(T.VECTOR3_STAMPED, raw, _STAMP_FIELDS + _doubles(_VECTOR3, len(raw) - 24))


@functools.cache
def wrench_stamped_layout(frame_id: str) -> FixedLayout:
    """geometry_msgs/msg/WrenchStamped of ``frame_id``: sec, nanosec, force_x .. torque_z."""
    raw = cdr_wrench_stamped(0, frame_id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return FixedLayout(T.WRENCH_STAMPED, raw, _STAMP_FIELDS + _doubles(_WRENCH, len(raw) - 48))


@functools.cache
def joint_state_layout(name: str, frame_id: str = "") -> FixedLayout:
    """sensor_msgs/msg/JointState of one joint ``name`` with position, velocity, effort."""
    s, blob = _joint_layout(frame_id, name)
    raw = s.pack(_ENC, 0, 0, blob, 0.0, _SEP, 0.0, _SEP, 0.0)
    first = 12 + len(blob)
    return FixedLayout(
        T.JOINT_STATE,
        raw,
        _STAMP_FIELDS
        + (
            ("position", first, "<f8"),
            ("velocity", first + 16, "<f8"),
            ("effort", first + 32, "<f8"),
        ),
    )


@functools.cache
def joint_velocity_layout(name: str, frame_id: str = "") -> FixedLayout:
    """sensor_msgs/msg/JointState of one joint with only ``velocity`` (the speed reference)."""
    s, blob = _joint_velocity_layout(frame_id, name)
    raw = s.pack(_ENC, 0, 0, blob, 0.0, b"\0\0\0\0")
    return FixedLayout(T.JOINT_STATE, raw, _STAMP_FIELDS + (("velocity", 12 + len(blob), "<f8"),))


def _cdr_string(b: Buf, off: int) -> tuple[str, int] | None:
    """The CDR string at ``off`` (aligned to 4 after the encapsulation): (text, end)."""
    off += -(off - 4) % 4
    if off + 4 > len(b):
        return None
    n = _U32.unpack_from(b, off)[0]
    end = off + 4 + n
    if n == 0 or end > len(b) or b[end - 1] != 0:
        return None
    try:
        return bytes(b[off + 4 : end - 1]).decode(), end
    except UnicodeDecodeError:
        return None


def fixed_layout_of(msgtype: str, b: Buf) -> FixedLayout | None:
    """The fixed layout that payload ``b`` of ``msgtype`` would have, from its strings and
    counts, or None (another type, several joints, a frame_id that is not UTF-8...).

    Only a candidate: a payload belongs to the layout when its length is ``layout.size``
    and its bytes at ``layout.constant_index`` equal the template's (what the bag
    reader's fast path verifies for every message)."""
    if len(b) < 16 or bytes(b[:4]) != _ENC:
        return None
    frame = _cdr_string(b, 12)
    if frame is None:
        return None
    frame_id, off = frame
    if msgtype == T.VECTOR3_STAMPED:
        return vector3_stamped_layout(frame_id)
    if msgtype == T.WRENCH_STAMPED:
        return wrench_stamped_layout(frame_id)
    if msgtype != T.JOINT_STATE:
        return None
    off += -(off - 4) % 4
    if off + 4 > len(b) or _U32.unpack_from(b, off)[0] != 1:
        return None
    joint = _cdr_string(b, off + 4)
    if joint is None:
        return None
    name, off = joint
    counts = []
    for _ in range(3):
        off += -(off - 4) % 4
        if off + 4 > len(b):
            return None
        n = _U32.unpack_from(b, off)[0]
        counts.append(n)
        off += 4 + (-(off + 4 - 4) % 8 + 8 * n if n else 0)
    if counts == [1, 1, 1]:
        return joint_state_layout(name, frame_id)
    if counts == [0, 1, 0]:
        return joint_velocity_layout(name, frame_id)
    return None


# ------------------------------------------------------------------------- unpackers
def _check_le(b: Buf) -> None:
    if b[1] != 1:
        raise ValueError(f"CDR encapsulation {bytes(b[:4]).hex()} is not CDR_LE (00010000)")


def _stamp_end(b: Buf) -> tuple[int, int]:
    """(t_ns, offset after the header's frame_id), offsets relative to the payload."""
    _check_le(b)
    sec, nsec = _STAMP.unpack_from(b, 4)
    return sec * NS + nsec, 16 + _U32.unpack_from(b, 12)[0]


def uncdr_vector3_stamped(b: Buf) -> tuple[int, float, float, float]:
    """Vector3Stamped CDR -> (t_ns, x, y, z)."""
    t, off = _stamp_end(b)
    x, y, z = _D3.unpack_from(b, off + (-(off - 4) % 8))
    return t, x, y, z


def _wrench(b: Buf) -> tuple[int, float, float, float, float, float, float]:
    t, off = _stamp_end(b)
    fx, fy, fz, tx, ty, tz = _D6.unpack_from(b, off + (-(off - 4) % 8))
    return t, fx, fy, fz, tx, ty, tz


def uncdr_wrench_stamped(b: Buf) -> tuple[int, float]:
    """WrenchStamped CDR -> (t_ns, torque_z)."""
    w = _wrench(b)
    return w[0], w[6]


def uncdr_wrench_stamped_all(b: Buf) -> tuple[int, float, float, float, float, float, float]:
    """WrenchStamped CDR -> (t_ns, force_x, force_y, force_z, torque_x, torque_y, torque_z)."""
    return _wrench(b)


def uncdr_joint_state(b: Buf) -> tuple[int, float, float, float]:
    """JointState CDR -> (t_ns, position[0], velocity[0], effort[0]); NaN for an empty array."""
    t, off = _stamp_end(b)
    off += -(off - 4) % 4
    n_names = _U32.unpack_from(b, off)[0]
    off += 4
    for _ in range(n_names):
        off += -(off - 4) % 4
        off += 4 + _U32.unpack_from(b, off)[0]
    out: list[float] = []
    for _ in range(3):
        off += -(off - 4) % 4
        n = _U32.unpack_from(b, off)[0]
        off += 4
        if n:
            off += -(off - 4) % 8
            out.append(_D.unpack_from(b, off)[0])
            off += 8 * n
        else:
            out.append(_NAN)
    return t, out[0], out[1], out[2]


def uncdr_stamp(b: Buf) -> tuple[int]:
    """The header stamp of any message that starts with a std_msgs/Header (or a Clock)."""
    _check_le(b)
    sec, nsec = _STAMP.unpack_from(b, 4)
    return (sec * NS + nsec,)


def stamp_ns(b: Buf) -> int:
    """The header stamp (ns) of a message that starts with a std_msgs/Header or is a Clock,
    in either byte order (bit 0 of the encapsulation's second byte: 1 = little endian)."""
    sec, nsec = (_STAMP if b[1] & 1 else _STAMP_BE).unpack_from(b, 4)
    return sec * NS + nsec


def _fixed_joint_velocity(
    ref: bytes, values_from_end: int, velocity_from_end: int
) -> Callable[[Buf], tuple[int, float] | None]:
    """Fast reader of the velocity of one JointState layout of ours (``ref``): a message
    of the same size whose header strings and counts (bytes 12 .. the values) equal those
    of ``ref`` has its velocity at a fixed offset; returns None for any other message."""
    size = len(ref)
    fixed_end, at = size - values_from_end, size - velocity_from_end
    prefix = ref[12:fixed_end]

    def velocity(b: Buf) -> tuple[int, float] | None:
        if len(b) == size and b[1] == 1 and b[12:fixed_end] == prefix:
            sec, nsec = _STAMP.unpack_from(b, 4)
            return sec * NS + nsec, _D.unpack_from(b, at)[0]
        return None

    return velocity


# cdr_joint_state: [pos][count+pad][vel][count+pad][eff] = 40 bytes of values, the velocity
# 24 before the end; cdr_joint_velocity: [vel][effort count 0] = 12 bytes, velocity 12 before.
_STATE_REF = cdr_joint_state(0, JOINT, 0.0, 0.0, 0.0)
_STATE_VELOCITY = _fixed_joint_velocity(_STATE_REF, 40, 24)
_VELOCITY_ONLY = _fixed_joint_velocity(cdr_joint_velocity(0, JOINT, 0.0), 12, 12)


def uncdr_joint_velocity(b: Buf) -> tuple[int, float]:
    """JointState CDR -> (t_ns, velocity[0]); NaN for an empty velocity array.

    The lock-step hot path: the two layouts our nodes write (one joint ``rotor``, frame
    "": :func:`cdr_joint_state`, :func:`cdr_joint_velocity`) are read at fixed offsets,
    any other message is parsed in full (:func:`uncdr_joint_state`)."""
    fast = (_STATE_VELOCITY if len(b) == len(_STATE_REF) else _VELOCITY_ONLY)(b)
    if fast is not None:
        return fast
    t, _, v, _ = uncdr_joint_state(b)
    return t, v


def health_message(t_ns: int, gate_open: bool, reason: str) -> bytes:
    """/estimator/health: level OK while the adaptation gate is open, WARN while frozen or
    while the estimator has lost track and re-acquires (the message's own constants,
    docs/design.md §7, §3.7 (R10))."""
    return cdr_diagnostic_array(
        t_ns,
        "estimator",
        DIAG_OK if gate_open and not is_lost_track(reason) else DIAG_WARN,
        reason,
        {"gate_open": "true" if gate_open else "false"},
    )

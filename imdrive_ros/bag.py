"""Bag I/O for the rosbag2 contract of interfaces.md ("Bags"): pure Python, no rclpy.

Writing goes through the rosbags ``Writer`` (rosbag2 version 9, MCAP storage, zstd chunk
compression, ``imdrive.params`` / ``imdrive.scenario`` in ``custom_data``); reading uses
the ``mcap`` package directly. Payloads are CDR, packed and unpacked here by hand.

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
"""

from __future__ import annotations

import functools
import glob
import math
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from . import topics as T

NS = 1_000_000_000
_ENC = b"\x00\x01\x00\x00"  # CDR little-endian encapsulation header
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_D = struct.Struct("<d")
_D3 = struct.Struct("<3d")
_D6 = struct.Struct("<6d")
_NAN = math.nan


class BagError(RuntimeError):
    """A bag cannot be read: the message names the path and the problem."""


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

    def align(self, n: int) -> "_Blob":
        pad = -self.off % n
        self.buf += bytes(pad)
        self.off += pad
        return self

    def u32(self, v: int) -> "_Blob":
        self.align(4)
        self.buf += _U32.pack(v)
        self.off += 4
        return self

    def string(self, s: str) -> "_Blob":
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
def _joint_velocity_layout(name: str) -> tuple[struct.Struct, bytes]:
    """JointState, one joint, velocity only: [enc, sec, nsec, blob, vel, effort count 0]."""
    blob = bytes(_Blob(8).string("").u32(1).string(name).u32(0).u32(1).align(8).buf)
    return struct.Struct(f"<4siI{len(blob)}sd4s"), blob


def cdr_joint_velocity(t_ns: int, name: str, velocity: float) -> bytes:
    """sensor_msgs/msg/JointState of one joint with only ``velocity`` (position, effort empty)."""
    s, blob = _joint_velocity_layout(name)
    sec, nsec = divmod(t_ns, NS)
    return s.pack(_ENC, sec, nsec, blob, velocity, b"\0\0\0\0")


def cdr_clock(t_ns: int) -> bytes:
    """rosgraph_msgs/msg/Clock."""
    sec, nsec = divmod(t_ns, NS)
    return _CLOCK.pack(_ENC, sec, nsec)


def cdr_diagnostic_array(
    t_ns: int, name: str, level: int, message: str, values: dict[str, str], hardware_id: str = ""
) -> bytes:
    """diagnostic_msgs/msg/DiagnosticArray with one status (rare: uses the typestore)."""
    ts = typestore()
    M = ts.types
    sec, nsec = divmod(t_ns, NS)
    msg = M["diagnostic_msgs/msg/DiagnosticArray"](
        header=M["std_msgs/msg/Header"](
            stamp=M["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=""
        ),
        status=[
            M["diagnostic_msgs/msg/DiagnosticStatus"](
                level=level,
                name=name,
                message=message,
                hardware_id=hardware_id,
                values=[
                    M["diagnostic_msgs/msg/KeyValue"](key=str(k), value=str(v))
                    for k, v in values.items()
                ],
            )
        ],
    )
    return bytes(ts.serialize_cdr(msg, T.DIAGNOSTIC_ARRAY))


# ------------------------------------------------------------------------- unpackers
def _check_le(b) -> None:
    if b[1] != 1:
        raise ValueError(f"CDR encapsulation {bytes(b[:4]).hex()} is not CDR_LE (00010000)")


def _stamp_end(b) -> tuple[int, int]:
    """(t_ns, offset after the header's frame_id), offsets relative to the payload."""
    _check_le(b)
    sec, nsec = _STAMP.unpack_from(b, 4)
    return sec * NS + nsec, 16 + _U32.unpack_from(b, 12)[0]


def uncdr_vector3_stamped(b) -> tuple[int, float, float, float]:
    """Vector3Stamped CDR -> (t_ns, x, y, z)."""
    t, off = _stamp_end(b)
    return (t, *_D3.unpack_from(b, off + (-(off - 4) % 8)))


def _wrench(b) -> tuple[int, float, float, float, float, float, float]:
    t, off = _stamp_end(b)
    return (t, *_D6.unpack_from(b, off + (-(off - 4) % 8)))


def uncdr_wrench_stamped(b) -> tuple[int, float]:
    """WrenchStamped CDR -> (t_ns, torque_z)."""
    w = _wrench(b)
    return w[0], w[6]


def uncdr_wrench_stamped_all(b) -> tuple[int, float, float, float, float, float, float]:
    """WrenchStamped CDR -> (t_ns, force_x, force_y, force_z, torque_x, torque_y, torque_z)."""
    return _wrench(b)


def uncdr_joint_state(b) -> tuple[int, float, float, float]:
    """JointState CDR -> (t_ns, position[0], velocity[0], effort[0]); NaN for an empty array."""
    t, off = _stamp_end(b)
    off += -(off - 4) % 4
    n_names = _U32.unpack_from(b, off)[0]
    off += 4
    for _ in range(n_names):
        off += -(off - 4) % 4
        off += 4 + _U32.unpack_from(b, off)[0]
    out = [t]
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
    return tuple(out)


# ---------------------------------------------------------------------------- writer
class _LiteralDumper(yaml.SafeDumper):
    """Multi-line strings as YAML block literals, so imdrive.yaml reads like the files."""


_LiteralDumper.add_representer(
    str,
    lambda d, s: d.represent_scalar("tag:yaml.org,2002:str", s, style="|" if "\n" in s else None),
)


class BagWriter:
    """Write a rosbag2 bag (v9, MCAP, zstd) with the run's parameter and scenario texts.

    The bag folder is created at construction; ``imdrive.yaml`` (both texts) is written
    into it at once, before any message, so a killed recording can be recovered.
    ``close()`` (or leaving the ``with`` block, also on an exception) writes the index
    and ``metadata.yaml``, so a failed run keeps what it wrote.
    """

    def __init__(self, path: str | os.PathLike, params_text: str, scenario_text: str | None = None):
        from rosbags.rosbag2 import Writer, WriterError
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

        self.path = Path(path)
        if os.path.lexists(self.path):
            raise FileExistsError(
                f"{self.path} already exists: refusing to overwrite a bag "
                "(choose a new output path or remove the old one)"
            )
        if not isinstance(params_text, str):
            raise TypeError(
                f"params_text must be a str (the parameter YAML), got {type(params_text)}"
            )
        texts = {"imdrive.params": params_text}
        if scenario_text is not None:
            if not isinstance(scenario_text, str):
                raise TypeError(f"scenario_text must be a str or None, got {type(scenario_text)}")
            texts["imdrive.scenario"] = scenario_text
        w = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, text in texts.items():
            w.set_custom_data(key, text)
        try:
            w.open()
        except WriterError as exc:  # lost a race with another creator of the path
            raise FileExistsError(f"{self.path}: {exc}") from None
        self._writer = w
        self._handles: dict = {}
        self.counts: dict[str, int] = {}
        tmp = self.path / "imdrive.yaml.tmp"
        tmp.write_text(
            yaml.dump(texts, Dumper=_LiteralDumper, sort_keys=False, allow_unicode=True), "utf8"
        )
        os.replace(tmp, self.path / "imdrive.yaml")

    def add_topic(self, topic: str, msgtype: str | None = None, offered_qos_profiles=()):
        """Register ``topic`` (type from ``topics.TYPES`` when None); return its handle.

        ``offered_qos_profiles``: rosbags ``Qos`` tuples of the publishers (metadata only)."""
        if msgtype is None:
            if topic not in T.TYPES:
                raise ValueError(f"topic {topic!r} is not in topics.TYPES: give its msgtype")
            msgtype = T.TYPES[topic]
        handle = self._handles.get(topic)
        if handle is not None:
            if handle.msgtype != msgtype:
                raise ValueError(
                    f"topic {topic!r} already added with type {handle.msgtype}, not {msgtype}"
                )
            return handle
        handle = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=list(offered_qos_profiles)
        )
        self._handles[topic] = handle
        self.counts[topic] = 0
        return handle

    def write(self, handle_or_topic, t_ns: int, raw: bytes) -> None:
        """Write one CDR message at log time ``t_ns`` (a topic name is added on first use)."""
        if isinstance(handle_or_topic, str):
            handle_or_topic = self._handles.get(handle_or_topic) or self.add_topic(handle_or_topic)
        self._writer.write(handle_or_topic, t_ns, raw)
        self.counts[handle_or_topic.topic] += 1

    def flush(self) -> None:
        """Hand the bytes already written (closed chunks) to the OS, so that a killed
        process loses only the open chunk (rosbags keeps it in memory until 1 MiB)."""
        bio = getattr(getattr(self._writer, "storage", None), "bio", None)
        if bio is not None:
            bio.flush()

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml; safe to call twice."""
        w, self._writer = self._writer, None
        if w is not None:
            w.close()

    @property
    def closed(self) -> bool:
        return self._writer is None

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------------- reader
@dataclass
class TopicData:
    """One topic: header stamps, log times and decoded fields (float64), in log-time order."""

    msgtype: str
    t_ns: np.ndarray
    log_ns: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def count(self) -> int:
        return int(self.log_ns.size)


@dataclass
class BagData:
    path: Path
    params_text: str | None
    scenario_text: str | None
    topics: dict[str, TopicData]


# msgtype -> (decoder, names of the decoded fields after t_ns)
_DECODERS = {
    T.VECTOR3_STAMPED: (uncdr_vector3_stamped, ("x", "y", "z")),
    T.JOINT_STATE: (uncdr_joint_state, ("position", "velocity", "effort")),
    T.WRENCH_STAMPED: (
        uncdr_wrench_stamped_all,
        ("force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z"),
    ),
}


def _stamp_only(b) -> tuple[int]:
    _check_le(b)
    sec, nsec = _STAMP.unpack_from(b, 4)
    return (sec * NS + nsec,)


def _decoder_for(schema) -> tuple:
    """Decoder for a channel: fixed layouts, else the header stamp if the type starts
    with a std_msgs/Header (or is a Clock), else none (t_ns = log time)."""
    if schema is None:
        return None, ()
    if schema.name in _DECODERS:
        return _DECODERS[schema.name]
    lines = [ln.split("#")[0].split() for ln in schema.data.decode(errors="replace").splitlines()]
    first = next((ln for ln in lines if ln), None)
    if schema.name == T.CLOCK_TYPE or (
        first and first[0] in ("std_msgs/Header", "Header", "std_msgs/msg/Header")
    ):
        return _stamp_only, ()
    return None, ()


def _texts_from(mapping) -> tuple[str | None, str | None]:
    m = mapping if isinstance(mapping, dict) else {}
    return (m.get("imdrive.params", m.get("params")), m.get("imdrive.scenario", m.get("scenario")))


def read_bag(path: str | os.PathLike, topics=None) -> BagData:
    """Read a rosbag2 MCAP bag folder into numpy arrays (``topics``: names to keep)."""
    from mcap.reader import make_reader

    path = Path(path)
    meta_path = path / "metadata.yaml"
    files = (
        sorted(glob.glob(os.path.join(glob.escape(str(path)), "*.mcap"))) if path.is_dir() else []
    )
    if not path.is_dir() or (not files and not meta_path.is_file()):
        raise BagError(f"{path}: not a rosbag2 folder (no metadata.yaml and no .mcap file)")
    if not meta_path.is_file():
        raise BagError(
            f"{path}: no metadata.yaml (the recorder was probably killed before it "
            f"closed the bag); recover it with `imdrive bag reindex {path}`"
        )
    if not files:
        raise BagError(
            f"{path}: metadata.yaml but no .mcap file (a non-MCAP storage, or the "
            "data files were moved)"
        )
    try:
        info = yaml.safe_load(meta_path.read_text("utf8"))["rosbag2_bagfile_information"]
    except Exception as exc:
        raise BagError(
            f"{meta_path}: unreadable rosbag2 metadata ({exc}); try `imdrive bag reindex {path}`"
        ) from None
    params, scenario = _texts_from(info.get("custom_data"))
    if params is None and (path / "imdrive.yaml").is_file():
        try:
            params, s2 = _texts_from(yaml.safe_load((path / "imdrive.yaml").read_text("utf8")))
            scenario = scenario if scenario is not None else s2
        except yaml.YAMLError as exc:
            raise BagError(f"{path / 'imdrive.yaml'}: not valid YAML ({exc})") from None
    want = None if topics is None else [topics] if isinstance(topics, str) else list(topics)

    acc: dict[str, tuple[str, list, list]] = {}  # topic -> (msgtype, rows, log times)
    for f in files:
        decoders: dict[int, tuple] = {}
        try:
            with open(f, "rb") as fh:
                reader = make_reader(fh, validate_crcs=True)
                summary = reader.get_summary()
                for ch in summary.channels.values() if summary else ():
                    if want is None or ch.topic in want:  # topics without messages too
                        sch = summary.schemas.get(ch.schema_id)
                        acc.setdefault(ch.topic, (sch.name if sch else "", [], []))
                for schema, channel, msg in reader.iter_messages(topics=want, log_time_order=False):
                    dec = decoders.get(channel.id)
                    if dec is None:
                        msgtype = schema.name if schema else ""
                        dec = decoders[channel.id] = (*_decoder_for(schema), msgtype)
                        entry = acc.setdefault(channel.topic, (msgtype, [], []))
                        if entry[0] != msgtype:
                            raise BagError(
                                f"{f}: topic {channel.topic} has type {msgtype} and {entry[0]}"
                            )
                    rows, logs = acc[channel.topic][1:]
                    logs.append(msg.log_time)
                    if dec[0] is not None:
                        try:
                            rows.append(dec[0](msg.data))
                        except (struct.error, ValueError, IndexError) as exc:
                            raise BagError(
                                f"{f}: message on {channel.topic} at log time "
                                f"{msg.log_time} is not a valid {dec[2]} CDR "
                                f"payload ({exc})"
                            ) from None
                if params is None:
                    for rec in reader.iter_metadata():
                        if rec.name == "imdrive":
                            params, s2 = _texts_from(rec.metadata)
                            scenario = scenario if scenario is not None else s2
        except BagError:
            raise
        except Exception as exc:
            why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise BagError(
                f"{f}: truncated or corrupted MCAP file ({why}); try "
                f"`imdrive bag reindex {path}` to recover the complete chunks"
            ) from None

    out: dict[str, TopicData] = {}
    for topic, (msgtype, rows, logs) in acc.items():
        log_ns = np.array(logs, dtype=np.int64)
        order = None if np.all(log_ns[1:] >= log_ns[:-1]) else np.argsort(log_ns, kind="stable")
        names = _DECODERS.get(msgtype, (None, ()))[1]
        if rows or not logs:  # decoded (or no messages: empty arrays, fields still named)
            cols = list(zip(*rows)) if rows else [()] * (1 + len(names))
            t_ns = np.array(cols[0], dtype=np.int64)
            fields = {k: np.array(c, dtype=np.float64) for k, c in zip(names, cols[1:])}
        else:  # no decoder for this type: the log time stands in for the stamp
            t_ns, fields = log_ns.copy(), {}
        if order is not None:
            log_ns, t_ns = log_ns[order], t_ns[order]
            fields = {k: v[order] for k, v in fields.items()}
        out[topic] = TopicData(msgtype, t_ns, log_ns, fields)
    return BagData(path, params, scenario, out)

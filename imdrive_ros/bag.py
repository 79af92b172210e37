"""Bag I/O for the rosbag2 contract of interfaces.md ("Bags"): pure Python, no rclpy.

Writing goes through the rosbags ``Writer`` (rosbag2 version 9, MCAP storage, zstd chunk
compression, ``imdrive.params`` / ``imdrive.scenario`` in ``custom_data``); reading uses
the ``mcap`` package directly. The CDR payloads are packed and unpacked in
:mod:`imdrive_ros.wire`.
"""

from __future__ import annotations

import glob
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from . import topics as T
from .wire import (
    typestore,
    uncdr_joint_state,
    uncdr_stamp,
    uncdr_vector3_stamped,
    uncdr_wrench_stamped_all,
)


class BagError(RuntimeError):
    """A bag cannot be read: the message names the path and the problem."""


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

    def __enter__(self) -> BagWriter:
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
        return uncdr_stamp, ()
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

"""The bag writer: a rosbag2 folder (``metadata.yaml`` version 9, storage ``mcap``) with one
``.mcap`` file written by :mod:`.mcapio` (zstd chunks; chunk, data-section and summary
CRCs), the run's texts in ``custom_data`` and ``imdrive.yaml``.

Two ways in, one chunk builder (so both give the same file for the same messages):

* :meth:`BagWriter.write` one CDR message at a time (the recorder and replay: ~0.9 us per
  message here);
* :meth:`BagWriter.write_samples` a whole run held in arrays: per sample one message per
  column, every payload a ``wire.FixedLayout`` packed by numpy into one structured array
  of message records (``imdrive_ros.recording.write_sim_bag``: ~12x the rosbags writer).

What a bag holds, as the rosbags writer wrote it before (tests compare the two message by
message): schemas ``ros2msg`` from the ROS 2 Jazzy typestore, channel ids in the order
topics are added, channel metadata ``offered_qos_profiles`` (a YAML list, rosbag2 v9 form),
sequence 0, publish time = log time, a ``rosbag2`` metadata record with the
metadata.yaml content at close; and ``metadata.yaml``: topics with type, serialization
format, offered QoS, RIHS01 type hash and count, ``custom_data`` ``imdrive.params`` and
``imdrive.scenario``. Beyond that, an ``imdrive`` metadata record with the texts at open,
and ``ros_distro: jazzy`` (rosbags wrote "rosbags").
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsInt

import numpy as np
import yaml

from .. import topics as T
from ..files import replace_text
from ..wire import NS, Buf, FixedLayout, typestore
from . import mcapio

HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = (
    "system_default",
    "automatic",
    "manual_by_node",
    "manual_by_topic",
    "unknown",
    "best_available",
)


def _library() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"imdrive_ros {version('imdrive_ros')}"
    except PackageNotFoundError:  # not installed (a source tree on sys.path)
        return "imdrive_ros"


@dataclass(frozen=True)
class Qos:
    """One offered QoS profile, as rosbag2 (metadata version 9) stores it.

    Names are the rmw policy names in lower case; durations are (sec, nsec)."""

    history: str = "keep_last"
    depth: int = 0
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = (0, 0)
    lifespan: tuple[int, int] = (0, 0)
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = (0, 0)
    avoid_ros_namespace_conventions: bool = False

    @classmethod
    def from_profile(cls, q: Any) -> Qos:
        """From an rclpy ``QoSProfile`` (or anything with its attributes): policies by their
        rmw numbers (unknown numbers -> "unknown"), durations by ``.nanoseconds``."""

        def name(table: Sequence[str], v: SupportsInt) -> str:
            try:
                return table[int(v)]
            except (ValueError, TypeError, IndexError):
                return "unknown"

        def dur(d: Any) -> tuple[int, int]:
            return divmod(int(d.nanoseconds), NS)

        return cls(
            name(HISTORY, q.history),
            int(q.depth),
            name(RELIABILITY, q.reliability),
            name(DURABILITY, q.durability),
            dur(q.deadline),
            dur(q.lifespan),
            name(LIVELINESS, q.liveliness),
            dur(q.liveliness_lease_duration),
            bool(q.avoid_ros_namespace_conventions),
        )

    def to_dict(self) -> dict:
        t = lambda v: {"sec": int(v[0]), "nsec": int(v[1])}  # noqa: E731
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": t(self.deadline),
            "lifespan": t(self.lifespan),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": t(self.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }


@dataclass(frozen=True, eq=False)
class Topic:
    """The handle :meth:`BagWriter.add_topic` returns (a channel of the MCAP file)."""

    id: int
    topic: str
    msgtype: str
    qos: tuple[Qos, ...]
    digest: str  # RIHS01 type hash


# the base is chosen at run time (PyYAML's C emitter when it has one): mypy cannot take a
# call as a base class, and PyYAML ships no types (types-PyYAML is not a requirement)
class _LiteralDumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):  # type: ignore[misc]
    """Multi-line strings as YAML block literals, so the texts read like the files (the C
    emitter when PyYAML has it: 10x faster on a metadata.yaml)."""


_LiteralDumper.add_representer(
    str,
    lambda d, s: d.represent_scalar("tag:yaml.org,2002:str", s, style="|" if "\n" in s else None),
)


def dump_yaml(doc: object) -> str:
    """Block style, keys in their order, texts as literals."""
    return yaml.dump(
        doc,
        Dumper=_LiteralDumper,
        sort_keys=False,
        allow_unicode=True,
        width=1000,
        default_flow_style=False,
    )


def _schema(msgtype: str) -> tuple[str, str, str]:
    """(encoding, schema text, RIHS01 hash) of ``msgtype``: the contract's types from the
    table of :mod:`.schemas` (no typestore to load), any other from rosbags' typestore;
    KeyError if it has none."""
    from .schemas import SCHEMAS

    if msgtype in SCHEMAS:
        return SCHEMAS[msgtype]
    ts = typestore()
    msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
    enc = "ros2idl" if msgdef.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
    return enc, msgdef, ts.hash_rihs01(msgtype)


class BagWriter:
    """Write a rosbag2 bag (v9, MCAP, zstd chunks with CRCs) with the run's texts.

    The bag folder is created at construction (an existing path is refused);
    ``imdrive.yaml`` (both texts) and the MCAP header with an ``imdrive`` metadata record
    are on disk at once, before any message, so a killed recording can be recovered.
    ``close()`` (or leaving the ``with`` block, also on an exception) writes the last chunk,
    the summary and ``metadata.yaml``, so a failed run keeps what it wrote.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        params_text: str,
        scenario_text: str | None = None,
        *,
        chunk_size: int = mcapio.CHUNK_SIZE,
        compression: str = "zstd",
        extra_texts: dict[str, str] | None = None,
    ):
        """``extra_texts``: more ``custom_data`` entries (strings; e.g. the problems of a
        replayed input bag), stored beside the texts and not read back by the reader."""
        self.path = Path(path)
        if not isinstance(params_text, str):
            raise TypeError(
                f"params_text must be a str (the parameter YAML), got {type(params_text)}"
            )
        texts = {"imdrive.params": params_text}
        if scenario_text is not None:
            if not isinstance(scenario_text, str):
                raise TypeError(f"scenario_text must be a str or None, got {type(scenario_text)}")
            texts["imdrive.scenario"] = scenario_text
        for k, v in (extra_texts or {}).items():
            if not isinstance(v, str) or k in texts:
                raise TypeError(f"extra_texts[{k!r}] must be a str of a new key, got {type(v)}")
            texts[k] = v
        if os.path.lexists(self.path):
            raise FileExistsError(
                f"{self.path} already exists: refusing to overwrite a bag "
                "(choose a new output path or remove the old one)"
            )
        try:
            self.path.mkdir(mode=0o755, parents=True)
        except FileExistsError:  # lost a race with another creator of the path
            raise FileExistsError(
                f"{self.path} already exists: refusing to overwrite a bag"
            ) from None
        self.texts = texts
        self.file = self.path / f"{self.path.name}.mcap"
        self._fh = open(self.file, "xb")
        self._sink = mcapio.McapSink(self._fh, _library(), compression)
        self._sink.metadata("imdrive", texts)
        self._chunks: mcapio.ChunkBuilder | mcapio.Closed = mcapio.ChunkBuilder(
            self._sink, chunk_size
        )
        self._handles: dict[str, Topic] = {}
        self._schemas: dict[str, int] = {}
        self._fh.flush()
        replace_text(self.path / "imdrive.yaml", dump_yaml(texts))

    # ----------------------------------------------------------------- topics
    def add_topic(
        self, topic: str, msgtype: str | None = None, offered_qos_profiles: Iterable[Qos] = ()
    ) -> Topic:
        """Register ``topic`` (type from ``topics.TYPES`` when None); return its handle.

        ``offered_qos_profiles``: :class:`Qos` of the publishers (metadata only)."""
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
        if isinstance(self._chunks, mcapio.Closed):
            raise ValueError("the bag is closed: no topic can be added")
        qos = tuple(offered_qos_profiles)
        if not all(isinstance(q, Qos) for q in qos):
            raise TypeError("offered_qos_profiles must be imdrive_ros.bag.Qos values")
        try:
            enc, msgdef, digest = _schema(msgtype)
        except KeyError:
            raise ValueError(
                f"message type {msgtype!r} is not in the ROS 2 Jazzy typestore"
            ) from None
        sid = self._schemas.get(msgtype)
        if sid is None:
            sid = self._schemas[msgtype] = len(self._schemas) + 1
            self._sink.schema(sid, msgtype, enc, msgdef.encode())
        handle = Topic(len(self._handles) + 1, topic, msgtype, qos, digest)
        qos_text = dump_yaml([q.to_dict() for q in qos]).strip()
        self._sink.channel(handle.id, sid, topic, "cdr", {"offered_qos_profiles": qos_text})
        self._handles[topic] = handle
        return handle

    # ----------------------------------------------------------------- messages
    def write(self, handle_or_topic: Topic | str, t_ns: int, raw: Buf) -> None:
        """Write one CDR message at log time ``t_ns`` (a topic name is added on first use)."""
        if isinstance(handle_or_topic, str):
            handle_or_topic = self._handles.get(handle_or_topic) or self.add_topic(handle_or_topic)
        self._chunks.add(handle_or_topic.id, t_ns, raw)

    def write_samples(
        self,
        t_ns: np.ndarray,
        columns: Sequence[tuple[Topic | str, FixedLayout, Mapping[str, np.ndarray]]],
        extra: Iterable[tuple[int, int, Topic | str, bytes]] = (),
    ) -> None:
        """Write ``len(t_ns)`` samples at once: for sample k one message per column, in the
        order of ``columns``, each at log time ``t_ns[k]`` with header stamp ``t_ns[k]``.

        ``columns``: (handle or topic, layout, values): ``values[name]`` an array of
        ``len(t_ns)`` for every field of the layout but ``sec``/``nanosec`` (the stamp).
        ``extra``: (k, position, handle or topic, raw CDR) messages written in sample k
        before column ``position`` (``len(columns)``: after the last), e.g. rare
        diagnostics. The same file as :meth:`write` per message in that order.
        """
        t = np.ascontiguousarray(t_ns, dtype=np.int64)
        n = t.size
        if n and (t.min() < 0 or t.max() // NS >= 2**31):
            raise ValueError("stamps must lie in [0, 2**31) s")
        handles = [self._topic(h, lay.msgtype) for h, lay, _ in columns]
        names, offsets, formats, template, sizes = [], [], [], bytearray(), []
        for i, (h, (_, lay, values)) in enumerate(zip(handles, columns)):
            base = len(template)
            template += mcapio.MESSAGE_HEAD.pack(5, 22 + lay.size, h.id, 0, 0, 0)
            template += lay.template
            sizes.append(mcapio.MESSAGE_HEAD_SIZE + lay.size)
            names += [f"{i}.log", f"{i}.pub"]
            offsets += [base + 15, base + 23]
            formats += ["<u8", "<u8"]
            for name, off, fmt in lay.fields:
                if name not in ("sec", "nanosec") and name not in values:
                    raise ValueError(f"column {i} ({h.topic}): no values for field {name!r}")
                names.append(f"{i}.{name}")
                offsets.append(base + mcapio.MESSAGE_HEAD_SIZE + off)
                formats.append(fmt)
        width = len(template)
        rows = np.empty((n, width), np.uint8)
        rows[:] = np.frombuffer(bytes(template), np.uint8)
        sv = rows.view(
            np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": width})
        )[:, 0]
        sec, nsec = np.divmod(t, NS)
        for i, (_, lay, values) in enumerate(columns):
            sv[f"{i}.log"] = t
            sv[f"{i}.pub"] = t
            for name, _, _ in lay.fields:
                v = sec if name == "sec" else nsec if name == "nanosec" else values[name]
                if np.shape(v) != (n,):
                    raise ValueError(f"column {i}: {name} has shape {np.shape(v)}, not ({n},)")
                sv[f"{i}.{name}"] = v
        # the record stream: rows back to back, with the extra messages spliced in
        ncol = len(columns)
        cids = np.array([h.id for h in handles], np.int64)
        size = np.array(sizes, np.int64)
        col_start = np.concatenate(([0], np.cumsum(size)))
        flat = rows.reshape(-1)
        done = 0  # records (k * ncol + column) written so far
        for k, pos, to, raw in sorted(extra, key=lambda e: (e[0], e[1])):
            if not (0 <= k < n and 0 <= pos <= ncol):
                raise ValueError(f"extra message at sample {k}, position {pos}: out of range")
            self._records(flat, t, cids, size, col_start, done, k * ncol + pos)
            done = k * ncol + pos
            self.write(to, int(t[k]), raw)
        self._records(flat, t, cids, size, col_start, done, n * ncol)

    def _records(
        self,
        flat: np.ndarray,
        t: np.ndarray,
        cids: np.ndarray,
        sizes: np.ndarray,
        col_start: np.ndarray,
        g0: int,
        g1: int,
    ) -> None:
        """Records g0 .. g1 - 1 of the row stream (g = k * ncol + column) to the builder."""
        if g1 <= g0:
            return
        ncol = cids.size
        g = np.arange(g0, g1)
        width = int(col_start[-1])

        def byte(gi: int) -> int:
            return (gi // ncol) * width + int(col_start[gi % ncol])

        self._chunks.add_records(
            flat[byte(g0) : byte(g1)], cids[g % ncol], t[g // ncol], sizes[g % ncol]
        )

    def _topic(self, h: Topic | str, msgtype: str) -> Topic:
        if isinstance(h, str):
            h = self._handles.get(h) or self.add_topic(h)
        if h.msgtype != msgtype:
            raise ValueError(f"topic {h.topic} has type {h.msgtype}, the layout is {msgtype}")
        return h

    # ----------------------------------------------------------------- state
    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (every added topic, also those without messages)."""
        closed = self._sink.channel_counts
        chunks = self._chunks
        pending = chunks.pending_counts if isinstance(chunks, mcapio.ChunkBuilder) else {}
        return {
            name: closed.get(h.id, 0) + pending.get(h.id, 0) for name, h in self._handles.items()
        }

    def flush(self) -> None:
        """Hand the closed chunks to the OS, so that a killed process loses only the open
        chunk (up to ``chunk_size`` uncompressed bytes of the newest messages)."""
        if not self.closed:
            self._fh.flush()

    def close(self) -> None:
        """Write the open chunk, the summary and metadata.yaml; safe to call twice."""
        chunks = self._chunks
        if not isinstance(chunks, mcapio.ChunkBuilder):  # closed: safe to call twice
            return
        self._chunks = mcapio.Closed()
        try:
            chunks.close_chunk()
            info = self._metadata()
            self._sink.metadata("rosbag2", {"serialized_metadata": dump_yaml(info).strip()})
            self._sink.finish()
        finally:
            self._fh.close()
        replace_text(self.path / "metadata.yaml", dump_yaml({"rosbag2_bagfile_information": info}))

    def _metadata(self) -> dict:
        s = self._sink
        counts = s.channel_counts
        start = s.t_min if s.t_min is not None else 0
        duration = (s.t_max - s.t_min) if s.t_min is not None and s.t_max is not None else 0
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [self.file.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": s.messages,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": h.topic,
                        "type": h.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [q.to_dict() for q in h.qos],
                        "type_description_hash": h.digest,
                    },
                    "message_count": counts.get(h.id, 0),
                }
                for h in self._handles.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": self.file.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": s.messages,
                }
            ],
            "custom_data": dict(self.texts),
            "ros_distro": "jazzy",
        }

    @property
    def closed(self) -> bool:
        return isinstance(self._chunks, mcapio.Closed)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

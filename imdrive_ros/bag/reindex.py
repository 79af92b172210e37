"""Bag maintenance: ``reindex`` rebuilds ``metadata.yaml`` from a bag's ``.mcap`` files and
recovers a recording whose writer was killed (``imdrive bag reindex BAG``).

What a hard kill (SIGKILL, power loss, OOM) leaves behind: the writer keeps the open chunk
in memory and writes it (zstd compressed, with its CRC) only when it passes CHUNK_SIZE
(1 MiB) uncompressed or at close, then writes the summary and ``metadata.yaml`` at close.
So a killed bag folder has ``imdrive.yaml`` (both texts, written at start) and a ``.mcap``
that ends after the last closed chunk (perhaps inside its message index records, or
inside a half-written record), without summary or footer, and no ``metadata.yaml``. The
open chunk, the newest messages (up to ~1 MiB uncompressed, a few thousand messages), is
lost.

``reindex`` reads every complete top-level record of each ``.mcap`` in file order with
``mcap.stream_reader.StreamReader`` (a non-seeking read that needs no summary), checks each
chunk's CRC when it has one (a corrupt chunk is skipped and reported), and stops at the
first record that runs past the end of the file. A file that lacks its summary is
rewritten as a complete MCAP by the bag writer's own file writer (:mod:`.mcapio`: same
schemas, channels with their QoS metadata, messages in the original order with their log
and publish times and sequence numbers, zstd chunks with CRCs, data-section and summary
CRCs, an ``imdrive`` metadata record) and the original is kept beside it as
``<name>.mcap.orig``. Then ``metadata.yaml`` (rosbag2 version 9, storage mcap) is written
from what was read, with ``custom_data`` from the old ``metadata.yaml``, the MCAP metadata
records and ``imdrive.yaml``. An existing ``metadata.yaml`` that differs is kept as
``metadata.yaml.orig``.
"""

from __future__ import annotations

import glob
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import yaml
from mcap.records import Channel, Chunk, McapRecord, Message, Metadata, Schema, Statistics

from ..files import replace_text
from ..wire import typestore
from . import mcapio
from .errors import BagError
from .mcapio import MAGIC
from .meta import TEXT_KEYS as _TEXT_KEYS

if TYPE_CHECKING:
    from mcap.summary import Summary

_HDR = struct.Struct("<BQ")
OP_FOOTER = 0x02


class _Limited:
    """Read-only view of the first ``limit`` bytes of a binary file (StreamReader input)."""

    def __init__(self, fh: BinaryIO, limit: int) -> None:
        self.fh, self.left = fh, limit

    def read(self, n: int | None = -1) -> bytes:
        n = self.left if n is None or n < 0 else min(n, self.left)
        data = self.fh.read(n) if n else b""
        self.left -= len(data)
        return data


def _scan(fh: BinaryIO, size: int) -> tuple[int, bool, int]:
    """Walk the top-level record headers after the magic: (end offset of the last
    complete record, footer seen, number of complete records)."""
    pos, n = len(MAGIC), 0
    while pos + _HDR.size <= size:
        fh.seek(pos)
        op, length = _HDR.unpack(fh.read(_HDR.size))
        end = pos + _HDR.size + length
        if end > size:
            break
        pos, n = end, n + 1
        if op == OP_FOOTER:
            tail_ok = size >= pos + len(MAGIC)
            if tail_ok:
                fh.seek(pos)
                tail_ok = fh.read(len(MAGIC)) == MAGIC
            return (pos + len(MAGIC), True, n) if tail_ok else (pos, False, n)
    return pos, False, n


def _summary_ok(path: Path) -> tuple[Summary, Statistics, dict[str, dict[str, str]]] | None:
    """The summary of a complete MCAP, its statistics and metadata records; None for a
    file without a summary or statistics."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            return summary, summary.statistics, meta
    except Exception:  # noqa: BLE001 - any failure: not a complete file, recover it
        return None


def _qos_list(channel: Channel) -> list[Any]:
    text = (channel.metadata or {}).get("offered_qos_profiles", "")
    if not text:
        return []
    try:
        val = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return val if isinstance(val, list) else []


def _type_hash(msgtype: str, schema: Schema | None) -> str:
    ts = typestore()
    try:
        if msgtype not in ts.fielddefs and schema is not None and schema.encoding == "ros2msg":
            from rosbags.typesys import get_types_from_msg

            ts.register(get_types_from_msg(schema.data.decode(), msgtype))
        return ts.hash_rihs01(msgtype)
    except Exception:  # noqa: BLE001 - a type the typestore cannot parse: no hash
        return ""


def _free_name(path: Path) -> Path:
    """``path`` if free, else path.1, path.2, ... (never overwrite a backup)."""
    if not os.path.lexists(path):
        return path
    i = 1
    while os.path.lexists(f"{path}.{i}"):
        i += 1
    return Path(f"{path}.{i}")


class _FileStats:
    def __init__(self, name: str) -> None:
        self.name = name
        self.count = 0
        self.t_min: int | None = None
        self.t_max: int | None = None
        self.per_channel: dict[int, int] = {}

    def add(self, cid: int, t: int) -> None:
        self.count += 1
        self.per_channel[cid] = self.per_channel.get(cid, 0) + 1
        if self.t_min is None or t < self.t_min:
            self.t_min = t
        if self.t_max is None or t > self.t_max:
            self.t_max = t


@dataclass
class _FileRead:
    """What one ``.mcap`` file gave: its line of the report (``info``: path, state, counts,
    what was lost), its message counts, schemas, channels and metadata records (by name)."""

    info: dict[str, Any]
    stats: _FileStats
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    metadata: dict[str, dict[str, str]]


class _Copy:
    """The complete records of one file copied into a new MCAP (see :func:`_recover`):
    schemas and channels get new ids in order of first use, a channel whose schema was
    never seen is dropped and so are the messages of a channel never seen (counted)."""

    def __init__(self, sink: mcapio.McapSink, info: dict[str, Any], st: _FileStats) -> None:
        self.sink, self.info, self.st = sink, info, st
        self.chunks = mcapio.ChunkBuilder(sink)
        self.schemas: dict[int, Schema] = {}  # original id -> record
        self.channels: dict[int, Channel] = {}
        self.out_schema: dict[int, int] = {}  # original id -> new id
        self.out_channel: dict[int, int] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self._ids = {"schema": 0, "channel": 0}

    def _new_id(self, kind: str) -> int:
        self._ids[kind] += 1
        return self._ids[kind]

    def channel_id(self, cid: int) -> int | None:
        """The new id of channel ``cid`` (its schema and channel written on first use)."""
        new = self.out_channel.get(cid)
        if new is None and cid in self.channels:
            ch = self.channels[cid]
            sid = 0
            if ch.schema_id:
                known = self.out_schema.get(ch.schema_id)
                if known is None:
                    s = self.schemas[ch.schema_id]
                    sid = self.out_schema[ch.schema_id] = self._new_id("schema")
                    self.sink.schema(sid, s.name, s.encoding, s.data)
                else:
                    sid = known
            new = self.out_channel[cid] = self._new_id("channel")
            self.sink.channel(new, sid, ch.topic, ch.message_encoding, dict(ch.metadata))
        return new

    def take(self, rec: McapRecord) -> None:
        """One schema, channel or message record (any other kind is not copied)."""
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            if rec.schema_id and rec.schema_id not in self.schemas:
                return
            self.channels[rec.id] = rec
            self.channel_id(rec.id)
        elif isinstance(rec, Message):
            new = self.channel_id(rec.channel_id)
            if new is None:
                self.info["unknown_channel_messages"] += 1
                return
            self.chunks.add(new, rec.log_time, rec.data, rec.publish_time, rec.sequence)
            self.st.add(rec.channel_id, rec.log_time)

    def records(self, fh: BinaryIO, end: int) -> None:
        """Every complete top-level record of the first ``end`` bytes of ``fh``, in file
        order; a chunk whose CRC fails is skipped and noted, an unreadable record stops."""
        from mcap.exceptions import EndOfFile, McapError
        from mcap.stream_reader import StreamReader, breakup_chunk

        info = self.info
        fh.seek(0)
        # StreamReader reads its input only by .read(n); its signature names IO classes
        reader = StreamReader(_Limited(fh, end), emit_chunks=True)  # type: ignore[arg-type]
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception as exc:  # noqa: BLE001 - a corrupt chunk
                        info["corrupt_chunks"] += 1
                        info.setdefault("corrupt", []).append(
                            f"chunk {rec.message_start_time}..{rec.message_end_time} ns: "
                            f"{type(exc).__name__}"
                        )
                        continue
                    info["chunks"] += 1
                    for r in inner:
                        self.take(r)
                elif isinstance(rec, Metadata):
                    self.metadata[rec.name] = dict(rec.metadata)
                    if rec.name not in ("imdrive", "rosbag2"):
                        self.sink.metadata(rec.name, dict(rec.metadata))
                else:
                    self.take(rec)
        except EndOfFile:
            pass  # expected: a killed file ends after its last complete record
        except (McapError, struct.error, ValueError, UnicodeDecodeError) as exc:
            info["stop"] = f"unreadable record ({type(exc).__name__}: {exc})"


def _recover(path: Path, tmp: Path, texts: dict[str, str]) -> _FileRead:
    """Copy every complete record of ``path`` into a new complete MCAP ``tmp``."""
    from .writer import _library

    size = path.stat().st_size
    info: dict[str, Any] = {
        "path": path.name,
        "state": "recovered",
        "size": size,
        "chunks": 0,
        "corrupt_chunks": 0,
        "unknown_channel_messages": 0,
        "stop": None,
    }
    st = _FileStats(path.name)
    with open(path, "rb") as fh:
        head = fh.read(len(MAGIC))
        if head != MAGIC:
            if size == 0 or MAGIC.startswith(head):
                end, footer = len(head), False
                info["stop"] = "the file holds no complete record (killed before the first write)"
            else:
                raise BagError(f"{path}: not an MCAP file (magic {head[:8]!r})")
        else:
            end, footer, _ = _scan(fh, size)
        info["tail_bytes_lost"] = size - end
        with open(tmp, "xb") as out:
            copy = _Copy(mcapio.McapSink(out, f"{_library()} bag reindex"), info, st)
            if texts:
                copy.sink.metadata("imdrive", dict(texts))
            if head == MAGIC:
                copy.records(fh, end)
            copy.chunks.close_chunk()
            copy.sink.finish()
    info.update(footer=footer, messages=st.count, start_ns=st.t_min, end_ns=st.t_max)
    return _FileRead(info, st, copy.schemas, copy.channels, copy.metadata)


def _read_complete(
    path: Path, summary: Summary, s: Statistics, meta: dict[str, dict[str, str]]
) -> _FileRead:
    st = _FileStats(path.name)
    st.count = s.message_count
    st.per_channel = dict(s.channel_message_counts)
    if s.message_count:
        st.t_min, st.t_max = s.message_start_time, s.message_end_time
    info = {
        "path": path.name,
        "state": "complete",
        "size": path.stat().st_size,
        "chunks": len(summary.chunk_indexes),
        "messages": st.count,
        "start_ns": st.t_min,
        "end_ns": st.t_max,
        "tail_bytes_lost": 0,
    }
    return _FileRead(info, st, summary.schemas, summary.channels, meta)


def _read_or_recover(f: Path, texts: dict[str, str]) -> _FileRead:
    """A complete file as it is; else its complete records copied into a new file put in
    its place, the original kept beside it as ``<name>.orig``."""
    ok = _summary_ok(f)
    if ok is not None:
        return _read_complete(f, *ok)
    tmp = _free_name(f.with_name(f.name + ".reindex.tmp"))
    try:
        res = _recover(f, tmp, texts)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    orig = _free_name(f.with_name(f.name + ".orig"))
    os.rename(f, orig)  # keep the original, then put the readable copy in place
    os.replace(tmp, f)
    res.info["original"] = orig.name
    return res


def _load_yaml(path: Path) -> Any:
    try:
        return yaml.safe_load(path.read_text("utf8"))
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None


def _texts(bag: Path, old_info: object) -> dict[str, str]:
    """imdrive texts known before reading the MCAP files: old metadata, imdrive.yaml."""
    out: dict[str, str] = {}
    sources = []
    if isinstance(old_info, dict) and isinstance(old_info.get("custom_data"), dict):
        sources.append(old_info["custom_data"])
    doc = _load_yaml(bag / "imdrive.yaml") if (bag / "imdrive.yaml").is_file() else None
    if isinstance(doc, dict):
        sources.append(doc)
    for src in sources:
        for k, v in src.items():
            key = _TEXT_KEYS.get(k)
            if key and isinstance(v, str):
                out.setdefault(key, v)
    return out


def _custom_data(
    results: list[_FileRead], old_info: object, texts: dict[str, str]
) -> tuple[dict[str, str], dict[object, dict[str, Any]]]:
    """(custom_data, topic_metadata by topic name) from the old metadata.yaml and
    imdrive.yaml (``texts``), then the MCAP metadata records of each file."""
    custom = dict(old_info.get("custom_data") or {}) if isinstance(old_info, dict) else {}
    custom = {k: v for k, v in custom.items() if isinstance(v, str)}
    for k, v in texts.items():
        custom.setdefault(k, v)
    old_topics: dict[object, dict[str, Any]] = {}  # keyed by what the YAML says
    for r in results:
        rb = r.metadata.get("rosbag2", {}).get("serialized_metadata")
        if rb:
            try:
                doc = yaml.safe_load(rb) or {}
                doc = doc.get("rosbag2_bagfile_information", doc)
                for k, v in (doc.get("custom_data") or {}).items():
                    if isinstance(v, str):
                        custom.setdefault(k, v)
                for t in doc.get("topics_with_message_count") or []:
                    tm = t.get("topic_metadata") or {}
                    old_topics.setdefault(tm.get("name"), tm)
            except (yaml.YAMLError, AttributeError, TypeError):
                pass
        for k, v in r.metadata.get("imdrive", {}).items():
            if _TEXT_KEYS.get(k):
                custom.setdefault(_TEXT_KEYS[k], v)
    if isinstance(old_info, dict):
        for t in old_info.get("topics_with_message_count") or []:
            tm = (t or {}).get("topic_metadata") or {}
            old_topics.setdefault(tm.get("name"), tm)
    return custom, old_topics


def _topics(
    results: list[_FileRead], old_topics: dict[object, dict[str, Any]]
) -> dict[tuple[str, str], dict[str, Any]]:
    """The topics over all files, keyed (name, type), in order of appearance: their
    metadata.yaml entries (the type hash kept from the old entry of the same type)."""
    topics: dict[tuple[str, str], dict[str, Any]] = {}
    for r in results:
        for cid, ch in r.channels.items():
            sch = r.schemas.get(ch.schema_id)
            msgtype = sch.name if sch else ""
            key = (ch.topic, msgtype)
            entry = topics.get(key)
            if entry is None:
                old = old_topics.get(ch.topic) or {}
                digest = old.get("type_description_hash") if old.get("type") == msgtype else None
                entry = topics[key] = {
                    "topic_metadata": {
                        "name": ch.topic,
                        "type": msgtype,
                        "serialization_format": ch.message_encoding or "cdr",
                        "offered_qos_profiles": _qos_list(ch),
                        "type_description_hash": digest or _type_hash(msgtype, sch),
                    },
                    "message_count": 0,
                }
            entry["message_count"] += r.stats.per_channel.get(cid, 0)
    return topics


def _bag_info(
    files: list[Path],
    stats: list[_FileStats],
    topics: dict[tuple[str, str], dict[str, Any]],
    custom: dict[str, str],
    old_info: object,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of metadata.yaml (rosbag2 version 9)."""
    t_mins = [s.t_min for s in stats if s.t_min is not None]
    t_maxs = [s.t_max for s in stats if s.t_max is not None]
    start = min(t_mins) if t_mins else 0
    distro = old_info.get("ros_distro") if isinstance(old_info, dict) else None
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "relative_file_paths": [f.name for f in files],
        "duration": {"nanoseconds": (max(t_maxs) - start) if t_maxs else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(s.count for s in stats),
        "topics_with_message_count": list(topics.values()),
        "compression_format": "",
        "compression_mode": "",
        "files": [
            {
                "path": s.name,
                "starting_time": {"nanoseconds_since_epoch": s.t_min or 0},
                "duration": {
                    "nanoseconds": (s.t_max - s.t_min)
                    if s.count and s.t_max is not None and s.t_min is not None
                    else 0
                },
                "message_count": s.count,
            }
            for s in stats
        ],
        "custom_data": custom or None,
        "ros_distro": distro or "jazzy",
    }


def _write_metadata(bag: Path, info: dict[str, Any]) -> Path | None:
    """Write ``bag/metadata.yaml`` unless it already says exactly that; a previous one
    that differs is kept as ``metadata.yaml.orig`` (returned, else None)."""
    meta_path = bag / "metadata.yaml"
    text = yaml.safe_dump(
        {"rosbag2_bagfile_information": info}, sort_keys=False, allow_unicode=True, width=1000
    )
    backup = None
    if meta_path.is_file():
        if meta_path.read_text("utf8", errors="replace") == text:
            return None
        backup = _free_name(bag / "metadata.yaml.orig")
        os.rename(meta_path, backup)
    replace_text(meta_path, text)
    return backup


def _notes(results: list[_FileRead], custom: dict[str, str]) -> list[str]:
    """What the report says was recovered, lost and missing."""
    notes = []
    for r in results:
        i = r.info
        if i["state"] != "recovered":
            continue
        last = f"log time {i['end_ns']} ns" if i["end_ns"] is not None else "the start"
        notes.append(
            f"{i['path']}: no summary (the writer did not close it: killed?). Recovered "
            f"{i['messages']} messages from {i['chunks']} complete chunks; kept the original "
            f"as {i['original']}. Lost: the chunk that was open when the writer stopped (up "
            f"to ~1 MiB uncompressed of the newest messages, after {last}), never written"
        )
        if i["tail_bytes_lost"]:
            notes.append(
                f"{i['path']}: {i['tail_bytes_lost']} bytes at the end are an "
                "incomplete record (index records or a half-written chunk), dropped"
            )
        if i.get("corrupt_chunks"):
            notes.append(
                f"{i['path']}: {i['corrupt_chunks']} corrupt chunks skipped: "
                + "; ".join(i.get("corrupt", []))
            )
        if i.get("unknown_channel_messages"):
            notes.append(
                f"{i['path']}: {i['unknown_channel_messages']} messages of unknown channels dropped"
            )
        if i.get("stop"):
            notes.append(f"{i['path']}: stopped reading: {i['stop']}")
    missing = [k for k in ("imdrive.params", "imdrive.scenario") if k not in custom]
    if missing:
        notes.append(
            f"custom_data has no {', '.join(missing)} (no imdrive.yaml, no MCAP "
            "metadata record, no old metadata.yaml with them)"
        )
    return notes


def reindex(bag_dir: str | os.PathLike) -> dict[str, Any]:
    """Rebuild ``metadata.yaml`` of ``bag_dir`` from its ``.mcap`` files (recovering files
    without a summary, see the module doc). Returns what was found, recovered and lost."""
    bag = Path(bag_dir)
    if not bag.is_dir():
        raise BagError(f"{bag}: not a folder")
    files = [Path(f) for f in sorted(glob.glob(os.path.join(glob.escape(str(bag)), "*.mcap")))]
    if not files:
        raise BagError(f"{bag}: no .mcap file to reindex")
    meta_path = bag / "metadata.yaml"
    old_doc = _load_yaml(meta_path) if meta_path.is_file() else None
    old_info = old_doc.get("rosbag2_bagfile_information") if isinstance(old_doc, dict) else None
    texts = _texts(bag, old_info)
    results = [_read_or_recover(f, texts) for f in files]
    custom, old_topics = _custom_data(results, old_info, texts)
    topics = _topics(results, old_topics)
    info = _bag_info(files, [r.stats for r in results], topics, custom, old_info)
    backup = _write_metadata(bag, info)
    return {
        "bag": str(bag),
        "files": [r.info for r in results],
        "topics": {k[0]: {"type": k[1], "count": v["message_count"]} for k, v in topics.items()},
        "message_count": info["message_count"],
        "start_ns": info["starting_time"]["nanoseconds_since_epoch"],
        "duration_ns": info["duration"]["nanoseconds"],
        "custom_data_keys": sorted(custom),
        "metadata_backup": backup.name if backup else None,
        "recovered": any(r.info["state"] == "recovered" for r in results),
        "notes": _notes(results, custom),
    }


def format_reindex(res: dict[str, Any]) -> str:
    """The human-readable report of ``reindex`` (what the CLI prints)."""
    lines = [f"bag: {res['bag']}"]
    for i in res["files"]:
        if i["state"] == "complete":
            lines.append(
                f"  {i['path']}: complete ({i['messages']} messages, {i['chunks']} chunks)"
            )
        else:
            lines.append(
                f"  {i['path']}: RECOVERED {i['messages']} messages from "
                f"{i['chunks']} complete chunks (original kept as {i['original']})"
            )
    lines.append(
        f"messages: {res['message_count']}  start {res['start_ns'] * 1e-9:.6f} s  "
        f"duration {res['duration_ns'] * 1e-9:.6f} s"
    )
    for name, t in res["topics"].items():
        lines.append(f"  {name:<32} {t['type']:<36} {t['count']:>8}")
    lines.append("custom_data: " + (", ".join(res["custom_data_keys"]) or "(none)"))
    if res["metadata_backup"]:
        lines.append(f"previous metadata.yaml kept as {res['metadata_backup']}")
    lines.append("wrote metadata.yaml (rosbag2 version 9, storage mcap)")
    for n in res["notes"]:
        lines.append("note: " + n)
    return "\n".join(lines)

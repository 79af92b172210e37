"""MCAP as the bag package writes and reads it: record layouts, the chunk builder, the file
writer with every CRC the format defines, and the scan that checks a file's framing.

Spec: https://mcap.dev/spec; the ``mcap`` package (``records.py``, ``writer.py``,
``_chunk_builder.py``) is the reference this module matches byte for byte in the records
it writes. Every record is ``opcode u8, length u64, body``; integers little endian;
a string is ``u32 byte length + UTF-8``; a map is ``u32 byte length + key, value strings``.

The file this module writes (one ``.mcap`` per bag)::

    magic "\\x89MCAP0\\r\\n"
    Header            profile "ros2", library "imdrive_ros"
    Metadata          "imdrive" {imdrive.params, imdrive.scenario}: at open, so a killed
                      recording keeps its texts inside the file too
    Schema, Channel   at the top level when a topic is added, before its first message
    Chunk             compressed (zstd) records, CRC-32 of the uncompressed records; closed
                      after the message that takes it past CHUNK_SIZE uncompressed bytes (the
                      rosbags writer's rule), or at close
    MessageIndex      one per channel of the chunk, right after it: (log time, offset) pairs
    ...               more chunks (and schemas/channels of topics added later)
    Metadata          "rosbag2" {serialized_metadata: the metadata.yaml content}, at close
    DataEnd           CRC-32 of every byte before it (magic included)
    summary           Schemas, Channels, Statistics, ChunkIndexes, MetadataIndexes,
                      SummaryOffsets
    Footer            summary start, summary-offsets start, CRC-32 of the summary section and
                      of the footer up to that field
    magic

A Message record is ``05, u64 length = 22 + payload, u16 channel id, u32 sequence (0),
u64 log time, u64 publish time (= log time), payload``: a 31-byte head before the payload,
so messages whose payloads have a fixed layout (``wire.FixedLayout``) are fixed-size
records that numpy packs (bulk writer) and parses (fast reader) as structured arrays.

:func:`scan` walks the top-level records of a whole file and checks its framing (every
record inside the file, the footer and the closing magic at the end, the summary where the
footer says); :class:`Scan` then verifies the CRCs (:meth:`Scan.summary_crc_ok`,
:meth:`Scan.data_crc_ok`, :meth:`Scan.chunk_into` for each chunk) and cross-checks the
summary's chunk indexes against the chunks found (:meth:`Scan.check_index`).
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, BinaryIO, TypeVar

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from ..core.errors import ImdriveError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..wire import Buf

MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 2**20  # close a chunk after the message that takes it past this many bytes
ZSTD_LEVEL = -1  # bench_bag.py: 1.3-2.5x faster than 3 (rosbags), 2.6 % larger; 1: no gain
MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
MESSAGE_HEAD_SIZE = MESSAGE_HEAD.size  # 31
_REC = struct.Struct("<BQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_MI_HEAD = struct.Struct("<HI")  # channel id, byte length of the (log, offset) entries
_FOOTER = struct.Struct("<BQQQI")  # opcode, length 20, summary start, offsets start, crc
_FOOTER_SIZE = _FOOTER.size  # 29


class McapFormatError(ImdriveError, ValueError):
    """The file is not a complete, well-formed MCAP file (the text says where and why)."""


# ------------------------------------------------------------------------- records
def _str(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _map(d: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return _U32.pack(len(body)) + body


def record(op: int, body: bytes) -> bytes:
    return _REC.pack(op, len(body)) + body


def schema_record(sid: int, name: str, encoding: str, data: bytes) -> bytes:
    return record(
        Opcode.SCHEMA, _U16.pack(sid) + _str(name) + _str(encoding) + _U32.pack(len(data)) + data
    )


def channel_record(cid: int, sid: int, topic: str, encoding: str, meta: dict[str, str]) -> bytes:
    return record(
        Opcode.CHANNEL, _U16.pack(cid) + _U16.pack(sid) + _str(topic) + _str(encoding) + _map(meta)
    )


def metadata_record(name: str, meta: dict[str, str]) -> bytes:
    return record(Opcode.METADATA, _str(name) + _map(meta))


# ------------------------------------------------------------------------- writer
class McapSink:
    """The file side of the writer: header, top-level records, chunks with their message
    indexes, and at :meth:`finish` the data-end CRC, the summary and the footer."""

    def __init__(self, fh: BinaryIO, library: str, compression: str = "zstd") -> None:
        if compression not in ("zstd", ""):
            raise ValueError(f"compression {compression!r}: only 'zstd' or '' (none)")
        self.fh = fh
        self.pos = 0
        self.crc = 0  # of every byte written so far: the data-section CRC at finish()
        self.compression = compression
        if compression:
            import zstandard

            self._compress = zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress
        self._summary_schemas: list[bytes] = []
        self._summary_channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self.channel_counts: dict[int, int] = {}
        self.messages = 0
        self.chunks = 0
        self.t_min: int | None = None
        self.t_max: int | None = None
        self._write(MAGIC)
        self._write(record(Opcode.HEADER, _str("ros2") + _str(library)))

    def _write(self, b: Buf) -> None:
        self.fh.write(b)
        self.crc = zlib.crc32(b, self.crc)
        self.pos += len(b) if isinstance(b, bytes) else memoryview(b).nbytes

    def schema(self, sid: int, name: str, encoding: str, data: bytes) -> None:
        rec = schema_record(sid, name, encoding, data)
        self._write(rec)
        self._summary_schemas.append(rec)

    def channel(self, cid: int, sid: int, topic: str, encoding: str, meta: dict) -> None:
        rec = channel_record(cid, sid, topic, encoding, meta)
        self._write(rec)
        self._summary_channels.append(rec)
        self.channel_counts.setdefault(cid, 0)

    def metadata(self, name: str, meta: dict[str, str]) -> None:
        rec = metadata_record(name, meta)
        offset = self.pos
        self._write(rec)
        self._metadata_indexes.append(
            record(Opcode.METADATA_INDEX, _U64.pack(offset) + _U64.pack(len(rec)) + _str(name))
        )

    def chunk(self, data: Buf, cids: np.ndarray, logs: np.ndarray, offs: np.ndarray) -> None:
        """Write one chunk of message records (``data``) and its message indexes.
        ``cids``, ``logs``, ``offs``: channel, log time and offset in ``data`` of each."""
        usize = memoryview(data).nbytes
        crc = zlib.crc32(data)
        comp = self._compress(data) if self.compression else bytes(data)
        start, end = int(logs.min()), int(logs.max())
        head = (
            _CHUNK_HEAD.pack(start, end, usize, crc) + _str(self.compression) + _U64.pack(len(comp))
        )
        chunk_start = self.pos
        self._write(_REC.pack(Opcode.CHUNK, len(head) + len(comp)) + head)
        self._write(comp)
        chunk_length = self.pos - chunk_start
        # message indexes: channels in order of first appearance, entries in record order
        order = np.argsort(cids.astype(np.uint16), kind="stable")  # a radix sort
        sorted_cids = cids[order]
        starts = np.flatnonzero(np.diff(sorted_cids, prepend=-1))
        uniq = sorted_cids[starts]
        first = order[starts]  # stable: the first of each group is its first appearance
        bounds = np.append(starts, cids.size)
        pairs = np.empty((cids.size, 2), "<u8")
        pairs[:, 0] = logs[order]
        pairs[:, 1] = offs[order]
        mi_start = self.pos
        mi_offsets = []
        for i in np.argsort(first, kind="stable"):
            c = int(uniq[i])
            entries = pairs[bounds[i] : bounds[i + 1]].tobytes()
            mi_offsets.append(_U16.pack(c) + _U64.pack(self.pos))
            self._write(record(Opcode.MESSAGE_INDEX, _MI_HEAD.pack(c, len(entries)) + entries))
            self.channel_counts[c] = self.channel_counts.get(c, 0) + int(bounds[i + 1] - bounds[i])
        mi_map = b"".join(mi_offsets)
        self._chunk_indexes.append(
            record(
                Opcode.CHUNK_INDEX,
                struct.pack("<QQQQ", start, end, chunk_start, chunk_length)
                + _U32.pack(len(mi_map))
                + mi_map
                + _U64.pack(self.pos - mi_start)
                + _str(self.compression)
                + _U64.pack(len(comp))
                + _U64.pack(usize),
            )
        )
        self.messages += int(cids.size)
        self.chunks += 1
        self.t_min = start if self.t_min is None else min(self.t_min, start)
        self.t_max = end if self.t_max is None else max(self.t_max, end)

    def finish(self) -> None:
        """DataEnd (data-section CRC), the summary, the footer (summary CRC), the magic."""
        self._write(record(Opcode.DATA_END, _U32.pack(self.crc)))
        summary_start = self.pos
        counts = b"".join(
            _U16.pack(c) + _U64.pack(n) for c, n in sorted(self.channel_counts.items())
        )
        statistics = record(
            Opcode.STATISTICS,
            struct.pack(
                "<QHIIIIQQ",
                self.messages,
                len(self._summary_schemas),
                len(self._summary_channels),
                0,  # attachments
                len(self._metadata_indexes),
                self.chunks,
                self.t_min or 0,
                self.t_max or 0,
            )
            + _U32.pack(len(counts))
            + counts,
        )
        groups = [
            (Opcode.SCHEMA, self._summary_schemas),
            (Opcode.CHANNEL, self._summary_channels),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        summary, offsets = bytearray(), bytearray()
        for op, recs in groups:
            if recs:
                body = b"".join(recs)
                offsets += record(
                    Opcode.SUMMARY_OFFSET,
                    bytes([op]) + _U64.pack(summary_start + len(summary)) + _U64.pack(len(body)),
                )
                summary += body
        offsets_start = summary_start + len(summary)
        summary += offsets
        footer_head = _FOOTER.pack(Opcode.FOOTER, 20, summary_start, offsets_start, 0)[:-4]
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(bytes(summary))
        self._write(footer_head + _U32.pack(crc))
        self._write(MAGIC)


class ChunkBuilder:
    """Pending message records of the open chunk; hands each full chunk to the sink.

    Two ways in, one rule for where a chunk ends (after the record that takes it past
    ``limit`` bytes), so the per-message and the bulk path write the same file for the same
    messages: :meth:`add` (one message, ~0.7 us) and :meth:`add_records` (records already
    packed back to back, e.g. a whole simulated run).
    """

    def __init__(self, sink: McapSink, limit: int = CHUNK_SIZE):
        self.sink = sink
        self.limit = limit
        self._parts: list[tuple] = []  # (bytes-like, cids, logs, offsets) in record order
        self._base = 0  # bytes in _parts
        self._new()

    def _new(self) -> None:
        self._buf = bytearray()
        self._cids: list[int] = []
        self._logs: list[int] = []
        self._offs: list[int] = []
        self._room = self.limit - self._base  # bytes the per-message buffer may take

    def add(
        self, cid: int, log_time: int, raw: Buf, publish_time: int | None = None, sequence: int = 0
    ) -> None:
        """One message record (publish time = log time unless given: reindex keeps both)."""
        buf = self._buf
        self._offs.append(len(buf))
        pub = log_time if publish_time is None else publish_time
        buf += MESSAGE_HEAD.pack(5, 22 + len(raw), cid, sequence, log_time, pub)
        buf += raw
        self._cids.append(cid)
        self._logs.append(log_time)
        if len(buf) > self._room:
            self.close_chunk()

    def _seal(self) -> None:
        """Move the per-message buffer into the parts list (before bulk records)."""
        if self._cids:
            offs = np.array(self._offs, np.int64) + self._base
            self._parts.append(
                (self._buf, np.array(self._cids, np.int64), np.array(self._logs, np.int64), offs)
            )
            self._base += len(self._buf)
        self._new()

    def add_records(
        self, data: Buf | np.ndarray, cids: np.ndarray, logs: np.ndarray, sizes: ArrayLike
    ) -> None:
        """Message records packed back to back in ``data`` (1-D uint8 array or bytes), with
        the channel, log time and byte size of each; cut into chunks like :meth:`add`."""
        self._seal()
        data = np.frombuffer(data, np.uint8) if not isinstance(data, np.ndarray) else data
        sizes = np.asarray(sizes, np.int64)
        ends = np.cumsum(sizes)
        if ends.size and ends[-1] != data.size:
            raise ValueError(f"records of {int(ends[-1])} bytes in {data.size} bytes of data")
        i, byte0, n = 0, 0, sizes.size
        while i < n:
            # the chunk ends after the first record whose end passes limit - pending bytes
            j = int(np.searchsorted(ends, byte0 + self.limit - self._base, side="right"))
            last = min(j, n - 1)
            stop = int(ends[last])
            starts = ends[i : last + 1] - sizes[i : last + 1]
            self._parts.append(
                (
                    data[byte0:stop],
                    np.asarray(cids[i : last + 1], np.int64),
                    np.asarray(logs[i : last + 1], np.int64),
                    starts - byte0 + self._base,
                )
            )
            self._base += stop - byte0
            self._room = self.limit - self._base
            i, byte0 = last + 1, stop
            if j < n:
                self.close_chunk()

    @property
    def pending_counts(self) -> dict[int, int]:
        """Messages per channel in the open chunk."""
        out: dict[int, int] = {}
        for c in self._cids:
            out[c] = out.get(c, 0) + 1
        for p in self._parts:
            u, n = np.unique(p[1], return_counts=True)
            for c, k in zip(u.tolist(), n.tolist()):
                out[c] = out.get(c, 0) + k
        return out

    def close_chunk(self) -> None:
        """Write the open chunk (if it holds a message)."""
        self._seal()
        parts, self._parts, self._base = self._parts, [], 0
        self._new()
        if not parts:
            return
        data = parts[0][0] if len(parts) == 1 else b"".join(p[0] for p in parts)
        cat = [np.concatenate([p[i] for p in parts]) for i in (1, 2, 3)]
        self.sink.chunk(data, *cat)


class Closed:
    """Stands in for the chunk builder of a closed writer: every write is refused."""

    def add(self, *args: object, **kwargs: object) -> None:
        raise ValueError("the bag is closed: no more messages can be written")

    add_records = add


# --------------------------------------------------------------------------- scan
@dataclass
class ChunkInfo:
    """A Chunk record found by :func:`scan` and the MessageIndex records after it."""

    pos: int  # file offset of the record (its opcode)
    length: int  # of the whole record
    start: int
    end: int
    usize: int
    crc: int
    compression: str
    data_pos: int  # file offset of the compressed records
    data_len: int
    indexes: list[tuple[int, int, int]] = field(default_factory=list)  # (channel, pos, bytes)

    def where(self) -> str:
        return f"chunk at offset {self.pos} (log time {self.start}..{self.end} ns)"


@dataclass
class Scan:
    """What :func:`scan` found in one file, in file order."""

    size: int
    library: str = ""
    chunks: list[ChunkInfo] = field(default_factory=list)
    messages: list[int] = field(default_factory=list)  # top-level Message records (offsets)
    schemas: dict[int, Schema] = field(default_factory=dict)  # data section, top level
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[tuple[str, dict]] = field(default_factory=list)
    data_end: tuple[int, int] | None = None  # (offset, crc)
    summary_start: int = 0
    summary_offsets_start: int = 0
    summary_crc: int = 0
    footer_pos: int = 0
    statistics: Statistics | None = None
    summary_schemas: dict[int, Schema] = field(default_factory=dict)
    summary_channels: dict[int, Channel] = field(default_factory=dict)
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    orphan_indexes: int = 0  # MessageIndex records not right after a chunk

    def summary_crc_ok(self, data: Buf) -> bool | None:
        """None: the file has no summary CRC (0); else whether it matches."""
        if not self.summary_crc:
            return None
        start = self.summary_start or self.footer_pos
        return zlib.crc32(memoryview(data)[start : self.footer_pos + 25]) == self.summary_crc

    def data_crc_ok(self, data: Buf) -> bool | None:
        """None: no data-section CRC (0, or no DataEnd); else whether it matches."""
        if self.data_end is None or not self.data_end[1]:
            return None
        return zlib.crc32(memoryview(data)[: self.data_end[0]]) == self.data_end[1]

    def check_index(self) -> None:
        """The summary's chunk indexes name exactly the chunks found, with their fields."""
        if not self.chunk_indexes:
            return
        found = {c.pos: c for c in self.chunks}
        seen = set()
        for ix in self.chunk_indexes:
            c = found.get(ix.chunk_start_offset)
            if c is None or ix.chunk_start_offset in seen:
                what = "no chunk" if c is None else "a chunk indexed twice"
                raise McapFormatError(
                    f"the summary's chunk index points at offset {ix.chunk_start_offset}: {what}"
                )
            seen.add(c.pos)
            want = (c.length, c.start, c.end, c.compression, c.data_len, c.usize)
            got = (
                ix.chunk_length,
                ix.message_start_time,
                ix.message_end_time,
                ix.compression,
                ix.compressed_size,
                ix.uncompressed_size,
            )
            if want != got:
                names = ("length", "start time", "end time", "compression", "size", "raw size")
                bad = [f"{n} {a!r} != {b!r}" for n, a, b in zip(names, want, got) if a != b]
                raise McapFormatError(
                    f"{c.where()} disagrees with its index in the summary ({', '.join(bad)})"
                )
        if len(seen) != len(self.chunks):
            lost = [c.pos for c in self.chunks if c.pos not in seen]
            raise McapFormatError(
                f"{len(lost)} chunk(s) missing from the summary's chunk index (first at "
                f"offset {lost[0]})"
            )

    def chunk_into(self, data: Buf, c: ChunkInfo, out: np.ndarray) -> None:
        """Decompress chunk ``c`` into ``out`` (a uint8 array of ``c.usize`` bytes) and
        verify its CRC when it has one (else McapFormatError naming the chunk)."""
        raw = memoryview(data)[c.data_pos : c.data_pos + c.data_len]
        view = out.data  # a memoryview of the uint8 array
        try:
            if c.compression == "zstd":
                import zstandard

                reader = zstandard.ZstdDecompressor().stream_reader(raw)
                n = 0
                while n < c.usize:
                    k = reader.readinto(view[n:])
                    if not k:
                        break
                    n += k
                extra = reader.read(1)
            elif c.compression in ("", "lz4"):
                if c.compression == "lz4":
                    import lz4.frame  # optional, as in the mcap package

                    raw = memoryview(lz4.frame.decompress(raw))
                n = min(len(raw), c.usize)
                view[:n] = raw[:n]
                extra = bytes(raw[n : n + 1])
            else:
                raise McapFormatError(f"{c.where()}: unknown compression {c.compression!r}")
        except McapFormatError:
            raise
        except ImportError:
            raise McapFormatError(f"{c.where()}: {c.compression} not installed") from None
        except Exception as exc:  # noqa: BLE001 - any decoder failure: a corrupt chunk
            raise McapFormatError(f"{c.where()}: cannot decompress ({exc})") from None
        if n != c.usize or len(extra):
            raise McapFormatError(
                f"{c.where()}: {'more than' if len(extra) else n} bytes uncompressed, the "
                f"chunk says {c.usize}"
            )
        if c.crc and zlib.crc32(view) != c.crc:
            raise McapFormatError(f"{c.where()}: CRC mismatch (the chunk is corrupted)")


_R = TypeVar("_R", Schema, Channel, Metadata, Statistics, ChunkIndex, MetadataIndex, SummaryOffset)


def _parse(cls: type[_R], data: Buf, pos: int, length: int) -> _R:
    """An ``mcap.records`` record from its body (a malformed body is McapFormatError)."""
    body = memoryview(data)[pos + 9 : pos + 9 + length]
    try:
        return cls.read(ReadDataStream(io.BytesIO(body)))
    except Exception as exc:  # noqa: BLE001 - whatever the parser meets: a malformed record
        raise McapFormatError(
            f"malformed {cls.__name__} record at offset {pos} ({type(exc).__name__})"
        ) from None


def _parse_message(data: Buf, pos: int, length: int) -> Message:
    """A top-level Message record (its length was checked by :func:`scan`)."""
    body = memoryview(data)[pos + 9 : pos + 9 + length]
    return Message.read(ReadDataStream(io.BytesIO(body)), length)


def _chunk(data: Buf, pos: int, length: int) -> ChunkInfo:
    b = pos + 9
    end = b + length
    if length < _CHUNK_HEAD.size + 4 + 8:
        raise McapFormatError(f"chunk at offset {pos}: {length} bytes, too short")
    start, stop, usize, crc = _CHUNK_HEAD.unpack_from(data, b)
    n = _U32.unpack_from(data, b + 28)[0]
    q = b + 32 + n
    if q + 8 > end:
        raise McapFormatError(f"chunk at offset {pos}: compression name runs past the record")
    try:
        comp = bytes(data[b + 32 : q]).decode()
    except UnicodeDecodeError:
        raise McapFormatError(f"chunk at offset {pos}: compression name not UTF-8") from None
    dlen = _U64.unpack_from(data, q)[0]
    if q + 8 + dlen != end:
        raise McapFormatError(
            f"chunk at offset {pos}: {dlen} bytes of records in a record of {length} bytes"
        )
    return ChunkInfo(pos, 9 + length, start, stop, usize, crc, comp, q + 8, dlen)


def _footer(s: Scan, data: Buf, pos: int, length: int) -> None:
    """The footer record at ``pos``: its summary offsets and CRC into ``s``; the file must
    end with the closing magic right after it."""
    if length != 20:
        raise McapFormatError(f"footer at offset {pos} of {length} bytes (not 20)")
    _, _, s.summary_start, s.summary_offsets_start, s.summary_crc = _FOOTER.unpack_from(data, pos)
    s.footer_pos = pos
    if pos + _FOOTER_SIZE + 8 != s.size or bytes(data[pos + _FOOTER_SIZE :]) != MAGIC:
        raise McapFormatError(
            f"{s.size - pos - _FOOTER_SIZE} bytes after the footer at offset {pos}, "
            "expected the 8-byte closing magic"
        )


def _message_index(s: Scan, data: Buf, pos: int, length: int, open_chunk: ChunkInfo | None) -> None:
    """A MessageIndex record: one of ``open_chunk``'s (channel, offset, entry bytes), or
    an orphan (counted) when it does not follow a chunk."""
    if open_chunk is None:
        s.orphan_indexes += 1
    elif length < 6:
        raise McapFormatError(f"message index at offset {pos}: {length} bytes")
    else:
        cid, n = _MI_HEAD.unpack_from(data, pos + 9)
        if n % 16 or 6 + n > length:
            raise McapFormatError(f"message index at offset {pos}: {n} entry bytes")
        open_chunk.indexes.append((cid, pos + 15, n))


def _record(s: Scan, op: int, data: Buf, pos: int, length: int, in_summary: bool) -> None:
    """Any other top-level record into ``s``: messages outside chunks, the header's
    library, schemas and channels (of the data section or the summary), metadata,
    statistics, chunk indexes; the other index records are parsed (checked) only."""
    if op == Opcode.MESSAGE:
        if length < 22:
            raise McapFormatError(f"message at offset {pos}: {length} bytes")
        s.messages.append(pos)
    elif op == Opcode.HEADER:
        h = memoryview(data)[pos + 9 : pos + 9 + length]
        try:
            stream = ReadDataStream(io.BytesIO(h))
            stream.read_prefixed_string()
            s.library = stream.read_prefixed_string()
        except Exception:  # noqa: BLE001 - whatever the parser meets: a malformed record
            raise McapFormatError(f"malformed header record at offset {pos}") from None
    elif op == Opcode.SCHEMA:
        schema = _parse(Schema, data, pos, length)
        (s.summary_schemas if in_summary else s.schemas)[schema.id] = schema
    elif op == Opcode.CHANNEL:
        channel = _parse(Channel, data, pos, length)
        (s.summary_channels if in_summary else s.channels)[channel.id] = channel
    elif op == Opcode.METADATA and not in_summary:
        meta = _parse(Metadata, data, pos, length)
        s.metadata.append((meta.name, meta.metadata))
    elif op == Opcode.STATISTICS:
        s.statistics = _parse(Statistics, data, pos, length)
    elif op == Opcode.CHUNK_INDEX:
        s.chunk_indexes.append(_parse(ChunkIndex, data, pos, length))
    elif op == Opcode.METADATA_INDEX:
        _parse(MetadataIndex, data, pos, length)
    elif op == Opcode.SUMMARY_OFFSET:
        _parse(SummaryOffset, data, pos, length)


def scan(data: Buf) -> Scan:
    """Walk every top-level record of a whole MCAP file (``data``: its bytes) and check
    the framing; raises McapFormatError saying where the file stops making sense."""
    size = len(data)
    if size < 8 or bytes(data[:8]) != MAGIC:
        if MAGIC.startswith(bytes(data[:8])):
            raise McapFormatError(f"only {size} bytes: the file ends before its first record")
        raise McapFormatError(f"not an MCAP file (starts with {bytes(data[:8])!r})")
    s = Scan(size)
    pos = 8
    open_chunk: ChunkInfo | None = None  # the last chunk, while only MessageIndex records follow
    in_summary = False
    while True:
        if pos + 9 > size:
            raise McapFormatError(
                f"the file ends inside a record at offset {pos}, before the footer (the writer "
                "did not close it, or the file was cut)"
            )
        op, length = _REC.unpack_from(data, pos)
        if pos + 9 + length > size:
            raise McapFormatError(
                f"record 0x{op:02x} at offset {pos} of {length} bytes runs past the end of the "
                f"file ({size} bytes): truncated or corrupted"
            )
        if op == Opcode.FOOTER:
            _footer(s, data, pos, length)
            break
        if op == Opcode.MESSAGE_INDEX:
            _message_index(s, data, pos, length, open_chunk)
        else:
            open_chunk = None
        if op == Opcode.CHUNK:
            open_chunk = _chunk(data, pos, length)
            s.chunks.append(open_chunk)
        elif op == Opcode.DATA_END:
            if length < 4:
                raise McapFormatError(f"data end at offset {pos}: {length} bytes")
            s.data_end = (pos, _U32.unpack_from(data, pos + 9)[0])
            in_summary = True
        else:
            _record(s, op, data, pos, length, in_summary)
        pos += 9 + length
    if s.summary_start and (
        s.data_end is None
        or s.summary_start != s.data_end[0] + 9 + (_REC.unpack_from(data, s.data_end[0])[1])
    ):
        raise McapFormatError(
            f"the footer puts the summary at offset {s.summary_start}, not right after the "
            "data end record"
        )
    return s

"""The bag reader: a rosbag2 MCAP folder into numpy arrays, with every check the format
allows, so that a damaged bag is an error (or, asked for, a flagged partial result) and
never data that merely looks right.

What :func:`read_bag` verifies, in order (:attr:`BagData.integrity` says what it found):

1. ``metadata.yaml`` and ``imdrive.yaml``: every field used is validated (:mod:`.meta`).
2. Each ``.mcap``: the framing of every top-level record up to the footer and the
   closing magic (a truncated file: error, ``imdrive bag reindex`` recovers it); the
   summary CRC and the data-section CRC when present (0 = "none": bags from other writers,
   e.g. rosbags, have none; reported as absent); the summary's chunk indexes against the
   chunks found (offsets, lengths, times, sizes, compression); every chunk decompressed
   with its CRC checked when present; schema and channel records of the data section
   equal to their summary copies; a contract topic (``topics.TYPES``) of another type is
   an error.
3. Message counts per topic against the MCAP statistics and against ``metadata.yaml``;
   every file listed there present. A count that is short is an error naming the topic,
   the expected and the found count — or, with ``accept_partial=True``, a problem in
   ``BagData.problems`` (so is a corrupt chunk, which is then skipped).
4. ``imdrive.params`` / ``imdrive.scenario``: the copies (custom_data, imdrive.yaml, the
   ``imdrive`` and ``rosbag2`` metadata records) must agree.

Two readers of the messages, the same result bit for bit (tested):

* the **fast path** (numpy, ~2.4 M messages/s on S1 here) for what it proves it reads right:
  the message index records of each chunk must tile the chunk exactly (every record
  indexed once, gaps only non-message records, walked), each record's channel and log
  time must equal its index entry, and a channel of a fixed layout
  (``wire.fixed_layout_of``: Vector3Stamped, WrenchStamped, JointState with one joint
  with all three values or velocity only) must have every payload of its size with
  exactly the template's constant bytes (encapsulation, string lengths, frame_id, joint
  name, counts, padding); types with a header or the Clock need the CDR_LE encapsulation
  and 12 bytes for the stamp;
* the **general path** (the ``mcap`` package's record parser, one message at a time, the
  ``wire`` decoders) for everything else: no message index, other layouts (several
  joints...), messages outside chunks.

A message index that disagrees with the records it indexes (an entry outside its chunk or
not at a message, records overlapping, another channel or log time) is corruption, not a
reason to change paths: which side is right is unknown (a bag without CRCs shows a flipped
log time only this way), so it is an error — or, with ``accept_partial``, a problem, the
records read by the general path.

Messages come per topic in the order of the summary's chunk index (else file order), then
record order, finally sorted by log time (stable) if they are not in order.
"""

from __future__ import annotations

import glob
import os
import struct
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.records import Channel, Message, Schema
from numpy.lib.stride_tricks import as_strided

from .. import topics as T
from ..wire import (
    NS,
    fixed_layout_of,
    uncdr_joint_state,
    uncdr_stamp,
    uncdr_vector3_stamped,
    uncdr_wrench_stamped_all,
)
from . import mcapio
from .errors import BagError
from .meta import agreed_texts, load_imdrive_yaml, load_metadata, parse_yaml, texts_in

if TYPE_CHECKING:
    from ..wire import Buf
    from .meta import BagMetadata

    Decoder = Callable[[Buf], tuple[Any, ...]]  # a CDR payload -> (t_ns, its fields)
    Records = dict[tuple[int, int], Schema | Channel]  # (opcode 3 or 4, id) -> the record
    Spans = list[tuple[mcapio.ChunkInfo, int, int]]  # (chunk, start, stop) in U


@dataclass
class TopicData:
    """One topic: header stamps, log times and decoded fields (float64), in log-time order."""

    msgtype: str
    t_ns: np.ndarray
    log_ns: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    raw: list[bytes] | None = None  # the CDR payloads, for the topics read_bag(raw=...) names

    @property
    def count(self) -> int:
        return int(self.log_ns.size)


@dataclass
class FileReport:
    """What was verified in one ``.mcap`` file."""

    name: str
    library: str = ""
    reader: str = "fast"  # or "general (why)"
    chunks: int = 0
    chunk_crcs: int = 0  # chunks whose CRC was present (and verified)
    data_crc: bool | None = None  # True verified, None absent
    summary_crc: bool | None = None
    statistics: bool = False

    def line(self) -> str:
        def crc(v):
            return "verified" if v else "absent (0)"

        chunk = (
            f"{self.chunk_crcs} of {self.chunks} chunk CRCs verified"
            + (
                f", {self.chunks - self.chunk_crcs} absent (0)"
                if self.chunk_crcs < self.chunks
                else ""
            )
            if self.chunks
            else "no chunks"
        )
        by = f", written by {self.library}" if self.library else ""
        return (
            f"{self.name}: {chunk}; data-section CRC {crc(self.data_crc)}; summary CRC "
            f"{crc(self.summary_crc)}; read by the {self.reader} reader{by}"
        )


@dataclass
class Integrity:
    """What :func:`read_bag` verified, and the problems accepted with accept_partial."""

    files: list[FileReport] = field(default_factory=list)
    counts: str = ""
    copies: list[str] = field(default_factory=list)  # where imdrive.params was found
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def lines(self) -> list[str]:
        out = [f.line() for f in self.files]
        out.append(self.counts)
        if self.copies:
            n = len(self.copies)
            out.append(
                f"imdrive.params: {n} cop{'ies agree' if n > 1 else 'y'} ({', '.join(self.copies)})"
            )
        else:
            out.append("imdrive.params: none in the bag")
        return out


@dataclass
class BagData:
    path: Path
    params_text: str | None
    scenario_text: str | None
    topics: dict[str, TopicData]
    integrity: Integrity = field(default_factory=Integrity)

    @property
    def problems(self) -> list[str]:
        """Damage accepted with ``accept_partial=True`` (empty for a sound bag): callers
        print these and give their result a status other than "ok"."""
        return self.integrity.problems


# msgtype -> (decoder, names of the decoded fields after t_ns)
_DECODERS: dict[str, tuple[Decoder, tuple[str, ...]]] = {
    T.VECTOR3_STAMPED: (uncdr_vector3_stamped, ("x", "y", "z")),
    T.JOINT_STATE: (uncdr_joint_state, ("position", "velocity", "effort")),
    T.WRENCH_STAMPED: (
        uncdr_wrench_stamped_all,
        ("force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z"),
    ),
}


def _decoder_for(schema: Schema | None) -> tuple[Decoder | None, tuple[str, ...]]:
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


class _NotFast(Exception):
    """The fast path cannot prove it reads this file right (the text says why)."""


class _Corrupt(_NotFast):
    """The message index and the records it indexes disagree: the file is corrupted (an
    MCAP writer indexes every message of a chunk), and which of them is right is unknown."""


@dataclass
class _Part:
    """Messages of one channel of one file, decoded."""

    cid: int
    topic: str
    msgtype: str
    t_ns: np.ndarray
    log_ns: np.ndarray
    fields: dict[str, np.ndarray] | None  # None: no decoder (t_ns = log_ns)
    raw: list[bytes] | None = None


# --------------------------------------------------------------------- fast path
def _window(U: np.ndarray, width: int) -> np.ndarray:
    """Every ``width`` bytes of U as a row (a view): rows at any offsets by one take."""
    return as_strided(U, shape=(max(U.size - width + 1, 0), width), strides=(1, 1))


def _runs(U: np.ndarray, starts: np.ndarray, width: int) -> list[tuple]:
    """Records of ``width`` bytes at ``starts`` in U as runs of equal spacing: (buffer,
    offset of the first, spacing, a, b) for starts[a:b]. A record field is then a strided
    view of the buffer (:func:`_col`), no copy; too many runs: one windowed take."""
    m = starts.size
    if m < 2:
        return [(U, int(starts[0]), width, 0, 1)] if m else []
    d = np.diff(starts)
    splits = (np.flatnonzero(d[1:] != d[:-1]) + 2).tolist()  # a new run after each change
    if len(splits) > 32:
        return [(_window(U, width)[starts].reshape(-1), 0, width, 0, m)]
    out = []
    for a, b in zip([0, *splits], [*splits, m]):
        if a < b:
            step = int(starts[a + 1] - starts[a]) if b - a > 1 else width
            out.append((U, int(starts[a]), step, a, b))
    return out


def _col(run: tuple, offset: int, fmt: str) -> np.ndarray:
    """The field at ``offset`` of every record of a run (a strided view)."""
    buf, o0, step, a, b = run
    return np.ndarray((b - a,), fmt, buffer=buf, offset=o0 + offset, strides=(step,))


def _walk_gap(U: np.ndarray, a: int, b: int, found: Records) -> None:
    """Records between indexed messages: must be non-message records ending exactly at b."""
    from .mcapio import _parse

    buf = U.data  # the bytes of U (a memoryview), what struct and the parser read
    while a < b:
        if a + 9 > b:
            raise _NotFast("a chunk has bytes that are not a whole record")
        op, length = struct.unpack_from("<BQ", buf, a)
        if a + 9 + length > b:
            raise _NotFast("a record inside a chunk overlaps an indexed message")
        if op == 5:
            raise _NotFast("a message inside a chunk is not in its message index")
        if op in (3, 4):
            try:
                rec = _parse(Schema, buf, a, length) if op == 3 else _parse(Channel, buf, a, length)
            except mcapio.McapFormatError as exc:
                raise _NotFast(str(exc)) from None
            found.setdefault((op, rec.id), rec)
        a += 9 + length


def _fast(
    data: Buf,
    sc: mcapio.Scan,
    U: np.ndarray,
    spans: Spans,
    channels: dict[int, Channel],
    schemas: dict[int, Schema],
    want: Collection[str] | None,
    inner: Records,
    raw: Collection[str],
) -> list[_Part]:
    """Every message of the wanted channels, vectorised (see the module docstring).
    ``U``: the uncompressed chunks back to back, ``spans``: (chunk, start, stop) in U."""
    if sc.messages:
        raise _NotFast("messages outside chunks")
    if sc.orphan_indexes:
        raise _NotFast("message indexes not right after their chunk")
    base = np.array([a for _, a, _ in spans] + [U.size], np.int64)
    sizes = np.diff(base)
    offs, logs, cids = [], [], []
    for i, (chunk, _, _) in enumerate(spans):
        for channel_id, p, n in chunk.indexes:
            e = np.frombuffer(data, "<u8", count=n // 8, offset=p).reshape(-1, 2)
            if e.size and int(e[:, 1].max()) + mcapio.MESSAGE_HEAD_SIZE > sizes[i]:
                raise _Corrupt("a message index points outside its chunk")
            logs.append(e[:, 0])
            offs.append(e[:, 1].astype(np.int64) + base[i])
            cids.append(np.full(len(e), channel_id, np.int64))
    off = np.concatenate(offs) if offs else np.zeros(0, np.int64)
    log = np.concatenate(logs) if logs else np.zeros(0, np.uint64)
    cid = np.concatenate(cids) if cids else np.zeros(0, np.int64)
    order = np.argsort(off, kind="stable")
    off, log, cid = off[order], log[order], cid[order]
    head = _window(U, 9)[off]
    if (head[:, 0] != 5).any():
        raise _Corrupt("a message index points at a record that is not a message")
    length = np.ascontiguousarray(head[:, 1:]).view("<u8")[:, 0].astype(np.int64)
    if length.size and (length.min() < 22 or length.max() > U.size):
        raise _Corrupt("a message record of an impossible length")
    end = off + 9 + length
    # tiling: within each chunk the indexed records and the walked gaps cover every byte
    cut = np.searchsorted(off, base)
    for i in range(len(spans)):
        a, b = cut[i], cut[i + 1]
        starts = np.concatenate((off[a:b], [base[i + 1]]))
        ends = np.concatenate(([base[i]], end[a:b]))
        if (ends > starts).any():
            raise _Corrupt("records of a chunk overlap (or run past it)")
        for g in np.flatnonzero(ends != starts):
            _walk_gap(U, int(ends[g]), int(starts[g]), inner)
    for (_, i), rec in inner.items():  # schemas and channels inside chunks (rosbags)
        if isinstance(rec, Schema):  # op 3
            schemas.setdefault(i, rec)
        else:
            channels.setdefault(i, rec)
    if not set(np.unique(cid).tolist()) <= set(channels):
        raise _NotFast("messages of a channel without a channel record")
    parts = []
    by_cid = np.argsort(cid.astype(np.uint16), kind="stable")  # a radix sort
    bounds = np.searchsorted(cid[by_cid], np.arange(max(channels, default=0) + 2))
    for c, ch in channels.items():
        if want is not None and ch.topic not in want:
            continue
        sel = by_cid[bounds[c] : bounds[c + 1]] if c + 1 < bounds.size else by_cid[:0]
        schema = schemas.get(ch.schema_id)
        part = _fast_channel(U, off[sel], length[sel], log[sel], c, ch, schema)
        if ch.topic in raw:
            head = mcapio.MESSAGE_HEAD_SIZE
            part.raw = [
                U[o + head : o + 9 + n].tobytes()
                for o, n in zip(off[sel].tolist(), length[sel].tolist())
            ]
        parts.append(part)
    return parts


def _fast_channel(
    U: np.ndarray,
    off: np.ndarray,
    length: np.ndarray,
    log_idx: np.ndarray,
    c: int,
    ch: Channel,
    schema: Schema | None,
) -> _Part:
    msgtype = schema.name if schema else ""
    dec, names = _decoder_for(schema)
    m = off.size
    t_ns = np.empty(m, np.int64)
    log_ns = np.empty(m, np.int64)
    fields = {k: np.empty(m, np.float64) for k in names}
    head = mcapio.MESSAGE_HEAD_SIZE
    one = not m or (length == length[0]).all()  # one record size (a lock-step bag)
    for L in length[:1] if one else np.unique(length):  # a group per record size
        sel = np.arange(m) if one else np.flatnonzero(length == L)
        P = int(L) - 22
        words: tuple[tuple[int, str, int], ...] = ()
        values: Sequence[tuple[str, int, str]] = ()
        if dec is None:
            width = head
        elif names:
            first = int(off[sel[0]]) + head
            lay = fixed_layout_of(msgtype, bytes(U[first : first + P]))
            if lay is None or lay.size != P:
                raise _NotFast(f"{ch.topic}: {msgtype} payloads without a fixed layout")
            width, words = head + P, lay.constant_words
            values = [(k, o, f) for k, o, f in lay.fields]
        else:  # the stamp only, after the CDR_LE encapsulation (its byte 1 is 1)
            if P < 12:
                raise _NotFast(f"{ch.topic}: a payload of {P} bytes, no stamp")
            width, words = head + 12, ((1, "<u1", 1),)
            values = [("sec", 4, "<i4"), ("nanosec", 8, "<u4")]
        for run in _runs(U, off[sel], width):
            idx = slice(run[3], run[4]) if one else sel[run[3] : run[4]]
            log = _col(run, 15, "<u8")
            if (
                (_col(run, 9, "<u2") != c).any()
                or (log != log_idx[idx]).any()
                or (log >> np.uint64(63)).any()
            ):
                raise _Corrupt("message records disagree with their index entries")
            log_ns[idx] = log
            if dec is None:
                t_ns[idx] = log
                continue
            for o, fmt, val in words:
                if (_col(run, head + o, fmt) != val).any():
                    raise _NotFast(f"{ch.topic}: payloads that differ from the {msgtype} layout")
            v = {k: _col(run, head + o, f) for k, o, f in values}
            t_ns[idx] = v["sec"].astype(np.int64) * NS + v["nanosec"]
            for k in names:
                fields[k][idx] = v[k] if k in v else np.nan
    return _Part(c, ch.topic, msgtype, t_ns, log_ns, fields if dec is not None else None)


# ------------------------------------------------------------------ general path
def _general(
    f: Path,
    data: Buf,
    sc: mcapio.Scan,
    U: np.ndarray,
    spans: Spans,
    channels: dict[int, Channel],
    schemas: dict[int, Schema],
    want: Collection[str] | None,
    inner: Records,
    raw: Collection[str],
) -> list[_Part]:
    """One message at a time through the ``mcap`` package's record parser."""
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    acc: dict[int, tuple] = {}  # channel -> (decoder, msgtype, rows, logs, payloads or None)

    def take(msg: Message) -> None:
        entry = acc.get(msg.channel_id)
        if entry is None:
            ch = channels.get(msg.channel_id)
            if ch is None:
                raise BagError(f"{f}: a message of channel {msg.channel_id}, which has no record")
            if want is not None and ch.topic not in want:
                acc[msg.channel_id] = entry = (None, None, None, None, None)
            else:
                schema = schemas.get(ch.schema_id)
                dec = _decoder_for(schema)[0]
                keep: list[bytes] | None = [] if ch.topic in raw else None
                entry = acc[msg.channel_id] = (dec, schema.name if schema else "", [], [], keep)
        dec, msgtype, rows, logs, payloads = entry
        if logs is None:
            return
        if payloads is not None:
            payloads.append(bytes(msg.data))
        if msg.log_time >= 2**63:
            raise BagError(f"{f}: a message with log time {msg.log_time} (>= 2**63 ns): corrupted")
        logs.append(msg.log_time)
        if dec is not None:
            try:
                rows.append(dec(msg.data))
            except (struct.error, ValueError, IndexError) as exc:
                topic = channels[msg.channel_id].topic
                raise BagError(
                    f"{f}: message on {topic} at log time {msg.log_time} is not a valid "
                    f"{msgtype} CDR payload ({exc})"
                ) from None

    for c, a, b in spans:
        try:
            recs = breakup_chunk(Chunk("", bytes(U[a:b]), c.end, c.start, 0, b - a))
        except Exception as exc:  # noqa: BLE001 - whatever the mcap parser meets
            raise BagError(f"{f}: {c.where()}: malformed records ({type(exc).__name__})") from None
        for rec in recs:
            if isinstance(rec, Message):
                take(rec)
            elif isinstance(rec, (Schema, Channel)):
                inner.setdefault((3 if isinstance(rec, Schema) else 4, rec.id), rec)
                if isinstance(rec, Channel):
                    channels.setdefault(rec.id, rec)
                else:
                    schemas.setdefault(rec.id, rec)
    for pos in sc.messages:  # messages outside chunks, in file order
        length = struct.unpack_from("<Q", data, pos + 1)[0]
        try:
            msg = mcapio._parse_message(data, pos, length)
        except Exception:  # noqa: BLE001 - whatever the mcap parser meets
            raise BagError(f"{f}: malformed message record at offset {pos}") from None
        take(msg)
    parts = []
    for cidx, ch in channels.items():
        if want is not None and ch.topic not in want:
            continue
        schema = schemas.get(ch.schema_id)
        dec, names = _decoder_for(schema)
        _, _, rows, logs, payloads = acc.get(cidx, (None, None, [], [], None))
        log_ns = np.array(logs, dtype=np.int64)
        if dec is None:
            part = _Part(cidx, ch.topic, schema.name if schema else "", log_ns.copy(), log_ns, None)
        else:
            cols = list(zip(*rows)) if rows else [()] * (1 + len(names))
            t_ns = np.array(cols[0], dtype=np.int64)
            fields = {k: np.array(v, dtype=np.float64) for k, v in zip(names, cols[1:])}
            part = _Part(cidx, ch.topic, schema.name if schema else "", t_ns, log_ns, fields)
        if ch.topic in raw:
            part.raw = payloads if payloads is not None else []
        parts.append(part)
    return parts


# ----------------------------------------------------------------------- reading
def _read_file(
    f: Path,
    bag: Path,
    want: Collection[str] | None,
    fast: bool,
    problem: Callable[[str], None],
    raw: Collection[str] = frozenset(),
) -> tuple[list[_Part], FileReport, list[tuple[str, dict[str, str]]]]:
    """(parts, report, text copies) of one .mcap file, verified (module docstring)."""
    try:
        data = f.read_bytes()
    except OSError as exc:
        raise BagError(f"{f}: cannot read ({exc.strerror})") from None
    try:
        sc = mcapio.scan(data)
        sc.check_index()
    except mcapio.McapFormatError as exc:
        raise BagError(
            f"{f}: truncated or corrupted MCAP file ({exc}); try `imdrive bag reindex {bag}` "
            "to recover the complete chunks"
        ) from None
    rep = FileReport(f.name, sc.library, chunks=len(sc.chunks))
    rep.statistics = sc.statistics is not None
    rep.summary_crc = sc.summary_crc_ok(data)
    if rep.summary_crc is False:
        raise BagError(
            f"{f}: summary CRC mismatch: the summary section (schemas, channels, statistics, "
            "chunk index) is corrupted"
        )
    schemas = {**sc.schemas, **sc.summary_schemas}
    channels = {**sc.channels, **sc.summary_channels}
    inner: Records = {(3, i): r for i, r in sc.schemas.items()}
    inner.update({(4, i): r for i, r in sc.channels.items()})
    U, spans = _uncompressed(f, data, sc, rep, problem)
    parts = None
    if fast:
        try:
            parts = _fast(data, sc, U, spans, channels, schemas, want, inner, raw)
        except _NotFast as why:
            rep.reader = f"general ({why})"
            if isinstance(why, _Corrupt):  # refuse to guess (fuzz suite, issue 14)
                problem(f"{f}: {why}: corrupted; the records were read without the index")
    else:
        rep.reader = "general (asked for)"
    if parts is None:
        parts = _general(f, data, sc, U, spans, channels, schemas, want, inner, raw)
    _check_records(f, sc, inner, schemas, channels, parts, problem)
    return parts, rep, _text_copies(f, sc)


def _uncompressed(
    f: Path, data: Buf, sc: mcapio.Scan, rep: FileReport, problem: Callable[[str], None]
) -> tuple[np.ndarray, Spans]:
    """(U, spans): the chunks uncompressed back to back in the summary's order (as the
    mcap package's indexed reader), each CRC checked (a bad chunk is a problem, its
    messages lost); then the data-section CRC."""
    order = sc.chunks
    if sc.chunk_indexes:  # the summary's order, as the mcap package's indexed reader
        at = {c.pos: c for c in sc.chunks}
        order = [at[ix.chunk_start_offset] for ix in sc.chunk_indexes]
    total = sum(c.usize for c in order)
    try:
        U = np.empty(total, np.uint8)
    except (MemoryError, ValueError):
        raise BagError(f"{f}: the chunks claim {total} bytes uncompressed: corrupted") from None
    spans: Spans = []
    pos = 0
    for c in order:
        try:
            sc.chunk_into(data, c, U[pos : pos + c.usize])
        except mcapio.McapFormatError as exc:
            problem(f"{f}: truncated or corrupted MCAP file: {exc}; its messages are lost")
            continue
        spans.append((c, pos, pos + c.usize))
        pos += c.usize
        rep.chunk_crcs += bool(c.crc)
    rep.data_crc = sc.data_crc_ok(data)  # after the chunks: their CRCs say which is bad
    if rep.data_crc is False:
        problem(f"{f}: data-section CRC mismatch: a record of the data section is corrupted")
    return U[:pos], spans


def _check_records(
    f: Path,
    sc: mcapio.Scan,
    inner: Records,
    schemas: dict[int, Schema],
    channels: dict[int, Channel],
    parts: list[_Part],
    problem: Callable[[str], None],
) -> None:
    """The schemas and channels inside chunks equal the summary's, the contract topics
    have their types in CDR, and the messages read per channel the MCAP statistics."""
    for (op, i), rec in inner.items():
        other = (schemas if op == 3 else channels).get(i)
        if other is not None and other != rec:
            what = "schema" if op == 3 else "channel"
            raise BagError(
                f"{f}: {what} {i} differs between the data section and the summary "
                f"({getattr(rec, 'name', getattr(rec, 'topic', ''))!r} vs "
                f"{getattr(other, 'name', getattr(other, 'topic', ''))!r}): corrupted"
            )
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        msgtype = schema.name if schema else "(no schema)"
        want_type = T.TYPES.get(ch.topic)
        if want_type is not None and (msgtype != want_type or ch.message_encoding != "cdr"):
            got = msgtype if msgtype != want_type else f"encoding {ch.message_encoding!r}"
            raise BagError(
                f"{f}: topic {ch.topic} has {got}, the contract (docs/design.md §7) says "
                f"{want_type} in CDR"
            )
    if sc.statistics is not None:
        expected = sc.statistics.channel_message_counts
        for p in parts:
            if p.log_ns.size != expected.get(p.cid, 0):
                problem(
                    f"{f}: {p.topic}: {p.log_ns.size} messages read, the MCAP statistics say "
                    f"{expected.get(p.cid, 0)}"
                )


def _text_copies(f: Path, sc: mcapio.Scan) -> list[tuple[str, dict[str, str]]]:
    """The copies of the imdrive texts in the file's MCAP metadata records (``imdrive``,
    and rosbag2's ``custom_data``), each labelled."""
    copies = []
    for name, record in sc.metadata:
        label = f"MCAP metadata record {name!r} ({f.name})"
        if name == "imdrive":
            copies.append((label, texts_in(record, f"{f}: metadata record 'imdrive'")))
        elif name == "rosbag2" and "serialized_metadata" in record:
            doc = parse_yaml(record["serialized_metadata"], f"{f}: metadata record 'rosbag2'")
            doc = doc.get("rosbag2_bagfile_information", doc) if isinstance(doc, dict) else doc
            if not isinstance(doc, dict):
                raise BagError(f"{f}: metadata record 'rosbag2' is not a mapping")
            copies.append(
                (
                    f"{label} custom_data",
                    texts_in(doc.get("custom_data"), f"{f}: metadata record 'rosbag2' custom_data"),
                )
            )
    return copies


def read_bag(
    path: str | os.PathLike,
    topics: str | Iterable[str] | None = None,
    *,
    accept_partial: bool = False,
    fast: bool = True,
    raw: str | Iterable[str] = (),
) -> BagData:
    """Read a rosbag2 MCAP bag folder into numpy arrays, verified (module docstring).

    ``topics``: names to keep (None: all). ``accept_partial``: read what is sound of a
    damaged bag and list the damage in ``BagData.problems`` instead of refusing it.
    ``fast=False``: always the general path (for tests and debugging). ``raw``: topics
    whose CDR payloads are kept too (``TopicData.raw``, in the order of the arrays).
    Any bad input is a :class:`BagError` of one line naming the file and the problem."""
    path = Path(path)
    meta_path = path / "metadata.yaml"
    files = _mcap_files(path)
    meta = load_metadata(meta_path)
    want = None if topics is None else [topics] if isinstance(topics, str) else list(topics)
    raw = frozenset([raw] if isinstance(raw, str) else raw)
    problems: list[str] = []

    def problem(text: str) -> None:
        if not accept_partial:
            raise BagError(f"{text} (--accept-partial reads the rest, flagged)")
        problems.append(text)

    names = [Path(f).name for f in files]
    if meta.files is not None:
        listed = [Path(x).name for x in meta.files]
        for x in listed:
            if x not in names:
                problem(f"{meta_path}: lists {x}, which is not in {path}: its messages are missing")
        for x in names:
            if x not in listed:
                problem(f"{path / x}: not listed in metadata.yaml relative_file_paths")
    copies = [("metadata.yaml custom_data", meta.texts)]
    yml = load_imdrive_yaml(path / "imdrive.yaml")
    if yml is not None:
        copies.append(("imdrive.yaml", yml))
    integ = Integrity(problems=problems)
    acc: dict[str, tuple[str, list[_Part]]] = {}  # topic -> (msgtype, parts)
    for f in files:
        parts, rep, more = _read_file(Path(f), path, want, fast, problem, raw)
        integ.files.append(rep)
        copies += more
        for p in parts:
            entry = acc.setdefault(p.topic, (p.msgtype, []))
            if entry[0] != p.msgtype:
                raise BagError(f"{f}: topic {p.topic} has type {p.msgtype} and {entry[0]}")
            entry[1].append(p)
    texts, integ.copies = agreed_texts(path, copies)
    out = {
        topic: _topic_data(msgtype, parts, topic in raw) for topic, (msgtype, parts) in acc.items()
    }
    integ.counts = _check_counts(meta, out, want, integ, problem)
    return BagData(path, texts.get("imdrive.params"), texts.get("imdrive.scenario"), out, integ)


def _mcap_files(path: Path) -> list[str]:
    """The ``.mcap`` files of bag folder ``path`` (sorted), which must have its
    ``metadata.yaml`` too (else a BagError saying what is missing and what to do)."""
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
    return files


def _topic_data(msgtype: str, parts: list[_Part], keep_raw: bool) -> TopicData:
    """One topic's parts (one per file, in file order) as one TopicData, in log-time order
    (a stable sort when the files' messages interleave)."""
    log_ns = np.concatenate([p.log_ns for p in parts])
    t_ns = np.concatenate([p.t_ns for p in parts])
    names_ = _DECODERS.get(msgtype, (None, ()))[1]
    fields: dict[str, np.ndarray] = {}
    if not all(p.fields is None for p in parts):
        fields = {k: np.concatenate([_fields(p)[k] for p in parts]) for k in names_}
    payloads = [b for p in parts for b in p.raw or ()] if keep_raw else None
    if not np.all(log_ns[1:] >= log_ns[:-1]):
        order = np.argsort(log_ns, kind="stable")
        log_ns, t_ns = log_ns[order], t_ns[order]
        fields = {k: v[order] for k, v in fields.items()}
        if payloads is not None:
            payloads = [payloads[i] for i in order.tolist()]
    return TopicData(msgtype, t_ns, log_ns, fields, payloads)


def _fields(p: _Part) -> dict[str, np.ndarray]:
    """A decoded part's fields (a part of a topic with a decoder has them)."""
    if p.fields is None:
        raise BagError(f"{p.topic}: a file's part has no decoded fields and another has")
    return p.fields


def _check_counts(
    meta: BagMetadata,
    out: dict[str, TopicData],
    want: Collection[str] | None,
    integ: Integrity,
    problem: Callable[[str], None],
) -> str:
    """Counts per topic (and in all) against metadata.yaml; the line for the report (the
    MCAP statistics were compared per file, in :func:`_read_file`)."""
    where = meta.path
    checked = ["the MCAP statistics"]
    if not all(r.statistics for r in integ.files):
        checked = ["the MCAP statistics (absent in some file: not checked there)"]
    if meta.topic_counts is None or meta.topic_types is None:  # both or neither
        checked.append("(metadata.yaml lists no topics_with_message_count: not checked)")
    else:
        checked.append("metadata.yaml")
        for topic, td in out.items():
            exp = meta.topic_counts.get(topic)
            if exp is None:
                problem(
                    f"{where}: {topic} ({td.count} messages in the .mcap files) is not in "
                    "topics_with_message_count"
                )
            elif exp != td.count:
                problem(
                    f"{where}: {topic}: {td.count} messages in the .mcap files, "
                    f"metadata.yaml says {exp}"
                )
            elif td.msgtype not in meta.topic_types[topic]:
                raise BagError(
                    f"{where}: {topic} has type {meta.topic_types[topic]}, the .mcap files "
                    f"say {td.msgtype}"
                )
        for topic, exp in meta.topic_counts.items():
            if exp and topic not in out and (want is None or topic in want):
                problem(
                    f"{where}: {topic}: metadata.yaml says {exp} messages, the .mcap files "
                    "have no such topic"
                )
    total = sum(td.count for td in out.values())
    if want is None and meta.message_count is not None and meta.message_count != total:
        problem(f"{where}: message_count {meta.message_count}, the .mcap files hold {total}")
    return (
        f"message counts of {len(out)} topics ({total} messages) compared with "
        + " and ".join(checked)
        + (": equal" if integ.ok else f": {len(integ.problems)} problem(s)")
    )

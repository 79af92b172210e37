#!/usr/bin/env python3
"""Fuzz the bag readers (issue 14): corrupted copies of tiny bags through the readers behind
``imdrive bag info``, ``imdrive compare`` and ``imdrive replay``, every outcome classified.

    .venv/bin/python scripts/fuzz_campaign.py [--cases N] [--seed S] [--json FILE]

The tiny bags (:func:`make_bags`, 0.1 s = 1001 samples of a sensored drive run, all
contract topics) are written three ways: ``ours`` by the project's writer (chunk,
data-section and summary CRCs), ``rosbags`` by the rosbags writer as the first round
wrote the sample bags (zstd chunks, no CRC at all) and ``rosbags-plain`` by it without
compression, so that flipped bits reach the payloads and only the plausibility rules
(``analysis/inputs.py``) stand between them and a score. Each case copies one bag and
corrupts it one way (:data:`KINDS`): truncation, a zeroed range, one flipped bit in a
chunk, in the header (magic, header and metadata records before the first chunk), in the
rest of the data section (message indexes, the closing metadata record, DataEnd), in the
summary (and footer), in ``metadata.yaml`` or in ``imdrive.yaml``, or (``value``, the
uncompressed bags) a float of a message the observers use made non-finite or huge.

Each copy goes through four readers, each under a time limit, in-process:

* ``info``: :func:`read_bag` (what ``bag info`` prints: topics, types, counts, times, texts);
* ``partial``: the same with ``accept_partial=True`` (``bag info --accept-partial``);
* ``compare``: :func:`analysis.compare.compare` with the ASMO (the metrics, no plot);
* ``replay``: :func:`analysis.replay.plan` (the input-reading path of ``imdrive replay``:
  the samples it would publish, raw CDR, and the truth it would copy; not the ROS part).

An outcome is **error** (a refusal of one line, no traceback), **same** (the result of the
pristine bag, bit for bit), **flagged** (a result that lists its problems and has no "ok"
status), **different** (a result that differs from the pristine one and says nothing:
silent wrong data), **traceback** (any other exception) or **timeout**. Two more name
what no check can see in a bag *without CRCs* (``rosbags*``), counted apart:

* **undetectable**: only the content of payloads changed (the same messages, counts,
  log times, texts) — for ``info`` any payload value or header stamp (the reader does not
  judge values; compare's and replay's plausibility rules do), for ``compare``/``replay``
  only float values that every plausibility rule accepts (a flipped mantissa bit of a
  current is still a current), and for ``replay``, which plays the raw CDR, bytes no
  reader decodes (a frame_id, a joint name, padding) with the values played unchanged;
* **noted**: header stamps changed in a way the documented handling of real bags repairs
  (a message out of stamp order is sorted, a voltage missing at a stamp is held) and the
  result says so in its notes, as it would for a bag whose messages overtook each other.

The acceptance (:func:`failures`): no traceback, no timeout, no different data, and
neither undetectable nor noted for the bag of our writer (its CRCs see every byte).
``tests/test_fuzz.py`` runs a seeded few hundred cases in CI; this script runs a longer
campaign and prints the table of the issue.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import signal
import struct
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

KINDS = (
    "truncate",
    "zero",
    "flip_chunk",
    "flip_header",
    "flip_data",
    "flip_summary",
    "flip_metadata_yaml",
    "flip_imdrive_yaml",
    "value",
)
BAGS = ("ours", "rosbags", "rosbags-plain")
READERS = ("info", "partial", "compare", "replay")
OUTCOMES = (
    "error",
    "same",
    "flagged",
    "undetectable",
    "noted",
    "different",
    "traceback",
    "timeout",
)
TIME_LIMIT_S = 20.0  # per reader call (the tiny bag reads in ~20 ms; a hang is a failure)

SCENARIO = """scenario:
  name: fuzz_tiny
  description: "0.1 s for the fuzz suite: short magnetisation, 0 -> 300 rpm, a load step"
  t_end: 0.1
  units: {speed: rpm, torque: N*m}
  speed_reference: [[0.0, 0.0], [0.03, 0.0], [0.08, 300.0]]
  load_torque: [[0.0, 0.0], [0.09, 0.0], [0.09, 3.6]]
  windows: [{name: loaded_300rpm, t0: 0.092, t1: 0.1}]
  load_steps: [0.09]
"""
PARAMS = {"controller.t_magnetise": 0.02, "controller.psi_ramp": 0.01}
SCORED = ("/motor/phase_currents", "/controller/voltage_command", "/motor/joint_state")


# ------------------------------------------------------------------------- the bags
def make_bags(root: Path) -> dict[str, Path]:
    """The tiny pristine bags (module docstring), under ``root``."""
    from imdrive_ros.bag import read_bag
    from imdrive_ros.core.params import load_params
    from imdrive_ros.core.scenario import parse_scenario
    from imdrive_ros.recording import write_sim_bag
    from imdrive_ros.sim import simulate

    p = load_params(PARAMS)
    sc = parse_scenario(SCENARIO, n_rated_rpm=1440.0, T_rated=7.2, source="fuzz_tiny")
    r = simulate(p, sc, sensored=True)
    if r.error:
        raise RuntimeError(f"the fuzz bag's run failed: {r.error}")
    out = {"ours": root / "ours"}
    write_sim_bag(r, out["ours"])
    names = list(read_bag(out["ours"]).topics)
    data = read_bag(out["ours"], raw=names)
    for name, compress in (("rosbags", True), ("rosbags-plain", False)):
        out[name] = root / name
        _rosbags_copy(data, out[name], compress)
        shutil.copy(out["ours"] / "imdrive.yaml", out[name] / "imdrive.yaml")
    return out


def _rosbags_copy(data, path: Path, compress: bool) -> None:
    """The messages of ``data`` (BagData with raw payloads) written by rosbags, as the
    first round's writer did (rosbag2 v9, MCAP; zstd chunks when ``compress``)."""
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

    from imdrive_ros import wire

    ts = wire.typestore()
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.set_custom_data("imdrive.params", data.params_text)
    w.set_custom_data("imdrive.scenario", data.scenario_text)
    w.open()
    rows = []
    for order, (topic, td) in enumerate(data.topics.items()):
        conn = w.add_connection(topic, td.msgtype, typestore=ts)
        rows += [(int(t), order, i, conn, raw) for i, (t, raw) in enumerate(zip(td.log_ns, td.raw))]
    for t, _, _, conn, raw in sorted(rows, key=lambda r: r[:3]):
        w.write(conn, t, raw)
    w.close()


# ---------------------------------------------------------------------- mutations
def _mcap(bag: Path) -> Path:
    return next(bag.glob("*.mcap"))


def _regions(data: bytes) -> dict[str, list[tuple[int, int]]]:
    """Byte ranges of the MCAP file per mutation kind (of the pristine file)."""
    from imdrive_ros.bag import mcapio

    sc = mcapio.scan(data)
    chunks = [(c.pos, c.pos + 9 + c.length) for c in sc.chunks]
    first = chunks[0][0] if chunks else sc.summary_start or len(data)
    data_end = sc.summary_start or sc.footer_pos
    gaps, a = [], first
    for lo, hi in chunks:
        if lo > a:
            gaps.append((a, lo))
        a = hi
    if data_end > a:
        gaps.append((a, data_end))
    return {
        "flip_chunk": chunks,
        "flip_header": [(0, first)],
        "flip_data": gaps,
        "flip_summary": [(data_end, len(data))],
    }


def _pick(rng, ranges) -> int:
    sizes = np.array([b - a for a, b in ranges], float)
    i = int(rng.choice(len(ranges), p=sizes / sizes.sum()))
    a, b = ranges[i]
    return int(rng.integers(a, b))


def _value_positions(bag: Path) -> list[tuple[int, str]]:
    """(file offset, what) of every float64 value the observers use in an uncompressed
    MCAP file: x, y, z of the currents and the voltage, the true speed (``wire`` layouts)."""
    from mcap.reader import make_reader

    from imdrive_ros.wire import fixed_layout_of

    f = _mcap(bag)
    data = f.read_bytes()
    out, at = [], 0
    with open(f, "rb") as fh:
        for schema, ch, msg in make_reader(fh).iter_messages(topics=list(SCORED)):
            off = data.find(msg.data, at)  # messages in file order
            lay = fixed_layout_of(schema.name, bytes(msg.data))
            if off < 0 or lay is None:
                continue
            at = off + len(msg.data)
            out += [
                (off + o, f"{ch.topic} {k}")
                for k, o, fmt in lay.fields
                if k in ("x", "y", "z", "velocity") and fmt == "<f8"
            ]
    return out


def mutate(kind: str, bag: Path, rng, regions, values) -> str:
    """Corrupt the copy ``bag`` one way; returns what was done."""
    if kind in ("flip_metadata_yaml", "flip_imdrive_yaml"):
        f = bag / ("metadata.yaml" if kind == "flip_metadata_yaml" else "imdrive.yaml")
    else:
        f = _mcap(bag)
    data = bytearray(f.read_bytes())
    if kind == "truncate":
        cut = int(rng.integers(0, len(data)))
        f.write_bytes(bytes(data[:cut]))
        return f"cut at {cut} of {len(data)}"
    if kind == "zero":
        width = int(rng.choice([1, 8, 64, 512, 4096]))
        a = int(rng.integers(0, max(len(data) - width, 1)))
        data[a : a + width] = bytes(len(data[a : a + width]))
        f.write_bytes(bytes(data))
        return f"{width} bytes zeroed at {a}"
    if kind == "value":
        pos, what = values[int(rng.integers(len(values)))]
        new = [
            struct.pack("<d", math.nan),
            struct.pack("<d", math.inf),
            struct.pack("<d", -math.inf),
            struct.pack("<d", -5.7e154),
            struct.pack("<d", 1e300),
        ][int(rng.integers(5))]
        data[pos : pos + 8] = new
        f.write_bytes(bytes(data))
        return f"{what} at {pos} := {struct.unpack('<d', new)[0]!r}"
    if kind.startswith("flip_") and not kind.endswith("yaml"):
        pos = _pick(rng, regions[kind])
    else:
        pos = int(rng.integers(0, len(data)))
    bit = int(rng.integers(8))
    data[pos] ^= 1 << bit
    f.write_bytes(bytes(data))
    return f"bit {bit} of byte {pos} flipped"


# ------------------------------------------------------------------------ readers
class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout()


def _texts_and_times(d) -> tuple:
    """What a read gave, bit for bit: texts, and per topic type, count, stamps, log
    times and every field."""
    return (
        d.params_text,
        d.scenario_text,
        tuple(
            (k, *_topic_key(td), *(v.tobytes() for v in td.fields.values()))
            for k, td in sorted(d.topics.items())
        ),
    )


def _read_info(bag: Path, accept_partial: bool):
    from imdrive_ros.bag import read_bag

    d = read_bag(bag, accept_partial=accept_partial)
    return _texts_and_times(d), bool(d.problems), d


def _read_compare(bag: Path, out: Path):
    from imdrive_ros.analysis.compare import compare
    from imdrive_ros.analysis.render import bag_json

    res = compare([bag], out, ["asmo"], progress=False, plots=False)
    if res.failed:
        raise _Refused(res.failed[0].reason)
    (b,) = res.bags
    j = bag_json(b)
    for o in j["observers"].values():
        for k in ("compute_s", "us_per_sample", "samples_per_s"):
            o.pop(k)
    j.pop("path")
    flagged = bool(b.problems) or any(m.status != "ok" for m in b.observers.values())
    return json.dumps(j, sort_keys=True, default=repr), flagged, b


def _read_replay(bag: Path):
    from imdrive_ros.analysis.replay import plan

    p = plan(bag)
    key = (
        tuple(p.samples),
        tuple((k, tuple(v)) for k, v in sorted(p.truth.items())),
        tuple(p.notes),
        p.scenario_text,
        p.params.to_yaml(),
    )
    return key, bool(p.problems), p


def decoded_plan(p) -> str:
    """What a replay plan plays and copies, decoded (stamps and values; as text, so that
    NaN equals NaN): the raw CDR without the bytes no reader decodes (frame_id, joint
    names, padding)."""
    from imdrive_ros import topics as T
    from imdrive_ros.wire import uncdr_joint_state, uncdr_vector3_stamped

    dec = {T.MOTOR_JOINT_STATE: uncdr_joint_state, T.MOTOR_ROTOR_FLUX: uncdr_vector3_stamped}
    return repr(
        (
            [(k, uncdr_vector3_stamped(c), uncdr_vector3_stamped(v)) for k, c, v in p.samples],
            [(t, [dec[t](r) for _, r in v]) for t, v in sorted(p.truth.items())],
        )
    )


class _Refused(Exception):
    """compare listed the bag as not compared (its reason is a clean one-line error)."""


def _clean_types():
    from imdrive_ros.analysis.inputs import CompareError
    from imdrive_ros.analysis.replay import ReplayError
    from imdrive_ros.bag import BagError
    from imdrive_ros.core.errors import ParameterError

    return (BagError, CompareError, ReplayError, ParameterError, _Refused)


def run_reader(reader: str, bag: Path, scratch: Path):
    """(key, flagged, detail object) of one reader on one bag (raises on refusal)."""
    if reader == "info":
        return _read_info(bag, False)
    if reader == "partial":
        return _read_info(bag, True)
    if reader == "compare":
        return _read_compare(bag, scratch / "cmp")
    if reader == "replay":
        return _read_replay(bag)
    raise ValueError(reader)


def _topic_key(td) -> tuple:
    return (td.msgtype, td.count, td.t_ns.tobytes(), td.log_ns.tobytes())


def payload_changed(got, base) -> str | None:
    """How the BagData ``got`` differs from ``base`` if only the content of payloads
    changed (same topics, types, counts, log times and texts): "finite" (float values,
    all finite), "non-finite" (float values, some not) or "stamps" (header stamps too);
    None for any other difference, or none."""
    if got.topics.keys() != base.topics.keys() or (got.params_text, got.scenario_text) != (
        base.params_text,
        base.scenario_text,
    ):
        return None
    changed_any, finite, stamps = False, True, False
    for k, x in got.topics.items():
        y = base.topics[k]
        if (x.msgtype, x.count, x.log_ns.tobytes()) != (y.msgtype, y.count, y.log_ns.tobytes()):
            return None
        if x.fields.keys() != y.fields.keys():
            return None
        stamps |= not np.array_equal(x.t_ns, y.t_ns)
        for f, v in x.fields.items():
            changed = v.view(np.uint64) != y.fields[f].view(np.uint64)
            changed_any |= bool(changed.any())
            finite &= bool(np.isfinite(v[changed]).all())
    if stamps:
        return "stamps"
    if not changed_any:
        return None
    return "finite" if finite else "non-finite"


def _read_inputs_topics(bag: Path):
    """The topics compare and replay read (``inputs.INPUT_TOPICS``), by the plain reader."""
    from imdrive_ros.analysis.inputs import INPUT_TOPICS
    from imdrive_ros.bag import read_bag

    return read_bag(bag, topics=INPUT_TOPICS)


def inputs_changed(bag: Path, base) -> str | None:
    """:func:`payload_changed` of the topics compare and replay read (None if unreadable)."""
    try:
        return payload_changed(_read_inputs_topics(bag), base)
    except Exception:  # noqa: BLE001 - any refusal: the readers' own outcome says what
        return None


def classify(reader, bag, base, scratch, changed=None) -> tuple[str, str, object]:
    """(outcome, detail, result) of one reader on a corrupted copy, against ``base`` = the
    pristine (key, flagged, result). ``changed``: :func:`inputs_changed` of the copy (for
    compare and replay)."""
    clean = _clean_types()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
    try:
        key, flagged, detail = run_reader(reader, bag, scratch)
    except _Timeout:
        return "timeout", f"over {TIME_LIMIT_S:g} s", None
    except clean as exc:
        msg = str(exc)
        if "\n" in msg or not msg:
            return "traceback", f"{type(exc).__name__} of several lines: {msg!r:.300}", None
        return "error", msg, None
    except Exception as exc:  # noqa: BLE001 - what the fuzzer is for
        return "traceback", f"{type(exc).__name__}: {exc!s:.300}", None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    if flagged:  # (also when the data read are the pristine ones: the output says PARTIAL)
        probs = getattr(detail, "problems", None) or []
        return "flagged", f"{len(probs)} problem(s): {probs[0]:.200}" if probs else "not ok", detail
    if key == base[0]:
        return "same", "", detail
    if reader in ("info", "partial"):
        changed = payload_changed(detail, base[2])
        if changed:  # the reader does not judge payload content: compare's/replay's rules do
            return "undetectable", f"payload content changed ({changed}; no CRC)", detail
    elif changed == "finite":  # and every rule of plausibility() passed
        return "undetectable", "plausible float values changed (no CRC covers them)", detail
    elif changed == "stamps" and detail.notes != base[2].notes:
        return "noted", f"stamps changed; the result says: {detail.notes}"[:300], detail
    elif (
        reader == "replay"
        and key[2:] == base[0][2:]
        and decoded_plan(detail) == decoded_plan(base[2])
    ):
        return "undetectable", "bytes no reader decodes changed (no CRC); values the same", detail
    return "different", _difference(reader, detail, base[2]), detail


def _difference(reader, got, base) -> str:
    if reader in ("info", "partial"):
        diffs = [
            k
            for k in sorted(set(got.topics) | set(base.topics))
            if k not in got.topics
            or k not in base.topics
            or _topic_key(got.topics[k]) != _topic_key(base.topics[k])
        ]
        if (got.params_text, got.scenario_text) != (base.params_text, base.scenario_text):
            diffs.append("texts")
        return "differ: " + ", ".join(diffs)[:300]
    if reader == "compare":
        return f"notes {got.notes[:2]}; asmo {got.observers['asmo'].status}"
    return f"{len(got.samples)} vs {len(base.samples)} samples; notes {got.notes[:2]}"


# ------------------------------------------------------------------------ campaign
def plan_cases(n: int, seed: int) -> list[tuple[str, str, int]]:
    """``n`` cases (bag, kind, seed of the case), spread evenly over bags and kinds
    (``value`` only for the uncompressed bag, where bytes are values)."""
    combos = [(b, k) for b in BAGS for k in KINDS if k != "value" or b == "rosbags-plain"]
    rng = np.random.default_rng(seed)
    return [(*combos[i % len(combos)], int(rng.integers(2**31))) for i in range(n)]


def campaign(n: int, seed: int, root: Path, log=None, readers=READERS) -> list[dict]:
    """Run ``n`` cases; one record per case and reader."""
    bags = make_bags(root / "pristine")
    scratch = root / "scratch"
    scratch.mkdir()
    base, regions, values, inputs = {}, {}, {}, {}

    def fresh(b: str) -> Path:  # a copy of a pristine bag where the cases are (same path)
        case = root / "case" / b
        shutil.rmtree(case, ignore_errors=True)
        shutil.copytree(bags[b], case)
        return case

    for b, path in bags.items():
        regions[b] = _regions(_mcap(path).read_bytes())
        values[b] = _value_positions(path) if b == "rosbags-plain" else []
        case = fresh(b)
        inputs[b] = _read_inputs_topics(case)
        for r in readers:
            shutil.rmtree(scratch / "cmp", ignore_errors=True)
            base[b, r] = run_reader(r, case, scratch)
            assert not base[b, r][1], f"the pristine {b} bag is flagged by {r}"
    rows = []
    for i, (b, kind, s) in enumerate(plan_cases(n, seed)):
        rng = np.random.default_rng(s)
        case = fresh(b)
        what = mutate(kind, case, rng, regions[b], values[b])
        changed = inputs_changed(case, inputs[b])
        for r in readers:
            shutil.rmtree(scratch / "cmp", ignore_errors=True)
            t0 = time.perf_counter()
            outcome, detail, _ = classify(r, case, base[b, r], scratch, changed)
            rows.append(
                {
                    "case": i,
                    "bag": b,
                    "kind": kind,
                    "mutation": what,
                    "reader": r,
                    "outcome": outcome,
                    "detail": detail,
                    "seconds": time.perf_counter() - t0,
                }
            )
        if log and (i + 1) % 50 == 0:
            log(f"{i + 1} of {n} cases")
    return rows


def failures(rows: list[dict]) -> list[dict]:
    """The records that break the acceptance (module docstring)."""
    bad = []
    for r in rows:
        o = r["outcome"]
        if o in ("traceback", "timeout", "different"):
            bad.append(r)
        elif o in ("undetectable", "noted") and r["bag"] == "ours":
            bad.append(r)
    return bad


def table(rows: list[dict], by=("reader",)) -> str:
    """Outcome counts per ``by`` (the issue's table), markdown."""
    counts: dict[tuple, Counter] = defaultdict(Counter)
    for r in rows:
        counts[tuple(r[k] for k in by)][r["outcome"]] += 1
    head = [*by, "cases", *OUTCOMES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key in sorted(counts):
        c = counts[key]
        lines.append(
            "| "
            + " | ".join([*key, str(sum(c.values()))] + [str(c.get(o, 0)) for o in OUTCOMES])
            + " |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=14)
    ap.add_argument("--json", help="write every record here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="imdrive_fuzz_") as tmp:
        rows = campaign(
            args.cases, args.seed, Path(tmp), log=lambda s: print(s, file=sys.stderr, flush=True)
        )
    wall = time.perf_counter() - t0
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    print(
        f"fuzz campaign: {args.cases} corrupted copies (seed {args.seed}), {len(rows)} reads, "
        f"{wall:.0f} s; slowest read {max(r['seconds'] for r in rows):.2f} s\n"
    )
    print(table(rows, ("reader",)))
    print()
    print(table(rows, ("bag", "reader")))
    print()
    print(table(rows, ("kind", "bag")))
    bad = failures(rows)
    print(f"\nfailures (traceback, timeout, different data): {len(bad)}")
    for r in bad[:40]:
        print(
            f"  case {r['case']} {r['bag']} {r['kind']} ({r['mutation']}) {r['reader']}: "
            f"{r['outcome']}: {r['detail']}"
        )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

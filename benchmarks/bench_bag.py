"""Bag I/O speed, every candidate in the same run on the same messages (issue 10, "Bag I/O").

Workload: scenario S1 sensorless simulated offline (3 s, 30 001 samples, 13 lock-step
topics + the estimator's health: 390 016 messages of 60-130 bytes), the contract topics
of docs/design.md §7. Timings are the best of ``--repeat`` runs (the machine is shared: read
the ratios, which are measured side by side, rather than the absolute figures).

Writers (all from the same pre-packed CDR payloads, zstd chunks of ~1 MiB, into a file):

* rosbags ``Writer`` (the first round's writer, per message);
* the ``mcap`` package ``Writer`` (per message, chunk CRCs on);
* foxglove-sdk ``open_mcap`` + ``Channel.log`` (Rust, per message);
* ours per message: ``BagWriter.write`` (what the recorder and replay use);
* ours bulk: ``BagWriter.write_samples`` via ``write_sim_bag`` (packing included), next to
  the first round's ``write_sim_bag`` (scalar packers + rosbags) on the same run.

Readers (the bag written by ours; a bag -> per-topic arrays where it says "BagData"):

* rosbags ``AnyReader`` and the ``mcap`` package: raw message iteration (no decoding);
* the ``mcap`` package + the ``wire`` decoders = ``read_bag(fast=False)``, the general path
  (what the first round's reader did);
* ours ``read_bag`` (fast path), with every integrity check.

foxglove-sdk has no reader in Python. Plus the zstd level behind ``mcapio.ZSTD_LEVEL``.

Run: .venv/bin/python benchmarks/bench_bag.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def best(fn, repeat: int) -> float:
    t = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    import sys

    from mcap.reader import make_reader

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_bag_fast import reference_sim_bag  # the first round's writer, the reference

    from imdrive_ros import topics as T
    from imdrive_ros import wire
    from imdrive_ros.analysis.inputs import INPUT_TOPICS
    from imdrive_ros.bag import BagWriter, mcapio, read_bag
    from imdrive_ros.core.params import load_params
    from imdrive_ros.core.scenario import load_scenario
    from imdrive_ros.recording import TOPICS, write_sim_bag
    from imdrive_ros.sim import simulate

    p = load_params()
    sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    result = simulate(p, sc, sensored=False)
    tmp = Path(tempfile.mkdtemp(prefix="bench_bag_"))
    k = [0]

    def fresh() -> Path:
        k[0] += 1
        return tmp / f"b{k[0]}"

    ref = fresh()
    write_sim_bag(result, ref)
    with open(ref / f"{ref.name}.mcap", "rb") as fh:
        msgs = [
            (ch.topic, m.log_time, bytes(m.data))
            for _, ch, m in make_reader(fh).iter_messages(log_time_order=False)
        ]
    n = len(msgs)
    ts = wire.typestore()
    types = {t: T.TYPES[t] for t in TOPICS}
    params_text, scenario_text = result.params.to_yaml(), result.scenario.text
    print(f"workload: S1 sensorless, {result.n} samples, {n} messages, {len(types)} topics")

    rows: list[tuple[str, float]] = []

    # ------------------------------------------------------------------ writers
    def w_rosbags():
        from rosbags.rosbag2 import Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

        w = Writer(fresh(), version=9, storage_plugin=StoragePlugin.MCAP)
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        w.set_custom_data("imdrive.params", params_text)
        w.open()
        h = {t: w.add_connection(t, ty, typestore=ts) for t, ty in types.items()}
        write = w.write
        for topic, t, raw in msgs:
            write(h[topic], t, raw)
        w.close()

    def w_mcap():
        from mcap.writer import CompressionType, Writer

        path = fresh()
        path.mkdir()
        with open(path / "x.mcap", "wb") as fh:
            w = Writer(fh, compression=CompressionType.ZSTD)
            w.start(profile="ros2")
            sid = {}
            for ty in set(types.values()):
                msgdef = ts.generate_msgdef(ty, ros_version=2)[0].encode()
                sid[ty] = w.register_schema(ty, "ros2msg", msgdef)
            h = {t: w.register_channel(t, "cdr", sid[ty]) for t, ty in types.items()}
            add = w.add_message
            for topic, t, raw in msgs:
                add(h[topic], t, raw, t)
            w.finish()

    def w_foxglove():
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        path = fresh()
        path.mkdir()
        ctx = foxglove.Context()
        opts = MCAPWriteOptions(compression=MCAPCompression.Zstd, profile="ros2")
        with foxglove.open_mcap(path / "x.mcap", context=ctx, writer_options=opts):
            h = {}
            for t, ty in types.items():
                msgdef = ts.generate_msgdef(ty, ros_version=2)[0].encode()
                schema = foxglove.Schema(name=ty, encoding="ros2msg", data=msgdef)
                h[t] = foxglove.Channel(t, schema=schema, message_encoding="cdr", context=ctx)
            for topic, t, raw in msgs:
                h[topic].log(raw, log_time=t)

    def w_ours():
        with BagWriter(fresh(), params_text, scenario_text) as w:
            h = {t: w.add_topic(t) for t in types}
            write = w.write
            for topic, t, raw in msgs:
                write(h[topic], t, raw)

    def w_sim_bulk():
        write_sim_bag(result, fresh())

    def w_sim_first_round():
        """The first round's write_sim_bag (scalar packers, rosbags), kept in the tests."""
        reference_sim_bag(result, fresh())

    print("\nwriters (same payloads, zstd chunks, into a file):")
    for name, fn in [
        ("rosbags Writer, per message (first round)", w_rosbags),
        ("mcap package Writer, per message", w_mcap),
        ("foxglove-sdk open_mcap + Channel.log", w_foxglove),
        ("ours BagWriter.write, per message", w_ours),
        ("ours write_sim_bag (bulk, packing incl.)", w_sim_bulk),
    ]:
        dt = best(fn, args.repeat)
        rows.append((name, dt))
    base = rows[0][1]
    for name, dt in rows:
        print(f"  {name:<44} {dt:7.3f} s  {n / dt / 1e6:5.2f} M msg/s  {base / dt:5.1f}x")
    t_old = best(w_sim_first_round, args.repeat)
    t_new = dict(rows)["ours write_sim_bag (bulk, packing incl.)"]
    print(
        f"  write_sim_bag of S1: first round {t_old:.3f} s, now {t_new:.3f} s "
        f"({t_old / t_new:.1f}x); the run itself is {result.t[-1]:.1f} s"
    )

    # ------------------------------------------------------------------ readers
    bag = ref
    mcap_file = bag / f"{bag.name}.mcap"

    def r_rosbags():
        from rosbags.highlevel import AnyReader

        with AnyReader([bag], default_typestore=ts) as r:
            for _ in r.messages():
                pass

    def r_mcap():
        with open(mcap_file, "rb") as fh:
            for _ in make_reader(fh, validate_crcs=True).iter_messages(log_time_order=False):
                pass

    readers = [
        ("rosbags AnyReader, raw iteration", r_rosbags),
        ("mcap package, raw iteration (CRCs on)", r_mcap),
        ("mcap + wire decoders -> BagData (general)", lambda: read_bag(bag, fast=False)),
        ("ours read_bag -> BagData (fast, verified)", lambda: read_bag(bag)),
        ("ours read_bag, 7 topics of compare", None),
    ]
    readers[-1] = (readers[-1][0], lambda: read_bag(bag, topics=INPUT_TOPICS))
    print("\nreaders (the bag above):")
    rrows = [(name, best(fn, args.repeat)) for name, fn in readers]
    base = rrows[0][1]
    for name, dt in rrows:
        m = 7 * result.n if "7 topics" in name else n
        print(f"  {name:<44} {dt:7.3f} s  {m / dt / 1e6:5.2f} M msg/s  {base / dt:5.1f}x")
    sample = Path(__file__).resolve().parents[1] / "bags" / "S1short"
    if sample.is_dir():
        dt = best(lambda: read_bag(sample), args.repeat)
        m = sum(td.count for td in read_bag(sample).topics.values())
        print(
            f"  {'ours read_bag, bags/S1short (rosbags-written)':<44} {dt:7.3f} s  "
            f"{m / dt / 1e6:5.2f} M msg/s"
        )

    # ------------------------------------------------------------------ zstd level
    import zstandard

    data = mcap_file.read_bytes()
    scan = mcapio.scan(data)
    chunks = []
    for c in scan.chunks:
        u = np.empty(c.usize, np.uint8)
        scan.chunk_into(data, c, u)
        chunks.append(u.tobytes())
    raw = sum(map(len, chunks))
    print(f"\nzstd on the {len(chunks)} chunks ({raw / 1e6:.1f} MB uncompressed):")
    for level in (-1, 1, 3):
        cctx = zstandard.ZstdCompressor(level=level)
        out = []
        dt = best(
            lambda cctx=cctx, out=out: out.__setitem__(slice(None), map(cctx.compress, chunks)),
            args.repeat,
        )
        size = sum(map(len, out))
        mark = "  <- mcapio.ZSTD_LEVEL" if level == mcapio.ZSTD_LEVEL else ""
        print(
            f"  level {level:>2}: {dt:6.3f} s  {raw / dt / 1e6:5.0f} MB/s  {size / 1e6:6.2f} MB{mark}"
        )
    shutil.rmtree(tmp)


if __name__ == "__main__":
    main()

"""Sweep engine scale (issue 11), on demand: the same N-case sweep on 1 and on 2 workers.

    .venv/bin/python benchmarks/bench_sweep.py [--n 40] [--workers 1,2]

Cases: scenario S1 (3 s simulated, sensorless ASMO in the loop) with sigma_i = 0.05 A and
sensor seeds 1..N, so every case is a distinct full-length closed-loop run. For each worker
count, measured in the same run: the cluster start-up (LocalCluster + client), the
workers' kernel loading (the warm-up plugin), and the sweep itself (submission to the last
row, start-up excluded); from the rows, the mean cost of a case on a worker, and the
engine's overhead per case = (wall x workers - sum of case costs) / N. Before them a few
cases run serially in this process (no Dask) as the per-case baseline. The 1,000-case
figures are extrapolated linearly from N (start-up excluded), and say so.
"""

from __future__ import annotations

import argparse
import time


def _spec(n: int):
    from imdrive_ros.analysis.sweep.spec import parse_spec

    return parse_spec(
        "sweep:\n  name: bench\n  observers: [asmo]\n"
        f"  axes: {{scenario: [S1], noise_std: [0.05], seed: {{from: 1, to: {n}}}}}\n",
        "<bench>",
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=40, help="cases per sweep (default 40)")
    ap.add_argument("--workers", default="1,2", help="worker counts (default 1,2)")
    ap.add_argument("--serial", type=int, default=3, help="serial baseline cases (default 3)")
    a = ap.parse_args()

    from imdrive_ros.analysis.sweep.case import run_case, warm_kernels
    from imdrive_ros.analysis.sweep.engine import Engine
    from imdrive_ros.analysis.sweep.spec import expand

    cases = expand(_spec(a.n))
    t = time.perf_counter()
    warm_kernels(["asmo"])
    print(f"parent warm-up (kernels loaded or compiled): {time.perf_counter() - t:.2f} s")
    serial = [run_case(c)["cost_s"] for c in cases[: a.serial]]
    base = sum(serial) / len(serial)
    print(
        f"serial baseline, this process: {base * 1e3:.0f} ms per 3 s case "
        f"({3.0 / base:.1f}x real time; {len(serial)} cases)"
    )

    res = {}
    for w in (int(x) for x in a.workers.split(",")):
        eng = Engine(workers=w, log=lambda s: None)
        t_start = eng.start()
        t = time.perf_counter()
        eng.warm(["asmo"])
        t_warm = time.perf_counter() - t
        rows = []
        t = time.perf_counter()
        eng.run(cases, rows.extend)
        wall = time.perf_counter() - t
        eng.close()
        assert len(rows) == len(cases) and not any(r["failed"] for r in rows)
        cost = sum(r["cost_s"] for r in rows)
        res[w] = wall
        print(
            f"{w} worker(s): start-up {t_start:.2f} s, kernel load {t_warm:.2f} s, "
            f"{len(cases)} cases in {wall:.2f} s ({len(cases) / wall:.2f} cases/s); "
            f"mean case cost on a worker {cost / len(rows) * 1e3:.0f} ms, engine overhead "
            f"{(wall * w - cost) / len(rows) * 1e3:.1f} ms per case; "
            f"1,000 cases extrapolated: {wall / len(cases) * 1000 / 60:.1f} min"
        )
    if 1 in res and 2 in res:
        print(f"2 workers / 1 worker wall time: {res[2] / res[1]:.3f} (goal <= 0.55)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

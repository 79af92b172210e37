"""Sweep engine scale (issue 11), on demand: the same N-case sweep on 1 and on 2 workers.

    .venv/bin/python benchmarks/bench_sweep.py [--n 40] [--workers 1,2]

Cases: scenario S1 (3 s simulated, sensorless ASMO in the loop) with sigma_i = 0.05 A and
sensor seeds 1..N, so every case is a distinct full-length closed-loop run. For each worker
count, measured in the same run: the cluster start-up (LocalCluster + client), the
workers' kernel loading (the warm-up plugin), and the sweep itself (submission to the last
row, start-up excluded); from the rows, the mean wall and CPU time of a case on a worker;
the CPU time of the worker processes and of this process (client + scheduler) over the
sweep. On a machine shared with other work the wall times show the CPU we were given (the
"cores obtained"); the CPU times do not depend on it, so the 2-vs-1 ratio on two free
cores is also predicted from them, and the engine's own cost is measured apart: CPU per
task around an empty chunk (the fixed cost a chunk of cases pays once). Before the sweeps a few cases run serially in this
process (no Dask) as the per-case baseline. The 1,000-case figures are extrapolated
linearly from N (start-up excluded), and say so.
"""

from __future__ import annotations

import argparse
import os
import time


def _spec(n: int):
    from imdrive_ros.analysis.sweep.spec import parse_spec

    return parse_spec(
        "sweep:\n  name: bench\n  observers: [asmo]\n"
        f"  axes: {{scenario: [S1], noise_std: [0.05], seed: {{from: 1, to: {n}}}}}\n",
        "<bench>",
    )


def _task_overhead(eng, n: int = 400) -> str:
    """CPU per Dask task around an empty chunk (client + scheduler here, and the workers)."""
    from distributed import as_completed

    from imdrive_ros.analysis.sweep.engine import run_chunk

    w0, p0, t = eng.client.run(time.process_time), time.process_time(), time.perf_counter()
    futs = [eng.client.submit(run_chunk, [], pure=False) for _ in range(n)]
    for f in as_completed(futs):
        f.result()
    wall, pcpu = time.perf_counter() - t, time.process_time() - p0
    wcpu = sum(v - w0[k] for k, v in eng.client.run(time.process_time).items())
    return (
        f"engine overhead: {n} empty tasks in {wall:.2f} s ({n / wall:.0f} tasks/s); CPU per "
        f"task {pcpu / n * 1e3:.2f} ms here (client + scheduler), {wcpu / n * 1e3:.2f} ms "
        "on the workers"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=40, help="cases per sweep (default 40)")
    ap.add_argument("--workers", default="1,2", help="worker counts (default 1,2)")
    ap.add_argument("--serial", type=int, default=3, help="serial baseline cases (default 3)")
    a = ap.parse_args()

    from imdrive_ros.analysis.sweep.case import run_case, warm_kernels, warm_params
    from imdrive_ros.analysis.sweep.engine import Engine
    from imdrive_ros.analysis.sweep.spec import expand

    cases = expand(_spec(a.n))
    t = time.perf_counter()
    warm = warm_params(cases)
    warm_kernels(warm)
    print(
        f"parent warm-up (kernels loaded or compiled): {time.perf_counter() - t:.2f} s; "
        f"load average before: {os.getloadavg()[0]:.1f} (2 cores, shared)"
    )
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
        eng.warm(warm)
        t_warm = time.perf_counter() - t
        rows = []
        wcpu0 = eng.client.run(time.process_time)
        p0, t = time.process_time(), time.perf_counter()
        eng.run(cases, rows.extend)
        wall, pcpu = time.perf_counter() - t, time.process_time() - p0
        wcpu = sum(v - wcpu0[k] for k, v in eng.client.run(time.process_time).items())
        overhead = _task_overhead(eng)
        eng.close()
        assert len(rows) == len(cases) and not any(r["failed"] for r in rows)
        cost = sum(r["cost_s"] for r in rows)
        cpu = sum(r["cpu_s"] for r in rows)
        n = len(rows)
        res[w] = (wall, wcpu, pcpu)
        print(
            f"{w} worker(s): start-up {t_start:.2f} s, kernel load {t_warm:.2f} s, "
            f"{n} cases in {wall:.2f} s ({n / wall:.2f} cases/s; 1,000 cases extrapolated: "
            f"{wall / n * 1000 / 60:.1f} min); per case {cost / n * 1e3:.0f} ms wall, "
            f"{cpu / n * 1e3:.0f} ms CPU in the case; worker processes {wcpu / n * 1e3:.0f} ms "
            f"CPU, this process (client + scheduler) {pcpu / n * 1e3:.1f} ms CPU per case; "
            f"CPU obtained {wcpu / wall:.2f} cores; load average {os.getloadavg()[0]:.1f}"
        )
        print(f"  {overhead}")
    if 1 in res and 2 in res:
        (w1, c1, p1), (w2, c2, p2) = res[1], res[2]
        print(f"2 workers / 1 worker wall time, measured: {w2 / w1:.3f} (goal <= 0.55)")
        # On 2 free cores: 1 worker runs its CPU c1 on one core (the client and scheduler on
        # the other); 2 workers share both cores with the client and scheduler.
        print(
            f"... predicted for 2 free cores from the CPU times: "
            f"{(c2 + p2) / 2 / max(c1, p1):.3f} (workers' + this process's CPU over 2 cores, "
            "against 1 worker's CPU)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

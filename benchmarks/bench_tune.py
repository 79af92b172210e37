"""What a tuning generation costs here, on demand (issue 12): the budget of the fair
comparison is chosen from it.

    .venv/bin/python benchmarks/bench_tune.py [--observer luenberger] [--gens 3] [--workers 2]

Measured in the same run (the machine is shared, so the rows are compared with each other):

* the training set of ``config/tune`` with the observer's defaults, each case once in this
  process (no Dask): wall and CPU time per case, by kind (sensorless, sensored replay);
* the tuner's own work per candidate: the rule check and ``expand`` of the training specs
  (ms), and writing one generation's trial file;
* ``--gens`` generations of ES-PSO (population 10) on a LocalCluster of ``--workers``
  processes through ``tune``: trials/s, cases/s, and the share of the wall time that was
  not spent in cases (engine, scheduling, the tuner), from the workers' CPU time;
* the projection: wall time of the fair comparison (5 observers x 2 methods x budget) at
  the measured rate, for budgets 200, 300, 500 and 2000.
"""

from __future__ import annotations

import argparse
import glob
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--observer", default="luenberger")
    ap.add_argument("--gens", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()

    import numpy as np

    from imdrive_ros.analysis.sweep.case import run_case, warm_kernels, warm_params
    from imdrive_ros.analysis.sweep.engine import Engine
    from imdrive_ros.analysis.tune.run import TuneConfig, Tuner, load_set
    from imdrive_ros.analysis.tune.space import space_for

    train = tuple(sorted(glob.glob(str(ROOT / "config" / "tune" / "train_*.yaml"))))
    val = tuple(sorted(glob.glob(str(ROOT / "config" / "tune" / "val_*.yaml"))))
    cs = load_set("train", train, a.observer)
    cases = [c for _, c in cs.cases({})]
    warm_kernels(warm_params(cases))
    by_kind: dict[str, list] = {}
    for c in cases:
        r = run_case(c)
        by_kind.setdefault(c.kind, []).append((r["cost_s"], r["cpu_s"]))
    print(f"training set: {len(cases)} cases ({a.observer}, defaults), serial in this process")
    for k, v in by_kind.items():
        w, cpu = np.array(v).T
        print(
            f"  {k:10s} {len(v):3d} cases: {w.mean() * 1e3:6.1f} ms wall, {cpu.mean() * 1e3:6.1f} ms CPU per case"
        )
    serial_cpu = sum(c for v in by_kind.values() for _, c in v)
    print(f"  one candidate = {serial_cpu:.2f} s CPU of cases")

    sp = space_for(a.observer)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = TuneConfig(a.observer, train, val, str(Path(tmp) / "t"), budget=10 * a.gens)
        tu = Tuner(cfg, None)
        rng = np.random.default_rng(0)
        t0 = time.perf_counter()
        for _ in range(20):
            ov = tu.candidate(rng.random(len(sp.dims)))
            sp.check(ov, tu.bases)
            tu.sets["train"].cases(ov, tu.base)
        print(
            f"tuner per candidate: rule check + expand {1e3 * (time.perf_counter() - t0) / 20:.1f} ms"
        )

        with Engine(a.workers) as eng:
            eng.warm(warm_params(cases))
            w0 = sum(eng.client.run(time.process_time).values())
            t0 = time.perf_counter()
            s = Tuner(cfg, eng, log=lambda s: None).run()
            wall = time.perf_counter() - t0
            wcpu = sum(eng.client.run(time.process_time).values()) - w0
        n_tr, n_cases = s["run"]["trials_run"], s["run"]["cases_run"]
        gen_files = sorted((Path(tmp) / "t" / "es-pso" / "trials").glob("gen-*.parquet"))
        size = sum(f.stat().st_size for f in gen_files) / max(len(gen_files), 1)
    rate = n_tr / wall
    print(
        f"{a.gens} generations x 10 on {a.workers} workers: {n_tr} trials + defaults and "
        f"validation, {n_cases} cases in {wall:.1f} s: {rate:.2f} trials/s, "
        f"{n_cases / wall:.1f} cases/s; workers' CPU {wcpu:.1f} s = "
        f"{wcpu / wall:.2f} cores obtained; trial file {size / 1e3:.1f} kB per generation"
    )
    per_trial = wall / (n_cases / len(cases))  # wall per candidate-equivalent
    for b in (200, 300, 500, 2000):
        print(
            f"  fair comparison, budget {b}: 5 x 2 x {b} trials ~ {10 * b * per_trial / 3600:.2f} h"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

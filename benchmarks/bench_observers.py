"""Offline speed of each observer over a recorded bag, beside a plain read of the same bag.

    .venv/bin/python benchmarks/bench_observers.py [BAG] [--repeat N]

Without BAG it simulates S1 (3 s, 30 001 samples, the sensorless drive on the ASMO) and
records it to a temporary bag first. Measured in the same run, best of --repeat (3):

* plain read: ``read_bag`` of the bag's replay topics (currents, both voltages, truth);
* inputs: the same read plus matching by stamp and the Clarke transform (``load_inputs``);
* each observer: the offline loop of ``imdrive compare`` (``run_observer``: correct(i_k)
  then predict(v_k) and storing the outputs), compiled (``core/fused.observer_loop``, the
  default) beside the per-sample Python calls of the estimator interface
  (``stepwise=True``: what the loop was before), samples/s; the outputs are checked equal.

Goals (issue 2): ASMO, MRAS, Luenberger and textbook SMO >= 100 000 samples/s (10x real
time at 10 kHz), the EKF >= 20 000 samples/s (the per-sample path's goals, kept).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from imdrive_ros import topics as T
from imdrive_ros.analysis.compare import OBSERVERS
from imdrive_ros.analysis.inputs import INPUT_TOPICS, load_inputs
from imdrive_ros.analysis.run import run_observer
from imdrive_ros.bag import read_bag
from imdrive_ros.core._kernels import JIT

GOALS = {"asmo": 100_000, "mras": 100_000, "luenberger": 100_000, "smo": 100_000, "ekf": 20_000}


def best(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", nargs="?", help="rosbag2 folder (default: simulate S1 into a temp bag)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    tmp = None
    try:
        if args.bag:
            bag = Path(args.bag)
        else:
            from imdrive_ros.core.params import load_params
            from imdrive_ros.core.scenario import load_scenario
            from imdrive_ros.recording import write_sim_bag
            from imdrive_ros.sim import simulate

            p = load_params()
            sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
            tmp = Path(tempfile.mkdtemp())
            bag = tmp / "S1"
            write_sim_bag(simulate(p, sc, sensored=False), bag)
        t_read, data = best(lambda: read_bag(bag, topics=INPUT_TOPICS), args.repeat)
        n = data.topics[T.PHASE_CURRENTS].count
        t_inp, inp = best(lambda: load_inputs(bag), args.repeat)
        print(
            f"bag {bag}: {n} samples ({inp.duration:.2f} s recorded); numba kernels "
            f"{'on' if JIT else 'off (IMDRIVE_NO_JIT or numba missing)'}; load average "
            f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} (2 cores, shared)"
        )
        print(f"  {'plain read (read_bag)':<28} {n / t_read:>12,.0f} samples/s  ({t_read:.3f} s)")
        print(f"  {'inputs (read + match)':<28} {n / t_inp:>12,.0f} samples/s  ({t_inp:.3f} s)")
        ok = True
        print(f"  {'observer':<12} {'compiled loop':>16} {'per-sample calls':>18} {'ratio':>7}")
        for name in OBSERVERS:
            _, fast = best(lambda name=name: run_observer(name, inp), args.repeat)
            _, slow = best(
                lambda name=name: run_observer(name, inp, stepwise=True), max(1, args.repeat // 2)
            )
            same = all(
                getattr(fast, f).tobytes() == getattr(slow, f).tobytes()
                for f in ("w_m", "psi_abs", "R_r", "gate")
            )
            sps, sps_py = fast.samples / fast.compute_s, slow.samples / slow.compute_s
            goal = GOALS[name]
            ok &= sps >= goal and same
            print(
                f"  {name:<12} {sps:>12,.0f} /s {sps_py:>14,.0f} /s {sps / sps_py:>6.0f}x"
                f"  ({fast.compute_s * 1e6 / fast.samples:.3f} us/sample, "
                f"{sps * inp.params.drive.T_s:.0f}x real time; goal >= {goal:,}: "
                f"{'ok' if sps >= goal else 'BELOW GOAL'}; outputs {'equal' if same else 'DIFFER'})"
            )
        return 0 if ok else 1
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

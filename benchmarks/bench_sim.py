"""Speed of the offline drive loop, the code path of `imdrive simulate` (sensored S1, T_s = 100 us).

Prints simulated seconds per wall second and microseconds per sample for the whole loop,
each block alone, and baselines measured in the same run (the bare plant step in CPython
and as the compiled kernel, an empty Python loop of the same length), plus the bag write.
Goals (issue 2): >= 10x real time required (<= 10 us/sample for plant + inverter +
controller + estimator), 50x wished. Run: .venv/bin/python benchmarks/bench_sim.py
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

from imdrive_ros.core._kernels import JIT, rk4_machine_py
from imdrive_ros.core.lockstep import Drive, lockstep_sample
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import load_scenario
from imdrive_ros.recording import write_sim_bag
from imdrive_ros.sim import simulate


def per_call(fn, n=20000, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def main() -> None:
    p = load_params()
    sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    simulate(p, sc, sensored=True)  # warm-up (kernel load from cache)
    runs = [simulate(p, sc, sensored=True) for _ in range(3)]
    best = min(runs, key=lambda r: r.wall_s)
    sim_s = best.t[-1]
    us = best.wall_s / best.n * 1e6
    print(f"numba kernel: {'on' if JIT else 'off (IMDRIVE_NO_JIT or numba missing)'}")
    print(
        f"simulate S1 sensored: {best.n} samples, {sim_s:.1f} s simulated in {best.wall_s:.3f} s "
        f"-> {sim_s / best.wall_s:.1f}x real time, {us:.2f} us/sample (incl. recording rows)"
    )

    d = Drive(p, True)
    for _ in range(4000):
        lockstep_sample(d, 100.0, 2.0)
    out = d.plant.output()
    m = d.plant.machine
    blocks = {
        "lockstep_sample (all blocks)": lambda: lockstep_sample(d, 100.0, 2.0),
        "plant output + sensor": d.plant.output,
        "plant advance (RK4)": lambda: d.plant.advance((10.0, -5.0, -5.0), 2.0),
        "inverter": lambda: d.inverter.step((10.0, -5.0, -5.0), out.i_meas_abc),
        "estimator correct": lambda: d.estimator.correct(out.i_meas_abc, 100.0),
        "estimator predict": lambda: d.estimator.predict((10.0, -5.0, -5.0)),
        "controller (DSFOC)": lambda: d.controller.step(out.i_meas_abc, 100.0, 99.0, 0.5 + 0.1j),
    }
    for name, fn in blocks.items():
        print(f"  {name:<32} {per_call(fn):7.2f} us")
    print("baselines (same run):")
    print(
        f"  {'bare machine.step, kernel':<32} {per_call(lambda: m.step(1 + 1j, 0.0, 1e-4)):7.2f} us"
    )
    print(
        f"  {'bare machine.step, CPython':<32} "
        f"{per_call(lambda: m.step(1 + 1j, 0.0, 1e-4, kernel=rk4_machine_py)):7.2f} us"
    )
    print(f"  {'empty Python call':<32} {per_call(lambda: None):7.2f} us")
    tmp = Path(tempfile.mkdtemp())
    try:
        t0 = time.perf_counter()
        counts = write_sim_bag(best, tmp / "bag")
        dt = time.perf_counter() - t0
        n = sum(counts.values())
        size = sum(f.stat().st_size for f in (tmp / "bag").iterdir())
        print(
            f"bag write: {n} messages in {dt:.2f} s ({n / dt / 1e3:.0f} k msg/s), "
            f"{size / 1e6:.1f} MB ({size / 1e6 / sim_s:.2f} MB per simulated second)"
        )
    finally:
        shutil.rmtree(tmp)


if __name__ == "__main__":
    main()

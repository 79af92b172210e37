"""Speed of the offline drive loop, the code path of `imdrive simulate` (S1, T_s = 100 us).

    .venv/bin/python benchmarks/bench_sim.py [--repeat N] [--no-process]

Measured in the same run (the machine is shared: read the ratios, and the load printed):

* the fused loop (``simulate``, one compiled kernel for the whole run): sensorless S1 with
  the ASMO and sensored S1, simulated seconds per wall second and us/sample;
* the stepwise loop (``simulate(..., stepwise=True)``: one ``lockstep_sample`` per sample,
  the blocks the nodes call) on the same runs, and each block alone from Python;
* baselines: the bare plant kernel step (``machine_advance``, one RK4 step) in a compiled
  loop and called from Python, the plant's RK4 in CPython, an empty Python call;
* ``imdrive simulate --scenario S1`` as a whole process (bag and PNG included), split
  into start-up (interpreter, imports, kernel loading), the run, the bag write (the bag
  writer's share) and the PNG, each measured in one process, plus the process wall time.

Goals (issue 10): fused loop >= 200x real time (required >= 100x; before: 9-12x).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from imdrive_ros.core._kernels import JIT
from imdrive_ros.core.lockstep import Drive, lockstep_sample
from imdrive_ros.core.machine import MACHINE_CONST, machine_advance, rk4_machine_py
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import load_scenario
from imdrive_ros.sim import simulate

PHASES = r"""
import sys, time
t0 = time.perf_counter()
from imdrive_ros.cli import main  # noqa: F401  (what the console script imports)
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import load_scenario
from imdrive_ros.sim import simulate
from imdrive_ros.core.lockstep import Drive
p = load_params()
sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
d = Drive(p, False)
r = simulate(p, sc, sensored=False, drive=d)
t1 = time.perf_counter()
from imdrive_ros.recording import write_sim_bag
counts = write_sim_bag(r, sys.argv[1])
t2 = time.perf_counter()
from imdrive_ros.analysis.summary import format_summary, plot_run
plot_run(r, sys.argv[1] + "/S1.png")
format_summary(r, sys.argv[1], counts)
t3 = time.perf_counter()
print(t1 - t0 - r.wall_s, r.wall_s, t2 - t1, t3 - t2)
"""


def per_call(fn, n=20000, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


@numba.njit
def _plant_steps(x, pc, n, h):
    for _ in range(n):
        machine_advance(x, pc, 10.0, 5.0, 1.0, h, 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-process", action="store_true", help="skip the whole-process rows")
    args = ap.parse_args(argv)
    p = load_params()
    sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    T_s = p.drive.T_s
    print(f"numba kernels: {'on' if JIT else 'off (IMDRIVE_NO_JIT or numba missing)'}")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} (2 cores, shared)")
    simulate(p, sc, sensored=False)  # warm-up (kernel load from the cache)
    simulate(p, sc, sensored=False, stepwise=True)
    rows = {}
    for label, sensored, stepwise in (
        ("fused, sensorless (ASMO)", False, False),
        ("fused, sensored", True, False),
        ("stepwise, sensorless (ASMO)", False, True),
        ("stepwise, sensored", True, True),
    ):
        reps = args.repeat if not stepwise else max(1, args.repeat // 2)
        runs = [simulate(p, sc, sensored=sensored, stepwise=stepwise) for _ in range(reps)]
        best = min(r.wall_s for r in runs)
        rows[label] = best / runs[0].n * 1e6
        print(
            f"  {label:<30} {runs[0].n} samples in {best:.3f} s: "
            f"{runs[0].t[-1] / best:7.1f}x real time, {rows[label]:6.3f} us/sample"
        )
    m = Drive(p, True).plant.machine
    x, pc = m._x.copy(), m._pc.copy()
    _plant_steps(x, pc, 10, T_s)
    best = float("inf")
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        _plant_steps(x, pc, 300_000, T_s)
        best = min(best, (time.perf_counter() - t0) / 300_000 * 1e6)
    print("baselines (same run):")
    print(f"  {'bare plant kernel step, compiled loop':<40} {best:7.3f} us")
    f = rows["fused, sensorless (ASMO)"]
    print(
        f"  -> the fused sample costs {f / best:.1f} plant steps; the fused loop is "
        f"{rows['stepwise, sensorless (ASMO)'] / f:.0f}x faster than the stepwise one"
    )
    print(f"  {'machine.step from Python (kernel)':<40} "
          f"{per_call(lambda: m.step(1 + 1j, 0.0, T_s)):7.2f} us")  # fmt: skip
    py = (
        m.i_s_ab,
        m.psi_r_ab,
        m.w_m,
        m.theta_m,
        1 + 1j,
        0.0,
        T_s,
        1,
        *m._pc[: MACHINE_CONST.b + 1].tolist(),
    )
    print(f"  {'plant RK4 step in CPython':<40} {per_call(lambda: rk4_machine_py(*py)):7.2f} us")
    print(f"  {'empty Python call':<40} {per_call(lambda: None):7.2f} us")
    d = Drive(p, True)
    for _ in range(4000):
        lockstep_sample(d, 100.0, 2.0)
    out = d.plant.output()
    print("stepwise blocks, each called from Python:")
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
        print(f"  {name:<40} {per_call(fn):7.2f} us")
    if not args.no_process:
        whole_process(args.repeat)
    return 0


def whole_process(repeat: int) -> None:
    tmp = Path(tempfile.mkdtemp())
    py = sys.executable
    try:
        cmd = [py, "-m", "imdrive_ros.cli", "simulate", "--scenario", "S1"]
        walls, phases = [], []
        for i in range(repeat):
            out = tmp / f"cli{i}"
            t0 = time.perf_counter()
            subprocess.run([*cmd, "--out", str(out)], cwd=tmp, check=True, capture_output=True)
            walls.append(time.perf_counter() - t0)
            res = subprocess.run(
                [py, "-c", PHASES, str(tmp / f"ph{i}")],
                cwd=tmp,
                check=True,
                capture_output=True,
                text=True,
            )
            phases.append([float(v) for v in res.stdout.split()])
        t_pass = min(_wall([py, "-c", "pass"], tmp) for _ in range(repeat))
        start, loop, bag, png = np.min(np.array(phases), axis=0)
        w = min(walls)
        print(f"imdrive simulate --scenario S1, whole process (best of {repeat}): {w:.2f} s")
        print(f"  {'interpreter start (python -c pass)':<40} {t_pass:6.2f} s")
        print(f"  {'imports + kernel loading (in-process)':<40} {start:6.2f} s")
        print(f"  {'the run (fused loop)':<40} {loop:6.3f} s")
        print(f"  {'bag write (the bag writer)':<40} {bag:6.2f} s")
        print(f"  {'PNG + summary':<40} {png:6.2f} s")
        print(
            f"  start-up share {(t_pass + start) / w:.0%}, bag share {bag / w:.0%}, "
            f"PNG share {png / w:.0%}, run {loop / w:.1%}"
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _wall(cmd, cwd) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, capture_output=True)
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.exit(main())

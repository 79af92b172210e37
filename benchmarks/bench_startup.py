"""Start-up of the ``imdrive`` commands on a warm kernel cache: whole-process wall time,
what each command imports, and what loading the compiled kernels costs.

    .venv/bin/python benchmarks/bench_startup.py [--repeat N]

Measured in the same run (the machine is shared: compare the rows with each other and
with the baselines, not with another run):

* baselines: ``python -c pass`` and ``python -c "import numpy"`` / ``"import numba"``;
* each command as a user runs it (``imdrive --help``, ``simulate --help``,
  ``scenarios``, ``bag info BAG``, ``simulate --scenario S1`` whole with the bag and
  the PNG, ``compare BAG`` with all five observers), best and median of --repeat;
* per command, the heavy packages it imports (``python -X importtime``: numba, numpy,
  matplotlib, rclpy, dask, rosbags, mcap, yaml, llvmlite; ms in each package's modules);
* in one process: import of the simulator, the first compiled call (numba's one-time
  initialisation and the first cache load), loading the fused loop and the loop itself,
  then loading the compare replay loop and the replay itself.

The first run of the script fills the cache (it says so); the rows are taken after that.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable
HEAVY = ("numba", "numpy", "matplotlib", "rclpy", "dask", "rosbags", "mcap", "yaml", "llvmlite")
KERNELS = r"""
import time
t0 = time.perf_counter()
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import load_scenario
t1 = time.perf_counter()
from imdrive_ros.sim import simulate
from imdrive_ros.core.lockstep import Drive
t2 = time.perf_counter()
p = load_params()
sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
t3 = time.perf_counter()
d = Drive(p, False)  # its first kernel call: numba's initialisation + one cache load
t4 = time.perf_counter()
r = simulate(p, sc, sensored=False, drive=d)
t5 = time.perf_counter()
from pathlib import Path
from imdrive_ros.analysis.inputs import BagInputs, clarke
from imdrive_ros.analysis.run import run_observer
s = r.signals
inp = BagInputs(Path("x"), "x", p, r.t_ns, r.t, clarke(s["i_a"], s["i_b"], s["i_c"]),
                clarke(s["v_ref_a"], s["v_ref_b"], s["v_ref_c"]), "command", None, None, [],
                "none", None)
t6 = time.perf_counter()
o = run_observer("asmo", inp)
t7 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4 - r.wall_s, r.wall_s, t7 - t6 - o.compute_s,
      o.compute_s)
"""


def run(cmd: list[str], cwd: Path) -> float:
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600)
    dt = time.perf_counter() - t0
    if out.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-2000:]}")
    return dt


def timed(cmd, cwd, repeat, fresh=None) -> tuple[float, float]:
    times = []
    for i in range(repeat):
        if fresh is not None:
            fresh(i)
        times.append(run(cmd, cwd))
    return min(times), statistics.median(times)


def imports(args: list[str], cwd: Path) -> dict[str, float]:
    """Milliseconds spent importing each heavy package's modules (the sum of their own
    times in ``-X importtime``) when running ``args``."""
    out = subprocess.run(
        [PY, "-X", "importtime", "-m", "imdrive_ros.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )
    found: dict[str, float] = {}
    for line in out.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+\d+ \|\s*(\S+)", line)
        if m and m.group(2).split(".")[0] in HEAVY:
            top = m.group(2).split(".")[0]
            found[top] = found.get(top, 0.0) + int(m.group(1)) / 1000.0
    return found


def ms(v: float) -> str:
    return f"{v:.0f}" if v >= 1.0 else f"{v:.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    imdrive = [PY, "-m", "imdrive_ros.cli"]
    try:
        bag = tmp / "S1"
        t0 = time.perf_counter()
        run([*imdrive, "simulate", "--scenario", "S1", "--out", str(bag)], tmp)
        print(f"warm-up (fills the kernel cache if cold): {time.perf_counter() - t0:.1f} s")
        print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} (2 cores)")

        def fresh_sim(i):
            shutil.rmtree(tmp / "sim", ignore_errors=True)

        def fresh_cmp(i):
            shutil.rmtree(tmp / "cmp", ignore_errors=True)

        rows = [
            ("python -c pass", [PY, "-c", "pass"], None, None),
            ("python -c 'import numpy'", [PY, "-c", "import numpy"], None, None),
            ("python -c 'import numba'", [PY, "-c", "import numba"], None, None),
            ("imdrive --help", [*imdrive, "--help"], None, ["--help"]),
            ("imdrive simulate --help", [*imdrive, "simulate", "--help"], None, None),
            ("imdrive scenarios", [*imdrive, "scenarios"], None, ["scenarios"]),
            ("imdrive bag info S1", [*imdrive, "bag", "info", str(bag)], None, None),
            (
                "imdrive simulate --scenario S1",
                [*imdrive, "simulate", "--scenario", "S1", "--out", str(tmp / "sim")],
                fresh_sim,
                None,
            ),
            (
                "imdrive compare S1 (5 observers)",
                [*imdrive, "compare", str(bag), "--out", str(tmp / "cmp")],
                fresh_cmp,
                None,
            ),
        ]
        print(f"\nwhole process, warm cache (best / median of {args.repeat}):")
        for label, cmd, fresh, _ in rows:
            best, med = timed(cmd, tmp, args.repeat, fresh)
            print(f"  {label:<36} {best:6.2f} s / {med:6.2f} s")
        print("\nheavy imports per command (ms in the package's own modules):")
        for label, a in (
            ("--help", ["--help"]),
            ("scenarios", ["scenarios"]),
            ("bag info", ["bag", "info", str(bag)]),
            ("simulate S1", ["simulate", "--scenario", "S1", "--out", str(tmp / "imp")]),
            ("compare", ["compare", str(bag), "--out", str(tmp / "impc")]),
        ):
            found = imports(a, tmp)
            text = ", ".join(f"{k} {ms(v)}" for k, v in found.items()) or "none of them"
            print(f"  {label:<12} {text}")
        print("\nin one process (best of the runs, s):")
        best = None
        for _ in range(args.repeat):
            out = subprocess.run([PY, "-c", KERNELS], capture_output=True, text=True, timeout=600)
            vals = [float(x) for x in out.stdout.split()]
            best = vals if best is None else [min(a, b) for a, b in zip(best, vals)]
        assert best is not None
        names = (
            "import params + scenario (yaml, numpy)",
            "import sim (numba and the kernel modules)",
            "load params and scenario",
            "first kernel call (numba init + one cache load)",
            "simulate: load the fused loop, setup",
            "simulate: the loop (30 001 samples)",
            "compare: load the replay loop, setup (ASMO)",
            "compare: the replay loop (ASMO, 30 001 samples)",
        )
        for name, v in zip(names, best):
            print(f"  {name:<48} {v:6.3f}")
        return 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

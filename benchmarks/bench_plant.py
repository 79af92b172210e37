"""Cost of the plant-realism options in the fused loop (issue 18), same run.

    .venv/bin/python benchmarks/bench_plant.py [--repeat N] [--rounds R]

S1 sensorless (the ASMO), the fused loop (``simulate``), us per sample, best of N in
each of R rounds that alternate the modes (the machine is shared: read the ratios):
the averaged linear plant (the default), with main-flux saturation (the Γ-model plant,
docs/design.md §1.1), with the thermal model (§1.2) and behind the carrier-PWM inverter
(§1.3, single and double update). Goals: carrier <= 3x, saturation <= 1.7x, thermal
<= 1.2x the averaged linear plant.
"""

from __future__ import annotations

import argparse
import os
import sys

from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import PlantSpec, Saturation, Thermal, load_scenario, replace_plant
from imdrive_ros.sim import simulate

MODES = {
    "linear (default)": PlantSpec(),
    "saturation": PlantSpec(Saturation(7, 1.2)),
    "thermal": PlantSpec(None, Thermal(0.55, 1.6, 1200.0, 1800.0)),
    "carrier, single": PlantSpec(pwm="single"),
    "carrier, double": PlantSpec(pwm="double"),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    p = load_params()
    sc = load_scenario("S1", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    runs = {k: replace_plant(sc, v) for k, v in MODES.items()}
    for s in runs.values():
        simulate(p, s, sensored=False)  # warm-up (kernel load or compile)
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} (2 cores, shared)")
    best = {k: float("inf") for k in runs}
    for _ in range(args.rounds):
        for k, s in runs.items():
            for _rep in range(args.repeat):
                res = simulate(p, s, sensored=False)
                best[k] = min(best[k], res.wall_s / res.n * 1e6)
    base = best["linear (default)"]
    for k, us in best.items():
        print(f"  {k:<20} {us:7.3f} us/sample  {us / base:5.2f}x the linear plant")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The fair comparison of issue 12, on demand (not CI): every observer tuned alike.

    .venv/bin/python scripts/run_fair_comparison.py [--budget 300] [--seed 1]
        [--method both|es-pso|cmaes] [--observers asmo,luenberger,ekf,smo,mras]
        [--out runs/fair] [--workers N | --scheduler ADDRESS] [--resume]

Each observer is tuned by ``imdrive_ros.analysis.tune.tune`` with the same method(s), the
same budget, seed and population and the same sets (``config/tune/``: train_*, val_*,
test_*), all on one Dask engine started once. The ASMO runs first: the textbook SMO shares
its current SMO (K1, Phi), so where the ASMO's tuned values beat its defaults on
validation they are the textbook SMO's base (``--params``) too. Per observer the method
better on validation is the candidate, and it is chosen (column "chosen") only where it
beats the observer's defaults on validation; the test set (the 2.2 kW motor and points
used in neither) is scored after that and judged by the goals of ``fair.goals`` with each
observer's chosen configuration. (Which tuned values became the shipped defaults of
``config/seed_motor.yaml`` also depended on the pinned behaviour tests: docs/tuning.md.)

Writes into ``--out``: one tuning folder per observer, ``summary.md`` / ``summary.json``
(tables, goals, the wall time and the machine's load while it ran) and
``convergence_all.png``; copies that plot, the summary and each ``scores.md`` to
``docs/evidence/tuning/``. ``--resume`` after a kill continues; on a finished campaign it
rebuilds the tables from the recorded trials and cases without running any. The script
starts a LocalCluster, hence the ``__main__`` guard.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TUNE = ROOT / "config" / "tune"
ORDER = ("asmo", "luenberger", "ekf", "smo", "mras")


class LoadSampler(threading.Thread):
    """The 1-minute load average every ``period`` s while the campaign runs."""

    def __init__(self, period: float = 30.0):
        super().__init__(daemon=True)
        self.period, self.samples = period, [os.getloadavg()[0]]
        self._stop = threading.Event()

    def run(self):
        while not self._stop.wait(self.period):
            self.samples.append(os.getloadavg()[0])

    def stop(self):
        self._stop.set()
        self.samples.append(os.getloadavg()[0])


def _cell(s):
    from imdrive_ros.analysis.tune.outputs import score_cell

    return score_cell(s)


def _chosen(s: dict) -> tuple[str, dict]:
    """(what is chosen: defaults or tuned, its scores by set) for one observer's tuning."""
    if s["beats_default"]:
        m = s["chosen"]
        return f"tuned ({m})", s["methods"][m]
    return "defaults", s["default"]


def _subset(score: dict, big_motor: bool) -> dict:
    """The set score of the 2.2 kW cases (or of the others) of a test-set score."""
    from imdrive_ros.analysis.tune.run import J_DIVERGED

    cs = [c for c in score["cases"] if ("motor" in c["axes"]) == big_motor]
    ok = [c for c in cs if c["J"] < J_DIVERGED]

    def mean(v):
        v = [x for x in v if math.isfinite(x)]
        return sum(v) / len(v) if v else math.nan

    return {
        "J": mean([c["J"] for c in cs]),
        "n": len(cs),
        "n_bad": len(cs) - len(ok),
        "steady_mean": mean([abs(c["e_mean"]) for c in ok]),
        "steady_rms": mean([c["e_rms"] for c in ok]),
        "run_max": mean([c["run_max"] for c in ok]),
    }


def summary(results: dict, walls: dict, load: list[float]) -> tuple[str, dict]:
    from imdrive_ros.analysis.tune.fair import goals, goals_md

    obs = list(results)
    r0 = results[obs[0]]  # the same budget, population, seed and methods for all
    lines = [
        "# The fair comparison (issue 12)",
        "",
        f"Budget {r0['budget']} trials per observer and method (population {r0['popsize']}), "
        f"seed {r0['seed']}, methods {', '.join(r0['methods'])}. Cells: mean J over the set (over the cases "
        "that finished: mean |signed mean of e| / mean RMS of e in the steady windows / mean "
        "run max |e|, rpm; a diverged case counts 1000 in J).",
        "",
        "| observer | | train | validate | test | chosen |",
        "|---|---|---|---|---|---|",
    ]
    for o, s in results.items():
        what, _ = _chosen(s)
        d = s["default"]
        lines.append(
            f"| {o} | defaults | {_cell(d['train'])} | {_cell(d['validate'])} | "
            f"{_cell(d.get('test'))} | {'yes' if what == 'defaults' else ''} |"
        )
        for m, r in s["methods"].items():
            mark = "yes" if what == f"tuned ({m})" else ""
            lines.append(
                f"| | {m} | {_cell(r['train'])} | {_cell(r['validate'])} | "
                f"{_cell(r.get('test'))} | {mark} |"
            )
    lines += [
        "",
        "## The test set by motor: defaults against the chosen (mean J, |mean| / RMS / max)",
        "",
        "| observer | 2.2 kW motor: defaults | chosen | seed motor, new points: defaults | chosen |",
        "|---|---|---|---|---|",
    ]
    for o, s in results.items():
        if "test" not in s["default"]:
            continue
        sh = _chosen(s)[1]["test"]
        cells = []
        for big in (True, False):
            for sc in (s["default"]["test"], sh):
                cells.append(_cell(_subset(sc, big)))
        lines.append(f"| {o} | " + " | ".join(cells) + " |")
    lines += ["", "## ES-PSO against CMA-ES (best training objective within the budget)", ""]
    lines += ["| observer | ES-PSO | CMA-ES | ES-PSO - CMA-ES | better on validation |"]
    lines += ["|---|---|---|---|---|"]
    for o, s in results.items():
        ms = s["methods"]
        if {"es-pso", "cmaes"} <= set(ms):
            a, b = ms["es-pso"]["train"]["J"], ms["cmaes"]["train"]["J"]
            lines.append(
                f"| {o} | {a:.3f} | {b:.3f} | {a - b:+.3f} ({(a - b) / b * 100:+.1f} %) | "
                f"{s['chosen']} |"
            )
    out = {"observers": obs, "walls_s": walls, "load": load}
    if all("test" in s["default"] for s in results.values()) and "asmo" in results:
        chosen = {o: _chosen(s)[1]["test"] for o, s in results.items()}
        defaults = {o: s["default"]["test"] for o, s in results.items()}
        g, g0 = goals(chosen), goals(defaults)
        out["goals"], out["goals_defaults"] = g, g0
        lines += [
            "",
            "## Goals on the test set (the chosen configuration of every observer)",
            "",
            goals_md(g, obs),
            "## The same with every observer's defaults (before tuning)",
            "",
            f"- RMS {g0['rms']['met']} of {g0['rms']['judged']}, run max "
            f"{g0['run_max']['met']} of {g0['run_max']['judged']}, MRAS "
            f"{g0['mras']['met']} of {g0['mras']['judged']}",
        ]
    tot = sum(walls.values())
    lines += [
        "",
        f"Wall time of the tuning {tot / 60:.1f} min ("
        + ", ".join(f"{o} {w / 60:.1f}" for o, w in walls.items())
        + " min; summed over the invocations each tune.json records)"
        + (
            f"; 1-min load average during the last invocation {min(load):.1f}-{max(load):.1f} "
            f"(mean {sum(load) / len(load):.1f}) on {os.cpu_count()} cores."
            if load
            else "."
        ),
    ]
    return "\n".join(lines) + "\n", out


def convergence_all(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, len(results), figsize=(3.2 * len(results), 3.2), squeeze=False)
    for ax, (o, s) in zip(axs[0], results.items()):
        for m, r in s["methods"].items():
            ax.plot(range(1, len(r["curve"]) + 1), r["curve"], label=m, lw=1.3)
        ax.axhline(s["default"]["train"]["J"], color="grey", ls="--", lw=1, label="defaults")
        vals = [v for r in s["methods"].values() for v in r["curve"] if math.isfinite(v)]
        vals.append(s["default"]["train"]["J"])
        if max(vals) / max(min(vals), 1e-9) > 20:
            ax.set_yscale("log")
        ax.set_title(o)
        ax.set_xlabel("evaluations")
        ax.grid(alpha=0.3)
    axs[0][0].set_ylabel("best training J (rpm)")
    axs[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--budget", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--popsize", type=int, default=10)
    ap.add_argument("--method", default="both", choices=("both", "es-pso", "cmaes"))
    ap.add_argument("--observers", default=",".join(ORDER))
    ap.add_argument("--out", default=str(ROOT / "runs" / "fair"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "evidence" / "tuning"))
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--resume", action="store_true", help="continue the runs in --out")
    ap.add_argument(
        "--tables-only",
        action="store_true",
        help="rebuild the summary and the plot from each DIR/<observer>/scores.json (runs "
        "nothing; for a campaign run under other defaults)",
    )
    a = ap.parse_args()

    from imdrive_ros.analysis.sweep.engine import Engine
    from imdrive_ros.analysis.tune.run import TuneConfig, tune
    from imdrive_ros.core.errors import ParameterError

    obs = [o for o in ORDER if o in a.observers.split(",")]
    sets = {
        k: tuple(str(p) for p in sorted(TUNE.glob(f"{k}_*.yaml"))) for k in ("train", "val", "test")
    }
    methods = ("es-pso", "cmaes") if a.method == "both" else (a.method,)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    results, walls = {}, {}
    sampler = LoadSampler()
    sampler.start()
    t_all = time.perf_counter()
    try:
        if a.tables_only:
            results = {o: json.loads((out / o / "scores.json").read_text()) for o in obs}
        else:
            with Engine(a.workers, a.scheduler, log) as eng:
                for o in obs:
                    base = None
                    if o == "smo" and "asmo" in results and results["asmo"]["beats_default"]:
                        base = str(out / "asmo" / "params.yaml")  # the shared current SMO
                    cfg = TuneConfig(
                        observer=o,
                        train=sets["train"],
                        validate=sets["val"],
                        test=sets["test"],
                        out=str(out / o),
                        methods=methods,
                        budget=a.budget,
                        seed=a.seed,
                        popsize=a.popsize,
                        params=base,
                        resume=a.resume,
                    )
                    t0 = time.perf_counter()
                    results[o] = tune(cfg, eng, log, progress=True)
                    log(f"{o}: {(time.perf_counter() - t0) / 60:.1f} min; chosen "
                        f"{results[o]['chosen']}, beats the defaults on validation: "
                        f"{results[o]['beats_default']}")  # fmt: skip
        for o in obs:  # the tuning's wall time over every invocation (a resume adds its own)
            runs = json.loads((out / o / "tune.json").read_text())["runs"]
            walls[o] = sum(r.get("wall_s", 0.0) for r in runs)
    except (ParameterError, OSError) as exc:
        print(f"run_fair_comparison: {exc}", file=sys.stderr)
        return 2
    finally:
        sampler.stop()
    walls["total"] = time.perf_counter() - t_all
    load = [] if a.tables_only else sampler.samples
    md, js = summary(results, {k: v for k, v in walls.items() if k != "total"}, load)
    (out / "summary.md").write_text(md)
    (out / "summary.json").write_text(
        json.dumps({**js, "total_s": walls["total"]}, indent=1, default=str)
    )
    convergence_all(results, out / "convergence_all.png")
    docs = Path(a.docs)
    docs.mkdir(parents=True, exist_ok=True)
    shutil.copy(out / "convergence_all.png", docs / "convergence_all.png")
    for o in results:
        shutil.copy(out / o / "scores.md", docs / f"scores_{o}.md")
    shutil.copy(out / "summary.md", docs / "summary.md")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The realistic map (config/sweeps/realism.yaml, issue 20 item 5), on demand, not in CI.

    .venv/bin/python scripts/make_realism_map.py [--out runs/realism_seed1] [--seed 1]
                                                 [--workers N] [--scheduler ADDRESS]
                                                 [--restart] [--no-run] [--docs DIR | --no-docs]

Runs the shipped spec (with ``--seed S``: its draws from ``default_rng(S)``, the held-out
seed 2 of issue 20) through the sweep engine into ``--out`` (continuing a sweep already
there: ``--resume``; ``--no-run``: only read its table), then writes from the table

- ``realism_summary.md``: per observer the counts ok / diverged / lost control / tripped / refused /
  failed and failures (diverged, lost control, tripped or recovered: a case's ``status`` other than
  ``ok`` among the cases with a run, as the sweep table counts them), the steady error of
  the ``ok`` cases (RMS: median, mean, worst; the signed steady mean: median of |mean|,
  mean; the worst case's draw), the failures per factor (each two-level axis, speed band,
  load sign), and every draw where the ASMO fails while the EKF holds (and the count of
  the reverse), with the draw's values;
- ``realism_summary.json``: the same numbers (for a comparison of two ASMO versions);

into ``--docs`` (default ``docs/realism/`` for seed 1; none for another seed unless given).
The sweep's own ``summary.md`` and scatter plots stay in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "config" / "sweeps" / "realism.yaml"
FAIL = ("diverged", "lost_control", "tripped", "recovered")  # results that lose the speed
# (a recovery, the ASMO's loss-of-track event, counts as a failure: issue 20)
REF = "ekf"  # the baseline the ASMO is held against (issue 20)
# the draw's columns shown, with their format
COLS = (
    ("speed_rpm", "rpm", ".0f"),
    ("load_pu", "load pu", "+.2f"),
    ("noise_std", "σ_i A", ".3f"),
    ("quantum", "q A", "g"),
    ("offset_a", "off_a A", "g"),
    ("plant_R_s", "R_s", ".2f"),
    ("plant_R_r", "R_r", ".2f"),
    ("plant_L_m", "L_m", ".2f"),
    ("plant_J", "J", ".2f"),
    ("inverter.t_d", "t_d µs", "scale6"),
    ("controller.dead_time_comp", "comp", "bool"),
    ("plant_pwm", "PWM", "s"),
    ("plant_saturation", "sat", "bool"),
    ("seed", "noise seed", "d"),
)


def _fmt(v, f: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if f == "bool":
        return "on" if v else "off"
    if f == "scale6":
        return f"{v * 1e6:g}"
    if f == "s":
        return str(v)
    if f == "big":  # a run max of a diverged estimate can be astronomically large
        return f"{v:.0f}" if abs(v) < 1e5 else f"{v:.1e}"
    return format(v, f)


def _stats(v: list[float]) -> dict:
    v = [x for x in v if x is not None and math.isfinite(x)]
    if not v:
        return {"n": 0, "median": math.nan, "mean": math.nan, "worst": math.nan}
    return {
        "n": len(v),
        "median": float(np.median(v)),
        "mean": float(np.mean(v)),
        "worst": float(np.max(v)),
    }


def failed(r: dict) -> bool:
    """An observer result that lost the speed (refused and failed cases have no run)."""
    return r["status"] in FAIL


def observer_summary(rows: list[dict], observers) -> list[dict]:
    out = []
    for o in observers:
        rs = [r for r in rows if r["observer"] == o]
        ok = [r for r in rs if r["status"] == "ok"]
        worst = max(ok, key=lambda r: r["e_rms"], default=None)
        out.append(
            {
                "observer": o,
                "cases": len(rs),
                **{k: sum(r["status"] == k for r in rs) for k in ("ok", *FAIL)},
                **{k: sum(r["status"] == k for r in rs) for k in ("refused", "failed")},
                "failures": sum(failed(r) for r in rs),
                "rms": _stats([r["e_rms"] for r in ok]),
                "abs_mean": _stats([abs(r["e_mean"]) for r in ok]),
                "mean_of_mean": float(np.mean([r["e_mean"] for r in ok])) if ok else math.nan,
                "worst_rms_point": None if worst is None else worst["point"],
                "worst_rms_mean": math.nan if worst is None else worst["e_mean"],
            }
        )
    return out


def _factors(points: dict[int, dict], observers) -> list[tuple[str, list[tuple[str, list]]]]:
    """Failures / draws per level of each two-level axis, speed band and load sign."""

    def level_sets():
        any_pt = next(iter(points.values()))["draw"]
        for name, label, f in COLS:
            if name not in any_pt:
                continue
            vals = sorted({p["draw"][name] for p in points.values()}, key=repr)
            if len(vals) == 2:
                yield label, [(_fmt(v, f), lambda d, v=v, n=name: d[n] == v) for v in vals]
        td, comp = "inverter.t_d", "controller.dead_time_comp"
        if td in any_pt and comp in any_pt:  # the dead time with its compensation
            yield (
                "t_d µs / comp",
                [
                    (
                        f"{t * 1e6:g} / {'on' if c else 'off'}",
                        lambda d, t=t, c=c: (d[td], d[comp]) == (t, c),
                    )
                    for t in sorted({p["draw"][td] for p in points.values()})
                    for c in (False, True)
                ],
            )
        if "speed_rpm" in any_pt:
            bands = ((15, 60), (60, 300), (300, 1440.0001))
            yield (
                "speed rpm",
                [(f"{a}-{b:.0f}", lambda d, a=a, b=b: a <= d["speed_rpm"] < b) for a, b in bands],
            )
        if "load_pu" in any_pt:
            yield (
                "load",
                [
                    ("regenerating (< 0)", lambda d: d["load_pu"] < 0),
                    ("motoring (>= 0)", lambda d: d["load_pu"] >= 0),
                ],
            )

    out = []
    for label, levels in level_sets():
        rows = []
        for name, pick in levels:
            pts = [p for p in points.values() if pick(p["draw"])]
            rows.append((name, [len(pts)] + [sum(failed(p[o]) for p in pts) for o in observers]))
        out.append((label, rows))
    return out


def _commit() -> str:
    import subprocess

    try:
        r = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        )
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "--", "imdrive_ros"],
            capture_output=True,
            text=True,
        ).stdout.strip()
        return r.stdout.strip() + (" (imdrive_ros modified)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def analyse(rows: list[dict], spec) -> dict:
    """Everything summary.md and summary.json show, from the table's rows."""
    observers = list(spec.observers)
    n_obs = len(observers)
    names = [a.name for a in spec.axes]
    points: dict[int, dict] = {}
    for r in rows:
        pt = r["index"] // n_obs  # cases are expanded observers innermost
        r["point"] = pt
        d = points.setdefault(pt, {"draw": {n: r[n] for n in names}})
        d[r["observer"]] = r
    summ = observer_summary(rows, observers)
    asmo_only, ref_only = [], []
    if "asmo" in observers and REF in observers:
        for pt in sorted(points):
            a, e = points[pt]["asmo"], points[pt][REF]
            if failed(a) and e["status"] == "ok":
                asmo_only.append(pt)
            elif failed(e) and a["status"] == "ok":
                ref_only.append(pt)
    return {
        "version": rows[0]["version"] if rows else "?",
        "commit": _commit(),
        "spec": str(spec.source),
        "draw_seed": spec.draw_seed,
        "n_draws": spec.n_draws,
        "observers": observers,
        "per_observer": summ,
        "factors": _factors(points, observers),
        "asmo_fails_ekf_holds": asmo_only,
        "ekf_fails_asmo_holds": ref_only,
        "points": points,
    }


def _draw_cells(d: dict) -> list[str]:
    return [_fmt(d.get(n), f) for n, _, f in COLS if n in d]


def summary_md(res: dict, cost: dict) -> str:
    obs = res["observers"]
    pts = res["points"]
    L = [
        f"# The realistic map (`config/sweeps/realism.yaml`, draws of seed {res['draw_seed']})",
        "",
        f"Code: imdrive_ros {res['version']}, commit {res['commit']} (the observers as "
        "shipped there). Regenerate: `scripts/make_realism_map.py` (module docstring).",
        "",
        f"Monte Carlo, {res['n_draws']} draws, every observer on the same draws, closed loop "
        "sensorless (each observer's speed is the feedback), seed motor; the draws and the "
        "timeline as the spec states (robustness.yaml's timeline and 0.4 s steady window). "
        "e = ω̂_m − ω_m (rpm). *Failure* = diverged (|e| > 300 rpm or non-finite from 0.3 s "
        "on), loss of control (true speed > 0.2 × rated from its reference for > 0.5 s) or "
        "tripped (the inverter's over-current trip) or recovered (the estimator lost track and "
        "re-acquired: a safety net, not a pass), one status per case, as the sweep "
        "table counts them (`status`); refused / failed cases have no run. The steady "
        "statistics are over the `ok` cases of each observer (so each over its own set): "
        "RMS of e in the window, and its signed mean.",
        "",
        "| observer | draws | ok | diverged | lost control | tripped | recovered | refused | failed | "
        "failures | steady RMS median / mean / worst (rpm) | steady mean: median abs / mean "
        "(rpm) | worst-RMS draw (its mean, rpm) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---|",
    ]
    for s in res["per_observer"]:
        r, m = s["rms"], s["abs_mean"]
        L.append(
            f"| {s['observer']} | {s['cases']} | {s['ok']} | {s['diverged']} | "
            f"{s['lost_control']} | {s['tripped']} | {s['recovered']} | {s['refused']} | "
            f"{s['failed']} | **{s['failures']}** | {r['median']:.2f} / {r['mean']:.2f} / {r['worst']:.1f} | "
            f"{m['median']:.2f} / {s['mean_of_mean']:+.2f} | "
            f"#{s['worst_rms_point']} ({s['worst_rms_mean']:+.1f}) |"
        )
    a, e = res["asmo_fails_ekf_holds"], res["ekf_fails_asmo_holds"]
    L += [
        "",
        f"The ASMO fails where the EKF holds (`ok`) in **{len(a)}** draws; the EKF fails "
        f"where the ASMO holds in {len(e)}.",
        "",
        "## Failures per factor",
        "",
        "Failures of each observer among the draws at each level (a draw's other axes are "
        "drawn independently, so a level's count mixes everything else).",
        "",
    ]
    for label, rows in res["factors"]:
        L += [
            f"| {label} | draws | " + " | ".join(obs) + " |",
            "|---|---:|" + "---:|" * len(obs),
        ]
        L += [f"| {n} | " + " | ".join(str(x) for x in v) + " |" for n, v in rows]
        L.append("")
    heads = [lab for n, lab, _ in COLS if n in next(iter(pts.values()))["draw"]]
    L += [
        "## Draws where the ASMO fails while the EKF holds",
        "",
        "ASMO: its status and whole-run max |e| (rpm; – if not finite); EKF: its steady RMS "
        "and mean (rpm). Re-run one: the draw's case texts are in the table "
        "(`params_text`, `scenario_text` of the rows with `index` // 5 = the draw; the "
        "observers in the spec's order).",
        "",
        "| draw | " + " | ".join(heads) + " | ASMO | ASMO run max | EKF RMS / mean |",
        "|---:|" + "---|" * len(heads) + "---|---:|---|",
    ]
    for pt in a:
        p = pts[pt]
        ar, er = p["asmo"], p[REF]
        L.append(
            f"| {pt} | "
            + " | ".join(_draw_cells(p["draw"]))
            + f" | {ar['status']} | {_fmt(ar['run_max'], 'big')} | "
            f"{er['e_rms']:.2f} / {er['e_mean']:+.2f} |"
        )
    L += [
        "",
        f"Cost: {cost['cases']} cases, {cost['cpu_s']:.0f} s CPU in the workers "
        f"({cost['cpu_per_case'] * 1e3:.0f} ms per case), {cost['wall_s']:.0f} s of case "
        "wall time.",
        "",
    ]
    return "\n".join(L)


def _jsonable(res: dict) -> dict:
    out = {k: v for k, v in res.items() if k not in ("points", "factors")}
    out["factors"] = {label: dict(rows) for label, rows in res["factors"]}
    out["asmo_fails_ekf_holds_draws"] = [
        res["points"][p]["draw"] for p in res["asmo_fails_ekf_holds"]
    ]
    return json.loads(
        json.dumps(out, default=lambda x: None if x != x else str(x)).replace("NaN", "null")
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=1, help="the draws' seed (held out: 2)")
    ap.add_argument("--out", default=None, help="default runs/realism_seed<SEED>")
    ap.add_argument("--docs", default=None, help="default docs/realism for seed 1")
    ap.add_argument("--no-docs", action="store_true")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--restart", action="store_true", help="drop the table in --out first")
    ap.add_argument("--no-run", action="store_true", help="only read the table in --out")
    a = ap.parse_args()

    from imdrive_ros.analysis.sweep.engine import run_sweep
    from imdrive_ros.analysis.sweep.spec import parse_spec
    from imdrive_ros.analysis.sweep.table import SweepTable
    from imdrive_ros.core.errors import ParameterError

    out = Path(a.out or ROOT / "runs" / f"realism_seed{a.seed}")
    text = SPEC.read_text(encoding="utf-8")
    shipped = "sampling: {mode: monte_carlo, n: 300, seed: 1}"
    if shipped not in text:
        print(f"make_realism_map: {SPEC}: no line {shipped!r} to set the seed", file=sys.stderr)
        return 2
    text = text.replace(shipped, shipped.replace("seed: 1}", f"seed: {a.seed}}}"))
    try:
        spec = parse_spec(text, str(SPEC.relative_to(ROOT)), SPEC.parent)
        if not a.no_run:
            out.mkdir(parents=True, exist_ok=True)  # the code the cases ran with
            (out / "realism_commit.txt").write_text(_commit() + "\n", encoding="utf-8")
            run_sweep(
                spec,
                out,
                workers=a.workers,
                scheduler=a.scheduler,
                resume=not a.restart,
                restart=a.restart,
                progress=True,
            )
    except ParameterError as exc:
        print(f"make_realism_map: {exc}", file=sys.stderr)
        return 2
    t = SweepTable(out).read()
    if t is None:
        print(f"make_realism_map: {out}: no table", file=sys.stderr)
        return 2
    rows = t.drop_columns(["params_text", "scenario_text"]).to_pylist()
    if len(rows) != spec.n_cases:
        print(f"make_realism_map: {out}: {len(rows)} of {spec.n_cases} cases", file=sys.stderr)
        return 2
    res = analyse(rows, spec)
    cf = out / "realism_commit.txt"  # written when this script ran the sweep
    res["commit"] = (
        cf.read_text(encoding="utf-8").strip() if cf.is_file() else f"{res['commit']} (at analysis)"
    )
    cost = {
        "cases": len(rows),
        "cpu_s": float(np.nansum([r["cpu_s"] for r in rows])),
        "wall_s": float(np.nansum([r["cost_s"] for r in rows])),
    }
    cost["cpu_per_case"] = cost["cpu_s"] / len(rows)
    md = summary_md(res, cost)
    docs = None if a.no_docs else a.docs or (ROOT / "docs" / "realism" if a.seed == 1 else None)
    dirs = [out] + ([Path(docs)] if docs else [])
    for d in dirs:
        d.mkdir(parents=True, exist_ok=True)
        (d / "realism_summary.md").write_text(md, encoding="utf-8")
        js = {**_jsonable(res), "cost": cost}
        (d / "realism_summary.json").write_text(json.dumps(js, indent=1) + "\n", encoding="utf-8")
    for s in res["per_observer"]:
        print(
            f"{s['observer']:>10}: {s['failures']:3d} failures of {s['cases']} "
            f"(diverged {s['diverged']}, lost control {s['lost_control']}, tripped "
            f"{s['tripped']}, recovered {s['recovered']}); steady RMS median {s['rms']['median']:.2f}, worst "
            f"{s['rms']['worst']:.1f} rpm"
        )
    print(
        f"ASMO fails / EKF holds: {len(res['asmo_fails_ekf_holds'])}, the reverse "
        f"{len(res['ekf_fails_asmo_holds'])}; written: "
        + ", ".join(str(d / "realism_summary.md") for d in dirs)
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""What a sweep leaves beside its table: ``summary.md`` and the heatmaps (PNG).

Heatmaps: observer x speed x load, one sheet (PNG) per level of every other axis that
varies (noise, detuning, dead-time compensation, motor, ...). A cell shows the steady RMS
of e (rpm; the median over the cell's cases when a seed axis repeats them); a cell with a
diverged case is marked X, a trip T, a loss of control L, a recovery (the estimator lost track and re-acquired: a
failure) V, and a case without a run to
score (never an observer result) R when refused (bad input) or F when it failed. Monte-Carlo
sweeps get a scatter plot (speed against load) per observer instead. Without speed/load
axes (scenario or bag sweeps) the sheet is observer x scenario (or bag).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Iterator
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from imdrive_ros.core.metrics import SETTLE_S

from .spec import LOAD_AXES, SPEED_AXES, SweepSpec

if TYPE_CHECKING:
    from .table import SweepTable

# cell marks by status, the first present wins: no run scored, then the observer results
_MARKS = (
    ("refused", "R"),
    ("failed", "F"),
    ("tripped", "T"),
    ("diverged", "X"),
    ("lost_control", "L"),
    ("recovered", "V"),
)
_LABELS = {
    "speed_rpm": "speed (rpm)",
    "speed_pu": "speed (pu of rated)",
    "load_Nm": "load torque (N·m; < 0 regenerating)",
    "load_pu": "load torque (pu of rated; < 0 regenerating)",
}


def _finished(r: dict) -> bool:
    """The case's run was scored and it neither tripped nor diverged."""
    return r["status"] in ("ok", "lost_control")


def _pct(v: list[float], q: float) -> float:
    v = [x for x in v if x is not None and math.isfinite(x)]
    return float(np.percentile(v, q)) if v else math.nan


def _f(x: float, fmt: str = ".2f") -> str:
    return "–" if x is None or not math.isfinite(x) else format(x, fmt)


def per_observer(rows: list[dict[str, Any]], observers: Iterable[str]) -> list[dict[str, Any]]:
    """Counts and steady-RMS statistics per observer (the summary's table)."""
    out = []
    for o in observers:
        rs = [r for r in rows if r["observer"] == o]
        fin = [r for r in rs if _finished(r)]
        out.append(
            {
                "observer": o,
                "cases": len(rs),
                "ok": sum(r["status"] == "ok" for r in rs),
                # flags (a diverged case may have lost control too); no run: by status
                **{k: sum(bool(r[k]) for r in rs) for k in ("diverged", "lost_control")},
                "tripped": sum(bool(r["tripped"]) for r in rs),
                **{
                    k: sum(r["status"] == k for r in rs) for k in ("recovered", "refused", "failed")
                },
                "rms_median": _pct([r["e_rms"] for r in fin], 50),
                "rms_p95": _pct([r["e_rms"] for r in fin], 95),
                "mean_abs_median": _pct([abs(r["e_mean"]) for r in fin], 50),
                "run_max_worst": max(
                    (r["run_max"] for r in fin if math.isfinite(r["run_max"])), default=math.nan
                ),
                "cost_s": float(np.nansum([r["cost_s"] for r in rs])),
            }
        )
    return out


def _axes_of(spec: SweepSpec) -> tuple[str | None, str | None]:
    names = spec.axis_names
    y = next((n for n in SPEED_AXES if n in names), None)
    x = next((n for n in LOAD_AXES if n in names), None)
    if y is None:
        y = "scenario" if "scenario" in names else "bag" if "bag" in names else None
    return y, x


def _sheets(
    spec: SweepSpec, rows: list[dict[str, Any]], y: str | None, x: str | None
) -> Iterator[tuple[str, dict[str, Any]]]:
    """(title, {axis: value}) for every level combination of the other varying axes."""
    other = []
    for a in spec.axes:
        if a.name in (y, x, "seed"):
            continue
        vals = sorted({r[a.name] for r in rows}, key=_sort_key)
        if len(vals) > 1:
            other.append((a.name, vals))
    for combo in product(*(v for _, v in other)):
        sel = dict(zip((n for n, _ in other), combo))
        title = ", ".join(f"{k} = {v}" for k, v in sel.items()) or "all cases"
        yield title, sel


def _sort_key(v):
    return (0, v, "") if isinstance(v, (int, float)) else (1, 0, str(v))


def _safe(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=+-]+", "_", s).strip("_") or "all"


def _tick(v: object) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _scatter(ax, rows, x, y, norm):
    good = [r for r in rows if _finished(r)]
    bad = [r for r in rows if not _finished(r)]
    xv = (lambda rs: [r[x] for r in rs]) if x else (lambda rs: [0.0] * len(rs))
    im = ax.scatter(
        xv(good),
        [r[y] for r in good],
        c=[r["e_rms"] for r in good],
        norm=norm,
        s=14,
        cmap="viridis",
    )
    ax.scatter(xv(bad), [r[y] for r in bad], marker="x", color="red", s=18)
    return im


def _grid(ax, rows, x, y, xs, ys, norm):
    grid = np.full((len(ys), len(xs)), np.nan)
    labels = {}
    for iy, vy in enumerate(ys):
        for ix, vx in enumerate(xs):
            cell = [r for r in rows if r[y] == vy and (x is None or r[x] == vx)]
            mark = next((m for k, m in _MARKS if any(r["status"] == k for r in cell)), "")
            if cell and not mark:
                grid[iy, ix] = float(np.median([r["e_rms"] for r in cell]))
            labels[iy, ix] = mark or (_f(grid[iy, ix], ".2g") if cell else "")
    im = ax.imshow(
        np.ma.masked_invalid(grid), norm=norm, cmap="viridis", aspect="auto", origin="lower"
    )
    mid = math.sqrt(norm.vmin * norm.vmax)
    for (iy, ix), txt in labels.items():
        v = grid[iy, ix]
        if math.isfinite(v):
            ax.text(
                ix,
                iy,
                txt,
                ha="center",
                va="center",
                fontsize=6,
                color="white" if v < mid else "black",
            )
        elif txt:
            ax.text(
                ix, iy, txt, ha="center", va="center", fontsize=8, color="red", fontweight="bold"
            )
    ax.set_facecolor("0.9")
    ax.set_xticks(range(len(xs)), [_tick(v) for v in xs] if x else [""], fontsize=7)
    ax.set_yticks(range(len(ys)), [_tick(v) for v in ys], fontsize=7)
    return im


def heatmaps(spec: SweepSpec, rows: list[dict[str, Any]], out: Path) -> list[str]:
    """One PNG per sheet (see the module docstring); returns the file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    y, x = _axes_of(spec)
    if y is None or not rows:
        return []
    fin = [r["e_rms"] for r in rows if _finished(r) and math.isfinite(r["e_rms"])]
    lo = max(min(fin, default=0.01), 1e-3)
    hi = max(max(fin, default=10.0), lo * 10)
    norm = LogNorm(vmin=lo, vmax=hi)
    obs = list(spec.observers)
    files = []
    mc = spec.sampling == "monte_carlo"
    for title, sel in _sheets(spec, rows, y, x) if not mc else [("all draws", {})]:
        rs = [r for r in rows if all(r[k] == v for k, v in sel.items())]
        ys = sorted({r[y] for r in rs}, key=_sort_key)
        xs = sorted({r[x] for r in rs}, key=_sort_key) if x else [None]
        fig, axs = plt.subplots(
            1,
            len(obs),
            figsize=(1.5 + 0.45 * len(obs) * max(len(xs), 3), 1.4 + 0.3 * max(len(ys), 3)),
            squeeze=False,
            sharey=True,
            layout="constrained",
        )
        im = None
        for j, o in enumerate(obs):
            ax = axs[0][j]
            ro = [r for r in rs if r["observer"] == o]
            if mc:
                im = _scatter(ax, ro, x, y, norm)
            else:
                im = _grid(ax, ro, x, y, xs, ys, norm)
            ax.set_title(o, fontsize=9)
        fig.supxlabel(_LABELS.get(x, x) if x else "", fontsize=8)
        axs[0][0].set_ylabel(_LABELS.get(y, y), fontsize=8)
        if im is not None:
            fig.colorbar(im, ax=axs[0].tolist(), shrink=0.9, label="steady RMS of e (rpm)")
        fig.suptitle(
            f"{spec.name}: {title}\nsteady RMS of e per case; X diverged, T trip, "
            "L loss of control; no run: R refused, F failed",
            fontsize=8,
        )
        name = ("scatter_" if mc else "heatmap_") + _safe(title.replace(" = ", "=")) + ".png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        files.append(name)
    return files


def summary_md(spec: SweepSpec, rows: list[dict], pngs: list[str], n_cases: int) -> str:
    """``summary.md``: per observer counts and statistics, cost, the failed cases."""
    lines = [
        f"# Sweep `{spec.name}`",
        "",
        spec.description or "",
        "",
        f"Spec `{spec.source}`, kind `{spec.kind}`, {spec.sampling} sampling: "
        f"{n_cases} cases ({spec.n_points} points x {len(spec.observers)} observers); "
        f"{len(rows)} in the table. Axes: " + ", ".join(f"`{a.name}`" for a in spec.axes) + ".",
        "",
        "e = w_m_hat - w_m (rpm). *Steady RMS* is the RMS of e over the case's steady "
        "window(s) (mean over windows); its median and 95th percentile are taken over the "
        "cases that finished without divergence or trip. *Worst run max* is the largest "
        "whole-run max |e| of those cases too (a diverged one is counted as diverged). Diverged: "
        f"|e| > 300 rpm or non-finite from {SETTLE_S:g} s on; loss of control: true "
        "speed > 0.2 x rated from its reference for > 0.5 s (closed loop). Refused (bad "
        "input: params, scenario, a plant event making an invalid motor) and failed (an "
        "error, a worker died) cases have no run: they are no observer's result. Recovered: "
        "the estimator lost track and re-acquired (closed loop; a failure, not in *ok*).",
        "",
        "| observer | cases | ok | diverged | loss of control | tripped | recovered | refused | failed "
        "| median steady RMS (rpm) | p95 steady RMS (rpm) | median abs. steady mean (rpm) "
        "| worst run max (rpm) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s in per_observer(rows, spec.observers):
        lines.append(
            f"| {s['observer']} | {s['cases']} | {s['ok']} | {s['diverged']} | "
            f"{s['lost_control']} | {s['tripped']} | {s['recovered']} | {s['refused']} | {s['failed']} | "
            f"{_f(s['rms_median'])} | {_f(s['rms_p95'])} | {_f(s['mean_abs_median'])} | "
            f"{_f(s['run_max_worst'], '.1f')} |"
        )
    cost = [r["cost_s"] for r in rows if math.isfinite(r["cost_s"])]
    cpu = [r["cpu_s"] for r in rows if math.isfinite(r["cpu_s"])]
    sim = [r["t_end"] for r in rows if math.isfinite(r["t_end"])]
    if cost and cpu:
        lines += [
            "",
            f"Cost: {sum(cost):.1f} case-seconds of wall time ({sum(cpu):.1f} s CPU): per "
            f"case {np.mean(cost) * 1e3:.0f} ms wall, {np.mean(cpu) * 1e3:.0f} ms CPU, for "
            f"{np.mean(sim) if sim else 0:.2f} s simulated on average.",
        ]
    bad = [r for r in rows if r["status"] in ("refused", "failed", "tripped")]
    if bad:
        lines += ["", "## Refused, failed or tripped cases (first 20)", ""]
        for r in sorted(bad, key=lambda r: r["index"])[:20]:
            ax = ", ".join(f"{a.name} = {r[a.name]}" for a in spec.axes)
            lines.append(f"- #{r['index']} {r['observer']} ({ax}), {r['status']}: {r['error']}")
    if pngs:
        lines += ["", "## Heatmaps", ""] + [f"![{p}]({p})" for p in pngs]
    lines += ["", "Table: `table/` (Parquet; `pyarrow.parquet.read_table('table')`).", ""]
    return "\n".join(lines)


def write_outputs(spec: SweepSpec, table: SweepTable, plots: bool = True) -> dict[str, Any]:
    """Write ``summary.md`` (and the PNGs) from the table; returns what was written."""
    t = table.read()
    rows = [] if t is None else t.drop_columns(["params_text", "scenario_text"]).to_pylist()
    seen, uniq = set(), []
    for r in rows:
        if r["key"] not in seen:
            seen.add(r["key"])
            uniq.append(r)
    pngs = heatmaps(spec, uniq, table.out) if plots else []
    (table.out / "summary.md").write_text(summary_md(spec, uniq, pngs, spec.n_cases))
    return {"summary": str(table.out / "summary.md"), "pngs": pngs, "rows": len(uniq)}

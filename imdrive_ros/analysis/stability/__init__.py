"""Stability of the observers, linearised beside a sensored drive (``imdrive stability``).

- :mod:`.linear`: the operating point (the plant in steady state), one sample of an
  observer's block kernels as a map in the synchronous frame, its fixed point and
  Jacobian (finite differences on the named state layout), frequency responses;
- :mod:`.grid`: the speed x load grid for the nominal and detuned plants, classes with
  margin, option parsing;
- :mod:`.plots`: the pole map and the root locus (PNG);
- :mod:`.lyapunov`: the ASMO's Lyapunov function V(t), dV/dt along a scenario.

:func:`run_stability` does what the command does and writes its outputs (the method and
the findings: docs/stability.md).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ...core.params import Params
from ...core.registry import estimator_info
from ..jsonout import write_json
from .grid import CLASS_RULES, MARGIN, Case, CaseResult, run_grid

# the observer whose Lyapunov function (design §3.3) lyapunov.py evaluates: the ASMO's
# design, not a hook of every observer
LYAPUNOV = "asmo"


@dataclass
class StabilityResult:
    observer: str
    cases: list[CaseResult]
    speeds: list[float]
    loads: list[float]
    files: list[Path] = field(default_factory=list)
    lyapunov: list[dict] = field(default_factory=list)
    wall_s: float = 0.0

    def markdown(self) -> str:
        """The summary table (one row per case) and the f_e = 0 line."""
        lines = [f"# Stability map: {estimator_info(self.observer).label}", ""]
        if self.cases:
            lines += [
                f"Grid {len(self.speeds)} speeds {min(self.speeds):g}..{max(self.speeds):g} rpm "
                f"x {len(self.loads)} loads {min(self.loads):+g}..{max(self.loads):+g} N m; "
                f"classes: stable max Re lambda < -{MARGIN:g} 1/s, unstable > +{MARGIN:g}, "
                f"marginal between. Wall time {self.wall_s:.0f} s.",
                "",
                "| case | stable | marginal | unstable | no fixed point | worst max Re [1/s] "
                "(at) | unstable set: speeds [rpm], loads [N m], f_e [Hz] | f_e = 0 line: "
                "max Re [1/s] |",
                "|---|---|---|---|---|---|---|---|",
            ]
        for res in self.cases:
            s = res.summary()
            c = s["counts"]
            w = s.get("worst")
            worst = f"{w['max_re']:+.2f} ({w['n_rpm']:g} rpm, {w['T_L']:+.2f})" if w else "-"
            u = s.get("unstable_range")
            un = (
                f"{u['n_rpm'][0]:g}-{u['n_rpm'][1]:g}, {u['T_L'][0]:+.2f}..{u['T_L'][1]:+.2f}, "
                f"{u['f_e'][0]:+.2f}..{u['f_e'][1]:+.2f}"
                if u
                else "none"
            )
            z = s.get("zero_frequency_max_re")
            zf = f"{z[0]:+.2f}..{z[1]:+.2f}" if z else "-"
            lines.append(
                f"| {res.tag} | {c['stable']} | {c['marginal']} | {c['unstable']} | "
                f"{c['no fixed point']} | {worst} | {un} | {zf} |"
            )
        for ly in self.lyapunov:
            s1 = ly["per_scale"].get("1", {})
            lines += [
                "",
                f"## Lyapunov function along {ly['scenario']} (sensorless)",
                "",
                f"{ly['form']}, lambda_w = w_b eta/psi_r_nom² = {ly['lambda_w']:.4g}, "
                f"w_b = {ly['w_b']:.0f} rad/s, k2 = w_b²/3. Gate open at {ly['gate_open_s']:.3f} s.",
                "",
                "| lambda_w scale | dV/dt > 0 | dV/dt > 1 % of its max | d ln V/dt > 1/s |",
                "|---|---|---|---|",
            ]
            for k, d in ly["per_scale"].items():
                lines.append(
                    f"| {k} | {d['frac_dV_pos']:.1%} | {d['frac_dV_pos_significant']:.1%} | "
                    f"{d['frac_growing']:.1%} |"
                )
            if s1:
                iv = s1["intervals_dV_pos_significant"]
                lines += [
                    "",
                    "dV/dt > 1 % of its max (lambda_w scale 1): "
                    + (", ".join(f"{a:.4f}-{b:.4f} s" for a, b in iv[:12]) if iv else "never")
                    + (f" and {len(iv) - 12} more" if len(iv) > 12 else "")
                    + ".",
                    "",
                    "| phase (lambda_w scale 1) | V growing | V start | V max | V end |",
                    "|---|---|---|---|---|",
                ]
                for r in s1["phases"]:
                    lines.append(
                        f"| {r['t0']:g}-{r['t1']:g} s: {r['phase']} | {r['frac_growing']:.0%} | "
                        f"{r['V_start']:.2g} | {r['V_max']:.2g} | {r['V_end']:.2g} |"
                    )
        return "\n".join(lines) + "\n"

    def as_json(self, params: Params) -> dict:
        return {
            "observer": self.observer,
            "label": estimator_info(self.observer).label,
            "method": "linearised discrete observer beside a sensored drive in steady state "
            "(imdrive_ros/analysis/stability/linear.py, docs/stability.md)",
            "T_s": params.drive.T_s,
            "margin": MARGIN,
            "classes": CLASS_RULES,
            "speeds_rpm": self.speeds,
            "loads_Nm": self.loads,
            "bandwidth": (
                "noise estimate frozen at sigma_ab = sqrt(2/3) sigma_i (sigma_i 0: the "
                "noise-free cap K1/(4 Phi)); w_b follows |psi_hat| through (R4)"
                if estimator_info(self.observer).spec().freeze_noise is not None
                else None
            ),
            "cases": [
                {
                    "case": r.case.name,
                    "plant_scale": r.case.scale,
                    "plant": {"R_s": r.plant.motor.R_s, "R_r": r.plant.motor.R_r},
                    "sigma_i": r.sigma_i,
                    "summary": r.summary(),
                    "points": [p.as_json() for row in r.grid for p in row],
                    "zero_frequency": [p.as_json() for p in r.zero_frequency],
                }
                for r in self.cases
            ],
            "lyapunov": self.lyapunov,
            "wall_s": self.wall_s,
            "files": [str(f) for f in self.files],
        }


def run_stability(
    params: Params,
    observer: str,
    speeds: Sequence[float],
    loads: Sequence[float],
    cases: Sequence[Case],
    sigmas: Sequence[float] | None,
    scenarios: Sequence = (),
    out: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    lyapunov_progress: Callable[[str], Callable[[int, int], None] | None] | None = None,
) -> StabilityResult:
    """The grid (none if ``speeds`` is empty) for every case and, for the ASMO, every
    frozen noise level ``sigmas``; the Lyapunov run of each scenario (ASMO only); with
    ``out`` the files: stability.json, stability.md, pole_map[_sigma<S>].png,
    root_locus[_sigma<S>].png (the first case: nominal), lyapunov_<scenario>.png."""
    t0 = time.perf_counter()
    noise = estimator_info(observer).spec().freeze_noise is not None  # the ASMO
    sig: list[float | None] = list(sigmas) if noise and sigmas else [None]
    results = run_grid(params, observer, speeds, loads, cases, sig, progress) if speeds else []
    res = StabilityResult(observer, results, list(speeds), list(loads))
    runs = []
    if observer == LYAPUNOV:
        from .lyapunov import lyapunov_run

        for sc in scenarios:
            prog = lyapunov_progress(sc.name) if lyapunov_progress else None
            runs.append(lyapunov_run(params, sc, prog))
            res.lyapunov.append({"scenario": sc.name, **runs[-1].stats})
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        res.files += [out / "stability.json", out / "stability.md"]
        label = estimator_info(observer).label
        for s in sig if results else []:
            from . import plots

            sel = [r for r in results if r.sigma_i == s]
            tag = "" if s is None else f"_sigma{s:g}"
            wb = ""
            if s is not None:
                w = [p.w_b for r in sel for row in r.grid for p in row if math.isfinite(p.w_b)]
                span = f"{min(w):.0f}" + (f"-{max(w):.0f}" if max(w) - min(w) >= 0.5 else "")
                wb = f", w_b frozen at {span} rad/s (sigma_i {s:g} A)" if w else ""
            title = f"{label}: dominant pole of the linearised discrete observer{wb}"
            res.files.append(
                plots.pole_map(sel, res.speeds, res.loads, title, out / f"pole_map{tag}.png")
            )
            worst = sel[0].summary().get("worst")
            sel_loads = plots.locus_loads(res.loads, worst["T_L"] if worst else None)
            res.files.append(
                plots.root_locus(sel[:1], sel_loads, f"{label}: root locus over speed{wb}",
                                 out / f"root_locus{tag}.png")
            )  # fmt: skip
        for ly in runs:
            from .lyapunov import plot

            res.files.append(plot(ly, out / f"lyapunov_{ly.scenario}.png"))
        res.wall_s = time.perf_counter() - t0
        (out / "stability.md").write_text(res.markdown(), encoding="utf-8")
        write_json(out / "stability.json", res.as_json(params), indent=None)
    res.wall_s = time.perf_counter() - t0
    return res

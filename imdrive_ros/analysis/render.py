"""The comparison's results as JSON (``metrics.json``), markdown tables (``metrics.md``)
and one PNG per bag."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .. import topics as T
from ..core import metrics
from ..core.metrics import RPM, ErrorStats
from ..files import replace_file
from .inputs import BagInputs
from .plotting import envelope
from .score import BagResult, CompareResult, ObserverRun, ObserverScore

# ------------------------------------------------------------------------------ JSON


def _stats_json(st: ErrorStats) -> dict:
    out = {
        "rmse_rpm": st.rms,
        "mean_rpm": st.mean,
        "mean_abs_rpm": st.mean_abs,
        "max_abs_rpm": st.max_abs,
        "n": st.n,
    }
    if st.n == 0 or st.nonfinite:
        out["nonfinite"] = st.nonfinite
    return out


def observer_json(m: ObserverScore) -> dict:
    out = {
        "observer": m.observer,
        "label": m.label,
        "samples": m.samples,
        "compute_s": m.compute_s,
        "us_per_sample": m.us_per_sample,
        "samples_per_s": m.samples_per_s,
        "error": m.error,
        "status": m.status,
        "ground_truth": m.ground_truth,
        "gate": {"first_open_s": m.gate.first_open_s, "open_fraction": m.gate.open_fraction},
    }
    if m.speed is not None and m.e is not None:
        out["speed"] = _stats_json(m.speed)
        out["windows"] = {
            w.label: {"t0": w.t0, "t1": w.t1, **_stats_json(w.scored)} for w in m.windows
        }
        out["score"] = {
            "settle_s": m.e.settle_s,
            "run_max_abs_rpm": m.e.run_max_abs,
            "diverged": m.e.diverged,
            "diverged_at_s": m.e.diverged_at,
            "steady_rms_rpm": m.e.steady_rms,
            "J": m.e.J,
        }
    else:
        out["speed"] = {
            "note": f"no {T.MOTOR_JOINT_STATE} in the bag: no ground truth, speed error not scored",
            "mean_estimate_rpm": m.mean_estimate_rpm,
        }
        out["windows"] = {
            w.label: {
                "t0": w.t0,
                "t1": w.t1,
                "n": w.n,
                "mean_estimate_rpm": w.mean_estimate_rpm,
                "note": "no ground truth",
            }
            for w in m.windows
        }
    if m.flux is not None:
        out["flux"] = {
            "rms_mag_err_pct": m.flux.rms_mag_err_pct,
            "max_abs_mag_err_pct": m.flux.max_abs_mag_err_pct,
        }
    rr = {"estimated": m.R_r.estimated}
    for k in ("final_ohm", "true_final_ohm", "error_final_pct", "mean_abs_error_pct", "note"):
        v = getattr(m.R_r, k)
        if v is not None:
            rr[k] = v
    out["R_r"] = rr
    return out


def bag_json(b: BagResult) -> dict:
    return {
        "name": b.name,
        "path": b.path,
        "samples": b.samples,
        "duration_s": b.duration_s,
        "T_s": b.T_s,
        "voltage_topic": b.voltage_topic,
        "ground_truth": b.ground_truth,
        "true_flux": b.true_flux,
        "windows": [list(w) for w in b.windows],
        "windows_source": b.windows_source,
        "notes": b.notes,
        "problems": b.problems,
        "checks": b.checks,
        "plot": b.plot,
        "observers": {k: observer_json(m) for k, m in b.observers.items()},
    }


def result_json(res: CompareResult) -> dict:
    """What ``metrics.json`` holds (before NaN -> null, :func:`jsonout.json_ready`)."""
    return {
        "observers": list(res.observers),
        "params_files": list(res.params_files),
        "bags": [bag_json(b) for b in res.bags],
        "failed": [{"path": f.path, "reason": f.reason} for f in res.failed],
    }


# ------------------------------------------------------------------------------ markdown


def fmt_num(x: float | None, spec: str = ".2f") -> str:
    """``x`` formatted, or a dash for None / nan."""
    return "–" if x is None or x != x else format(x, spec)


def _row(cells: Iterable[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def problems_md(problems: list[str]) -> list[str]:
    """The loud block of a flagged bag (read with --accept-partial), or nothing."""
    if not problems:
        return []
    return [
        f"**FLAGGED: {len(problems)} problem(s) of this bag, read with --accept-partial "
        "(damaged or implausible): the results below are not ok.**",
        "",
        *(f"- **PROBLEM:** {p}" for p in problems),
        "",
    ]


def markdown(res: CompareResult) -> str:
    lines = [
        "# Observer comparison",
        "",
        "Speed error e = w_m_hat - w_m, mechanical rpm (estimate minus true). Observers run "
        "offline from the core on each bag's recorded currents and voltages.",
        "",
    ]
    for bag in res.bags:
        lines += [
            f"## {bag.name}",
            "",
            f"{bag.samples} samples, {bag.duration_s:.3f} s; voltage from "
            f"`{bag.voltage_topic}`; windows: {bag.windows_source}.",
            "",
        ]
        lines += problems_md(bag.problems)
        lines += [f"- note: {note}" for note in bag.notes]
        if bag.notes:
            lines.append("")
        obs = bag.observers.values()
        wnames = [w[0] for w in bag.windows]
        if bag.ground_truth:
            head = ["observer", "RMSE", "mean", "mean abs", "max abs"]
            head += [f"{w} mean / RMS / max" for w in wnames]
            head += ["run max", "J", "R_r err %", "µs/sample", "status"]
            lines += [_row(head), "|" + "---|" * len(head)]
            for m in obs:
                s, e = m.scored
                row = [
                    m.label,
                    fmt_num(s.rms),
                    fmt_num(s.mean),
                    fmt_num(s.mean_abs),
                    fmt_num(s.max_abs),
                ]
                for w in m.windows:
                    st = w.scored
                    row.append(f"{fmt_num(st.mean)} / {fmt_num(st.rms)} / {fmt_num(st.max_abs)}")
                row += [fmt_num(e.run_max_abs), fmt_num(e.J)]
                row.append(fmt_num(m.R_r.error_final_pct) if m.R_r.estimated else "not est.")
                row += [fmt_num(m.us_per_sample), m.status]
                lines.append(_row(row))
        else:
            lines.append(
                f"**No ground truth** (`{T.MOTOR_JOINT_STATE}` missing): speed error "
                "not scored; mean estimated speed per window shown."
            )
            lines.append("")
            head = ["observer", "mean estimate (rpm)"] + [f"{w} (rpm)" for w in wnames]
            head += ["µs/sample", "status"]
            lines += [_row(head), "|" + "---|" * len(head)]
            for m in obs:
                row = [m.label, fmt_num(m.mean_estimate_rpm, ".1f")]
                row += [fmt_num(w.mean_estimate_rpm, ".1f") for w in m.windows]
                row += [fmt_num(m.us_per_sample), m.status]
                lines.append(_row(row))
        lines += ["", "Checked before scoring:", ""]
        lines += [f"- {c}" for c in bag.checks]
        lines.append("")
        if bag.plot:
            lines += [f"![{bag.name}]({bag.plot})", ""]
    if res.failed:
        lines += ["## Not compared", ""]
        lines += [f"- {f.message}" for f in res.failed]
        lines.append("")
    lines.append(
        "RMSE / mean / mean abs / max abs in rpm over the whole bag; per window the signed "
        "mean / RMS / max |e| (design note §5.4); run max = max |e| from "
        f"t = {metrics.SETTLE_S:g} s on; J = mean over the windows of RMS(e) + "
        f"{metrics.J_MAX_WEIGHT:g} · run max ({metrics.J_DIVERGED:g} if diverged: |e| > "
        f"{metrics.DIVERGED_RPM:g} rpm or not finite from {metrics.SETTLE_S:g} s on); "
        "µs/sample = wall time of the offline loop per sample (correct + predict + storing "
        "the outputs)."
    )
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ plot


def plot_bag(
    inp: BagInputs, runs: dict[str, ObserverRun], scores: dict[str, ObserverScore], path: Path
) -> None:
    """Speed true and estimated, speed error (legend: steady RMS and run max; zoomed on the
    observers that did not diverge),
    rotor-flux magnitude (with the true one where recorded), R_r_hat; windows shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = inp.t
    fig, ax = plt.subplots(4, 1, figsize=(11, 11), sharex=True)

    def line(a, y, *fmt, **kw):  # every peak kept, a few thousand points drawn
        a.plot(*envelope(t, y), *fmt, **kw)

    if inp.w_m is not None:
        line(ax[0], inp.w_m * RPM, "k", lw=2.0, label="true")
    for name, r in runs.items():
        label = scores[name].label
        line(ax[0], r.w_m * RPM, lw=1.0, label=label)
        if inp.w_m is not None:
            _, e = scores[name].scored
            line(
                ax[1],
                (r.w_m - inp.w_m) * RPM,
                lw=0.8,
                label=f"{label}: steady RMS {fmt_num(e.steady_rms)}, run max "
                f"{fmt_num(e.run_max_abs, '.1f')} rpm" + (" (diverged)" if e.diverged else ""),
            )
        line(ax[2], r.psi_abs, lw=0.8, label=label)
        line(ax[3], r.R_r, lw=0.8, label=label)
    if inp.psi_abs is not None:
        line(ax[2], inp.psi_abs, "k", lw=1.5, label="true")
    if inp.R_r_true is not None:
        line(ax[3], inp.R_r_true, "k--", lw=1.2, label="plant")
    ax[0].set_ylabel("speed, rpm")
    if inp.w_m is not None:
        ax[1].set_ylabel("w_m_hat - w_m, rpm")
        kept = [n for n in runs if not scores[n].scored[1].diverged] or list(runs)
        errs = [np.abs((runs[n].w_m - inp.w_m) * RPM) for n in kept]
        finite = np.concatenate([f[np.isfinite(f)] for f in errs]) if errs else np.array([])
        if finite.size:  # zoom on the errors of the observers that did not diverge
            lim = max(float(np.percentile(finite, 99)) * 1.5, 1.0)
            ax[1].set_ylim(-lim, lim)
    else:
        ax[1].text(
            0.5,
            0.5,
            "no ground truth (/motor/joint_state missing)",
            ha="center",
            va="center",
            transform=ax[1].transAxes,
        )
    for _, t0, t1 in inp.windows:
        for x in ax:
            x.axvspan(t0, t1, color="0.9", zorder=0)
    ax[2].set_ylabel("|psi_r|, Wb")
    ax[3].set_ylabel("R_r_hat, ohm")
    ax[3].set_xlabel("t, s (from the first current sample)")
    for x in ax:
        x.grid(True, alpha=0.3)
        if x.get_legend_handles_labels()[1]:
            x.legend(loc="upper left", fontsize=7)  # "best" searches every point: slow
    ax[0].set_title(inp.name)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.05, top=0.96, hspace=0.1)
    try:  # see plotting.py for the compression; replaced at once (a full disk: no half PNG)
        replace_file(
            path,
            lambda tmp: fig.savefig(tmp, format="png", dpi=90, pil_kwargs={"compress_level": 1}),
        )
    finally:
        plt.close(fig)

"""Accuracy report of the ASMO over S1-S6 (design note §5.3 table, goals G1-G7 of §5.4).

``imdrive report [--out DIR]`` runs every scenario sensored and sensorless, prints the
table and writes ``report.md``, ``report.json`` and one PNG per scenario into DIR (about
10 s here, most of it the plots; ``tests/test_goals.py`` runs it without them). The goal
runs (G1 grid, G5, G6 identification) go through the sweep engine (:func:`goal_runs`;
``--workers N`` on Dask); ``--quick`` skips them and reports those goals "not run".

Metrics (§5.4, :mod:`imdrive_ros.core.metrics`): e = w_m_hat - w_m in rpm; per steady
window the signed mean, the RMS and the max |e|; the whole-run max |e| from
``metrics.SETTLE_S``; a run diverged when it stopped on an error or |e| > 300 rpm (or not
finite) from the same ``SETTLE_S`` on; loss of control: the true speed more than 0.2 x rated
speed from its reference for longer than 0.5 s; J as in the core. A load-step dip is the
largest drop of the true speed below the reference after the step, the recovery the time
until it stays within ±2 % of rated speed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..core import metrics
from ..core.config import PathLike
from ..core.metrics import RPM, ErrorStats
from ..core.params import Params, load_params
from ..core.registry import COMPARED, estimator_info
from ..core.scenario import PlantSpec, default_config_dir, load_run, load_scenario
from ..progress import Progress
from ..sim import SimResult, simulate
from . import experiments
from .jsonout import write_json
from .plotting import annotate_windows, envelope
from .summary import loss_of_control, recoveries, run_metrics, speed_error

if TYPE_CHECKING:
    import numpy as np

ParamSource = PathLike | Mapping[str, Any]  # a params file, or a mapping over it

SCENARIOS = ("S1", "S2", "S3", "S4", "S5a", "S5b", "S5c", "S5d", "S5e", "S5f", "S5g", "S6")
G2_MEAN_RPM = 1.0  # §5.4 G2: |mean e| <= 1 rpm and steady RMS(e) <= 1 rpm
G2_RMS_RPM = 1.0


def _err(r: SimResult) -> np.ndarray:
    return (r["w_m_hat"] - r["w_m"]) * RPM


def diverged(r: SimResult) -> bool:
    """§5.4 divergence (:func:`summary.speed_error`: the core's rule, or stopped early)."""
    return speed_error(r).diverged


@dataclass
class WindowRow:
    sensorless: ErrorStats  # e of the sensorless drive
    sensored: ErrorStats  # e of the ASMO beside the sensored drive
    tracking_mean: float  # w_m - w_m_ref of the sensorless drive, rpm


@dataclass
class LoadStepRow:
    dip: float  # rpm, sensorless drive
    recovery: float  # s
    dip_sensored: float
    recovery_sensored: float
    dip_ratio: float


@dataclass
class ScenarioRow:
    """One scenario, sensored and sensorless."""

    scenario: str
    description: str
    diverged_sensored: bool
    diverged_sensorless: bool
    windows: dict[str, WindowRow] = field(default_factory=dict)
    load_steps: dict[str, LoadStepRow] = field(default_factory=dict)
    R_r_hat_err_pct: float = math.nan
    max_abs_e: float = math.nan  # sensorless, whole run from metrics.SETTLE_S
    J: float = math.nan  # sensorless
    loss_of_control_s: float | None = None  # sensorless drive, start of the loss
    recoveries: int = 0  # sensorless: the estimator's lost-track events (design §3.7 (R10))


@dataclass
class Goal:
    goal: str
    rule: str
    measured: str
    met: bool | None  # None: not run


@dataclass
class Report:
    rows: dict[str, ScenarioRow]
    goals: list[Goal]
    markdown: str
    extra: dict


def scenario_row(name: str, sensored: SimResult, sensorless: SimResult) -> ScenarioRow:
    """Numbers of one scenario: per window and per load step, both runs."""
    es, el = speed_error(sensored), speed_error(sensorless)
    ms, ml = run_metrics(sensored), run_metrics(sensorless)
    row = ScenarioRow(
        name, sensorless.scenario.description, es.diverged, el.diverged, max_abs_e=el.run_max_abs
    )
    row.J = el.J
    row.loss_of_control_s = loss_of_control(sensorless)
    row.recoveries = len(recoveries(sensorless))
    for w in sensorless.scenario.windows:
        row.windows[w.name] = WindowRow(
            el.windows[w.name], es.windows[w.name], ml["windows"][w.name]["tracking_mean_rpm"]
        )
    for step, d in ml["load_steps"].items():
        ref = ms["load_steps"][step]
        row.load_steps[step] = LoadStepRow(
            d["dip_rpm"],
            d["recovery_s"],
            ref["dip_rpm"],
            ref["recovery_s"],
            d["dip_rpm"] / ref["dip_rpm"] if ref["dip_rpm"] else math.nan,
        )
    rr = sensorless["R_r_hat"]
    R_r_true = sensorless.params.motor.R_r * _plant_scale(sensorless, "R_r")
    row.R_r_hat_err_pct = float((rr[-1] - R_r_true) / R_r_true * 100.0)
    return row


def _plant_scale(r: SimResult, param: str) -> float:
    s = r.scenario.plant_scale_samples(param, r.params.drive.T_s)
    return 1.0 if s is None else float(s[min(r.n, len(s)) - 1])


def plot_scenario(name: str, sensored: SimResult, sensorless: SimResult, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(10, 8))
    r = sensorless

    def line(a, res, y, *fmt, **kw):  # every peak kept, a few thousand points drawn
        a.plot(*envelope(res.t, y), *fmt, **kw)

    line(ax[0], r, r["w_m_ref"] * RPM, "k--", lw=1, label="reference")
    line(ax[0], r, r["w_m"] * RPM, lw=1.2, label="true w_m (sensorless drive)")
    line(ax[0], r, r["w_m_hat"] * RPM, lw=1, label="ASMO w_m_hat")
    line(
        ax[0], sensored, sensored["w_m"] * RPM, lw=0.8, alpha=0.6, label="true w_m (sensored drive)"
    )
    ax[0].set_ylabel("speed (rpm)")
    line(ax[1], r, _err(r), lw=1, label="e sensorless")
    line(ax[1], sensored, _err(sensored), lw=0.8, alpha=0.7, label="e sensored (ASMO beside)")
    se = speed_error(r)
    annotate_windows(ax[1], r.scenario.windows, se.windows)
    lim = np.nanpercentile(np.abs(_err(r)), 99.5) if r.n else 1.0
    ax[1].set_ylim(-1.3 * max(lim, 1.0), 1.3 * max(lim, 1.0))
    ax[1].set_ylabel("e = w_m_hat - w_m (rpm)")
    line(ax[2], r, r["T_e"], lw=1, label="T_e")
    line(ax[2], r, r["T_e_hat"], lw=0.8, label="T_e_hat")
    line(ax[2], r, r["T_L"], "k--", lw=1, label="T_L")
    ax[2].set_ylabel("torque (N m)")
    ax[2].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="upper left")  # loc="best" searches every point (slow)
    fig.suptitle(f"{name}: {r.scenario.description}", fontsize=9)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.07, top=0.94, hspace=0.12)
    fig.savefig(png, dpi=100, pil_kwargs={"compress_level": 1})
    plt.close(fig)


def _fmt(x: float | None, f: str = "+.2f") -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, f)


def _loaded(row: ScenarioRow) -> WindowRow | None:
    """The last window whose name says 'loaded'."""
    w = [v for k, v in row.windows.items() if "loaded" in k]
    return w[-1] if w else None


NOT_RUN = "not run (imdrive report --quick)"


def _g1_steady_accuracy(grid: list[dict[str, Any]] | None) -> Goal:
    """G1 (§5.4) over the operating-point grid of :func:`goal_runs`."""
    rule = "steady abs(mean e) <= 7 rpm, 150-1440 rpm, loads -rated..rated"
    if not grid:
        return Goal("G1", rule, NOT_RUN, None)
    worst = max(grid, key=lambda p: abs(p["mean"]) if p["stable"] else math.inf)
    worst_rms = max(grid, key=lambda p: p["rms"] if p["stable"] else math.inf)
    ok = all(p["stable"] and abs(p["mean"]) <= 7.0 for p in grid)
    return Goal(
        "G1",
        rule,
        f"worst mean {worst['mean']:+.2f} rpm at {worst['speed_rpm']:g} rpm, "
        f"{worst['load_Nm']:+g} N m; worst RMS {worst_rms['rms']:.2f} rpm at "
        f"{worst_rms['speed_rpm']:g} rpm, {worst_rms['load_Nm']:+g} N m "
        f"({len(grid)} points)",
        ok,
    )


def _g2_low_speed_load(s5g: ScenarioRow) -> Goal:
    """G2 (§5.4) on S5g: 30 rpm, rated load, current noise."""
    w = _loaded(s5g)
    st = w.sensorless if w else ErrorStats(math.nan, math.nan, math.nan, math.nan, 0)
    lost = s5g.loss_of_control_s
    ok = (
        not s5g.diverged_sensorless
        and lost is None
        and abs(st.mean) <= G2_MEAN_RPM
        and st.rms <= G2_RMS_RPM
    )
    if s5g.diverged_sensorless:
        measured = "diverged"
    elif lost is not None:
        measured = f"loss of control from {lost:.3f} s"
    else:
        measured = f"mean {st.mean:+.2f} rpm, RMS {st.rms:.2f} rpm"
    return Goal(
        "G2",
        "30 rpm rated load, sigma_i = 0.05 A: abs(mean e) <= 1 rpm and steady "
        "RMS(e) <= 1 rpm, no loss of control",
        measured,
        ok,
    )


def _g3_load_step(s4: ScenarioRow) -> Goal:
    """G3 (§5.4) on the first load step of S4, against the sensored drive's."""
    ls = next(iter(s4.load_steps.values()))
    w = _loaded(s4)
    m = w.sensorless.mean if w else math.nan
    rms = w.sensorless.rms if w else math.nan
    ok = ls.dip_ratio <= 1.2 and ls.recovery <= 0.5 and abs(m) <= 5.0 and not s4.diverged_sensorless
    return Goal(
        "G3",
        "S4 dip <= 1.2 x sensored, recovery <= 0.5 s, abs(mean e) <= 5 rpm",
        f"dip {ls.dip:.0f}/{ls.dip_sensored:.0f} rpm = {ls.dip_ratio:.2f}x, "
        f"recovery {ls.recovery:.3f} s, mean {m:+.2f} rpm (RMS {rms:.2f} rpm)",
        ok,
    )


def _g4_s2_max_error(s2: ScenarioRow) -> Goal:
    """G4 (§5.4): the largest speed error of S2."""
    return Goal(
        "G4",
        "S2 max abs(e) <= 20 rpm",
        f"max {s2.max_abs_e:.1f} rpm",
        not s2.diverged_sensorless and s2.max_abs_e <= 20.0,
    )


def _g5_convergence(g5: list[dict[str, Any]] | None) -> Goal:
    """G5 (§5.4) over the initial-error runs of :func:`goal_runs`."""
    rule = "±30 rpm initial error removed (abs(e) <= 3 rpm) in <= 50 ms at f_e >= 5 Hz"
    if not g5:
        return Goal("G5", rule, NOT_RUN, None)

    def t_of(p: dict[str, Any]) -> float:
        t = p.get("t_threshold", math.nan)
        return t if math.isfinite(t) else math.inf

    worst = max(g5, key=t_of)
    return Goal(
        "G5",
        rule,
        f"worst {t_of(worst) * 1e3:.1f} ms at {worst['speed_rpm']:g} rpm, "
        f"{worst['load_Nm']:+g} N m ({worst['error_rpm']:+g} rpm)",
        all(t_of(p) <= 0.05 for p in g5),
    )


def _g6_rotor_resistance(rows: dict[str, ScenarioRow], extra: dict[str, Any]) -> Goal | None:
    """G6 (§5.4) on S5a / S5b (R_r x1.5 / x0.5): the bias without adaptation against the
    slip model's prediction, and with config/rr_identification.yaml (``extra``); None
    without either scenario."""
    parts, ok6 = [], True
    idents = extra.get("g6_identification")
    for sid, scale in (("S5a", 1.5), ("S5b", 0.5)):
        r = rows.get(sid)
        if not r:
            continue
        bias = next((v.sensorless.mean for k, v in r.windows.items() if "bias" in k), math.nan)
        # the model's slip is R_r_nom/R_r times the true one, so w_hat = w_e - w_sl_model
        # overestimates the speed when the plant's R_r is higher: e = +(dRr/Rr)·w_sl
        pred = (scale - 1.0) * extra["rated_slip_rpm"]
        ok6 &= abs(bias - pred) <= 0.2 * abs(pred)
        text = (
            f"{sid}: bias {bias:+.1f} (pred {pred:+.1f}) rpm; with config/rr_identification.yaml "
        )
        if idents is None:
            text += NOT_RUN
        else:
            ident = idents.get(sid, {})
            adapted = ident.get("adapted_mean", math.nan)
            ok6 &= abs(adapted) <= 10.0 and not ident.get("diverged", True)
            text += (
                f"{adapted:+.1f} rpm after 5 s, R_r_hat "
                f"{_fmt(ident.get('R_r_ratio', math.nan), '.2f')} x nominal"
            )
        parts.append(text)
    if not parts:
        return None
    return Goal(
        "G6",
        "bias = (dRr/Rr) w_sl within 20 % (adaptation off); "
        "abs(e) <= 10 rpm 5 s after the load with adaptation + flux ripple",
        "; ".join(parts),
        ok6 if idents is not None or not ok6 else None,  # a failed bias is known
    )


def _g7_stator_resistance(rows: dict[str, ScenarioRow]) -> Goal | None:
    """G7 (§5.4) on S5e / S5f (R_s ±10 % at 30 rpm); None without either."""
    parts, ok7 = [], True
    for sid in ("S5e", "S5f"):
        r = rows.get(sid)
        if r:
            dv = r.diverged_sensorless
            ok7 &= not dv
            parts.append(f"{sid}: " + ("diverged" if dv else f"max abs(e) {r.max_abs_e:.1f} rpm"))
    if not parts:
        return None
    return Goal("G7", "stable with R_s ±10 % at 30 rpm", "; ".join(parts), ok7)


def goals(rows: dict[str, ScenarioRow], params: Params, extra: dict[str, Any]) -> list[Goal]:
    """G1-G7 of §5.4, each with the measured number and met / not met / not run (None);
    a goal whose scenarios are not in ``rows`` is left out (G2-G4, G6, G7)."""
    s5g, s4, s2 = rows.get("S5g"), rows.get("S4"), rows.get("S2")
    g: list[Goal | None] = [
        _g1_steady_accuracy(extra.get("g1_grid")),
        _g2_low_speed_load(s5g) if s5g else None,
        _g3_load_step(s4) if s4 and s4.load_steps else None,
        _g4_s2_max_error(s2) if s2 else None,
        _g5_convergence(extra.get("g5")),
        _g6_rotor_resistance(rows, extra),
        _g7_stator_resistance(rows),
    ]
    return [x for x in g if x is not None]


def _status(met: bool | None) -> str:
    return "not run" if met is None else ("met" if met else "**not met**")


def to_markdown(
    rows: dict[str, ScenarioRow], goal_rows: list[Goal], params_note: str, wall: float
) -> str:
    lines = [
        "# ASMO accuracy report",
        "",
        f"Generated by `imdrive report` ({params_note}); {wall:.0f} s wall. "
        "e = w_m_hat − w_m (rpm); per steady window the signed mean, the RMS and the max "
        f"|e|; run max = max |e| from {metrics.SETTLE_S:g} s on; dips in rpm of the true "
        "speed below the reference; recovery to ±2 % of rated speed.",
        "",
        "## Goals (design note §5.4)",
        "",
        "| goal | rule | measured | status |",
        "|---|---|---|---|",
    ]
    for g in goal_rows:
        lines.append(f"| {g.goal} | {g.rule} | {g.measured} | {_status(g.met)} |")
    lines += [
        "",
        "## Per scenario (§5.3)",
        "",
        "| scenario | window | sensorless mean | RMS | max | sensored mean | RMS | max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        tag = " (diverged)" if r.diverged_sensorless else ""
        for wname, w in r.windows.items():
            a, b = w.sensorless, w.sensored
            lines.append(
                f"| {name}{tag} | {wname} | {_fmt(a.mean)} | {_fmt(a.rms, '.2f')} | "
                f"{_fmt(a.max_abs, '.2f')} | {_fmt(b.mean)} | {_fmt(b.rms, '.2f')} | "
                f"{_fmt(b.max_abs, '.2f')} |"
            )
    lines += [
        "",
        "| scenario | load step | dip sensorless | dip sensored | ratio | recovery sensorless | recovery sensored |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        for step, d in r.load_steps.items():
            lines.append(
                f"| {name} | {step} | {_fmt(d.dip, '.1f')} | {_fmt(d.dip_sensored, '.1f')} | "
                f"{_fmt(d.dip_ratio, '.2f')} | {_fmt(d.recovery, '.3f')} s | "
                f"{_fmt(d.recovery_sensored, '.3f')} s |"
            )
    lines += [
        "",
        f"| scenario | run max abs e (rpm, from {metrics.SETTLE_S:g} s) | J (rpm) | "
        "diverged / loss of control | R_r_hat error at end (%) |",
        "|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        state = "diverged" if r.diverged_sensorless else "no"
        if r.loss_of_control_s is not None:
            state += f" / lost control from {r.loss_of_control_s:.2f} s"
        lines.append(
            f"| {name} | {_fmt(r.max_abs_e, '.1f')} | {_fmt(r.J, '.2f')} | {state} | "
            f"{_fmt(r.R_r_hat_err_pct, '+.1f')} |"
        )
    lines += ["", "## Plots", ""]
    for name in rows:
        lines.append(f"![{name}]({name}.png)")
    return "\n".join(lines) + "\n"


# The plant beyond its nameplate (docs/design.md §1.1-1.2): every compared observer in the
# loop on these scenarios, and on the same runs with the nameplate plant (options off);
# hot_motor: issue 20's hot motor at 150 rpm, +-rated (config/scenarios/hot_motor.yaml)
REALISM = ("S7", "S7c", "S8", "S9", "hot_motor")


@dataclass
class RealismRow:
    """One observer in one steady window of a plant-realism scenario, sensorless."""

    scenario: str
    window: str
    estimator: str
    real: ErrorStats  # the plant with its scenario's options
    nameplate: ErrorStats  # the same run on the nameplate plant
    diverged: bool


def realism_rows(
    param_sources: Sequence[ParamSource] = (),
    scenarios: Sequence[str] = REALISM,
    log: Callable[[str], None] = print,
) -> list[RealismRow]:
    """Each compared observer sensorless on ``scenarios`` (their own params overlays under
    ``param_sources``), with the scenario's plant and with the nameplate plant."""
    rows = []
    for sid in scenarios:
        params, sc = load_run(sid, *param_sources)
        plain = replace(sc, plant=PlantSpec(), plant_events=())  # hot_motor's R_s, R_r events too
        log(
            f"plant realism {sc.name}: {len(COMPARED)} observers sensorless, real and nameplate plant"
        )
        for est in COMPARED:
            p = replace(params, estimator=replace(params.estimator, type=est))
            real, base = (
                speed_error(simulate(p, sc, sensored=False)),
                speed_error(simulate(p, plain, sensored=False)),
            )
            for w in sc.windows:
                rows.append(
                    RealismRow(
                        sc.name,
                        w.name,
                        est,
                        real.windows[w.name],
                        base.windows[w.name],
                        real.diverged,
                    )
                )
    return rows


def realism_markdown(rows: list[RealismRow]) -> list[str]:
    if not rows:
        return []
    lines = [
        "",
        "## The plant beyond its nameplate (S7/S7c carrier PWM, S8 saturation, S9 hot, hot_motor)",
        "",
        "Every observer in the loop (sensorless); e over the steady windows, the plant with its "
        "scenario's options and the same run on the nameplate plant behind the averaged "
        "inverter (docs/design.md §1.1-1.3; S7, S7c: the same dead time, averaged).",
        "",
        "| scenario | window | observer | mean | RMS | nameplate plant mean | RMS |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        tag = " (diverged)" if r.diverged else ""
        lines.append(
            f"| {r.scenario} | {r.window} | {estimator_info(r.estimator).label}{tag} | "
            f"{_fmt(r.real.mean)} | {_fmt(r.real.rms, '.2f')} | {_fmt(r.nameplate.mean)} | "
            f"{_fmt(r.nameplate.rms, '.2f')} |"
        )
    return lines


def run_report(
    out_dir: Path,
    param_sources: Sequence[ParamSource] = (),
    scenarios: Sequence[str] = SCENARIOS,
    log: Callable[[str], None] = print,
    with_goal_runs: bool = True,
    progress: bool | None = None,
    plots: bool = True,
    workers: int = 0,
    realism: Sequence[str] = REALISM,
) -> Report:
    """Run the scenarios and (unless ``with_goal_runs`` is false) the goal runs
    (:func:`goal_runs`, on ``workers``); write report.md, report.json and (unless ``plots``
    is false) the PNGs into ``out_dir``. ``progress``: bars for the goal runs on stderr
    (None: on a terminal)."""
    out_dir = Path(out_dir)
    params = load_params(*param_sources)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows: dict[str, ScenarioRow] = {}
    for j, sid in enumerate(scenarios):
        sc = load_scenario(sid, n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated)
        log(f"[{j + 1}/{len(scenarios)}] {sid}: sensored and sensorless ({sc.t_end:g} s each)")
        a = simulate(params, sc, sensored=True)
        b = simulate(params, sc, sensored=False)
        rows[sc.name] = scenario_row(sc.name, a, b)
        if plots:
            plot_scenario(sc.name, a, b, out_dir / f"{sc.name}.png")
    extra: dict = {"rated_slip_rpm": _rated_slip_rpm(params)}
    if with_goal_runs:
        extra.update(goal_runs(params, param_sources, workers, log, progress))
    goal_rows = goals(rows, params, extra)
    real_rows = realism_rows(param_sources, realism, log)
    wall = time.perf_counter() - t0
    note = (
        "defaults of config/seed_motor.yaml"
        if not param_sources
        else "params " + ", ".join(map(str, param_sources))
    )
    md = to_markdown(rows, goal_rows, note, wall)
    if real_rows:
        head, plots_part = md.split("\n## Plots", 1)
        md = "\n".join(
            [head.rstrip("\n"), *realism_markdown(real_rows), "", "## Plots" + plots_part]
        )
    (out_dir / "report.md").write_text(md, encoding="utf-8")
    write_json(
        out_dir / "report.json",
        {
            "scenarios": {k: asdict(v) for k, v in rows.items()},
            "goals": [asdict(g) for g in goal_rows],
            "plant_realism": [asdict(r) for r in real_rows],
            "extra": extra,
        },
        indent=1,
    )
    return Report(rows, goal_rows, md, extra)


def goal_runs(
    params: Params,
    param_sources: Sequence[ParamSource] = (),
    workers: int = 0,
    log: Callable[[str], None] = print,
    progress: bool | None = None,
) -> dict[str, Any]:
    """The goal runs beyond the scenarios, on the sweep engine (``imdrive sweep``'s): the G1
    grid (25 steady points), the G5 initial-error runs (8) and the G6 identification runs
    (S5a, S5b with ``config/rr_identification.yaml``), each one pure call. ``workers`` 0
    runs them in this process (the default: the 35 runs take about 2 s of CPU here, less
    than a Dask cluster's start-up of 3-4 s), N > 0 on a LocalCluster of N processes."""
    from .sweep.engine import Engine, SerialEngine

    ident = load_params(*param_sources, default_config_dir() / "rr_identification.yaml")
    T_r = params.motor.T_rated
    g1 = [
        (params, s, lo * T_r) for s in (150, 300, 600, 1000, 1440) for lo in (-1, -0.5, 0, 0.5, 1)
    ]
    g5 = [(params, s, lo, e) for s in (300.0, 1000.0) for lo in (0.0, T_r) for e in (30.0, -30.0)]
    g6 = [(ident, sid) for sid in ("S5a", "S5b")]
    engine = SerialEngine(log) if workers == 0 else Engine(workers, log=log)
    with engine:
        if workers:
            engine.warm([params.to_yaml(), ident.to_yaml()])
        log("G1 grid (sensorless steady points) ...")
        out: dict[str, Any] = {
            "g1_grid": engine.map(experiments.steady_point, g1, Progress("G1 grid", progress))
        }
        log("G6 R_r identification runs (config/rr_identification.yaml) ...")
        out["g6_identification"] = dict(zip(("S5a", "S5b"), engine.map(g6_point, g6)))
        log("G5 initial speed errors ...")
        out["g5"] = engine.map(experiments.initial_speed_error, g5, Progress("G5 runs", progress))
    return out


def g6_point(params: Params, sid: str) -> dict:
    """G6 with R_r adaptation (``params`` with the identification overlay): S5a or S5b
    sensorless; the error in its last "adapted" window and R_r_hat / R_r at the end."""
    sc = load_scenario(sid, n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated)
    r = simulate(params, sc, sensored=False)
    win = [w for w in sc.windows if "adapted" in w.name][-1]
    st = metrics.window_stats(r.t, _err(r), win.t0, win.t1)
    true_rr = params.motor.R_r * _plant_scale(r, "R_r")
    return {
        "adapted_mean": st.mean,
        "adapted_rms": st.rms,
        "R_r_ratio": float(r["R_r_hat"][-1] / true_rr),
        "diverged": diverged(r),
        "recoveries": len(recoveries(r)),
    }


def _rated_slip_rpm(params: Params) -> float:
    """Mechanical rated slip from the steady state at rated torque and nominal flux:
    w_sl = T_e·R_r/((3/2)·n_p·psi_r²) (electrical), divided by n_p."""
    m = params.motor
    psi_r = params.psi_r_nom
    w_sl = m.T_rated * m.R_r / (1.5 * m.n_p * psi_r**2)
    return w_sl / m.n_p * RPM

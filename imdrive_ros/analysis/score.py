"""Scores of the comparison as typed records: one observer on one bag, one bag, one call.

The speed metrics are those of :mod:`imdrive_ros.core.metrics` (design note §5.4) over
the samples with a true speed: over the whole bag (RMSE, signed mean, mean |e|, max |e|),
per steady window (mean, RMS, max), and the whole-run max (from ``metrics.SETTLE_S``),
divergence and the tuning objective J.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core import metrics
from ..core.metrics import RPM, ErrorStats, SpeedErrorMetrics
from ..core.registry import ESTIMATORS
from .inputs import BagInputs

LABELS = {name: e.label for name, e in ESTIMATORS.items()}


@dataclass
class ObserverRun:
    """Per-sample outputs of one observer on one bag (NaN after a failure) and timing."""

    w_m: np.ndarray  # mechanical rad/s
    psi_abs: np.ndarray  # |psi_r_hat|, Wb
    R_r: np.ndarray  # R_r_hat, ohm
    gate: np.ndarray  # adaptation gate open (bool)
    samples: int  # samples computed
    compute_s: float  # wall time of the loop
    error: str | None  # why it stopped early, or None
    estimates_R_r: bool
    recoveries: int = 0  # lost-track events (the ASMO's self-recovery, design §3.7 (R10))
    t_first_recovery: float = math.nan  # s from the first sample, nan if none


@dataclass
class WindowScore:
    """One steady window: the speed error there, or without truth the mean estimate."""

    label: str
    t0: float
    t1: float
    n: int  # samples in the window (with truth: samples scored)
    error: ErrorStats | None  # None without ground truth
    mean_estimate_rpm: float | None = None  # without ground truth

    @property
    def scored(self) -> ErrorStats:
        """The window's speed error (a bag with ground truth; else ValueError)."""
        if self.error is None:
            raise ValueError(f"window {self.label}: no ground truth, no speed error")
        return self.error


@dataclass
class GateStats:
    first_open_s: float | None
    open_fraction: float


@dataclass
class FluxScore:
    """|psi_r_hat| against the true |psi_r| where the true one is above half nominal."""

    rms_mag_err_pct: float
    max_abs_mag_err_pct: float


@dataclass
class RotorResistanceScore:
    estimated: bool
    final_ohm: float | None = None
    true_final_ohm: float | None = None
    error_final_pct: float | None = None
    mean_abs_error_pct: float | None = None
    note: str | None = None


@dataclass
class ObserverScore:
    """One observer on one bag."""

    observer: str
    label: str
    samples: int
    compute_s: float
    error: str | None  # the run stopped early: why
    ground_truth: bool
    gate: GateStats
    speed: ErrorStats | None  # whole bag; None without ground truth
    e: SpeedErrorMetrics | None  # §5.4: per window, run max, divergence, J
    windows: list[WindowScore]
    flux: FluxScore | None
    R_r: RotorResistanceScore
    mean_estimate_rpm: float | None = None  # without ground truth
    bag_problems: int = 0  # problems of the bag it ran on (BagInputs.problems): flagged
    recoveries: int = 0  # lost-track events (design §3.7 (R10)): a WARN in the status
    t_first_recovery: float = math.nan  # s from the bag's first sample

    @property
    def us_per_sample(self) -> float:
        return self.compute_s / max(self.samples, 1) * 1e6

    @property
    def scored(self) -> tuple[ErrorStats, SpeedErrorMetrics]:
        """(speed, e) of a run on a bag with ground truth (else ValueError)."""
        if self.speed is None or self.e is None:
            raise ValueError(f"{self.observer}: no ground truth, no speed error")
        return self.speed, self.e

    @property
    def samples_per_s(self) -> float | None:
        return self.samples / self.compute_s if self.compute_s > 0 else None

    @property
    def status(self) -> str:
        """The status: ok, or why not (failed, diverged; FLAGGED when its bag has problems,
        read with accept_partial: damaged or implausible)."""
        out = []
        if self.error is not None:
            out.append("FAILED: " + self.error)
        elif self.e is not None and self.e.diverged:
            out.append(f"diverged at t = {self.e.diverged_at:.3f} s")
        if self.recoveries:
            out.append(
                f"RECOVERED {self.recoveries}x (lost track first at "
                f"t = {self.t_first_recovery:.4f} s)"
            )
        if self.bag_problems:
            out.append(f"FLAGGED: {self.bag_problems} problem(s) of the bag (listed with it)")
        return "; ".join(out) or "ok"


@dataclass
class BagResult:
    """One bag: what was read and each observer's score."""

    name: str
    path: str
    samples: int
    duration_s: float
    T_s: float
    voltage_topic: str
    ground_truth: bool
    true_flux: bool
    windows: list[tuple[str, float, float]]
    windows_source: str
    notes: list[str]
    plot: str  # PNG file name in the output folder
    observers: dict[str, ObserverScore]
    problems: list[str] = field(default_factory=list)  # BagInputs.problems: flagged
    checks: list[str] = field(default_factory=list)  # BagInputs.checks: what was verified


@dataclass
class BagFailure:
    """A bag that could not be compared, and why."""

    path: str
    reason: str

    @property
    def message(self) -> str:
        """The reason, naming the bag (most reasons already start with its path)."""
        return self.reason if self.path in self.reason else f"{self.path}: {self.reason}"


@dataclass
class CompareResult:
    observers: list[str]
    params_files: list[str]
    bags: list[BagResult] = field(default_factory=list)
    failed: list[BagFailure] = field(default_factory=list)


def _mean_or_none(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def score(inp: BagInputs, name: str, run: ObserverRun) -> ObserverScore:
    """Metrics of one observer on one bag."""
    n = max(inp.n, 1)
    opened = np.flatnonzero(run.gate)
    gate = GateStats(
        float(inp.t[opened[0]]) if opened.size else None, float(np.count_nonzero(run.gate) / n)
    )
    w_hat = run.w_m * RPM
    speed = e = mean_est = None
    if inp.w_m is not None:
        ok = inp.scored
        t, err = inp.t[ok], w_hat[ok] - inp.w_m[ok] * RPM
        speed = metrics.error_stats(err)
        e = metrics.speed_error_metrics(t, err, inp.windows)
        wins = [
            WindowScore(label, t0, t1, e.windows[label].n, e.windows[label])
            for label, t0, t1 in inp.windows
        ]
    else:
        mean_est = _mean_or_none(w_hat)
        wins = []
        for label, t0, t1 in inp.windows:
            m = metrics.window_mask(inp.t, t0, t1)
            wins.append(WindowScore(label, t0, t1, int(m.sum()), None, _mean_or_none(w_hat[m])))
    flux = None
    if inp.psi_abs is not None:
        m = (inp.psi_abs > 0.5 * inp.params.psi_r_nom) & np.isfinite(run.psi_abs)
        if m.any():
            rel = (run.psi_abs[m] / inp.psi_abs[m] - 1.0) * 100.0
            flux = FluxScore(float(np.sqrt(np.mean(rel * rel))), float(np.abs(rel).max()))
    rr = RotorResistanceScore(run.estimates_R_r)
    fin = np.isfinite(run.R_r)
    if fin.any():
        last = np.flatnonzero(fin)[-1]
        rr.final_ohm = float(run.R_r[last])
        if run.estimates_R_r and inp.R_r_true is not None:
            rel = (run.R_r[fin] - inp.R_r_true[fin]) / inp.R_r_true[fin] * 100.0
            rr.true_final_ohm = float(inp.R_r_true[last])
            rr.error_final_pct = float(rel[-1])
            rr.mean_abs_error_pct = float(np.abs(rel).mean())
        elif run.estimates_R_r:
            rr.note = "true R_r unknown (no imdrive.scenario)"
    return ObserverScore(
        observer=name,
        label=LABELS.get(name, name),
        samples=run.samples,
        compute_s=run.compute_s,
        error=run.error,
        ground_truth=inp.w_m is not None,
        gate=gate,
        speed=speed,
        e=e,
        windows=wins,
        flux=flux,
        R_r=rr,
        mean_estimate_rpm=mean_est,
        bag_problems=len(inp.problems),
        recoveries=run.recoveries,
        t_first_recovery=float(inp.t[0]) + run.t_first_recovery if run.recoveries else math.nan,
    )


def bag_result(inp: BagInputs, scores: dict[str, ObserverScore], plot: str) -> BagResult:
    return BagResult(
        name=inp.name,
        path=str(inp.path),
        samples=inp.n,
        duration_s=inp.duration,
        T_s=inp.params.drive.T_s,
        voltage_topic=inp.voltage_topic,
        ground_truth=inp.w_m is not None,
        true_flux=inp.psi_abs is not None,
        windows=list(inp.windows),
        windows_source=inp.windows_source,
        notes=list(inp.notes),
        plot=plot,
        observers=scores,
        problems=list(inp.problems),
        checks=list(inp.checks),
    )

"""Run metrics of design note §5.4 (pure numpy), defined once for report, compare, the
simulate summary, sweeps and tuning.

The speed error is e = w_m_hat - w_m in mechanical rpm (estimate minus true).

- Per steady window (:func:`error_stats`): the signed **mean** of e, its **RMS**
  sqrt(mean(e²)) and the **max** |e| (also the mean |e|). A mean alone hides a ripple
  (a ±9 rpm noise ripple has a mean near 0); every output gives mean *and* RMS.
- One start for the run's scores, ``SETTLE_S`` = 0.3 s, the release of the speed
  reference (§5.2, §5.4): before it the drive magnetises at standstill and the estimator
  starts (its gate opens at about 0.26 s), so the start-up of a fresh estimator is left
  out and no speed transient is: on the sample bags every observer's |e| is 0 before
  0.3 s, while 0.5 s would hide the MRAS's 65 rpm at 0.48 s of S1short.
- **Whole-run max** (:func:`run_max_abs`): the largest |e| from ``SETTLE_S`` on.
- **Divergence** (:func:`divergence_time`): |e| > ``DIVERGED_RPM`` = 300 rpm or a
  non-finite e from ``SETTLE_S`` on: the same start, so a run max above 300 rpm is always
  a divergence (issue 19: with 0.5 s here, an MRAS with a 940 rpm run max was "ok").
- **Loss of control** (:func:`loss_of_control_time`, closed loop): the true speed more than
  ``LOSS_OF_CONTROL_PU`` = 0.2 × rated speed away from its reference for longer than
  ``LOSS_OF_CONTROL_S`` = 0.5 s.
- **Tuning objective** (:func:`objective`, issue 12): J = mean over the steady windows of
  RMS(e) + 0.1 · (whole-run max |e|), in rpm; ``J_DIVERGED`` = 1000 for a diverged case;
  nan when the case has no steady window with samples (J needs windows).
- A load-step **dip** is the largest drop of the true speed below its reference after the
  step; **recovery** the time from the step until the true speed stays within ±2 % of rated
  speed of the reference (:func:`load_step_response`).

Statistics are taken over the finite samples; ``nonfinite`` counts the others (a diverged
estimate), so a number is never silently computed over NaN.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

RPM = 30.0 / math.pi  # rad/s -> rpm
SETTLE_S = 0.3  # s, run max and divergence from here on (release of the reference, §5.2)
DIVERGED_RPM = 300.0
LOSS_OF_CONTROL_PU = 0.2  # of rated speed
LOSS_OF_CONTROL_S = 0.5
J_MAX_WEIGHT = 0.1
J_DIVERGED = 1000.0


@dataclass(frozen=True)
class ErrorStats:
    """Statistics of e over a set of samples (rpm); nan where no finite sample."""

    mean: float  # signed
    rms: float
    max_abs: float
    mean_abs: float
    n: int  # finite samples used
    nonfinite: int = 0  # samples left out because e was not finite


def error_stats(e: np.ndarray) -> ErrorStats:
    """Signed mean, RMS, max |e| and mean |e| of the finite samples of ``e``."""
    e = np.asarray(e, dtype=float)
    x = e[np.isfinite(e)]
    bad = int(e.size - x.size)
    if x.size == 0:
        return ErrorStats(math.nan, math.nan, math.nan, math.nan, 0, bad)
    a = np.abs(x)
    return ErrorStats(
        mean=float(x.mean()),
        rms=float(np.sqrt(np.mean(x * x))),
        max_abs=float(a.max()),
        mean_abs=float(a.mean()),
        n=int(x.size),
        nonfinite=bad,
    )


def window_mask(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (t >= t0) & (t <= t1)


def window_stats(t: np.ndarray, e: np.ndarray, t0: float, t1: float) -> ErrorStats:
    """:func:`error_stats` of ``e`` over the window [t0, t1] (s)."""
    return error_stats(e[window_mask(t, t0, t1)])


def run_max_abs(t: np.ndarray, e: np.ndarray, settle_s: float = SETTLE_S) -> float:
    """Whole-run max |e| over the finite samples from ``settle_s`` on (nan if none)."""
    a = np.abs(e[t >= settle_s])
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else math.nan


def divergence_time(
    t: np.ndarray,
    e: np.ndarray,
    limit: float = DIVERGED_RPM,
    after_s: float = SETTLE_S,
) -> float | None:
    """First time from ``after_s`` on with |e| > ``limit`` or e not finite; None if none."""
    late = t >= after_s
    bad = late & ~(np.abs(e) <= limit)  # a NaN fails the comparison: counted as bad
    k = np.flatnonzero(bad)
    return float(t[k[0]]) if k.size else None


def loss_of_control_time(
    t: np.ndarray,
    w_m: np.ndarray,
    w_m_ref: np.ndarray,
    w_m_rated: float,
    band_pu: float = LOSS_OF_CONTROL_PU,
    hold_s: float = LOSS_OF_CONTROL_S,
) -> float | None:
    """Start of the first stretch longer than ``hold_s`` in which the true speed is more
    than ``band_pu``·``w_m_rated`` away from its reference (or not finite); None if none.
    ``w_m``, ``w_m_ref`` and ``w_m_rated`` in the same unit."""
    out = ~(np.abs(w_m - w_m_ref) <= band_pu * w_m_rated)
    if t.size == 0 or not out.any():
        return None
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], out.astype(np.int8), [0]))))
    for a, b in zip(edges[::2], edges[1::2]):  # stretch = samples a .. b-1
        if t[b - 1] - t[a] + dt > hold_s:
            return float(t[a])
    return None


def objective(window_rms: Iterable[float], run_max: float, diverged: bool) -> float:
    """J = mean(window RMS) + 0.1·run max (rpm); 1000 if diverged; nan without windows."""
    if diverged:
        return J_DIVERGED
    rms = [r for r in window_rms if math.isfinite(r)]
    if not rms or not math.isfinite(run_max):
        return math.nan
    return float(np.mean(rms)) + J_MAX_WEIGHT * run_max


@dataclass(frozen=True)
class SpeedErrorMetrics:
    """The §5.4 metrics of e for one run (see the module docstring)."""

    windows: dict[str, ErrorStats]  # per steady window
    run_max_abs: float  # max |e| from settle_s on
    settle_s: float  # the start of the run max and of the divergence rule
    diverged_at: float | None  # s, None if it did not diverge
    J: float

    @property
    def diverged(self) -> bool:
        return self.diverged_at is not None

    @property
    def steady_rms(self) -> float:
        """Mean over the steady windows of RMS(e) (the first term of J); nan if none."""
        rms = [w.rms for w in self.windows.values() if math.isfinite(w.rms)]
        return float(np.mean(rms)) if rms else math.nan


def speed_error_metrics(
    t: np.ndarray,
    e: np.ndarray,
    windows: Iterable[tuple[str, float, float]],
    settle_s: float = SETTLE_S,
) -> SpeedErrorMetrics:
    """Per-window stats, whole-run max and divergence (both from ``settle_s`` on) and J
    of e (rpm) at times t (s).

    ``windows``: (name, t0, t1). Pass only the samples where e is defined (where the true
    speed is known); a non-finite e among them is a diverged estimate."""
    wins = {name: window_stats(t, e, t0, t1) for name, t0, t1 in windows}
    run_max = run_max_abs(t, e, settle_s)
    div = divergence_time(t, e, after_s=settle_s)
    used = [w.rms for w in wins.values() if w.n]
    return SpeedErrorMetrics(
        wins, run_max, settle_s, div, objective(used, run_max, div is not None)
    )


def load_step_response(
    t: np.ndarray,
    w_m: np.ndarray,
    w_m_ref: np.ndarray,
    t_step: float,
    band: float,
    t_end: float | None = None,
) -> dict[str, float]:
    """Dip (rad/s, >= 0) and recovery time (s) after the load step at ``t_step``.

    ``band`` is the ±tolerance (rad/s) the speed must stay within; the analysis ends at
    ``t_end`` (default: end of data). Recovery is nan if the speed never settles.
    """
    sel = (t >= t_step) if t_end is None else (t >= t_step) & (t < t_end)
    tt, dw = t[sel], (w_m_ref - w_m)[sel]
    if tt.size == 0:
        return {"dip": math.nan, "recovery": math.nan}
    dip = float(max(dw.max(), 0.0))
    outside = np.flatnonzero(np.abs(dw) > band)
    if outside.size == 0:
        rec = 0.0
    elif outside[-1] == tt.size - 1:
        rec = math.nan
    else:
        rec = float(tt[outside[-1] + 1] - t_step)
    return {"dip": dip, "recovery": rec}


def rise_time_90(t: np.ndarray, y: np.ndarray, t_step: float, y0: float, y1: float) -> float:
    """Time from ``t_step`` until y first reaches 90 % of the step y0 -> y1."""
    target = y0 + 0.9 * (y1 - y0)
    sel = t >= t_step
    yy = (y[sel] - target) * math.copysign(1.0, y1 - y0)
    hit = np.flatnonzero(yy >= 0.0)
    return float(t[sel][hit[0]] - t_step) if hit.size else math.nan

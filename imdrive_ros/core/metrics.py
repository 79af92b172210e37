"""Run metrics of design note §5.4 (pure numpy).

e = w_m_hat - w_m in mechanical rpm (estimate minus true). "Mean" is the signed mean of
e over a steady window, "max" the largest |e|. A load-step "dip" is the largest drop of
the true speed below its reference after the step; "recovery" the time from the step
until the true speed stays within ±2 % of rated speed of the reference.
"""

from __future__ import annotations

import math

import numpy as np

RPM = 30.0 / math.pi


def window_mask(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (t >= t0) & (t <= t1)


def window_stats(t: np.ndarray, err: np.ndarray, t0: float, t1: float) -> dict[str, float]:
    """Signed mean, max |.| and RMS of ``err`` over [t0, t1]."""
    e = err[window_mask(t, t0, t1)]
    if e.size == 0:
        return {"mean": math.nan, "max_abs": math.nan, "rms": math.nan, "n": 0}
    return {
        "mean": float(e.mean()),
        "max_abs": float(np.abs(e).max()),
        "rms": float(np.sqrt(np.mean(e * e))),
        "n": int(e.size),
    }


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

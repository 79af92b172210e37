"""What the plots of runs share: a min/max envelope that keeps every peak of a long signal
while drawing a few thousand points instead of every sample.

A 3 s run at T_s = 100 µs has 30 001 samples per signal; drawing each costs matplotlib
about 1 s per figure (measured: `legend(loc="best")` alone 0.7 s on S1's five panels),
and a plain stride (`x[::k]`) can drop the one-sample spike a reader looks for. The
envelope splits the signal into equal buckets and draws each bucket's minimum and maximum
in time order, so a line plot of it covers exactly the pixels the full signal would.
"""

from __future__ import annotations

import numpy as np

MAX_POINTS = 4000  # per signal: ~2 points per horizontal pixel of a 10-inch figure


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """``(t_env, y_env)``: ``y`` reduced to the min and max of each of max_points/2 buckets
    (NaN-aware: a bucket of NaN stays NaN), in time order; unchanged if already short."""
    n = y.size
    if n <= max_points:
        return t, y
    b = int(np.ceil(n / (max_points // 2)))
    m = n // b
    yb = y[: m * b].reshape(m, b)
    with np.errstate(all="ignore"):
        nan = np.isnan(yb)
        lo = np.where(nan.all(axis=1), np.nan, np.nanargmin(np.where(nan, np.inf, yb), axis=1))
        hi = np.where(nan.all(axis=1), np.nan, np.nanargmax(np.where(nan, -np.inf, yb), axis=1))
    rows = np.arange(m)
    i_lo = np.nan_to_num(lo, nan=0).astype(np.int64)
    i_hi = np.nan_to_num(hi, nan=b - 1).astype(np.int64)
    first = np.minimum(i_lo, i_hi)
    second = np.maximum(i_lo, i_hi)
    idx = np.empty(2 * m, dtype=np.int64)
    idx[0::2] = rows * b + first
    idx[1::2] = rows * b + second
    yy = y[: m * b][idx]
    yy[np.repeat(nan.all(axis=1), 2)] = np.nan
    te, ye = t[: m * b][idx], yy
    if m * b < n:  # the tail that does not fill a bucket, as is
        te, ye = np.concatenate((te, t[m * b :])), np.concatenate((ye, y[m * b :]))
    return te, ye

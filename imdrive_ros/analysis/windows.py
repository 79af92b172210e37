"""Steady windows of a bag: given (``--windows``), the scenario's, or detected.

Times in s from the bag's first current sample. Order of choice (:func:`choose_windows`):
``--windows`` if given, else the scenario's windows (``imdrive.scenario``), else detected
where the speed reference and load torque (or, without them, the true speed) hold still.
Samples without a value (NaN: before a topic's first stamp) belong to no window.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..core.metrics import RPM, SETTLE_S

if TYPE_CHECKING:
    from ..core.scenario import Scenario

Window = tuple[str, float, float]  # (label, t0, t1)


def parse_windows(text: str | None) -> list[Window] | None:
    """``LABEL:T0:T1,LABEL:T0:T1`` -> [(label, t0, t1)]; None for no option."""
    if not text:
        return None
    out: list[Window] = []
    for item in text.split(","):
        parts = item.strip().split(":")
        if len(parts) != 3:
            raise ValueError(f"--windows item {item!r}: want LABEL:T0:T1 (times in s)")
        try:
            t0, t1 = float(parts[1]), float(parts[2])
        except ValueError:
            raise ValueError(f"--windows item {item!r}: T0 and T1 must be numbers (s)") from None
        if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
            raise ValueError(f"--windows item {item!r}: want finite T0 < T1")
        out.append((parts[0] or f"w{len(out) + 1}", t0, t1))
    return out


MIN_STEADY_S = 0.3  # s, every steady part at least this long gets a window


def detect_windows(
    t: np.ndarray,
    signals: Sequence[np.ndarray],
    min_len: float = MIN_STEADY_S,
    settle: float = 0.5,
) -> list[tuple[float, float]]:
    """Steady windows where every signal of ``signals`` holds (to 1e-9 of its range): of
    each stretch of at least ``min_len`` s (up to the next change), the part after
    max(``settle``, half of it), but never less than its last ``min_len``/2: every steady
    part of 0.3 s or more is found (issue 19: a 0.4 s one was not). No window starts
    before ``SETTLE_S``, where the scores start (the drive magnetises before it). A 0.3-0.65 s stretch
    keeps its last 0.15-0.3 s, which is settled after a speed ramp (the seed drive is
    within 0.2 % of rated speed 0.09-0.17 s after a ramp to 300 or 1440 rpm ends); the
    windows of longer stretches are as before."""
    if not signals or t.size < 2:
        return []
    valid = np.ones(t.size, bool)
    for s in signals:
        valid &= np.isfinite(s)
    change = np.zeros(t.size, bool)
    change[1:] = valid[1:] != valid[:-1]
    for s in signals:
        tol = 1e-9 * max(float(np.max(np.abs(s[valid]), initial=0.0)), 1.0)
        change[1:] |= np.abs(np.diff(s)) > tol
    starts = np.concatenate(([0], np.flatnonzero(change)))
    ends = np.concatenate((starts[1:] - 1, [t.size - 1]))
    dt = float(np.median(np.diff(t)))
    out = []
    for a, b in zip(starts, ends):
        if not valid[a]:
            continue
        t0, t1 = float(t[a]), float(t[b])
        length = t1 + dt - t0  # the stretch holds until the next sample
        if length < min_len - 1e-9 * dt:
            continue
        w0 = t0 + min(max(settle, 0.5 * (t1 - t0)), length - 0.5 * min_len)
        w0 = max(w0, SETTLE_S)  # where the scores start (core.metrics): no start-up window
        if t1 + dt - w0 >= 0.5 * min_len - 1e-9 * dt:
            out.append((w0, t1))
    return out


def detect_from_speed(t: np.ndarray, w: np.ndarray, rated_w: float) -> list[tuple[float, float]]:
    """Steady windows of the true speed: |w(t) - w(t - 0.1 s)| < 0.2 % of rated, >= 0.3 s."""
    if t.size < 10:
        return []
    T = float(np.median(np.diff(t)))
    lag = max(int(round(0.1 / T)), 1)
    if w.size <= lag:
        return []
    steady = np.zeros(w.size, bool)
    steady[lag:] = np.abs(w[lag:] - w[:-lag]) < 0.002 * rated_w
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate(([0], steady.astype(np.int8), [0]))))
    for a, b in zip(edges[::2], edges[1::2]):
        if t[b - 1] - t[a] >= 0.3:
            out.append((float(t[a]) + 0.1, float(t[b - 1])))
    return out


def choose_windows(
    t: np.ndarray,
    given: Sequence[Window] | None,
    scenario: Scenario | None,
    signals: Sequence[np.ndarray],
    w_m: np.ndarray | None,
    rated_w: float,
) -> tuple[list[Window], str]:
    """The bag's windows and where they came from (see the module docstring).

    ``signals``: the speed reference and load torque at the samples (those recorded);
    ``w_m``: the true speed or None; ``rated_w``: the rated speed (same unit as w_m)."""
    if given:
        return list(given), "--windows"
    if scenario is not None and scenario.windows:
        return [(w.name, w.t0, w.t1) for w in scenario.windows], "imdrive.scenario"
    if signals:
        spans, src = detect_windows(t, signals), "detected (speed reference / load torque hold)"
        level = signals[0]
    elif w_m is not None:
        spans, src = detect_from_speed(t, w_m, rated_w), "detected (true speed steady)"
        level = w_m
    else:
        return [], "none (no reference, no ground truth)"
    wins: list[Window] = []
    for a, b in spans:
        m = (t >= a) & (t <= b)
        wins.append((f"steady{len(wins) + 1}_{level[m].mean() * RPM:.0f}rpm", a, b))
    return wins, src

"""The §5.4 metrics of ``core/metrics.py`` on signals whose answer is known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imdrive_ros.core import metrics as M

T_S = 1e-4
t = np.arange(0, 2.0 + T_S / 2, T_S)


def test_a_ripple_with_zero_mean_shows_in_the_rms_not_the_mean():
    """The case that hid the ASMO's ripple: ±9 rpm of noise-like ripple, mean ~0."""
    e = 0.1 + 9.0 * np.sin(2 * np.pi * 50.0 * t)  # 100 whole periods over 0..2 s
    st = M.window_stats(t, e, 0.0, 2.0 - T_S)
    assert st.mean == pytest.approx(0.1, abs=1e-9)
    assert st.rms == pytest.approx(math.sqrt(0.1**2 + 9.0**2 / 2), rel=1e-6)
    assert st.max_abs == pytest.approx(9.1, rel=1e-4) and st.n == 20000 and st.nonfinite == 0
    assert st.mean_abs == pytest.approx(9.0 * 2 / math.pi, rel=1e-3)


def test_non_finite_samples_are_counted_never_averaged():
    e = np.array([1.0, -1.0, np.nan, np.inf, 3.0])
    st = M.error_stats(e)
    assert (st.n, st.nonfinite) == (3, 2) and st.mean == pytest.approx(1.0)
    assert st.rms == pytest.approx(math.sqrt(11 / 3)) and st.max_abs == 3.0
    none = M.error_stats(np.array([np.nan]))
    assert none.n == 0 and none.nonfinite == 1 and math.isnan(none.rms)


def test_run_max_starts_at_the_settle_time():
    e = np.zeros_like(t)
    e[t < 0.29] = 50.0  # the estimator's start-up: left out
    e[np.argmin(np.abs(t - 1.0))] = -12.0
    assert M.run_max_abs(t, e) == 12.0
    e[np.argmin(np.abs(t - M.SETTLE_S))] = 20.0  # from 0.3 s on: counted
    assert M.run_max_abs(t, e) == 20.0 and M.SETTLE_S == 0.3


@pytest.mark.parametrize(
    "t_bad, value, diverged",
    [
        (0.29, 1000.0, False),
        (0.3, 301.0, True),
        (0.4, 940.0, True),
        (0.6, 301.0, True),
        (0.6, 300.0, False),
        (1.5, math.nan, True),
    ],
)
def test_divergence_is_300_rpm_or_not_finite_from_the_settle_time(t_bad, value, diverged):
    e = np.zeros_like(t)
    k = int(round(t_bad / T_S))
    e[k] = value
    at = M.divergence_time(t, e)
    assert (at is not None) == diverged
    if diverged:
        assert at == pytest.approx(t_bad)


@pytest.mark.parametrize("t_bad", [0.3, 0.4, 0.49, 1.0])
def test_a_run_max_above_300_rpm_is_always_a_divergence(t_bad):
    """One start for the run max and the divergence rule (issue 19, item 7: an MRAS with a
    940 rpm run max at 0.4 s was "ok", the rule starting at 0.5 s)."""
    e = np.zeros_like(t)
    e[int(round(t_bad / T_S))] = 940.0
    m = M.speed_error_metrics(t, e, [("w", 1.5, 2.0)])
    assert m.run_max_abs == 940.0 and m.diverged_at == pytest.approx(t_bad)
    assert m.J == M.J_DIVERGED
    late = M.speed_error_metrics(t, e, [("w", 1.5, 2.0)], settle_s=1.2)  # a later start
    assert late.run_max_abs == 0.0
    assert late.diverged_at is None


@pytest.mark.parametrize("length, lost", [(0.45, False), (0.55, True)])
def test_loss_of_control_is_20_percent_of_rated_for_over_half_a_second(length, lost):
    rated = 150.0  # rad/s
    ref = np.full_like(t, 100.0)
    w = ref.copy()
    w[(t >= 1.0) & (t < 1.0 + length)] = 100.0 - 0.21 * rated
    w[(t >= 0.2) & (t < 0.9)] = 100.0 - 0.19 * rated  # long but inside the band
    at = M.loss_of_control_time(t, w, ref, rated)
    assert (at is not None) == lost
    if lost:
        assert at == pytest.approx(1.0)


def test_objective_J_is_mean_window_rms_plus_a_tenth_of_the_run_max():
    e = np.zeros_like(t)
    e[(t >= 1.0) & (t <= 1.2)] = 2.0  # RMS 2 in window a
    e[(t >= 1.5) & (t <= 1.7)] = -4.0  # RMS 4 in window b
    e[np.argmin(np.abs(t - 0.8))] = 30.0  # a transient outside the windows
    m = M.speed_error_metrics(t, e, [("a", 1.0, 1.2), ("b", 1.5, 1.7)])
    assert m.windows["a"].rms == pytest.approx(2.0) and m.windows["b"].mean == pytest.approx(-4.0)
    assert m.steady_rms == pytest.approx(3.0) and m.run_max_abs == 30.0 and not m.diverged
    assert m.J == pytest.approx(3.0 + 0.1 * 30.0)
    e[int(round(0.9 / T_S))] = 400.0
    d = M.speed_error_metrics(t, e, [("a", 1.0, 1.2)])
    assert d.diverged and d.diverged_at == pytest.approx(0.9) and d.J == M.J_DIVERGED == 1000.0
    assert math.isnan(M.speed_error_metrics(t, np.zeros_like(t), []).J)  # J needs windows

"""The plots' shared pieces: the min/max envelope keeps every peak, and the forked plotting
process draws its jobs, reports a failure, and ends at once when closed."""

from __future__ import annotations

import time

import numpy as np
import pytest

from imdrive_ros.analysis.plotting import PlotProcess, envelope


def test_envelope_keeps_every_extreme_in_time_order_and_few_points():
    rng = np.random.default_rng(3)
    t = np.arange(30001) * 1e-4
    y = np.sin(7 * t) + 0.01 * rng.standard_normal(t.size)
    y[12345], y[23456] = 5.0, -4.0  # one-sample spikes a stride would likely drop
    y[20000:20100] = np.nan
    te, ye = envelope(t, y)
    assert te.size <= 4100 and np.all(np.diff(te) >= 0)
    assert np.nanmax(ye) == 5.0 and np.nanmin(ye) == -4.0
    assert np.isnan(ye).any()  # a gap stays a gap
    # every bucket's extremes are samples of the signal at their own times
    k = np.searchsorted(t, te)
    ok = np.isfinite(ye)
    assert np.array_equal(y[k][ok], ye[ok])
    short = np.arange(10.0)
    assert envelope(short, short)[1] is short


def _write(path, text):
    path.write_text(text)


def _fail(path):
    raise ValueError(f"cannot draw {path.name}")


def test_plot_process_draws_reports_failures_and_closes_at_once(tmp_path):
    with PlotProcess() as plots:
        plots.submit(_write, tmp_path / "a.txt", "A")
        plots.submit(_write, tmp_path / "b.txt", "B")
        plots.wait()
    assert (tmp_path / "a.txt").read_text() == "A" and (tmp_path / "b.txt").read_text() == "B"
    plots = PlotProcess()
    plots.submit(_fail, tmp_path / "c.png")
    with pytest.raises(RuntimeError, match="plot: ValueError: cannot draw c.png"):
        plots.wait()
    t0 = time.monotonic()
    plots.close()  # the child sees the end of its pipe (its copy of our end is closed)
    assert time.monotonic() - t0 < 2.0

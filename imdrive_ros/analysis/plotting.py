"""What the plots of runs share: a min/max envelope that keeps every peak of a long signal
while drawing a few thousand points instead of every sample, and a forked process that
draws the PNGs while the command goes on.

A 3 s run at T_s = 100 µs has 30 001 samples per signal; drawing each costs matplotlib
about 1 s per figure (measured: `legend(loc="best")` alone 0.7 s on S1's five panels),
and a plain stride (`x[::k]`) can drop the one-sample spike a reader looks for. The
envelope splits the signal into equal buckets and draws each bucket's minimum and maximum
in time order, so a line plot of it covers exactly the pixels the full signal would.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from multiprocessing.connection import Connection
    from multiprocessing.process import BaseProcess

    from matplotlib.axes import Axes

    from ..core.metrics import ErrorStats
    from ..core.scenario import Window as WindowSpec

MAX_POINTS = 4000  # per signal: ~2 points per horizontal pixel of a 10-inch figure


def envelope(
    t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
) -> tuple[np.ndarray, np.ndarray]:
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


def annotate_windows(
    ax: Axes, windows: Iterable[WindowSpec], stats: Mapping[str, ErrorStats]
) -> None:
    """Shade each steady window of ``windows`` on ``ax`` and write its mean and RMS of the
    speed error (``stats[name]``: an ErrorStats) at the top."""
    for w in windows:
        st = stats[w.name]
        ax.axvspan(w.t0, w.t1, color="g", alpha=0.08)
        ax.annotate(
            f"mean {st.mean:+.2f}\nRMS {st.rms:.2f}",
            (0.5 * (w.t0 + w.t1), 1.0),
            xycoords=("data", "axes fraction"),
            ha="center",
            va="top",
            fontsize=7,
            bbox={"fc": "white", "alpha": 0.8, "lw": 0},
        )


class PlotProcess:
    """PNGs drawn in a forked process while the caller goes on (writes a bag, runs the
    next observers): the child imports matplotlib at once (~0.4-0.6 s here, in parallel
    with numba's import and the run), then calls each submitted ``fn(*args)`` (a
    module-level plotting function: the job is pickled) in order. Without ``fork``, or
    once the child has died, jobs are drawn in this process. :meth:`wait` returns when
    every job is done and raises the first failure. Measured (S1, load ~2): ``imdrive
    simulate`` 2.9 s with the plot after the bag, 2.45 s with this."""

    def __init__(self, preload: tuple[str, ...] = ()) -> None:
        """``preload``: modules the child imports after matplotlib, before the first job
        (those the jobs' functions and arguments need to unpickle)."""
        import multiprocessing as mp

        self.proc: BaseProcess | None = None
        self.conn: Connection | None = None
        self.pending = 0
        self.errors: list[OSError | str] = []  # failures kept by wait(raise_errors=False)
        if "fork" in mp.get_all_start_methods():
            ctx = mp.get_context("fork")
            self.conn, child = ctx.Pipe()
            self.proc = ctx.Process(
                target=_plot_child, args=(child, self.conn, preload), daemon=True
            )
            self.proc.start()
            child.close()

    def submit(self, fn: Callable[..., object], *args: object) -> None:
        if self.conn is not None:
            try:
                self.conn.send((fn, args))
                self.pending += 1
                return
            except (BrokenPipeError, OSError, EOFError):
                self.close()
        fn(*args)

    def wait(self, raise_errors: bool = True) -> None:
        """Until every job is done; then raise the first failure (an OSError as it was
        raised, a full disk say; else RuntimeError ``plot: <type>: <message>``), or with
        ``raise_errors=False`` keep it for the next :meth:`wait`."""
        errors = self.errors
        self.errors = []
        while self.pending and self.conn is not None:
            try:
                err = self.conn.recv()
            except (EOFError, OSError):
                err = "the plotting process died"
                self.close()
            self.pending -= 1
            if err is not None:
                errors.append(err)
        self.pending = 0
        if errors and not raise_errors:
            self.errors = errors
        elif errors:
            if isinstance(errors[0], OSError):
                raise errors[0]
            raise RuntimeError(f"plot: {errors[0]}")

    def close(self) -> None:
        """End the child (after :meth:`wait`, or to give up); safe to call twice."""
        if self.conn is not None:
            self.conn.close()
            self.conn = None
        if self.proc is not None:
            self.proc.join(timeout=5.0)
            if self.proc.is_alive():
                self.proc.kill()
                self.proc.join()
            self.proc = None

    def __enter__(self) -> PlotProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _plot_child(conn: Connection, parent_end: Connection, preload: Iterable[str] = ()) -> None:
    parent_end.close()  # the fork's copy: else closing the parent's end never ends recv()
    import importlib

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401 - imported while the parent works

    for name in preload:
        importlib.import_module(name)

    while True:
        try:
            fn, args = conn.recv()
        except (EOFError, OSError):  # the parent closed: no more jobs
            return
        try:
            fn(*args)
            err: OSError | str | None = None
        except OSError as exc:  # a full disk, a read-only folder: the parent's wait() raises it
            err = OSError(exc.errno, exc.strerror, exc.filename)
        except Exception as exc:  # noqa: BLE001 - reported by the parent's wait()
            err = f"{type(exc).__name__}: {exc}"
        try:
            conn.send(err)
        except OSError:  # the parent has gone (it stopped on its own error): end quietly
            return

"""The pole map and the root locus as PNG (matplotlib, Agg)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any  # matplotlib's figures and axes (no stubs in requirements.txt)

import numpy as np

from .grid import MARGIN, CaseResult
from .linear import zero_frequency_speed

CLIP = 6.0  # 1/s: colour range of the map
DPI = 80


def save_png(fig: Any, path: Path, dpi: int = DPI) -> Path:
    """``fig`` as a 256-colour palette PNG at ``path`` (a third of the RGBA file's size,
    measured on these maps: they are committed as evidence), then closed."""
    import io

    from PIL import Image  # matplotlib's own dependency

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    pyplot().close(fig)
    img = Image.open(buf).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    img.save(path, format="PNG", optimize=True)
    return path


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _sqrt_axis(ax: Any, lo: float) -> None:
    """A square-root speed axis: the low speeds, where f_e crosses 0, get room."""
    if lo >= 0.0:
        ax.set_yscale(
            "function", functions=(lambda x: np.sqrt(np.maximum(x, 0.0)), lambda y: y * y)
        )


def pole_map(
    results: Sequence[CaseResult],
    speeds: Sequence[float],
    loads: Sequence[float],
    title: str,
    path: Path,
) -> Path:
    """One panel per case: max Re lambda over (T_L, speed), the classes marked (unstable
    hatched inside the +MARGIN contour, marginal dotted between the +-MARGIN contours), the
    w_e = 0 line, points without a fixed point as x."""
    plt = pyplot()
    n = len(results)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axs = plt.subplots(
        rows, cols, figsize=(4.2 * cols + 1.3, 3.7 * rows + 0.7), squeeze=False,
        sharex=True, sharey=True, constrained_layout=True,
    )  # fmt: skip
    T = np.asarray(loads)
    S = np.asarray(speeds)
    im = None
    for ax, res in zip(axs.flat, results):
        M = res.max_re()
        Mf = np.where(np.isfinite(M), M, np.nan)
        im = ax.pcolormesh(
            T, S, np.clip(Mf, -CLIP, CLIP), cmap="RdBu_r", vmin=-CLIP, vmax=CLIP, shading="nearest"
        )
        if len(T) > 1 and len(S) > 1:
            Mc = np.where(np.isfinite(M), M, -CLIP)
            if np.nanmax(Mc) > MARGIN:
                ax.contourf(T, S, Mc, levels=[MARGIN, 1e9], colors="none", hatches=["///"])
                ax.contour(T, S, Mc, levels=[MARGIN], colors="k", linewidths=1.2)
            if np.nanmax(Mc) > -MARGIN:
                ax.contourf(T, S, Mc, levels=[-MARGIN, MARGIN], colors="none", hatches=[".."])
                ax.contour(T, S, Mc, levels=[-MARGIN], colors="k", linewidths=0.7, linestyles="--")
        bad = np.argwhere(~np.isfinite(M))
        if bad.size:
            ax.plot(T[bad[:, 1]], S[bad[:, 0]], "kx", ms=5)
        neg = T[T < 0]
        if neg.size:
            n0 = []
            for t in np.linspace(neg.min(), 0.0, 25):
                try:
                    n0.append(zero_frequency_speed(res.plant, float(t)))
                except ValueError:
                    n0.append(np.nan)
            ax.plot(np.linspace(neg.min(), 0.0, 25), n0, "g-", lw=1.2, label="f_e = 0")
        ax.axvline(0.0, color="0.4", lw=0.6)
        s = res.summary()["counts"]
        ax.set_title(
            f"{res.tag}: unstable {s['unstable']}, marginal {s['marginal']},\n"
            f"stable {s['stable']}"
            + (f", no fixed point {s['no fixed point']}" if s["no fixed point"] else ""),
            fontsize=9,
        )
        ax.set_ylim(S.min(), S.max())
        _sqrt_axis(ax, float(S.min()))
    for ax in axs.flat[n:]:
        ax.set_visible(False)
    for ax in axs[-1]:
        ax.set_xlabel("load torque T_L [N m]")
    for ax in axs[:, 0]:
        ax.set_ylabel("speed [rpm] (square-root axis)")
    axs.flat[0].legend(loc="upper left", fontsize=8)
    if im is not None:
        fig.colorbar(im, ax=axs, shrink=0.8, label=f"max Re λ [1/s] (clipped at ±{CLIP:g})")
    fig.suptitle(
        title + f"\nhatched: unstable (max Re λ > +{MARGIN:g} 1/s), dotted: marginal "
        f"(±{MARGIN:g}), x: no fixed point; T_L < 0 regenerates above the f_e = 0 line",
        fontsize=9,
    )
    return save_png(fig, path)


def locus_loads(loads: Sequence[float], worst_load: float | None) -> list[float]:
    """A few loads of the grid for the root locus: the largest, the one nearest 0, half
    the most negative, the most negative, and that of the worst point."""
    L = np.asarray(sorted(loads))
    want = [L.max(), 0.0, 0.5 * L.min(), L.min()]
    if worst_load is not None:
        want.append(worst_load)
    out: list[float] = []
    for w in want:
        v = float(L[np.argmin(np.abs(L - w))])
        if v not in out:
            out.append(v)
    return out


def root_locus(
    results: Sequence[CaseResult], loads_sel: Sequence[float], title: str, path: Path,
    re_min: float = -40.0, im_max: float = 60.0,
) -> Path:  # fmt: skip
    """Rows: cases; columns: loads; the slow poles (Re lambda > re_min) of every speed,
    coloured by speed."""
    plt = pyplot()
    rows, cols = len(results), len(loads_sel)
    fig, axs = plt.subplots(
        rows, cols, figsize=(3.3 * cols + 1.0, 2.8 * rows + 0.6), squeeze=False,
        sharex=True, sharey=True, constrained_layout=True,
    )  # fmt: skip
    import matplotlib.colors as mcolors

    speeds = [row[0].n_rpm for row in results[0].grid]
    lo, hi = min(speeds), max(speeds)
    norm = mcolors.PowerNorm(0.5, vmin=lo, vmax=hi) if lo >= 0 else mcolors.Normalize(lo, hi)
    sc = None
    for r, res in enumerate(results):
        for c, T in enumerate(loads_sel):
            ax = axs[r, c]
            j = min(range(len(res.grid[0])), key=lambda jj: abs(res.grid[0][jj].T_L - T))
            xs, ys, cs = [], [], []
            for row in res.grid:
                p = row[j]
                for z in p.lam:
                    if np.isfinite(z) and z.real > re_min and abs(z.imag) < 4 * im_max:
                        xs.append(z.real)
                        ys.append(z.imag)
                        cs.append(p.n_rpm)
            sc = ax.scatter(xs, ys, c=cs, cmap="viridis", s=5, norm=norm)
            ax.axvspan(-MARGIN, MARGIN, color="0.85", zorder=0)
            ax.axvline(0.0, color="r", lw=0.7)
            ax.set_xlim(re_min, 10.0)
            ax.set_ylim(-im_max, im_max)
            ax.grid(alpha=0.3)
            ax.set_title(f"{res.tag}, T_L = {res.grid[0][j].T_L:+.2f} N m", fontsize=8)
    for ax in axs[-1]:
        ax.set_xlabel("Re lambda [1/s]")
    for ax in axs[:, 0]:
        ax.set_ylabel("Im lambda [rad/s]\n(synchronous frame)")
    if sc is not None:
        fig.colorbar(sc, ax=axs, shrink=0.8, label="speed [rpm] (square-root scale)")
    fig.suptitle(
        title + f" (poles with Re lambda > {re_min:g} 1/s; grey: marginal band)", fontsize=10
    )
    return save_png(fig, path)

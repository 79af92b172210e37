"""``imdrive compare``: the observers of the core, run offline over recorded bags, scored.

    imdrive compare BAG [BAG ...] [--observers asmo,mras,luenberger,ekf,smo]
                    [--params FILE] [--windows LABEL:T0:T1,...] --out DIR [--accept-partial]

For each bag (:mod:`.inputs`: bag -> arrays, the bad-input and plausibility rules;
:mod:`.windows`: the steady windows) each observer runs exactly as the estimator node
would run it (:mod:`.run`), is scored (:mod:`.score`, the metrics of
:mod:`imdrive_ros.core.metrics`) and rendered (:mod:`.render`). A bag that cannot be read
or fails the plausibility rules is reported with its reason and the others are still
compared; with ``--accept-partial`` such a bag is scored instead, flagged: its problems
in every output, no status "ok".

Writes into DIR: ``metrics.json`` (per bag and observer: rmse_rpm, mean_rpm, mean_abs_rpm,
max_abs_rpm of e = w_m_hat - w_m over the run and per window; ``score``: the whole-run
max from 0.3 s, divergence and J; the R_r estimate error where R_r is estimated, samples
processed, compute time per sample, ``status``; per bag ``problems`` (flagged) and
``checks`` (what was verified before scoring); ``failed``: the bags not compared and why),
``metrics.md`` (the same as tables) and one PNG per bag (speed true and estimated, speed
error, rotor-flux magnitude with the true one where recorded, R_r_hat).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..core.registry import COMPARED
from ..files import replace_text
from ..progress import Progress
from .inputs import CompareError, load_inputs
from .jsonout import write_json
from .render import fmt_num, markdown, plot_bag, result_json
from .run import run_observer
from .score import BagFailure, CompareResult, bag_result, score

if TYPE_CHECKING:
    from .plotting import PlotProcess

OBSERVERS = COMPARED
PROGRESS_AFTER_S = 3.0  # bags longer than this (recorded time) get a progress bar


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "bag"


def check_observers(observers: Iterable[str]) -> None:
    """ValueError naming the unknown ones."""
    bad = [o for o in observers if o not in OBSERVERS]
    if bad:
        raise ValueError(f"--observers {','.join(bad)}: unknown; choose from {','.join(OBSERVERS)}")


def compare(
    bags: Iterable[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    observers: Sequence[str] = OBSERVERS,
    params_files: Sequence[str | os.PathLike[str]] = (),
    windows: Sequence[tuple[str, float, float]] | None = None,
    progress: bool | None = None,
    log: Callable[[str], None] | None = None,
    *,
    accept_partial: bool = False,
    plots: bool = True,
    plot_process: PlotProcess | None = None,
) -> CompareResult:
    """Run ``observers`` over each bag; write metrics.json, metrics.md and the PNGs into ``out``.

    A bag that cannot be read (:class:`CompareError`) is listed in ``failed`` with its
    reason and the others are still compared; nothing is written when no bag could be.
    ``progress``: True/False forces the progress bar on/off; None shows it on a terminal
    for bags longer than ``PROGRESS_AFTER_S``. ``accept_partial``: a damaged or
    implausible bag is scored instead of refused, its problems in every output and no
    status "ok" (:mod:`.inputs`). ``plots=False``: no PNG (the numbers only);
    ``plot_process``: a :class:`.plotting.PlotProcess` that draws them while the next bag
    runs (waited for before returning).
    """
    check_observers(observers)
    out = Path(out)
    res = CompareResult(list(observers), [str(p) for p in params_files])
    used = set()
    for bag in bags:
        if log:
            log(f"reading {bag}")
        try:
            inp = load_inputs(bag, params_files, windows, accept_partial=accept_partial)
        except CompareError as exc:
            res.failed.append(BagFailure(str(bag), str(exc)))
            if log:
                log(f"  not compared: {exc}")
            continue
        if log:
            for p in inp.problems:
                log(f"  FLAGGED: {p}")
        stem = _safe(inp.name)
        while stem in used:
            stem += "_"
        used.add(stem)
        long_bag = inp.duration > PROGRESS_AFTER_S
        runs, scores = {}, {}
        for name in observers:
            pb = None
            if progress or (progress is None and long_bag):
                pb = Progress(f"{inp.name}: {name:<10}", True if progress else None)
            runs[name] = run_observer(name, inp, pb)
            scores[name] = m = score(inp, name, runs[name])
            if log:
                what = "no ground truth"
                if m.ground_truth:
                    sp, e = m.scored
                    what = (
                        f"RMSE {fmt_num(sp.rms)} / mean {fmt_num(sp.mean)} rpm, steady "
                        f"RMS {fmt_num(e.steady_rms)} rpm, run max {fmt_num(e.run_max_abs)} "
                        f"rpm, J {fmt_num(e.J)}"
                    )
                log(
                    f"  {name:<10} {m.samples} samples, {m.us_per_sample:.2f} µs/sample, {what}"
                    + ("" if m.status == "ok" else f"  [{m.status}]")
                )
        png = f"{stem}.png" if plots else ""
        out.mkdir(parents=True, exist_ok=True)
        if plots and plot_process is not None:
            plot_process.submit(plot_bag, inp, runs, scores, out / png)
        elif plots:
            plot_bag(inp, runs, scores, out / png)
        res.bags.append(bag_result(inp, scores, png))
    if plot_process is not None:
        plot_process.wait()
    if res.bags:
        write_json(out / "metrics.json", result_json(res))
        replace_text(out / "metrics.md", markdown(res))
    return res

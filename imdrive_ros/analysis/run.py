"""The observer loop: one observer of the core over one bag's inputs, as the estimator
node would run it (per sample k: ``correct(i_k)``, then ``predict(v_k)``; no ROS)."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from ..core.observers import make_estimator
from .inputs import BagInputs

_CHUNK = 8192  # samples between progress calls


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


def observer_params(params, name: str):
    """``params`` with ``estimator.type = name`` (validated again)."""
    return dataclasses.replace(params, estimator=dataclasses.replace(params.estimator, type=name))


def run_observer(name: str, inp: BagInputs, progress=None) -> ObserverRun:
    """Run observer ``name`` over the bag's inputs.

    ``progress(k, n)`` is called between chunks of samples. A failure part-way (a
    diverged state) keeps the samples computed so far (the rest NaN) and names the error.
    """
    p = observer_params(inp.params, name)
    warm = make_estimator(p)  # load the compiled kernels outside the timed loop
    warm.correct(0j, math.nan)
    warm.predict(0j)
    obs = make_estimator(p)
    n = inp.n
    i_list = inp.i_ab.tolist()
    v_list = inp.v_ab.tolist()
    w = np.full(n, np.nan)
    psi = np.full(n, np.nan)
    rr = np.full(n, np.nan)
    gate = np.zeros(n, bool)
    correct, predict = obs.correct, obs.predict
    nan = math.nan
    error = None
    k = 0
    t0 = time.perf_counter()
    try:
        for a in range(0, n, _CHUNK):
            for k in range(a, min(a + _CHUNK, n)):
                e = correct(i_list[k], nan)
                predict(v_list[k])
                w[k] = e.w_m
                psi[k] = abs(e.psi_r_ab)
                rr[k] = e.R_r
                gate[k] = e.gate_open
            if progress is not None:
                progress(k + 1, n)
    except (ValueError, FloatingPointError, ZeroDivisionError, OverflowError) as exc:
        error = f"stopped at sample {k} (t = {inp.t[k]:.4f} s): {exc}"
        w[k:] = psi[k:] = rr[k:] = np.nan
    compute = time.perf_counter() - t0
    done = n if error is None else k
    if progress is not None and error is not None:
        progress(n, n)  # close the bar
    varies = bool(np.isfinite(rr).any() and np.nanmax(rr) != np.nanmin(rr))
    estimates_rr = varies or (name == "asmo" and p.asmo.lambda_eta > 0.0)
    return ObserverRun(w, psi, rr, gate, done, compute, error, estimates_rr)

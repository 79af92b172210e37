"""The observer loop: one observer of the core over one bag's inputs, as the estimator
node would run it (per sample k: ``correct(i_k)``, then ``predict(v_k)``; no ROS).

The loop is compiled (:func:`imdrive_ros.core.fused.observer_loop`: the estimator's own
block kernels on its state vectors, the same bits as its ``correct``/``predict``); a
sample the estimator refuses (a non-finite input or state) ends it there with the error
the estimator raises (:func:`imdrive_ros.core.fused.end_error`), as the per-sample Python
loop (``stepwise=True``) ends; only an error numba raises is left to that loop."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import cast

import numpy as np

from ..core.fused import CHECK, DONE, end_error, observer_loop
from ..core.observers import make_estimator
from ..core.observers.base import Estimator, ObserverBase
from ..core.params import Params
from ..core.registry import estimator_info
from .inputs import BagInputs
from .score import ObserverRun

_CHUNK = 8192  # samples between progress calls


def observer_params(params: Params, name: str) -> Params:
    """``params`` with ``estimator.type = name`` (validated again)."""
    return dataclasses.replace(params, estimator=dataclasses.replace(params.estimator, type=name))


def run_observer(
    name: str,
    inp: BagInputs,
    progress: Callable[[int, int], None] | None = None,
    stepwise: bool = False,
) -> ObserverRun:
    """Run observer ``name`` over the bag's inputs.

    ``progress(k, n)`` is called between chunks of samples. A failure part-way (a
    diverged state) keeps the samples computed so far (the rest NaN) and names the error.
    ``stepwise``: call ``correct``/``predict`` from Python per sample (the same results).
    """
    p = observer_params(inp.params, name)
    n = inp.n
    w = np.full(n, np.nan)
    psi = np.full(n, np.nan)
    rr = np.full(n, np.nan)
    gate = np.zeros(n, bool)
    if not stepwise:
        obs = make_estimator(p)
        i_re, i_im = np.ascontiguousarray(inp.i_ab.real), np.ascontiguousarray(inp.i_ab.imag)
        v_re, v_im = np.ascontiguousarray(inp.v_ab.real), np.ascontiguousarray(inp.v_ab.imag)
        vec = (obs.kind, *obs.vectors())
        io = (i_re, i_im, v_re, v_im, w, psi, rr, gate)
        observer_loop(0, 0, *vec, *io)  # load the compiled loop outside the timed part
        k, how, v1, v2, v3 = 0, DONE, 0.0, 0.0, 0.0
        t0 = time.perf_counter()
        try:
            for a in range(0, n, _CHUNK):
                k, how, v1, v2, v3 = observer_loop(a, min(a + _CHUNK, n), *vec, *io)
                if how != DONE:
                    break
                if progress is not None:
                    progress(k, n)
        except ArithmeticError:  # numba raises ZeroDivisionError like CPython
            how = CHECK
        compute = time.perf_counter() - t0
        if how == DONE:
            return _result(name, p, w, psi, rr, gate, n, compute, None, obs)
        exc = end_error(how, v1, v2, v3, cast(ObserverBase, obs)) if how != CHECK else None
        if exc is not None:  # the estimator's check at sample k, as the stepwise loop says it
            if progress is not None:
                progress(n, n)  # close the bar
            stop = f"stopped at sample {k} (t = {inp.t[k]:.4f} s): {exc}"
            return _result(name, p, w, psi, rr, gate, k, compute, stop, obs)
        w[:] = psi[:] = rr[:] = np.nan  # the per-sample loop says what numba raised (rare)
        gate[:] = False
    warm = make_estimator(p)  # load the compiled kernels outside the timed loop
    warm.correct(0j, math.nan)
    warm.predict(0j)
    obs = make_estimator(p)
    i_list = inp.i_ab.tolist()
    v_list = inp.v_ab.tolist()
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
    return _result(name, p, w, psi, rr, gate, done, compute, error, obs)


def _result(
    name: str,
    p: Params,
    w: np.ndarray,
    psi: np.ndarray,
    rr: np.ndarray,
    gate: np.ndarray,
    done: int,
    compute: float,
    error: str | None,
    obs: Estimator,
) -> ObserverRun:
    varies = bool(np.isfinite(rr).any() and np.nanmax(rr) != np.nanmin(rr))
    adapts = estimator_info(name).spec().estimates_R_r
    estimates_rr = varies or (adapts is not None and adapts(p))
    n_lost, t_lost = getattr(obs, "lost_events", (0, math.nan))  # the ASMO's (R10)
    return ObserverRun(w, psi, rr, gate, done, compute, error, estimates_rr, n_lost, t_lost)

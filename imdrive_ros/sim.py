"""Offline closed loop: plant, inverter, controller and estimator in one process.

It runs the lock-step contract (the order the ROS network follows) and records what
crosses the wire, stamped k·round(T_s·1e9) ns: the reference a network run must reproduce
bit for bit. By default the whole run is one compiled loop
(:func:`imdrive_ros.core.fused.run_drive`, about 20x faster); ``stepwise=True`` calls
:func:`imdrive_ros.core.lockstep.lockstep_sample` once per sample (the blocks the nodes
call), for debugging. Both run the same kernels on the same state, so they give the same
bits (tests/test_fused.py), and record the one row (:data:`imdrive_ros.core.lockstep.SIG`). A block input that is not finite ends
either run at its sample with the block's error (the fused loop checks what the blocks
check). What the fused loop cannot run (a drive with replaced or patched blocks:
:func:`imdrive_ros.core.fused.unsupported`) runs step by step, with a one-line notice on
stderr (none when that stops at once: the error says it all).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping

import numpy as np

from .core.fused import DriveRun, Fallback, run_drive
from .core.inverter import CurrentSensor
from .core.lockstep import COLUMNS, Drive, lockstep_sample, stepwise_row
from .core.machine import PLANT_TRUTH, TRUTH_SIGNALS
from .core.params import Params
from .core.scenario import Scenario
from .results import SimResult


def simulate(
    params: Params,
    scenario: Scenario,
    sensored: bool = True,
    progress: Callable[[int, int], None] | None = None,
    drive: Drive | None = None,
    stepwise: bool = False,
    blocks: Mapping[str, Params] | None = None,
) -> SimResult:
    """Run ``scenario``. ``progress(k, n)`` is called every 1000 samples (stepwise) or
    between chunks of the fused loop. ``drive``: run this drive (it may have run before;
    it continues from its state), else a new one. ``stepwise``: one
    :func:`lockstep_sample` call per sample instead of the fused loop (same results).
    ``blocks``: each block's own parameters by its node's name where a params file gives a
    node a section of its own (:func:`~imdrive_ros.core.params.load_node_params`; then
    ``params`` is their :func:`~imdrive_ros.core.params.run_params`), as the network does.

    A run that fails part-way (non-finite signal, diverged plant, an inverter over-current
    trip) keeps the samples computed so far (for a trip, up to the sample that tripped);
    the error text is in ``result.error``.
    """
    T_s = params.drive.T_s
    t_ns = scenario.sample_times_ns(T_s)
    w_ref = scenario.speed_reference_samples(T_s)
    T_L = scenario.load_torque_samples(T_s)
    if drive is None:
        sensor = CurrentSensor.from_spec(scenario.sensor)
        drive = Drive(params, sensored, sensor, plant=scenario.plant, blocks=blocks)
    events = scenario.plant_changes(T_s, (blocks or {}).get("plant", params).motor)
    if not stepwise:
        try:
            run = run_drive(drive, w_ref, T_L, events, progress)
        except Fallback as exc:
            start = 0 if exc.done is None else len(exc.done.data)
            notice = f"imdrive: running step by step from sample {start}: {exc}"
            return _stepwise(
                params, scenario, sensored, progress, drive, w_ref, T_L, events, exc.done, notice
            )
        else:
            if progress is not None:
                progress(len(run.data), len(t_ns))
            error = None
            if run.stop is not None:
                k, message = run.stop
                error = f"sample {k} (t = {k * T_s:.4f} s): {message}"
            n = len(run.data)
            signals = {name: run.data[:, j] for j, name in enumerate(COLUMNS)}
            signals |= _truth(drive, run.truth)
            return SimResult(
                params, scenario, sensored, t_ns[:n], signals, run.health, run.wall_s, error
            )
    return _stepwise(params, scenario, sensored, progress, drive, w_ref, T_L, events)


def _stepwise(
    params: Params,
    scenario: Scenario,
    sensored: bool,
    progress: Callable[[int, int], None] | None,
    drive: Drive,
    w_ref: np.ndarray,
    T_L: np.ndarray,
    events: dict[int, list[tuple[str, float]]],
    done: DriveRun | None = None,
    notice: str | None = None,
) -> SimResult:
    """:func:`simulate`, one :func:`lockstep_sample` per sample (after the samples
    ``done`` of the fused loop, when it stopped before the end). ``notice`` (the fallback's
    one line) goes to stderr once a sample has run step by step: a run that stops at its
    first step-by-step sample only has its error (``result.error``)."""
    T_s = params.drive.T_s
    n = scenario.n_samples(T_s)
    t_ns = scenario.sample_times_ns(T_s)
    w_ref = w_ref.tolist()
    T_L = T_L.tolist()
    machine = drive.plant.machine
    inverter = drive.inverter
    ctl = drive.controller.dsfoc
    start = 0 if done is None else len(done.data)
    rows = []
    truth = []
    health: list[tuple[int, bool, str]] = [] if done is None else list(done.health)
    last_health = None
    error = None
    t0 = time.perf_counter()
    for k in range(start, n):
        try:
            if k in events:  # one sample's plant events together (machine.changed)
                machine.apply_changes(events[k])
            io = lockstep_sample(drive, w_ref[k], T_L[k])
        except (ValueError, FloatingPointError) as exc:
            error = f"sample {k} (t = {k * T_s:.4f} s): {exc}"
            break
        rows.append(stepwise_row(io, ctl.telemetry))
        if io.plant.truth is not None:
            truth.append(io.plant.truth)
        if notice is not None:
            print(notice, file=sys.stderr)
            notice = None
        if inverter.tripped:  # a drive fault: the run ends here, samples kept
            error = f"sample {k} (t = {k * T_s:.4f} s): {inverter.trip_message}"
            break
        e = io.estimate
        if e.health is not last_health:  # reasons are new objects only when they change
            if not health or health[-1][1:] != (e.gate_open, e.health):
                health.append((k, e.gate_open, e.health))
            last_health = e.health
        if progress is not None and not k % 1000:
            progress(k, n)
    wall = time.perf_counter() - t0
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(COLUMNS))
    tr = np.array(truth, dtype=np.float64).reshape(len(truth), len(PLANT_TRUTH)) if truth else None
    if done is not None:
        data = np.concatenate([done.data, data])
        wall += done.wall_s
        if done.truth is not None:
            tr = done.truth if tr is None else np.concatenate([done.truth, tr])
    if progress is not None:
        progress(len(data), n)
    signals = {name: data[:, j] for j, name in enumerate(COLUMNS)}
    signals |= _truth(drive, tr)
    return SimResult(params, scenario, sensored, t_ns[: len(data)], signals, health, wall, error)


def _truth(drive: Drive, tr: np.ndarray | None) -> dict[str, np.ndarray]:
    """The recorded signals of the plant options' truth (none with every option off). The
    switched voltages (carrier PWM) are recorded for the period that starts at each sample,
    as the voltage command is (row k + 1 of ``tr``, which the plant holds after that
    period): NaN at the last sample, whose period the run does not integrate."""
    if tr is None:
        return {}
    switched = TRUTH_SIGNALS["pwm"]
    return {
        name: np.append(tr[1:, j], np.nan) if name in switched else tr[:, j]
        for name, j in drive.plant.machine.truth_signals().items()
    }


def rpm(w: np.ndarray | float) -> np.ndarray:
    """rad/s (mechanical) -> rpm."""
    return np.asarray(w) * (30.0 / math.pi)

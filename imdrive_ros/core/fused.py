"""The fused loops: N samples of the lock-step contract, or of an observer over recorded
inputs, inside one compiled kernel.

:func:`drive_loop` runs the order of :func:`.lockstep.lockstep_sample`, the one table
:data:`.lockstep.SAMPLE_ORDER` (plant output and sensor, estimator correct, controller,
inverter, estimator predict, plant advance, in its row for ``controller.delay``; both
delays, ``estimator.voltage_source`` command/applied,
``controller.flux_source`` estimator/internal) with the scenario's plant events, and
records per sample the row of :data:`.lockstep.SIG` (:func:`.lockstep.sample_row`, as
the stepwise path records it) and the estimator's health (gate, reason
code and values). It calls the very block kernels the stepwise classes call (machine,
sensor, estimator blocks through :mod:`.observers.blocks`, controller, inverter), on the
same state vectors, so the two paths give the same bits by construction (and
tests/test_fused.py checks it). Sensor noise comes from the sensor's own seeded blocks
(:meth:`.inverter.CurrentSensor.noise_rows`).

:func:`run_drive` runs a :class:`.lockstep.Drive` that way (its blocks' state vectors are
the kernel's: a drive can be run again, or continue from where it stopped). The
over-current trip, a diverged plant, a refused plant event (the samples before it run,
then its error, the text the stepwise plant gives) and a block's check end the run like
the stepwise run ends: a non-finite block input (the loop checks what each stepwise block
checks, in its order, and returns the check's code and values; the message is the
block's, :data:`.errors.INPUT` formatted by :func:`.errors.nonfinite_message`, which
:func:`.errors.check_finite` uses too), the EKF's non-finite state and an overflow
CPython would raise (a correct block's status, :meth:`.observers.base.ObserverBase.
raise_status`; the plant's, :func:`.machine.advance_error`: an OverflowError is raised, as
the stepwise run raises it), with the sample's partial work done as the stepwise blocks do
it before they raise.

:class:`Fallback` (the drive restored, the run handed to the stepwise path) is left for
what a compiled kernel cannot do: a drive whose blocks were replaced by another class or
whose methods were patched (:func:`unsupported`), since the kernel calls the blocks'
compiled kernels, never a Python method someone put in their place; an error numba
raises inside the loop (an ArithmeticError such as ZeroDivisionError: numba's exception
carries no state to resume from, and which CPython error the stepwise path raises there
is CPython's to say); and a correct block's status that its observer raises nothing for
(none does today: only the EKF returns NONFINITE).

:func:`observer_loop` is ``imdrive compare``'s loop: correct(i_k), then predict(v_k); it
ends on the estimator's checks as the drive loop does (:func:`end_error` names the error).
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, cast

import numpy as np

from ._kernels import clarke, inv_clarke, jit
from .dsfoc import DSFOC, controller_step
from .errors import INPUT, INPUT_CODE, InputCodes, SignalError, nonfinite_message
from .inverter import (
    INVERTER_STATE,
    SENSOR_CONST,
    CurrentSensor,
    Inverter,
    inverter_step,
    sensor_measure,
)
from .lockstep import (
    COLUMNS,
    SAMPLE_ORDER,
    STEP,
    ControllerBlock,
    Drive,
    EstimatorBlock,
    InverterBlock,
    PlantBlock,
    sample_row,
)
from .machine import (
    ABS_OVERFLOW,
    MACHINE_CONST,
    MACHINE_STATE,
    PLANT_OPTIONS,
    PLANT_TRUTH,
    InductionMachine,
    advance_error,
    diverged_message,
    machine_advance,
    plant_advance,
    plant_constants,
    plant_motors,
    plant_torque,
    plant_truth,
    switched_advance,
)
from .observers.base import ESTIMATE_OUT, FAULT, ObserverBase, health_text
from .observers.blocks import K_CURRENT_MODEL, estimator_correct, estimator_predict
from .observers.current_model import CurrentModelObserver, cm_correct_block, cm_predict_block
from .registry import ESTIMATORS, EstimatorInfo


# per-sample health: gate open, reason code and its values (observers/base.py)
class LoopHealth(NamedTuple):
    gate: int = 0
    code: int = 1
    a: int = 2
    b: int = 3


HEALTH = LoopHealth()


# the loop's options and counters: sensored, delay, applied, internal, the estimator's
# kind, the plant step (h, substeps), the next plant event, T_s, and |i_s| of a trip in
# the last sample (-1: none; for a run that ends there on another error: run_drive)
class LoopFlags(NamedTuple):
    sensored: int = 0
    delay: int = 1
    applied: int = 2
    internal: int = 3
    kind: int = 4
    h: int = 5
    nsub: int = 6
    ev_next: int = 7
    T_s: int = 8
    trip: int = 9


LOOP_FLAGS = LoopFlags()


# in flight between samples (lockstep.Drive): the command and the applied voltage, abc
class InFlight(NamedTuple):
    ref_a: int = 0
    ref_b: int = 1
    ref_c: int = 2
    a: int = 3
    b: int = 4
    c: int = 5


IN_FLIGHT = InFlight()


# how a loop ended: DONE; TRIPPED; DIVERGED (the plant); CHECK (an error numba raised:
# the run is handed to the stepwise path); STATUS (the estimator's correct block returned
# the status v1: :meth:`.observers.base.ObserverBase.raise_status`); OVERFLOW (the plant's
# advance overflowed: :func:`.machine.advance_error`); FAILED + c: the block input check c
# (:data:`.errors.INPUT_CODE`) failed on the values v1.. (:data:`INPUT_SIZE` of them)
DONE, TRIPPED, DIVERGED, CHECK, STATUS, OVERFLOW, FAILED = 0, 1, 2, 3, 4, 5, 8
# how many values each input check of the blocks passes to check_finite (INPUT_CODE order)
INPUT_SIZE = InputCodes(2, 1, 2, 2, 1, 1, 2, 3, 3, 2, 3, 1)
E = INPUT_CODE  # the kernel's codes of the checks
S_OUTPUT, S_CORRECT, S_PREDICT, S_CONTROL, S_INVERT = STEP[:5]  # the steps' codes


def _finite2(a, b):
    return math.isfinite(a) and math.isfinite(b)


def _finite3(a, b, c):
    return math.isfinite(a) and math.isfinite(b) and math.isfinite(c)


finite2 = jit(_finite2)
finite3 = jit(_finite3)


def _predict(kind, st, c, g, gc, cm, applied, vr_a, vr_b, vr_c, v_a, v_b, v_c):
    """Step 3 of the contract: the estimator predicts over [t_k, t_{k+1}) with the voltage
    stamped t_k, the applied one or the command (``estimator.voltage_source``). Returns
    whether it ran (not when that voltage is not finite: the caller stops the loop there,
    with the voltage's Clarke vector, also returned)."""
    if applied:
        u_re, u_im = clarke(v_a, v_b, v_c)
    else:
        u_re, u_im = clarke(vr_a, vr_b, vr_c)
    if not cm and not finite2(u_re, u_im):
        return False, u_re, u_im
    estimator_predict(kind, st, c, g, gc, u_re, u_im)
    return True, u_re, u_im


predict = jit(_predict)


def drive_loop_py(
    k0, k1, w_ref, T_L, noise, ev_k, ev_pc, f, vf, x, pc, po, sc,
    est_st, est_c, est_g, est_gc, est_o, dst, dc, tele,
    cm_st, cm_c, cm_g, cm_gc, cm_o, ist, ic, out, hl, tr,
):  # fmt: skip
    """Samples k0..k1-1 of the lock-step contract (module docstring); mutates every state.

    Returns (samples done, how it ended, v1, v2, v3): DONE; TRIPPED (the sample that
    tripped is recorded; v1 = |i_s| when the trip happened in this call, else -1);
    DIVERGED (the plant, at the returned sample, not recorded; v1..v3 = |i_s|, |psi_r|,
    w_m); at the returned sample, not recorded, its work up to there done as the stepwise
    blocks do it before they raise: FAILED + c (a block input check failed: c, the values
    v1..), STATUS (the estimator's correct block returned the status v1), OVERFLOW (the
    plant's advance).
    """
    sensored = f[LOOP_FLAGS.sensored] != 0.0
    delay = f[LOOP_FLAGS.delay] != 0.0
    order = 1 if delay else 0  # SAMPLE_ORDER's row
    applied = f[LOOP_FLAGS.applied] != 0.0
    internal = f[LOOP_FLAGS.internal] != 0.0
    kind = f[LOOP_FLAGS.kind]
    cm = kind == K_CURRENT_MODEL
    h = f[LOOP_FLAGS.h]
    nsub = int(f[LOOP_FLAGS.nsub])
    noisy = sc[SENSOR_CONST.noise] != 0.0
    n_ev = ev_k.shape[0]
    real = po[PLANT_OPTIONS.sat] != 0.0 or po[PLANT_OPTIONS.thermal] != 0.0
    truth = tr.shape[0] > 0
    carrier = po[PLANT_OPTIONS.pwm] != 0.0
    T_s = f[LOOP_FLAGS.T_s]
    trip = -1.0
    for k in range(k0, k1):
        vr_a = vr_b = vr_c = v_a = v_b = v_c = 0.0
        # plant events take effect at the start of sample k, before its output
        j = int(f[LOOP_FLAGS.ev_next])
        while j < n_ev and ev_k[j] == k:
            for m in range(pc.shape[0]):
                pc[m] = ev_pc[j, m]
            j += 1
        f[LOOP_FLAGS.ev_next] = j
        if delay:  # the voltages stamped t_k, in flight from the last sample
            vr_a = vf[IN_FLIGHT.ref_a]
            vr_b = vf[IN_FLIGHT.ref_b]
            vr_c = vf[IN_FLIGHT.ref_c]
            v_a = vf[IN_FLIGHT.a]
            v_b = vf[IN_FLIGHT.b]
            v_c = vf[IN_FLIGHT.c]
        y = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        ia = ib = ic_ = ci_re = ci_im = w_fb = ca = cb = cc = 0.0
        wr = w_ref[k]
        tl = T_L[k]
        for step in SAMPLE_ORDER[order]:  # lockstep_sample's steps, in its order
            if step == S_OUTPUT:  # the plant's output and its sensor
                i_re = x[MACHINE_STATE.i_re]
                i_im = x[MACHINE_STATE.i_im]
                p_re = x[MACHINE_STATE.psi_re]
                p_im = x[MACHINE_STATE.psi_im]
                w_m = x[MACHINE_STATE.w_m]
                ta, tb, tc = inv_clarke(i_re, i_im)
                na = nb = nc = 0.0
                if noisy:
                    na = noise[k, 0]
                    nb = noise[k, 1]
                    nc = noise[k, 2]
                ia, ib, ic_ = sensor_measure(sc, ta, tb, tc, na, nb, nc)
                if real:  # the plant options (machine.plant_options)
                    T_e = plant_torque(x, pc, po)
                else:
                    T_e = pc[MACHINE_CONST.kT] * (p_re * i_im - p_im * i_re)
                if truth:  # an option with truth signals on (machine.has_truth): a row a sample
                    plant_truth(x, pc, po, tr, k)
                y = (ia, ib, ic_, x[MACHINE_STATE.theta_m], w_m, T_e, p_re, p_im)  # the row's
            elif step == S_CORRECT:  # the estimator's correct(i_k)
                ci_re, ci_im = clarke(ia, ib, ic_)
                w_meas = y[4] if sensored else math.nan
                if not finite2(ci_re, ci_im):
                    return k, FAILED + E.est_i, ci_re, ci_im, 0.0
                if cm and not math.isfinite(w_meas):
                    return k, FAILED + E.est_w, w_meas, 0.0, 0.0
                status = estimator_correct(
                    kind, est_st, est_c, est_g, est_gc, ci_re, ci_im, w_meas, est_o
                )
                if status:
                    return k, STATUS, float(status), 0.0, 0.0
                w_fb = y[4] if sensored else est_o[ESTIMATE_OUT.w_m]
            elif step == S_PREDICT:  # over [t_k, t_{k+1}) with the voltage stamped t_k
                ran, u_re, u_im = predict(
                    kind, est_st, est_c, est_g, est_gc, cm, applied, vr_a, vr_b, vr_c, v_a, v_b, v_c
                )
                if not ran:
                    return k, FAILED + E.est_v, u_re, u_im, 0.0
            elif step == S_CONTROL:  # the controller (its own current model: internal)
                q_re = est_o[ESTIMATE_OUT.psi_re]
                q_im = est_o[ESTIMATE_OUT.psi_im]
                if internal:  # the flux model's checks (ci passed the estimator's)
                    if not math.isfinite(w_fb):
                        return k, FAILED + E.est_w, w_fb, 0.0, 0.0
                    cm_correct_block(cm_st, cm_c, cm_g, cm_gc, ci_re, ci_im, w_fb, cm_o)
                    q_re = cm_o[ESTIMATE_OUT.psi_re]
                    q_im = cm_o[ESTIMATE_OUT.psi_im]
                    cm_predict_block(cm_st, cm_c, cm_g, cm_gc, 0.0, 0.0)
                if not finite2(ci_re, ci_im):  # (passed the estimator's: kept for the order)
                    return k, FAILED + E.ctl_i, ci_re, ci_im, 0.0
                if not math.isfinite(w_fb):
                    return k, FAILED + E.ctl_w, w_fb, 0.0, 0.0
                if not math.isfinite(wr):
                    return k, FAILED + E.ctl_w_ref, wr, 0.0, 0.0
                if not finite2(q_re, q_im):
                    return k, FAILED + E.ctl_psi, q_re, q_im, 0.0
                ca, cb, cc = controller_step(dst, dc, tele, ia, ib, ic_, wr, w_fb, q_re, q_im)
                if delay:  # the command stamped t_{k+1}, held as the stepwise drive holds it
                    vf[IN_FLIGHT.ref_a] = ca
                    vf[IN_FLIGHT.ref_b] = cb
                    vf[IN_FLIGHT.ref_c] = cc
                else:
                    vr_a, vr_b, vr_c = ca, cb, cc
            elif step == S_INVERT:  # the inverter (the dead-time sign from the measured i)
                if not finite3(ca, cb, cc):
                    return k, FAILED + E.inv_v, ca, cb, cc
                if not finite3(ia, ib, ic_):
                    return k, FAILED + E.inv_i, ia, ib, ic_
                sa, sb, s_c, i_trip = inverter_step(ist, ic, ca, cb, cc, ia, ib, ic_)
                if i_trip >= 0.0:
                    trip = i_trip
                    f[LOOP_FLAGS.trip] = i_trip
                if delay:
                    vf[IN_FLIGHT.a] = sa
                    vf[IN_FLIGHT.b] = sb
                    vf[IN_FLIGHT.c] = s_c
                else:
                    v_a, v_b, v_c = sa, sb, s_c
            else:  # the plant: [t_k, t_{k+1}) with v_k and T_L,k
                u_re, u_im = clarke(v_a, v_b, v_c)
                if carrier and not finite3(v_a, v_b, v_c):
                    return k, FAILED + E.plant_v_abc, v_a, v_b, v_c
                if not carrier and not finite2(u_re, u_im):
                    return k, FAILED + E.plant_v_ab, u_re, u_im, 0.0
                if not math.isfinite(tl):
                    return k, FAILED + E.plant_T_L, tl, 0.0, 0.0
                if carrier:
                    status, a_i, a_p, w_new = switched_advance(
                        x, pc, po, v_a, v_b, v_c, tl, T_s, nsub
                    )
                elif real:
                    status, a_i, a_p, w_new = plant_advance(x, pc, po, u_re, u_im, tl, h, nsub)
                else:
                    status, a_i, a_p, w_new = machine_advance(x, pc, u_re, u_im, tl, h, nsub)
                if status == ABS_OVERFLOW:
                    return k, OVERFLOW, a_i, a_p, w_new
                if status:
                    return k, DIVERGED, a_i, a_p, w_new
        # the recorded row (lockstep.SIG)
        sample_row(out[k], y, wr, tl, (vr_a, vr_b, vr_c), (v_a, v_b, v_c), est_o, tele)
        hl[k, HEALTH.gate] = est_o[ESTIMATE_OUT.gate_open]
        hl[k, HEALTH.code] = est_o[ESTIMATE_OUT.health]
        hl[k, HEALTH.a] = est_o[ESTIMATE_OUT.health_a]
        hl[k, HEALTH.b] = est_o[ESTIMATE_OUT.health_b]
        if ist[INVERTER_STATE.tripped] != 0.0:  # a drive fault: the run ends with this sample
            return k + 1, TRIPPED, trip, 0.0, 0.0
    return k1, DONE, 0.0, 0.0, 0.0


drive_loop = jit(drive_loop_py)


def observer_loop_py(k0, k1, kind, st, c, g, gc, o, i_re, i_im, v_re, v_im, w, psi, rr, gate):
    """``imdrive compare``'s loop over recorded inputs, samples k0..k1-1: correct(i_k)
    without a measured speed, then predict(v_k); per sample w_m_hat, |psi_r_hat| (abs:
    libm hypot, as CPython's), R_r_hat and the gate. Returns (samples done, how it ended,
    v1, v2, v3) as :func:`drive_loop` does: DONE; at the returned sample, not recorded,
    its work up to there done as the stepwise estimator does it before it raises: FAILED
    + c (the estimator's input check c failed on the values v1..; the current model's
    measured speed is NaN here), STATUS (the correct block returned the status v1)."""
    for k in range(k0, k1):
        if not finite2(i_re[k], i_im[k]):
            return k, FAILED + E.est_i, i_re[k], i_im[k], 0.0
        if kind == K_CURRENT_MODEL:
            return k, FAILED + E.est_w, math.nan, 0.0, 0.0
        status = estimator_correct(kind, st, c, g, gc, i_re[k], i_im[k], math.nan, o)
        if status:
            return k, STATUS, float(status), 0.0, 0.0
        if not finite2(v_re[k], v_im[k]):
            return k, FAILED + E.est_v, v_re[k], v_im[k], 0.0
        estimator_predict(kind, st, c, g, gc, v_re[k], v_im[k])
        w[k] = o[ESTIMATE_OUT.w_m]
        psi[k] = abs(complex(o[ESTIMATE_OUT.psi_re], o[ESTIMATE_OUT.psi_im]))
        rr[k] = o[ESTIMATE_OUT.R_r]
        gate[k] = o[ESTIMATE_OUT.gate_open] != 0.0
    return k1, DONE, 0.0, 0.0, 0.0


observer_loop = jit(observer_loop_py)


# ---------------------------------------------------------------- running a Drive


class Fallback(Exception):
    """The fused loop cannot give this run's result from sample ``len(done.data)`` on
    (``done``: the samples before, run fused, or None: from the start): a replaced or
    patched block, an error numba raised (module docstring); the message says why (one
    line). The drive is in the state after ``done``: run the rest step by step."""

    def __init__(self, message: str, done: DriveRun | None = None):
        super().__init__(message)
        self.done = done


@dataclass
class DriveRun:
    """What :func:`run_drive` gives: the recorded rows, the health on change, how it
    stopped (None, or (sample, message) of the trip or the diverged plant)."""

    data: np.ndarray  # (samples, len(COLUMNS))
    health: list[tuple[int, bool, str]]
    stop: tuple[int, str] | None
    wall_s: float  # the loop's wall time
    truth: np.ndarray | None = None  # the plant's truth per sample (layout PLANT_TRUTH), options on


_KERNELS = (  # (object attribute, the kernel the fused loop calls in its place)
    ("_step", inverter_step, Inverter),
    ("_measure", sensor_measure, CurrentSensor),
    ("_step_abc", controller_step, DSFOC),
)
_METHODS = {  # methods the loop does the work of: replaced on an instance, it cannot
    PlantBlock: ("output", "advance"),
    InverterBlock: ("step",),
    EstimatorBlock: ("correct", "predict"),
    ControllerBlock: ("step",),
    InductionMachine: ("step",),
    CurrentSensor: ("measure",),
    Inverter: ("step",),
    DSFOC: ("step_abc",),
}


def unsupported(drive: Drive) -> str | None:
    """Why :func:`run_drive` cannot run ``drive`` (a block replaced by another class or
    a patched method), or None."""
    est = drive.estimator.estimator
    internal = drive.controller.internal if type(drive.controller) is ControllerBlock else None
    parts = {
        "drive": (drive, Drive),
        "plant": (drive.plant, PlantBlock),
        "plant machine": (drive.plant.machine, InductionMachine),
        "plant sensor": (drive.plant.sensor, CurrentSensor),
        "inverter": (drive.inverter, InverterBlock),
        "inverter core": (drive.inverter.inverter, Inverter),
        "estimator": (drive.estimator, EstimatorBlock),
        "controller": (drive.controller, ControllerBlock),
        "controller DSFOC": (getattr(drive.controller, "dsfoc", None), DSFOC),
    }
    if internal is not None:
        parts["controller flux model"] = (internal, CurrentModelObserver)
    for what, (obj, cls) in parts.items():
        if type(obj) is not cls:
            return f"the {what} is a {type(obj).__name__}, not a {cls.__name__}"
        for m in _METHODS.get(cls, ()):
            if m in vars(obj):
                return f"the {what}'s {m} is replaced"
        for attr, kernel, owner in _KERNELS:
            if owner is cls and getattr(obj, attr) is not kernel:
                return f"the {what} runs another kernel"
    info = ESTIMATORS.get(getattr(est, "name", ""))
    if info is None or type(est) is not _estimator_class(info):
        return f"the estimator is a {type(est).__name__}, not one of the registry's"
    for obs in (est, internal):
        if obs is not None and any(m in vars(obs) for m in ("correct", "predict")):
            return "an estimator's correct or predict is replaced"
    return None


def _estimator_class(info: EstimatorInfo) -> type:
    return getattr(importlib.import_module(f".observers.{info.module}", __package__), info.cls)


def _plant_events(
    machine: InductionMachine, events: dict[int, list[tuple[str, float]]]
) -> tuple[np.ndarray, np.ndarray, list, tuple[int, str] | None]:
    """The plant's constant vector after the events of each sample that has some (as
    ``machine.apply_changes`` would leave it: :func:`.machine.plant_motors`), the
    MotorParams after each, and (sample, error) of the first sample refused (the events up
    to the sample before it), or None."""
    ks, pars, refused = plant_motors(machine.par, events)
    pc = np.array([plant_constants(par) for par in pars]).reshape(len(pars), len(MACHINE_CONST))
    return np.array(ks, dtype=np.int64), pc, pars, refused


def run_drive(
    drive: Drive,
    w_ref: np.ndarray,
    T_L: np.ndarray,
    events: dict[int, list[tuple[str, float]]],
    progress: Callable[[int, int], None] | None = None,
    chunk: int = 16384,
) -> DriveRun:
    """Run ``drive`` over the samples of ``w_ref``/``T_L`` with the plant ``events``
    (``Scenario.plant_changes``) in the fused loop, as ``len(w_ref)`` calls of
    :func:`.lockstep.lockstep_sample` would (each sample's events applied first). The
    drive's blocks end in the state the stepwise run leaves. ``progress(k, n)`` is called
    between chunks (not at the end). A refused plant event or a block's check (a
    non-finite input, the EKF's state) ends the run at its sample (``stop``: the error
    text the stepwise block raises); an overflow the stepwise run raises (OverflowError)
    is raised. Raises :class:`Fallback` for what the loop cannot do (module docstring):
    with the drive unchanged (replaced blocks, an error numba raised), or after the
    samples before the one it cannot run (a correct block's status its observer raises
    nothing for), run fused again up to there.
    """
    why = unsupported(drive)
    if why is not None:
        raise Fallback(why)
    n = len(w_ref)
    machine, sensor = drive.plant.machine, drive.plant.sensor
    inv = drive.inverter.inverter
    est = cast(ObserverBase, drive.estimator.estimator)  # unsupported() checked it
    ctl = drive.controller.dsfoc
    cm = drive.controller.internal or CurrentModelObserver(drive.params)  # unused if None
    ev_k, ev_pc, ev_par, refused = _plant_events(machine, events)
    if refused is not None:
        k, exc = refused
        done = _prefix(drive, w_ref, T_L, events, k)
        if done is None:  # refused at the first sample: nothing ran
            return DriveRun(np.empty((0, len(COLUMNS))), [], (k, exc), 0.0, None)
        if done.stop is not None:
            return done  # the run ended (trip, diverged) before the refused event
        return DriveRun(done.data, done.health, (k, exc), done.wall_s, done.truth)
    ev, cv = est.vectors(), cm.vectors()
    mv, dv = machine.vectors(), ctl.vectors()
    arrays = [mv.x, ev.st, ev.g, ev.o, dv.st, dv.tele, inv.state]
    arrays += [cv.st, cv.g, cv.o]
    saved = [a.copy() for a in arrays]
    noise_at = sensor.snapshot()
    noise = sensor.noise_rows(n)
    f = _loop_flags(drive, est.kind)
    vf = np.array([*drive.v_ref_next, *drive.v_next], dtype=np.float64)
    pc = mv.pc.copy()
    out = np.empty((n, len(COLUMNS)))
    hl = np.empty((n, len(HEALTH)))
    tr = np.empty((n if machine.has_truth else 0, len(PLANT_TRUTH)))
    args = (
        w_ref, T_L, noise, ev_k, ev_pc, f, vf, mv.x, pc, mv.po, sensor.constants,
        *ev, *dv, *cv, inv.state, inv.constants, out, hl, tr,
    )  # fmt: skip
    (k, how, v1, v2, v3), why, at_sample, wall = _run_chunks(args, n, chunk, progress)
    error = end_error(how, v1, v2, v3, est) if how >= STATUS else None
    if how == CHECK or (how == STATUS and error is None):
        for a, s in zip(arrays, saved):
            a[:] = s
        sensor.restore(noise_at)
        raise Fallback(why, _prefix(drive, w_ref, T_L, events, k) if at_sample else None)
    # the blocks' state beyond the vectors: plant parameters, sensor, in-flight voltages
    started = k if how in (DONE, TRIPPED) else k + 1  # samples whose plant output ran
    applied_ev = int(np.searchsorted(ev_k, started - 1, side="right"))
    if applied_ev:
        machine.set_motor(ev_par[applied_ev - 1])
    if started < n:
        sensor.restore(noise_at)
        sensor.noise_rows(started)
    drive.v_ref_next, drive.v_next = tuple(vf[:3].tolist()), tuple(vf[3:].tolist())
    if how not in (DONE, TRIPPED) and f[LOOP_FLAGS.trip] >= 0.0:
        inv.trip(float(f[LOOP_FLAGS.trip]))  # the sample tripped before its error, as stepwise
    stop = _stop(how, k, v1, v2, v3, error, inv)
    n_health = k - 1 if how == TRIPPED else k
    truth = tr[:k] if machine.has_truth else None
    return DriveRun(out[:k], health_changes(hl[:n_health], est), stop, wall, truth)


def _loop_flags(drive: Drive, kind: float) -> np.ndarray:
    """The loop's options and counters (:data:`LOOP_FLAGS`) for ``drive``."""
    plant, machine = drive.plant, drive.plant.machine
    return np.array(
        [
            float(drive.sensored),
            float(bool(drive.delay)),
            float(drive.use_applied),
            float(drive.controller.internal is not None),
            kind,
            plant.T_s / machine.substeps,
            machine.substeps,
            0.0,
            plant.T_s,
            -1.0,
        ]
    )


def _run_chunks(
    args: tuple, n: int, chunk: int, progress: Callable[[int, int], None] | None
) -> tuple[tuple[int, int, float, float, float], str, bool, float]:
    """:func:`drive_loop` over samples 0..n-1 in chunks (``progress`` between them):
    (its result, why a Fallback would be raised, whether at the returned sample, the
    loop's wall time). An error numba raises ends it with CHECK."""
    k, how, v1, v2, v3 = 0, DONE, 0.0, 0.0, 0.0
    t0 = time.perf_counter()
    try:
        drive_loop(0, 0, *args)  # load (or compile) the loop outside the timed part
        t0 = time.perf_counter()
        for k0 in range(0, n, chunk):
            k, how, v1, v2, v3 = drive_loop(k0, min(k0 + chunk, n), *args)
            if how != DONE:
                break
            if progress is not None and k < n:  # the caller reports the end
                progress(k, n)
    except ArithmeticError as exc:  # numba raises ZeroDivisionError like CPython
        how, why, at_sample = CHECK, f"{type(exc).__name__}: {exc}", False
    else:
        why, at_sample = f"a correct block's status {v1:g} at sample {k}", True
    return (k, how, v1, v2, v3), why, at_sample, time.perf_counter() - t0


def _stop(
    how: int, k: int, v1: float, v2: float, v3: float, error: Exception | None, inv: Inverter
) -> tuple[int, str] | None:
    """How the run stopped, as :class:`DriveRun` says it (None: it ran to the end), the
    trip latched in ``inv``; raises an OverflowError, as the stepwise run raises it."""
    if how == TRIPPED:
        if v1 >= 0.0:
            inv.trip(v1)
        return (k - 1, inv.trip_message)
    if how == DIVERGED:
        return (k, diverged_message(v1, v2, v3))
    if isinstance(error, ValueError):  # what the stepwise run ends with (sim._stepwise)
        return (k, str(error))
    if error is not None:  # an OverflowError: the stepwise run raises it, as here
        raise error
    return None


def end_error(how: int, v1: float, v2: float, v3: float, est: ObserverBase) -> Exception | None:
    """The error the stepwise block raises where :func:`drive_loop` (or
    :func:`observer_loop`) ended with ``how``
    (STATUS, OVERFLOW or FAILED + a check) and the values it returned, from the block's own
    formatter (:func:`.errors.nonfinite_message`, :meth:`~.observers.base.ObserverBase.
    raise_status`, :func:`.machine.advance_error`); None where it raises nothing (a status
    the observer has no check for: the stepwise run goes on)."""
    if how == OVERFLOW:
        return advance_error(ABS_OVERFLOW, v1, v2, v3)
    if how == STATUS:
        try:
            est.raise_status(int(v1))
        except (ValueError, ArithmeticError) as exc:
            return exc
        return None
    code = how - FAILED
    return SignalError(nonfinite_message(INPUT[code], (v1, v2, v3)[: INPUT_SIZE[code]]))


def _prefix(
    drive: Drive,
    w_ref: np.ndarray,
    T_L: np.ndarray,
    events: dict[int, list[tuple[str, float]]],
    k: int,
) -> DriveRun | None:
    """The first ``k`` samples run fused (the drive restored to its start before)."""
    if k == 0:
        return None
    return run_drive(drive, w_ref[:k], T_L[:k], {j: e for j, e in events.items() if j < k})


def health_changes(hl: np.ndarray, est: ObserverBase) -> list[tuple[int, bool, str]]:
    """(k, gate_open, reason) at every sample whose (gate, reason) differs from the last
    one listed, as the stepwise simulator lists them."""
    if not len(hl):
        return []
    code = hl[:, HEALTH.code]
    at = np.flatnonzero(np.concatenate([[True], code[1:] != code[:-1]]) | (code == FAULT))
    on, off = est.gate.on_level, est.gate.off_level
    health: list[tuple[int, bool, str]] = []
    for k, (gate, c, a, b) in zip(at.tolist(), hl[at].tolist()):
        item = (gate != 0.0, health_text(c, a, b, on, off))
        if not health or health[-1][1:] != item:
            health.append((k, *item))
    return health

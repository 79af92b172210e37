"""The estimator interface shared by every observer of the project.

Each sample k an estimator is called in the order of docs/design.md §3.6:

1. ``correct(i_s_ab, w_m_meas)``: take the measurement of sample k (the measured stator
   current; the measured speed, ``nan`` when the drive has no sensor, used only by
   estimators whose ``needs_speed`` is true) and return the sample-k :class:`Estimate`;
2. (the controller runs, using the estimate);
3. ``predict(v_s_ab)``: advance the internal state over [t_k, t_{k+1}) with the voltage
   stamped t_k (commanded or applied, per ``estimator.voltage_source``).

The same two calls run in the offline simulator, the estimator node and the offline
comparison. :class:`Estimate` is what the estimator topics carry.

Each observer module writes both calls once, as block kernels on float64 vectors:
``<name>_correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)`` and
``<name>_predict_block(st, c, g, gc, v_re, v_im)`` (its own state and constants, the
shared state :data:`BASE_STATE` and constants :data:`BASE_CONST`, the estimate out :data:`ESTIMATE_OUT`). The
classes call them once per sample; the fused loops (:mod:`..fused`) call the same compiled
functions through :mod:`.blocks`. Text (the health reasons) is made here from the codes and
values the kernels leave (:func:`health_text`), for both.
"""

from __future__ import annotations

import errno
import math
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from .._kernels import Layout, c_div, c_mul, clarke, inv_clarke, jit, wrap_angle
from ..errors import ABS_TOO_LARGE, INPUT, check_finite
from ..inverter import dead_time_comp
from ..params import Params
from ..registry import ESTIMATORS
from .spec import ObserverSpec


@dataclass(slots=True)
class Estimate:
    """Sample-k estimate (SI units; space vectors alpha-beta, peak-valued)."""

    w_m: float  # estimated mechanical speed w_m_hat, rad/s
    theta_m: float  # integral of w_m_hat from the start, wrapped to [-pi, pi)
    T_e: float  # estimated torque T_e_hat, N m
    psi_r_ab: complex  # rotor flux psi_r_hat, Wb
    i_s_ab: complex  # stator current i_s_hat, A
    i_r_ab: complex  # rotor current i_r_hat, A
    psi_s_ab: complex  # stator flux psi_s_hat, Wb
    R_r: float  # rotor resistance R_r_hat (nominal when not adapted), ohm
    gate_open: bool  # adaptation gate (§3.6): adaptive states run only while open
    health: str  # "ok" or why states are frozen


@runtime_checkable
class Estimator(Protocol):
    name: str
    needs_speed: bool  # true: uses the measured speed (sensored observers only)

    def correct(self, i_s_ab: complex, w_m_meas: float) -> Estimate: ...

    def predict(self, v_s_ab: complex) -> None: ...


# The state every observer shares: the adaptation gate (open, hold count, reason code,
# |psi_r_hat| when it closed), the angle integral theta_m_hat and the speed it integrates,
# the samples corrected, and the gate input kept from the prediction (the ASMO's); the
# inverter's dead-time voltage (R11) the next prediction takes off the command (vd) and the
# one of the latest measured current, waiting for its command (vn, controller.delay = 1).
class ObserverBaseState(NamedTuple):
    gate_open: int = 0
    gate_count: int = 1
    gate_code: int = 2
    gate_psi: int = 3
    theta_m: int = 4
    w_m: int = 5
    k: int = 6
    psi_gate: int = 7
    vd_re: int = 8
    vd_im: int = 9
    vn_re: int = 10
    vn_im: int = 11


BASE_STATE = ObserverBaseState()


# Its constants: gate levels and hold, T_s, the nominal-model constants the estimate is
# reported with, the ASMO's fault time in samples, and ``two`` = 2.0 read at run time, so
# that ``math.pow(x, two)`` stays the libm pow that CPython's ``x ** 2`` calls (measured:
# pow differs from x*x in the last bit for ~0.1 % of arguments, and numba turns a literal
# exponent 2.0 into x*x).
class ObserverBaseConst(NamedTuple):
    on_level: int = 0
    off_level: int = 1
    hold_samples: int = 2
    T_s: int = 3
    n_p: int = 4
    L_m: int = 5
    L_r: int = 6
    Lm_Lr: int = 7
    sLs: int = 8
    k_T: int = 9
    R_r: int = 10
    fault_samples: int = 11
    two: int = 12
    dv_dead: int = 13
    i_band: int = 14
    dt_lag: int = 15


BASE_CONST = ObserverBaseConst()


# The sample-k estimate as the block kernels leave it (:class:`Estimate` is made from it):
# health is a reason code with its values health_a, health_b; d0..d2 are diagnostics.
class EstimateOut(NamedTuple):
    w_m: int = 0
    theta_m: int = 1
    T_e: int = 2
    psi_re: int = 3
    psi_im: int = 4
    ih_re: int = 5
    ih_im: int = 6
    ir_re: int = 7
    ir_im: int = 8
    ps_re: int = 9
    ps_im: int = 10
    R_r: int = 11
    gate_open: int = 12
    health: int = 13
    health_a: int = 14
    health_b: int = 15
    d0: int = 16
    d1: int = 17
    d2: int = 18


ESTIMATE_OUT = EstimateOut()


def estimate_vector(e: Estimate) -> list[float]:
    """The fields of ``e`` as the vector :data:`ESTIMATE_OUT` holds them (its values up to R_r; the
    rest zero): the inverse of :meth:`ObserverBase.correct`'s reading of that vector, for
    the recorded row of any estimator (:func:`..lockstep.sample_row`)."""
    o = [0.0] * len(ESTIMATE_OUT)
    L = ESTIMATE_OUT
    o[L.w_m], o[L.theta_m], o[L.T_e], o[L.R_r] = e.w_m, e.theta_m, e.T_e, e.R_r
    p, i, ir, ps = e.psi_r_ab, e.i_s_ab, e.i_r_ab, e.psi_s_ab
    o[L.psi_re], o[L.psi_im], o[L.ih_re], o[L.ih_im] = p.real, p.imag, i.real, i.imag
    o[L.ir_re], o[L.ir_im], o[L.ps_re], o[L.ps_im] = ir.real, ir.imag, ps.real, ps.imag
    return o


# health codes
OK, MAGNETISING, HOLD, CLOSED, FAULT, LOST = 0.0, 1.0, 2.0, 3.0, 4.0, 5.0
# the start of the LOST reason (a: the speed-error limit, rpm; b: the time it was detected, s)
LOST_TRACK = "lost track"
# what a correct block returns besides 0: a state that is not finite (the EKF's check), and
# where CPython raised OverflowError in the Python this was first written in: x ** 2 and
# abs() of a complex beyond the float range (numba gives inf there)
NONFINITE, POW_OVERFLOW, ABS_OVERFLOW = 1, 2, 3
# each estimator's code in the fused loops (:mod:`.blocks`): its row in the registry
KINDS = {name: float(i) for i, name in enumerate(ESTIMATORS)}


def health_text(code: float, a: float, b: float, on_level: float, off_level: float) -> str:
    """The health reason of ``code`` with its values (a: |psi_r_hat|, Wb; b: time, s)."""
    if code == OK:
        return "ok"
    if code == MAGNETISING:
        return "magnetising: |psi_r_hat| below the gate"
    if code == HOLD:
        return "gate hold: waiting for the flux to stay above the gate"
    if code == CLOSED:
        return f"gate closed: |psi_r_hat| = {a:.3f} Wb fell below {off_level:.3f} Wb"
    if code == LOST:
        return (
            f"{LOST_TRACK} at t = {b:.4f} s: the current innovation exceeds what the noise "
            f"and a {a:.0f} rpm speed error explain; re-acquiring"
        )
    return (
        f"fault: adaptation gate closed {b:.2f} s after the start "
        f"(|psi_r_hat| = {a:.3f} Wb, gate {on_level:.3f} Wb)"
    )


def is_lost_track(reason: str) -> bool:
    """Whether a health reason is the ASMO's loss-of-track warning (a recovery event)."""
    return reason.startswith(LOST_TRACK)


def sq_overflows_py(x, two):
    """x ** 2 as CPython computes it (libm pow) and whether CPython raised on it."""
    v = math.pow(x, two)
    return v, math.isinf(v) and math.isfinite(x)


sq_overflows = jit(sq_overflows_py)


def abs_overflows_py(re, im):
    """abs(complex(re, im)) as CPython computes it (libm hypot) and whether it raised."""
    v = abs(complex(re, im))
    return v, math.isinf(v) and math.isfinite(re) and math.isfinite(im)


abs_overflows = jit(abs_overflows_py)


def gate_update_py(g, gc, psi_abs):
    """The gate of §3.6 (:class:`AdaptationGate`) on the shared state ``g``; returns open."""
    if (
        g[BASE_STATE.gate_open] != 0.0 and psi_abs >= gc[BASE_CONST.off_level]
    ):  # the common case, first
        return True
    if g[BASE_STATE.gate_open] != 0.0:
        if psi_abs < gc[BASE_CONST.off_level]:
            g[BASE_STATE.gate_open] = 0.0
            g[BASE_STATE.gate_count] = 0.0
            g[BASE_STATE.gate_code] = CLOSED
            g[BASE_STATE.gate_psi] = psi_abs
    elif psi_abs > gc[BASE_CONST.on_level]:
        g[BASE_STATE.gate_count] += 1.0
        if g[BASE_STATE.gate_count] >= gc[BASE_CONST.hold_samples]:
            g[BASE_STATE.gate_open] = 1.0
            g[BASE_STATE.gate_code] = OK
        else:
            g[BASE_STATE.gate_code] = HOLD
    else:
        g[BASE_STATE.gate_count] = 0.0
    return g[BASE_STATE.gate_open] != 0.0


gate_update = jit(gate_update_py)


def estimate_out_py(o, g, gc, w_m, T_e, p_re, p_im, ih_re, ih_im, i_re, i_im, R_r, gate):
    """Write the sample-k estimate into ``o``: i_r = (psi_r - L_m i_s)/L_r and
    psi_s = (L_m/L_r) psi_r + sigma L_s i_s from the measured current (as CPython's complex
    arithmetic computes them: :func:`.._kernels.c_mul`), the gate's reason; keep w_m for
    the angle."""
    g[BASE_STATE.w_m] = w_m
    o[ESTIMATE_OUT.w_m] = w_m
    o[ESTIMATE_OUT.theta_m] = g[BASE_STATE.theta_m]
    o[ESTIMATE_OUT.T_e] = T_e
    o[ESTIMATE_OUT.psi_re] = p_re
    o[ESTIMATE_OUT.psi_im] = p_im
    o[ESTIMATE_OUT.ih_re] = ih_re
    o[ESTIMATE_OUT.ih_im] = ih_im
    x_re, x_im = c_mul(gc[BASE_CONST.L_m], 0.0, i_re, i_im)
    o[ESTIMATE_OUT.ir_re], o[ESTIMATE_OUT.ir_im] = c_div(
        p_re - x_re, p_im - x_im, gc[BASE_CONST.L_r], 0.0
    )
    a_re, a_im = c_mul(gc[BASE_CONST.Lm_Lr], 0.0, p_re, p_im)
    b_re, b_im = c_mul(gc[BASE_CONST.sLs], 0.0, i_re, i_im)
    o[ESTIMATE_OUT.ps_re] = a_re + b_re
    o[ESTIMATE_OUT.ps_im] = a_im + b_im
    o[ESTIMATE_OUT.R_r] = R_r
    o[ESTIMATE_OUT.gate_open] = 1.0 if gate else 0.0
    o[ESTIMATE_OUT.health] = g[BASE_STATE.gate_code]
    o[ESTIMATE_OUT.health_a] = g[BASE_STATE.gate_psi]
    o[ESTIMATE_OUT.health_b] = 0.0


estimate_out = jit(estimate_out_py)


def flux_gate_py(g, gc, p_re, p_im):
    """The gate of §3.6 on |psi_hat| = sqrt(p_re ** 2 + p_im ** 2) as CPython computes it:
    (open, overflow); on an overflow (CPython would raise) the gate is left as it was."""
    two = gc[BASE_CONST.two]  # x ** 2 as CPython computes it (libm pow), see OBC
    a, bad_a = sq_overflows(p_re, two)
    if bad_a:
        return False, True
    b, bad_b = sq_overflows(p_im, two)
    if bad_b:
        return False, True
    return gate_update(g, gc, math.sqrt(a + b)), False


flux_gate = jit(flux_gate_py)


def flux_estimate_out_py(o, g, gc, w_r, eps, p_re, p_im, ih_re, ih_im, i_re, i_im, gate):
    """:func:`estimate_out` of a rotor-flux observer: w_m = w_r/n_p, T_e = k_T·Im{psi_r* i_s}
    from the measured current, the speed law's error ``eps`` as the first diagnostic."""
    T_e = gc[BASE_CONST.k_T] * (p_re * i_im - p_im * i_re)
    estimate_out(
        o,
        g,
        gc,
        w_r / gc[BASE_CONST.n_p],
        T_e,
        p_re,
        p_im,
        ih_re,
        ih_im,
        i_re,
        i_im,
        gc[BASE_CONST.R_r],
        gate,
    )
    o[ESTIMATE_OUT.d0] = eps


flux_estimate_out = jit(flux_estimate_out_py)


def advance_theta_py(g, gc):
    """theta_m_hat integrates w_m_hat over the period just predicted."""
    g[BASE_STATE.theta_m] = wrap_angle(
        g[BASE_STATE.theta_m] + gc[BASE_CONST.T_s] * g[BASE_STATE.w_m]
    )


advance_theta = jit(advance_theta_py)


def _set_levels(
    gc: np.ndarray, psi_r_nom: float, ratio: float, hysteresis: float, hold: float, T_s: float
) -> None:
    on = ratio * psi_r_nom
    gc[BASE_CONST.on_level] = on
    gc[BASE_CONST.off_level] = on * (1.0 - hysteresis)
    gc[BASE_CONST.hold_samples] = int(round(hold / T_s))


def inverter_voltage_py(g, gc, i_re, i_im):
    """(R11) the inverter's dead-time voltage of the command the next prediction integrates,
    from the measured current i_k (design §3.6, docs/asmo_dead_time.md), the same for every
    observer: the pole error -sgn(i_x)·e, e = V_dc·t_d/T_s + V_on, sgn linear within
    ±i_band, as phase-to-neutral voltages (the controller's compensation formula,
    ``inverter.dead_time_comp``) on the balanced phase currents of i_k, in alpha-beta. The
    command stamped t_k was computed from i_{k-1} when ``controller.delay`` = 1 (the current
    the compensation and the inverter's sign read), so vd takes the last sample's vn then;
    with delay 0, i_k's own. Nothing when e = 0 (no dead time, or the observer fed the
    applied voltage). Mutates ``g``."""
    if gc[BASE_CONST.dv_dead] == 0.0:
        return
    ia, ib, ic = inv_clarke(i_re, i_im)
    da, db, dc = dead_time_comp(ia, ib, ic, gc[BASE_CONST.dv_dead], gc[BASE_CONST.i_band])
    v_re, v_im = clarke(da, db, dc)
    if gc[BASE_CONST.dt_lag] != 0.0:
        g[BASE_STATE.vd_re] = g[BASE_STATE.vn_re]
        g[BASE_STATE.vd_im] = g[BASE_STATE.vn_im]
        g[BASE_STATE.vn_re] = v_re
        g[BASE_STATE.vn_im] = v_im
    else:
        g[BASE_STATE.vd_re] = v_re
        g[BASE_STATE.vd_im] = v_im


inverter_voltage = jit(inverter_voltage_py, inline=True)


def base_vectors(T_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Fresh shared state (gate closed: magnetising) and constants (levels still zero)."""
    g = np.zeros(len(BASE_STATE))
    g[BASE_STATE.gate_code] = MAGNETISING
    gc = np.zeros(len(BASE_CONST))
    gc[BASE_CONST.T_s] = T_s
    gc[BASE_CONST.fault_samples] = math.inf
    gc[BASE_CONST.two] = 2.0
    return g, gc


class AdaptationGate:
    """Gate of §3.6: open while |psi_r_hat| > level (with hysteresis) has held ``hold`` s.

    The level is relative to the nominal rotor flux, so a drive run at a lower flux
    reference than ours still adapts. Its state lives in the shared observer vectors
    (:data:`BASE_STATE`, :data:`BASE_CONST`; an observer's gate works on the observer's own);
    :func:`gate_update` is the arithmetic.
    """

    def __init__(self, psi_r_nom: float, ratio: float, hysteresis: float, hold: float, T_s: float):
        self._g, self._c = base_vectors(T_s)
        self.set_levels(psi_r_nom, ratio, hysteresis, hold, T_s)
        self._key: tuple = ()
        self._text = ""

    @classmethod
    def of(cls, params: Params) -> AdaptationGate:
        """The gate of ``estimator.psi_gate``, ``gate_hysteresis`` and ``gate_hold``."""
        e = params.estimator
        return cls(params.psi_r_nom, e.psi_gate, e.gate_hysteresis, e.gate_hold, params.drive.T_s)

    def set_levels(
        self, psi_r_nom: float, ratio: float, hysteresis: float, hold: float, T_s: float
    ) -> None:
        """New levels and hold; the open/closed state and the hold count are kept."""
        _set_levels(self._c, psi_r_nom, ratio, hysteresis, hold, T_s)

    on_level = property(lambda self: float(self._c[BASE_CONST.on_level]))
    off_level = property(lambda self: float(self._c[BASE_CONST.off_level]))
    hold_samples = property(lambda self: int(self._c[BASE_CONST.hold_samples]))
    open = property(lambda self: bool(self._g[BASE_STATE.gate_open]))
    count = property(lambda self: int(self._g[BASE_STATE.gate_count]))

    def text(self, code: float, a: float = 0.0, b: float = 0.0) -> str:
        """:func:`health_text` with this gate's levels; the same string object while code
        and values stay the same (the simulator compares reasons by identity first)."""
        key = (code, a, b)
        if key != self._key:
            self._key = key
            self._text = health_text(code, a, b, self.on_level, self.off_level)
        return self._text

    @property
    def reason(self) -> str:
        """Why the gate is closed, or "ok"."""
        return self.text(float(self._g[BASE_STATE.gate_code]), float(self._g[BASE_STATE.gate_psi]))

    def update(self, psi_abs: float) -> bool:
        return gate_update(self._g, self._c, psi_abs)


class ObserverVectors(NamedTuple):
    """The float64 vectors an observer's block kernels run on (the same arrays, not
    copies: writing an entry changes the observer). Read them by layout, e.g.
    ``v.st[type(est).state_layout.psi_re]``."""

    st: np.ndarray  # its state (layout: the class's ``state_layout``)
    c: np.ndarray  # its constants (``const_layout``)
    g: np.ndarray  # the state every observer shares (:data:`BASE_STATE`)
    gc: np.ndarray  # the shared constants (:data:`BASE_CONST`)
    o: np.ndarray  # the sample-k estimate as the correct block leaves it (:data:`ESTIMATE_OUT`)


class ObserverBase:
    """What every observer class shares: its spec (``class X(ObserverBase, spec=SPEC)``:
    the name, ``needs_speed``, the layouts and the block kernels come from its module's
    :class:`.spec.ObserverSpec`, the fused loops' ``kind`` from its row in the registry),
    the shared vectors (gate, angle, estimate out), the input checks, and
    ``correct``/``predict`` on the spec's block kernels with the subclass's ``self._st`` and
    ``self._c`` (laid out by ``state_layout`` / ``const_layout``). Other modules read the
    vectors through :meth:`vectors`.
    """

    spec: ClassVar[ObserverSpec]
    name: ClassVar[str]
    needs_speed: ClassVar[bool]
    kind: ClassVar[float]
    state_layout: ClassVar[Layout]
    const_layout: ClassVar[Layout]
    _st: np.ndarray
    _c: np.ndarray
    _correct_block: Any
    _predict_block: Any

    def __init_subclass__(cls, *, spec: ObserverSpec, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        cls.spec = spec
        cls.name, cls.needs_speed = spec.name, spec.needs_speed
        # not in the registry yet (a new observer before the generator ran): a kind the
        # dispatch of observers/blocks.py refuses (ValueError), never another's kernels
        cls.kind = KINDS.get(spec.name, -1.0)
        cls.state_layout, cls.const_layout = spec.state_layout, spec.const_layout

    def __init__(self, params: Params) -> None:
        m = params.motor
        self.T_s = params.drive.T_s
        self.n_p = m.n_p
        self.L_m, self.L_r, self.sLs = m.L_m, m.L_r, m.sigma_L_s
        self.Lm_Lr = m.L_m / m.L_r
        self.k_T = m.k_T
        self.R_r = m.R_r
        self.gate = AdaptationGate.of(params)
        self._g, self._gc = self.gate._g, self.gate._c
        gc = self._gc
        gc[BASE_CONST.n_p] = m.n_p
        gc[BASE_CONST.L_m], gc[BASE_CONST.L_r], gc[BASE_CONST.Lm_Lr], gc[BASE_CONST.sLs] = (
            m.L_m,
            m.L_r,
            self.Lm_Lr,
            self.sLs,
        )
        gc[BASE_CONST.k_T], gc[BASE_CONST.R_r] = self.k_T, self.R_r
        # (R11): the inverter's nominal data, as the controller's compensation reads them;
        # none when the observer is fed the applied voltage (estimator.voltage_source)
        inv = params.inverter
        applied = params.estimator.voltage_source == "applied"
        gc[BASE_CONST.dv_dead] = 0.0 if applied else inv.V_dc * inv.t_d / self.T_s + inv.V_on
        gc[BASE_CONST.i_band] = inv.i_band
        gc[BASE_CONST.dt_lag] = 1.0 if params.controller.delay else 0.0
        self._o = np.zeros(len(ESTIMATE_OUT))
        self._correct_block, self._predict_block = self.spec.correct_block, self.spec.predict_block

    def vectors(self) -> ObserverVectors:
        """The vectors the block kernels run on (the observer's own arrays)."""
        return ObserverVectors(self._st, self._c, self._g, self._gc, self._o)

    @property
    def theta_m(self) -> float:
        """Integral of w_m_hat from the start, wrapped to [-pi, pi)."""
        return float(self._g[BASE_STATE.theta_m])

    @property
    def _w_m(self) -> float:
        return float(self._g[BASE_STATE.w_m])

    @_w_m.setter
    def _w_m(self, w_m: float) -> None:
        self._g[BASE_STATE.w_m] = w_m

    def _check_inputs(self, i_s_ab: complex, w_m_meas: float) -> None:
        if not math.isfinite(i_s_ab.real + i_s_ab.imag):
            check_finite(INPUT.est_i, i_s_ab.real, i_s_ab.imag)

    def _check_voltage(self, v_s_ab: complex) -> None:
        if not math.isfinite(v_s_ab.real + v_s_ab.imag):
            check_finite(INPUT.est_v, v_s_ab.real, v_s_ab.imag)

    def _diverged(self) -> None:
        """The correction kernel reported a non-finite state (the EKF checks its own)."""

    def raise_status(self, status: int) -> None:
        """What a status of the correct block (:data:`NONFINITE`, :data:`POW_OVERFLOW`,
        :data:`ABS_OVERFLOW`) raises, from the observer's state: :meth:`correct` and the
        fused loop (:func:`..fused.run_drive`, where its kernel stopped on one) call it.
        Returns when the status raises nothing here (a non-finite state of an observer
        without a check of its own)."""
        if status == NONFINITE:
            self._diverged()
        elif status == POW_OVERFLOW:
            raise OverflowError(errno.ERANGE, "Numerical result out of range")
        elif status == ABS_OVERFLOW:
            raise OverflowError(ABS_TOO_LARGE)

    def correct(self, i_s_ab: complex, w_m_meas: float = math.nan) -> Estimate:
        self._check_inputs(i_s_ab, w_m_meas)
        inverter_voltage(self._g, self._gc, i_s_ab.real, i_s_ab.imag)  # (R11)
        status = self._correct_block(
            self._st, self._c, self._g, self._gc, i_s_ab.real, i_s_ab.imag, w_m_meas, self._o
        )
        if status:
            self.raise_status(status)
        # the fields of EO up to the diagnostics, in its order
        (w, th, T_e, p_re, p_im, ih_re, ih_im, ir_re, ir_im, ps_re, ps_im, R_r, gate, h, ha, hb) = (
            self._o[: ESTIMATE_OUT.d0].tolist()
        )
        return Estimate(
            w,
            th,
            T_e,
            complex(p_re, p_im),
            complex(ih_re, ih_im),
            complex(ir_re, ir_im),
            complex(ps_re, ps_im),
            R_r,
            gate != 0.0,
            self.gate.text(h, ha, hb),
        )

    def predict(self, v_s_ab: complex) -> None:
        self._check_voltage(v_s_ab)
        g = self._g  # (R11): the voltage the inverter applies of the command
        v_re, v_im = v_s_ab.real - g[BASE_STATE.vd_re], v_s_ab.imag - g[BASE_STATE.vd_im]
        self._predict_block(self._st, self._c, g, self._gc, v_re, v_im)

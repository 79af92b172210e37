"""Induction machine in the stationary alpha-beta frame (docs/design.md §1, eq. 1-5).

States: stator current ``i_s_ab``, rotor flux ``psi_r_ab`` (T-model), mechanical speed
``w_m`` and rotor angle ``theta_m``:

    di_s/dt  = -a1·i_s + c·(eta - j·w_r)·psi_r + b·v_s                    (1)
    dpsi_r/dt = eta·L_m·i_s - (eta - j·w_r)·psi_r                         (2)
    T_e      = k_T·Im{conj(psi_r)·i_s}                                    (3)
    J·dw_m/dt = T_e - T_L - B·w_m                                         (4)
    psi_s    = (L_m/L_r)·psi_r + sigma·L_s·i_s                            (5)

with b = 1/(sigma L_s), c = L_m/(sigma L_s L_r), a1 = R_s/(sigma L_s) + c·L_m·eta.
The voltage and the load torque are held constant over a period (zero-order hold);
the full nonlinear state (electrical and mechanical) is integrated with classical RK4,
``substeps`` steps per period. Plant parameters may be changed during a run
(:meth:`InductionMachine.apply_changes`) to model drift or detuning against the nominal model.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace
from typing import Any

import numpy as np

from ._kernels import jit, layout, rk4_machine, wrap_angle
from .errors import ParameterError, check_finite
from .params import MotorParams
from .scenario import PLANT_PARAMS

# The plant's state and its constants (from the plant's MotorParams; they change with the
# scenario's plant events): the vectors :func:`machine_advance` works on.
MX = layout("MachineState", "i_re i_im psi_re psi_im w_m theta_m")
MP = layout("MachineConst", "eta n_p a1 c etaLm kT invJ B b")
DIVERGED = 1e6  # |i_s| (A), |psi_r| (Wb) or |w_m| (rad/s) at or above this: the plant diverged
_SAFE2 = (0.99 * DIVERGED) ** 2
ABS_OVERFLOW = 2  # machine_advance: |i_s| or |psi_r| beyond the float range


def machine_advance_py(x, pc, v_re, v_im, T_L, h, n):
    """``n`` RK4 steps of length ``h`` of the state ``x`` (layout MX) with v and T_L held,
    theta_m wrapped. The state is written only if it stays below :data:`DIVERGED`.

    Returns (status, |i_s|, |psi_r|, w_m): status 0 (state written; the magnitudes 0), 1
    diverged (magnitudes as CPython's abs: libm hypot), :data:`ABS_OVERFLOW` (a magnitude
    beyond the float range: CPython's abs raised OverflowError there).
    """
    i, p, w, th = rk4_machine(
        complex(x[MX.i_re], x[MX.i_im]),
        complex(x[MX.psi_re], x[MX.psi_im]),
        x[MX.w_m],
        x[MX.theta_m],
        complex(v_re, v_im),
        T_L,
        h,
        n,
        pc[MP.eta],
        pc[MP.n_p],
        pc[MP.a1],
        pc[MP.c],
        pc[MP.etaLm],
        pc[MP.kT],
        pc[MP.invJ],
        pc[MP.B],
        pc[MP.b],
    )
    # |x| < DIVERGED as CPython's abs (hypot, 28 ns) decides it, without the hypot where
    # x.real² + x.imag² is clearly below (within 1 %; hypot is within an ulp)
    i2 = i.real * i.real + i.imag * i.imag
    p2 = p.real * p.real + p.imag * p.imag
    safe = _SAFE2
    if not (i2 < safe and p2 < safe and abs(w) < DIVERGED):
        a_i = abs(i)
        a_p = abs(p)
        if (math.isinf(a_i) and math.isfinite(i.real) and math.isfinite(i.imag)) or (
            math.isinf(a_p) and math.isfinite(p.real) and math.isfinite(p.imag)
        ):
            return ABS_OVERFLOW, a_i, a_p, w  # CPython's abs raises OverflowError there
        if not (a_i < DIVERGED and a_p < DIVERGED and abs(w) < DIVERGED):
            return 1, a_i, a_p, w
    x[MX.i_re] = i.real
    x[MX.i_im] = i.imag
    x[MX.psi_re] = p.real
    x[MX.psi_im] = p.imag
    x[MX.w_m] = w
    x[MX.theta_m] = wrap_angle(th)
    return 0, 0.0, 0.0, w


machine_advance = jit(machine_advance_py)


def plant_constants(m: MotorParams) -> np.ndarray:
    """The constant vector (layout MP) of the plant with parameters ``m``."""
    eta = m.eta
    return np.array(
        [eta, m.n_p, m.a1, m.c, eta * m.L_m, m.k_T, 1.0 / m.J, m.B, m.b], dtype=np.float64
    )


def changed(par: MotorParams, changes: Iterable[tuple[str, float]]) -> MotorParams:
    """``par`` with the plant parameters ``changes`` ((name, value) pairs of R_s, R_r, L_s,
    L_r, L_m, J, B) applied together, the resulting motor validated once like the motor
    data (ParameterError): the events of one sample are one change of the circuit (an
    L_m moved with L_s and L_r, §1), never checked one parameter at a time."""
    change: dict[str, Any] = {}
    for name, value in changes:
        if name not in PLANT_PARAMS:
            raise ParameterError(f"plant parameter {name!r}: not a changeable machine parameter")
        change[name] = float(value)
    return replace(par, **change)


def plant_motors(
    par: MotorParams, events: dict[int, list[tuple[str, float]]]
) -> tuple[list[int], list[MotorParams], tuple[int, str] | None]:
    """The samples with plant events (``Scenario.plant_changes``), in order, the plant's
    MotorParams after each (:func:`changed` of that sample's events together, as
    :meth:`InductionMachine.apply_changes` leaves it), and (sample, error) of the first
    sample whose motor is refused (the lists stop before it), or None."""
    ks: list[int] = []
    pars: list[MotorParams] = []
    for k in sorted(events):
        try:
            par = changed(par, events[k])
        except ParameterError as exc:
            return ks, pars, (k, str(exc))
        ks.append(k)
        pars.append(par)
    return ks, pars, None


def check_plant_events(
    par: MotorParams, events: dict[int, list[tuple[str, float]]], T_s: float
) -> None:
    """ParameterError naming the first sample whose plant motor :func:`plant_motors`
    refuses: a scenario whose plant events make an invalid motor is bad input, refused
    before the run (``imdrive simulate``, sweep cases)."""
    refused = plant_motors(par, events)[2]
    if refused is not None:
        k, exc = refused
        raise ParameterError(
            f"scenario.plant_events: the plant at sample {k} (t = {k * T_s:.4f} s) is "
            f"refused: {exc}"
        )


def diverged_message(a_i: float, a_p: float, w: float) -> str:
    """The error text of a diverged plant state."""
    return (
        f"plant state diverged (|i_s| = {a_i:.3g} A, |psi_r| = {a_p:.3g} Wb, "
        f"w_m = {w:.3g} rad/s): check parameters and T_s"
    )


class InductionMachine:
    """The plant: integrates eq. (1)-(4) over one sample period per :meth:`step`."""

    def __init__(
        self, motor: MotorParams, substeps: int = 1, w_m0: float = 0.0, theta_m0: float = 0.0
    ):
        if int(substeps) != substeps or substeps < 1:
            raise ParameterError(f"drive.plant_substeps = {substeps!r}: must be an integer >= 1")
        self.substeps = int(substeps)
        self.nominal = motor
        self._x = np.array([0.0, 0.0, 0.0, 0.0, float(w_m0), float(theta_m0)])
        self._set(motor)

    # ------------------------------------------------------------------ state
    @property
    def i_s_ab(self) -> complex:
        return complex(self._x[MX.i_re], self._x[MX.i_im])

    @i_s_ab.setter
    def i_s_ab(self, v: complex) -> None:
        self._x[MX.i_re], self._x[MX.i_im] = v.real, v.imag

    @property
    def psi_r_ab(self) -> complex:
        return complex(self._x[MX.psi_re], self._x[MX.psi_im])

    @psi_r_ab.setter
    def psi_r_ab(self, v: complex) -> None:
        self._x[MX.psi_re], self._x[MX.psi_im] = v.real, v.imag

    @property
    def w_m(self) -> float:
        return float(self._x[MX.w_m])

    @w_m.setter
    def w_m(self, v: float) -> None:
        self._x[MX.w_m] = v

    @property
    def theta_m(self) -> float:
        return float(self._x[MX.theta_m])

    @theta_m.setter
    def theta_m(self, v: float) -> None:
        self._x[MX.theta_m] = v

    # ------------------------------------------------------------------ parameters
    def _set(self, m: MotorParams) -> None:
        self.par = m
        self._pc = plant_constants(m)
        (self._eta, self._np, self._a1, self._c, self._etaLm, self._kT, self._invJ, self._B) = (
            self._pc[: MP.b].tolist()
        )
        self._b = float(self._pc[MP.b])

    def set_param(self, name: str, value: float) -> None:
        """Change one plant parameter (R_s, R_r, L_s, L_r, L_m, J, B) from now on
        (:meth:`apply_changes` of that one change)."""
        self.apply_changes([(name, value)])

    def apply_changes(self, changes: Iterable[tuple[str, float]]) -> None:
        """Change plant parameters from now on, all at once (:func:`changed`: one sample's
        plant events, validated together; the plant is unchanged if refused). The states
        (i_s, psi_r) are kept, i.e. a change of an inductance is a change of the circuit,
        not of the stored flux."""
        self._set(changed(self.par, changes))

    # ------------------------------------------------------------------ outputs
    @property
    def T_e(self) -> float:
        """Air-gap torque, eq. (3)."""
        p, i = self.psi_r_ab, self.i_s_ab
        return self._kT * (p.real * i.imag - p.imag * i.real)

    @property
    def psi_s_ab(self) -> complex:
        """Stator flux, eq. (5)."""
        m = self.par
        return m.L_m / m.L_r * self.psi_r_ab + m.sigma_L_s * self.i_s_ab

    @property
    def i_r_ab(self) -> complex:
        """Rotor current from psi_r = L_m i_s + L_r i_r."""
        m = self.par
        return (self.psi_r_ab - m.L_m * self.i_s_ab) / m.L_r

    # ------------------------------------------------------------------ dynamics
    def rhs(
        self, i_s: complex, psi_r: complex, w_m: float, v_s_ab: complex, T_L: float
    ) -> tuple[complex, complex, float]:
        """Right-hand side of eq. (1), (2), (4)."""
        k = complex(self._eta, -self._np * w_m) * psi_r
        di = -self._a1 * i_s + self._c * k + self._b * v_s_ab
        dpsi = self._etaLm * i_s - k
        T_e = self._kT * (psi_r.real * i_s.imag - psi_r.imag * i_s.real)
        dw = (T_e - T_L - self._B * w_m) * self._invJ
        return di, dpsi, dw

    def step(self, v_s_ab: complex, T_L: float, T_s: float) -> None:
        """Advance the state by T_s with v_s_ab and T_L held (RK4, ``substeps`` times):
        :func:`machine_advance` (compiled with numba when available, about 10x faster than
        CPython here)."""
        if not math.isfinite(v_s_ab.real + v_s_ab.imag + T_L):
            check_finite("plant input v_s_ab", v_s_ab.real, v_s_ab.imag)
            check_finite("plant input T_L", T_L)
        status, a_i, a_p, w = machine_advance(
            self._x, self._pc, v_s_ab.real, v_s_ab.imag, T_L, T_s / self.substeps, self.substeps
        )
        if status == ABS_OVERFLOW:
            raise OverflowError("absolute value too large")
        if status:
            raise FloatingPointError(diverged_message(a_i, a_p, w))

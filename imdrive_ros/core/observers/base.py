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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

from ..errors import check_finite
from ..machine import wrap_angle
from ..params import Params
from ..registry import estimator_info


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


class AdaptationGate:
    """Gate of §3.6: open while |psi_r_hat| > level (with hysteresis) has held ``hold`` s.

    The level is relative to the nominal rotor flux, so a drive run at a lower flux
    reference than ours still adapts.
    """

    def __init__(self, psi_r_nom: float, ratio: float, hysteresis: float, hold: float, T_s: float):
        self.set_levels(psi_r_nom, ratio, hysteresis, hold, T_s)
        self.count = 0
        self.open = False
        self.reason = "magnetising: |psi_r_hat| below the gate"

    @classmethod
    def of(cls, params: Params) -> AdaptationGate:
        """The gate of ``estimator.psi_gate``, ``gate_hysteresis`` and ``gate_hold``."""
        e = params.estimator
        return cls(params.psi_r_nom, e.psi_gate, e.gate_hysteresis, e.gate_hold, params.drive.T_s)

    def set_levels(
        self, psi_r_nom: float, ratio: float, hysteresis: float, hold: float, T_s: float
    ) -> None:
        """New levels and hold; the open/closed state and the hold count are kept."""
        self.on_level = ratio * psi_r_nom
        self.off_level = self.on_level * (1.0 - hysteresis)
        self.hold_samples = int(round(hold / T_s))

    def update(self, psi_abs: float) -> bool:
        if self.open and psi_abs >= self.off_level:  # the common case, first
            return True
        if self.open:
            if psi_abs < self.off_level:
                self.open = False
                self.count = 0
                self.reason = (
                    f"gate closed: |psi_r_hat| = {psi_abs:.3f} Wb fell below "
                    f"{self.off_level:.3f} Wb"
                )
        elif psi_abs > self.on_level:
            self.count += 1
            if self.count >= self.hold_samples:
                self.open = True
                self.reason = "ok"
            else:
                self.reason = "gate hold: waiting for the flux to stay above the gate"
        else:
            self.count = 0
        return self.open


class ObserverBase:
    """What every observer class shares: its registry row (``class X(ObserverBase,
    name="x")``: the name and ``needs_speed`` come from :data:`..registry.ESTIMATORS`), the
    nominal-model constants it reports with, the adaptation gate, the :class:`Estimate`
    built from its state, the input checks and the angle integral."""

    name: ClassVar[str]
    needs_speed: ClassVar[bool]

    def __init_subclass__(cls, *, name: str, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        cls.name = name
        cls.needs_speed = estimator_info(name).needs_speed

    def __init__(self, params: Params) -> None:
        m = params.motor
        self.T_s = params.drive.T_s
        self.n_p = m.n_p
        self.L_m, self.L_r, self.sLs = m.L_m, m.L_r, m.sigma_L_s
        self.Lm_Lr = m.L_m / m.L_r
        self.k_T = m.k_T
        self.R_r = m.R_r
        self.gate = AdaptationGate.of(params)
        self.theta_m = 0.0
        self._w_m = 0.0

    @staticmethod
    def _check_current(i_s_ab: complex) -> None:
        if not math.isfinite(i_s_ab.real + i_s_ab.imag):
            check_finite("estimator input i_s_ab", i_s_ab.real, i_s_ab.imag)

    @staticmethod
    def _check_voltage(v_s_ab: complex) -> None:
        if not math.isfinite(v_s_ab.real + v_s_ab.imag):
            check_finite("estimator input v_s_ab", v_s_ab.real, v_s_ab.imag)

    def _estimate(
        self,
        w_m: float,
        T_e: float,
        p: complex,
        i_hat: complex,
        i_s_ab: complex,
        R_r: float,
        gate: bool,
        health: str,
    ) -> Estimate:
        """Sample-k estimate: i_r = (psi_r - L_m i_s)/L_r, psi_s = (L_m/L_r) psi_r + sigma L_s i_s."""
        self._w_m = w_m
        return Estimate(
            w_m,
            self.theta_m,
            T_e,
            p,
            i_hat,
            (p - self.L_m * i_s_ab) / self.L_r,
            self.Lm_Lr * p + self.sLs * i_s_ab,
            R_r,
            gate,
            health,
        )

    def _advance_theta(self) -> None:
        """theta_m_hat integrates w_m_hat over the period just predicted."""
        self.theta_m = wrap_angle(self.theta_m + self.T_s * self._w_m)

"""Two-level voltage-source inverter (period-averaged) and the phase-current sensors.

Inverter, per period:
1. min-max zero-sequence injection (SVPWM-equivalent): pole references
   u_x = v_x* - (max v* + min v*)/2 with respect to the DC-link midpoint;
2. linear-range limit: if max u - min u > V_dc the reference vector is scaled down onto
   the hexagon (direction kept), so every pole stays within ±V_dc/2;
3. non-idealities as average pole-voltage errors by current sign: dead time
   -sgn(i_x)·V_dc·t_d/T_s and device drop -sgn(i_x)·V_on, where sgn is linear within
   ±i_band (the dead-time effect fades at the zero crossing); the sign comes from the
   *measured* currents, as a real gate driver's compensation would see them;
4. applied phase-to-neutral voltages = pole voltages minus their mean (star point).

Over-current trip (given ``I_max``): if the measured phase-current magnitude |i_s| (the
amplitude-invariant space vector of the measured currents) exceeds
``inverter.trip_ratio * controller.I_max`` (above the controller's current limit, so a
rated load step does not trip it), the inverter latches a trip: zero voltage from that
period on, ``tripped`` true and ``trip_message`` naming the current and the level.

Current sensor, per phase: i_meas = Q(i + offset + sigma·n), n ~ N(0, 1) from a seeded
generator (reproducible), Q rounding to the quantum q (q = 0: none).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .errors import ParameterError, check_finite
from .params import InverterParams

if TYPE_CHECKING:
    from .scenario import SensorSpec


def _sgn(i: float, band: float) -> float:
    if i >= band:
        return 1.0
    if i <= -band:
        return -1.0
    return i / band


class Inverter:
    """Turns the phase voltage command into applied phase-to-neutral voltages."""

    def __init__(self, par: InverterParams, T_s: float, I_max: float | None = None):
        self.par = par
        self.V_dc = par.V_dc
        self.dv_dead = par.V_dc * par.t_d / T_s  # average pole-voltage error of the dead time
        self.V_on = par.V_on
        self.i_band = par.i_band
        self.limited = False  # last period hit the linear-range limit
        # over-current trip level (inf: no trip) and its latch
        self.I_max = I_max
        self.i_trip = math.inf if I_max is None else par.trip_ratio * I_max
        self._i_trip2 = self.i_trip * self.i_trip
        self.tripped = False
        self.trip_message = ""

    def step(
        self, v_ref_abc: tuple[float, float, float], i_meas_abc: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        """Applied (v_a, v_b, v_c) averaged over the period whose command is ``v_ref_abc``."""
        va, vb, vc = v_ref_abc
        ia, ib, ic = i_meas_abc
        if not math.isfinite(va + vb + vc + ia + ib + ic):
            check_finite("inverter input voltage_command", va, vb, vc)
            check_finite("inverter input phase_currents (dead-time sign)", ia, ib, ic)
        if self.tripped:
            return (0.0, 0.0, 0.0)
        # |i_s|^2 of the amplitude-invariant Clarke vector: alpha = (2/3)(ia - (ib + ic)/2)
        alpha = (2.0 / 3.0) * (ia - 0.5 * (ib + ic))
        d = ib - ic
        if alpha * alpha + d * d * (1.0 / 3.0) > self._i_trip2:
            self.trip(math.sqrt(alpha * alpha + d * d / 3.0))
            return (0.0, 0.0, 0.0)
        hi = max(va, vb, vc)
        lo = min(va, vb, vc)
        v0 = -0.5 * (hi + lo)
        span = hi - lo
        ua, ub, uc = va + v0, vb + v0, vc + v0
        self.limited = span > self.V_dc
        if self.limited:
            k = self.V_dc / span
            ua, ub, uc = k * ua, k * ub, k * uc
        e = self.dv_dead + self.V_on
        if e:
            band = self.i_band
            ua -= e * _sgn(ia, band)
            ub -= e * _sgn(ib, band)
            uc -= e * _sgn(ic, band)
        m = (ua + ub + uc) / 3.0
        return (ua - m, ub - m, uc - m)

    def trip(self, i_abs: float) -> None:
        """Latch the over-current trip (zero voltage from now on)."""
        self.tripped = True
        self.limited = False
        self.trip_message = (
            f"inverter over-current trip: |i_s| = {i_abs:.3f} A > trip level {self.i_trip:.3f} A "
            f"(inverter.trip_ratio = {self.par.trip_ratio:g} x controller.I_max = "
            f"{self.I_max:g} A); output voltage zero from then on"
        )


def dead_time_compensation(
    i_meas_abc: tuple[float, float, float], dv: float, band: float
) -> tuple[float, float, float]:
    """Phase-to-neutral voltage that cancels a pole error of -sgn(i)·dv (controller side)."""
    sa, sb, sc = (_sgn(i, band) for i in i_meas_abc)
    m = (sa + sb + sc) / 3.0
    return (dv * (sa - m), dv * (sb - m), dv * (sc - m))


class CurrentSensor:
    """Three phase-current sensors with noise, offset and quantisation (seeded)."""

    _BLOCK = 4096

    def __init__(
        self,
        noise_std: float = 0.0,
        offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        quantum: float = 0.0,
        seed: int = 1,
    ) -> None:
        for name, v in (("sensor.noise_std", noise_std), ("sensor.quantum", quantum)):
            if not (v >= 0.0 and np.isfinite(v)):
                raise ParameterError(f"{name} = {v!r}: must be a finite number >= 0")
        if np.ndim(offset) != 1 or len(offset) != 3 or not all(np.isfinite(offset)):
            raise ParameterError(f"sensor.offset = {offset!r}: must be 3 finite numbers")
        self.noise_std = float(noise_std)
        self.offset = tuple(float(o) for o in offset)
        self.quantum = float(quantum)
        self._rng = np.random.default_rng(seed)
        self._noise: list = []
        self._n = 0
        self.ideal = self.noise_std == 0.0 and self.quantum == 0.0 and not any(self.offset)

    @classmethod
    def from_spec(cls, spec: SensorSpec) -> CurrentSensor:
        """From a scenario's :class:`~imdrive_ros.core.scenario.SensorSpec`."""
        return cls(spec.noise_std, spec.offset, spec.quantum, spec.seed)

    def _next_noise(self) -> tuple[float, float, float]:
        if self._n == len(self._noise):
            self._noise = (self._rng.standard_normal((self._BLOCK, 3)) * self.noise_std).tolist()
            self._n = 0
        r = self._noise[self._n]
        self._n += 1
        return r

    def measure(self, i_abc: tuple[float, float, float]) -> tuple[float, float, float]:
        if self.ideal:
            return i_abc
        oa, ob, oc = self.offset
        a, b, c = i_abc
        if self.noise_std:
            na, nb, nc = self._next_noise()
            a, b, c = a + oa + na, b + ob + nb, c + oc + nc
        else:
            a, b, c = a + oa, b + ob, c + oc
        q = self.quantum
        if q:
            a, b, c = round(a / q) * q, round(b / q) * q, round(c / q) * q
        return (a, b, c)

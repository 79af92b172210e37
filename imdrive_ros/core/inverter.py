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
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ._kernels import jit
from .errors import INPUT, ParameterError, check_finite
from .params import InverterParams

if TYPE_CHECKING:
    from .scenario import SensorSpec


# Inverter state (the latched trip and the last period's limit flag) and constants.
class InverterState(NamedTuple):
    tripped: int = 0
    limited: int = 1


INVERTER_STATE = InverterState()


class InverterConst(NamedTuple):
    V_dc: int = 0
    dv_dead: int = 1
    V_on: int = 2
    i_band: int = 3
    i_trip2: int = 4


INVERTER_CONST = InverterConst()


# Sensor constants: ideal (1: pass the current through), noise (1: add the next noise row),
# the per-phase offsets and the quantum (0: none).
class SensorConst(NamedTuple):
    ideal: int = 0
    noise: int = 1
    off_a: int = 2
    off_b: int = 3
    off_c: int = 4
    quantum: int = 5


SENSOR_CONST = SensorConst()


def sgn_band_py(i, band):
    """sgn(i), linear within ±band (the dead-time effect fades at the zero crossing)."""
    if i >= band:
        return 1.0
    if i <= -band:
        return -1.0
    return i / band


sgn_band = jit(sgn_band_py)


def phase_extremes_py(va, vb, vc):
    """(max, min) of a phase triple as CPython's builtins pick them (the first of equal
    values): the min-max zero-sequence injection v0 = -(max + min)/2 of the inverter and of
    the carrier plant's pole references."""
    hi = va
    if vb > hi:
        hi = vb
    if vc > hi:
        hi = vc
    lo = va
    if vb < lo:
        lo = vb
    if vc < lo:
        lo = vc
    return hi, lo


phase_extremes = jit(phase_extremes_py, inline=True)


def inverter_step_py(st, c, va, vb, vc, ia, ib, ic):
    """One period of the inverter (module docstring, steps 1-4, and the trip) for finite
    inputs; mutates ``st``. Returns (v_a, v_b, v_c, i_trip): i_trip = |i_s| when this period
    tripped, else -1."""
    if st[INVERTER_STATE.tripped] != 0.0:
        return 0.0, 0.0, 0.0, -1.0
    # |i_s|^2 of the amplitude-invariant Clarke vector: alpha = (2/3)(ia - (ib + ic)/2)
    alpha = (2.0 / 3.0) * (ia - 0.5 * (ib + ic))
    d = ib - ic
    if alpha * alpha + d * d * (1.0 / 3.0) > c[INVERTER_CONST.i_trip2]:
        st[INVERTER_STATE.tripped] = 1.0
        st[INVERTER_STATE.limited] = 0.0
        return 0.0, 0.0, 0.0, math.sqrt(alpha * alpha + d * d / 3.0)
    hi, lo = phase_extremes(va, vb, vc)
    v0 = -0.5 * (hi + lo)  # the min-max zero-sequence injection
    span = hi - lo
    ua = va + v0
    ub = vb + v0
    uc = vc + v0
    limited = span > c[INVERTER_CONST.V_dc]
    st[INVERTER_STATE.limited] = 1.0 if limited else 0.0
    if limited:
        k = c[INVERTER_CONST.V_dc] / span
        ua = k * ua
        ub = k * ub
        uc = k * uc
    e = c[INVERTER_CONST.dv_dead] + c[INVERTER_CONST.V_on]
    if e != 0.0:
        band = c[INVERTER_CONST.i_band]
        ua -= e * sgn_band(ia, band)
        ub -= e * sgn_band(ib, band)
        uc -= e * sgn_band(ic, band)
    m = (ua + ub + uc) / 3.0
    return ua - m, ub - m, uc - m, -1.0


inverter_step = jit(inverter_step_py)


def dead_time_comp_py(ia, ib, ic, dv, band):
    """Phase-to-neutral voltage that cancels a pole error of -sgn(i)·dv (controller side)."""
    sa = sgn_band(ia, band)
    sb = sgn_band(ib, band)
    sc = sgn_band(ic, band)
    m = (sa + sb + sc) / 3.0
    return dv * (sa - m), dv * (sb - m), dv * (sc - m)


dead_time_comp = jit(dead_time_comp_py)


def sensor_measure_py(c, a, b, cc, na, nb, nc):
    """The measured phase currents: Q(i + offset + noise) (module docstring); the noise
    (na, nb, nc) is the sensor's next row when ``c[SC.noise]`` is set."""
    if c[SENSOR_CONST.ideal] != 0.0:
        return a, b, cc
    if c[SENSOR_CONST.noise] != 0.0:
        a = a + c[SENSOR_CONST.off_a] + na
        b = b + c[SENSOR_CONST.off_b] + nb
        cc = cc + c[SENSOR_CONST.off_c] + nc
    else:
        a = a + c[SENSOR_CONST.off_a]
        b = b + c[SENSOR_CONST.off_b]
        cc = cc + c[SENSOR_CONST.off_c]
    q = c[SENSOR_CONST.quantum]
    if q != 0.0:  # round() is Python's half to even in numba too (tested)
        a = round(a / q) * q
        b = round(b / q) * q
        cc = round(cc / q) * q
    return a, b, cc


sensor_measure = jit(sensor_measure_py)


class Inverter:
    """Turns the phase voltage command into applied phase-to-neutral voltages."""

    def __init__(
        self, par: InverterParams, T_s: float, I_max: float | None = None, ideal: bool = False
    ):
        self.par = par
        self.V_dc = par.V_dc
        # average pole-voltage error of the dead time, and the device drop (none when
        # ``ideal``: the plant switches and applies them, carrier PWM)
        self.dv_dead = 0.0 if ideal else par.V_dc * par.t_d / T_s
        self.V_on = 0.0 if ideal else par.V_on
        self.i_band = par.i_band
        # over-current trip level (inf: no trip) and its latch
        self.I_max = I_max
        self.i_trip = math.inf if I_max is None else par.trip_ratio * I_max
        self._c = np.array(
            [self.V_dc, self.dv_dead, self.V_on, self.i_band, self.i_trip * self.i_trip]
        )
        self._st = np.zeros(len(INVERTER_STATE))
        self.trip_message = ""
        self._step = inverter_step

    @property
    def state(self) -> np.ndarray:
        """The state vector (layout :data:`INVERTER_STATE`: the trip latch, the limit flag),
        the array itself (analysis/stability/closed.py saves and restores it)."""
        return self._st

    @property
    def constants(self) -> np.ndarray:
        """The constant vector its kernel runs on (layout :data:`INVERTER_CONST`), the array
        itself (the fused loop's)."""
        return self._c

    @property
    def tripped(self) -> bool:
        """The over-current trip has latched."""
        return bool(self._st[INVERTER_STATE.tripped])

    @property
    def limited(self) -> bool:
        """The last period hit the linear-range limit."""
        return bool(self._st[INVERTER_STATE.limited])

    def step(
        self, v_ref_abc: tuple[float, float, float], i_meas_abc: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        """Applied (v_a, v_b, v_c) averaged over the period whose command is ``v_ref_abc``."""
        va, vb, vc = v_ref_abc
        ia, ib, ic = i_meas_abc
        if not math.isfinite(va + vb + vc + ia + ib + ic):
            check_finite(INPUT.inv_v, va, vb, vc)
            check_finite(INPUT.inv_i, ia, ib, ic)
        ua, ub, uc, i_trip = self._step(self._st, self._c, va, vb, vc, ia, ib, ic)
        if i_trip >= 0.0:
            self.trip(i_trip)
        return (ua, ub, uc)

    def trip(self, i_abs: float) -> None:
        """Latch the over-current trip (zero voltage from now on)."""
        self._st[INVERTER_STATE.tripped] = 1.0
        self._st[INVERTER_STATE.limited] = 0.0
        self.trip_message = (
            f"inverter over-current trip: |i_s| = {i_abs:.3f} A > trip level {self.i_trip:.3f} A "
            f"(inverter.trip_ratio = {self.par.trip_ratio:g} x controller.I_max = "
            f"{self.I_max:g} A); output voltage zero from then on"
        )


def dead_time_compensation(
    i_meas_abc: tuple[float, float, float], dv: float, band: float
) -> tuple[float, float, float]:
    """Phase-to-neutral voltage that cancels a pole error of -sgn(i)·dv (controller side)."""
    return dead_time_comp(*i_meas_abc, dv, band)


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
        self._noise = np.zeros((0, 3))  # the block of noise rows in use, and as floats
        self._rows: list[Any] | None = []
        self._n = 0  # rows of the block used
        self.ideal = self.noise_std == 0.0 and self.quantum == 0.0 and not any(self.offset)
        self._c = np.array(
            [float(self.ideal), float(self.noise_std != 0.0), *self.offset, self.quantum]
        )
        self._measure = sensor_measure

    @classmethod
    def from_spec(cls, spec: SensorSpec) -> CurrentSensor:
        """From a scenario's :class:`~imdrive_ros.core.scenario.SensorSpec`."""
        return cls(spec.noise_std, spec.offset, spec.quantum, spec.seed)

    def _draw(self) -> None:
        self._noise = self._rng.standard_normal((self._BLOCK, 3)) * self.noise_std
        self._rows = None  # as Python floats once the stepwise path takes a row (35 ms a
        self._n = 0  # block: the fused loop reads the array and never needs them)

    def _next_noise(self) -> tuple[float, float, float]:
        if self._n == len(self._noise):
            self._draw()
        if self._rows is None:
            self._rows = self._noise.tolist()
        na, nb, nc = self._rows[self._n]
        self._n += 1
        return na, nb, nc

    def noise_rows(self, n: int) -> np.ndarray:
        """The noise rows of the next ``n`` measurements, taken as ``n`` calls of
        :meth:`measure` take them (the same blocks from the seeded generator): the fused loop
        reads them from this array. Empty without noise."""
        if not self.noise_std:
            return np.zeros((0, 3))
        parts = []
        while n > 0:
            if self._n == len(self._noise):
                self._draw()
            take = min(n, len(self._noise) - self._n)
            parts.append(self._noise[self._n : self._n + take])
            self._n += take
            n -= take
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    @property
    def constants(self) -> np.ndarray:
        """The constant vector its kernel runs on (layout :data:`SENSOR_CONST`), the array
        itself (the fused loop's)."""
        return self._c

    def snapshot(self) -> tuple:
        """The generator's and the block's state (:meth:`restore` puts it back)."""
        return (self._rng.bit_generator.state, self._noise, self._rows, self._n)

    def restore(self, snap: tuple) -> None:
        self._rng.bit_generator.state, self._noise, self._rows, self._n = snap

    def measure(self, i_abc: tuple[float, float, float]) -> tuple[float, float, float]:
        if self.ideal:
            return i_abc
        na, nb, nc = self._next_noise() if self.noise_std else (0.0, 0.0, 0.0)
        return self._measure(self._c, *i_abc, na, nb, nc)

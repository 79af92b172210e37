"""References of a live run: commands clamped and ramp-limited (docs/design.md §7.6).

A live run (``imdrive launch --live``) takes its speed reference and load torque from
commands that come at any rate; at each sample boundary the run owner takes the latest
command and shapes it here, once per sample, so the references it publishes (and the bag
records) are all that an offline re-simulation needs:

    ω_c   = clip(ω_cmd, ±ω_max),        ω_max = 1.5·ω_rated                     (L1)
    T_c   = clip(T_cmd, ±T_max),        T_max = the controller's torque limit     (L2)
    x_k   = x_{k−1} + clip(x_c − x_{k−1}, ±r·T_s)   (x_k = x_c once within a step) (L3)

with x_{−1} = 0 and the rates r of (L3) from the motor and controller data:
a_max = T_max/(2J) for the speed (half the torque limit accelerates the inertia, the
other half is left for the load and the speed PI's transient) and α_s·T_max for the load
torque (a change the speed loop, bandwidth α_s, can follow).
"""

from __future__ import annotations

import math

from .dsfoc import DSFOC
from .params import Params


def _toward(x: float, target: float, step: float) -> float:
    """(L3): one ramp step of at most ``step`` from x toward ``target`` (exactly the
    target once within a step)."""
    d = target - x
    if d > step:
        return x + step
    if d < -step:
        return x - step
    return target


class LiveReferences:
    """Shapes the latest commands into the references of one sample, (L1)-(L3)."""

    def __init__(self, params: Params):
        m = params.motor
        T_s = params.drive.T_s
        self.w_max = 1.5 * m.w_m_rated
        self.T_max = DSFOC(params).T_lim
        self.a_max = self.T_max / (2.0 * m.J)  # rad/s^2
        self.dT_max = params.controller.alpha_s * self.T_max  # N m/s
        self.dw_step = self.a_max * T_s
        self.dT_step = self.dT_max * T_s
        self.w_ref = 0.0
        self.T_L = 0.0

    @staticmethod
    def check(name: str, value: float) -> str | None:
        """None if ``value`` is a usable command, else the reason (non-finite)."""
        return None if math.isfinite(value) else f"{name} = {value!r}: must be finite"

    def step(self, w_cmd: float, T_cmd: float) -> tuple[float, float]:
        """The references (w_m_ref, T_L) of the next sample from the latest commands."""
        w_c = min(max(w_cmd, -self.w_max), self.w_max)
        T_c = min(max(T_cmd, -self.T_max), self.T_max)
        self.w_ref = _toward(self.w_ref, w_c, self.dw_step)
        self.T_L = _toward(self.T_L, T_c, self.dT_step)
        return self.w_ref, self.T_L

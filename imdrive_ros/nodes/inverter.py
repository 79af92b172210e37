"""``inverter``: voltage command -> applied phase voltages (core InverterBlock).

Subscribes /controller/voltage_command stamped t_{k+1} and /motor/phase_currents stamped
t_k (dead-time sign from the measured currents of the previous sample, as in
``lockstep_sample``) and publishes /inverter/phase_voltages stamped t_{k+1}. The applied
v_0 answers the zero command v*_0 with zero current (i_{-1} = 0). With
``controller.delay = 0`` command, current and output all carry t_k.

Over-current trip (``inverter.trip_ratio * controller.I_max``, core ``Inverter``): the
sample whose measured current trips publishes zero voltage, then the node aborts the run
on /drive/run (``aborted``, by ``inverter``, the reason names the current and the level),
so every node stops at once, and exits with code 3 (a drive fault). ``/diagnostics``
carries ``tripped`` and ``trip`` (the message), level ERROR once tripped.
"""

from __future__ import annotations

import sys
from typing import Any

from .. import topics as T
from ..core.lockstep import ZERO3, InverterBlock
from ..wire import cdr_vector3_stamped
from .base import DriveNode
from .diagnostics import ERROR, OK
from .params import load_scenario_param
from .ports import Abc
from .runtime import node_main


class InverterNode(DriveNode):
    NAME = "inverter"

    def __init__(self, name: str | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.delay = self.params.controller.delay
        self.first_sample(-self.delay)  # sample -1 turns v*_0 into v_0
        scenario = load_scenario_param(self, required=False)
        carrier = scenario is not None and scenario.plant.pwm is not None  # the plant switches
        self.block = InverterBlock(self.params, carrier=carrier)
        InverterBlock(self.params, carrier=carrier).step(ZERO3, ZERO3)  # load the compiled
        # kernel now (measured: else the first sample of a run takes ~0.3 s)
        self.input(T.VOLTAGE_COMMAND, "xyz", self.limits.voltage, offset=self.delay)
        cur = self.input(T.PHASE_CURRENTS, "xyz", self.limits.current)
        if self.delay:
            cur.prefill(-1, ZERO3)
        self.pub_v = self.output(T.PHASE_VOLTAGES)

    def last_sample(self, n: int) -> int:
        return n - 1 - self.delay

    def health(self) -> tuple[bytes, str, list]:
        tripped = self.block.tripped
        values = [("tripped", str(tripped).lower()), ("trip", self.block.trip_message)]
        return (ERROR, self.block.trip_message, values) if tripped else (OK, "", values)

    def step(self, k: int, v_ref_abc: Abc, i_meas_abc: Abc) -> None:
        v = self.block.step(v_ref_abc, i_meas_abc)
        self.pub_v(cdr_vector3_stamped((k + self.delay) * self.dt, T.FRAME_ABC, *v))
        if self.block.tripped:
            self.fault(f"sample {k} (t = {k * self.dt * 1e-9:.4f} s): {self.block.trip_message}")


def main(argv: list[str] | None = None) -> int:
    return node_main([InverterNode], argv)


if __name__ == "__main__":
    sys.exit(main())

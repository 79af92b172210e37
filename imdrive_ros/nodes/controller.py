"""``controller``: DSFOC (core ControllerBlock), parameter ``mode: sensorless|sensored``.

Subscribes /motor/phase_currents, /drive/speed_reference, the speed feedback
(/estimator/joint_state sensorless, /motor/joint_state sensored) and, unless
``controller.flux_source = internal``, /estimator/rotor_flux for the orientation, all
stamped t_k; publishes /controller/voltage_command stamped t_{k+1} (one-sample delay;
t_k with ``controller.delay = 0``). The zero command v*_0 goes out at the start. While an
input stays rejected for ``lockstep.max_invalid`` samples the command is zero (safe state;
``/diagnostics`` says so, level WARN).
"""

from __future__ import annotations

import sys
from typing import Any

from .. import topics as T
from ..core.errors import ParameterError
from ..core.lockstep import ZERO3, ControllerBlock
from ..core.registry import estimator_info
from ..wire import cdr_vector3_stamped
from .base import DriveNode
from .diagnostics import OK, WARN
from .ports import Abc, AlphaBeta, One
from .runtime import node_main


class ControllerNode(DriveNode):
    NAME = "controller"

    def __init__(self, name: str | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        mode = self.node_param(
            "mode",
            "sensorless",
            "speed feedback: sensorless = /estimator/joint_state, sensored = /motor/joint_state",
            choices=("sensorless", "sensored"),
        )
        p = self.params
        if mode == "sensorless" and estimator_info(p.estimator.type).needs_speed:
            raise ParameterError(
                f"estimator.type = {p.estimator.type!r}: needs the measured "
                "speed, it cannot run a sensorless drive (mode:=sensored)"
            )
        self.delay = p.controller.delay
        self.block = ControllerBlock(p)
        ControllerBlock(p).step(ZERO3, 0.0, 0.0, 0j)  # load the compiled kernel now
        lim = self.limits
        self.input(T.PHASE_CURRENTS, "xyz", lim.current)
        self.input(T.SPEED_REFERENCE, "velocity", lim.speed)
        self.input(
            T.MOTOR_JOINT_STATE if mode == "sensored" else T.EST_JOINT_STATE, "velocity", lim.speed
        )
        if p.controller.flux_source == "estimator":
            self.input(T.EST_ROTOR_FLUX, "xy", lim.flux)
        self.pub_v = self.output(T.VOLTAGE_COMMAND)
        self.safe = False

    def last_sample(self, n: int) -> int:
        return n - 1 - self.delay

    def on_start(self) -> None:
        if self.delay:
            self.pub_v(cdr_vector3_stamped(0, T.FRAME_ABC, *ZERO3))

    def health(self) -> tuple[bytes, str, list]:
        values = [("safe state", str(self.safe).lower())]
        if self.safe:
            return WARN, "zero voltage (safe state): inputs invalid", values
        return OK, "", values

    def step(
        self, k: int, i_abc: Abc, w_ref: One, w_fb: One, psi_r: AlphaBeta = (0.0, 0.0)
    ) -> None:
        bad = [p.topic for p in self.ports if p.held_run >= self.max_invalid]
        if bad and not self.safe:
            self.get_logger().error(
                f"sample {k}: {', '.join(bad)} invalid for "
                f"{self.max_invalid} samples: zero voltage (safe state)"
            )
        elif self.safe and not bad:
            self.get_logger().warning(f"sample {k}: inputs valid again, leaving the safe state")
        self.safe = bool(bad)
        v = ZERO3 if bad else self.block.step(i_abc, w_ref[0], w_fb[0], complex(*psi_r))
        self.pub_v(cdr_vector3_stamped((k + self.delay) * self.dt, T.FRAME_ABC, *v))


def main(argv: list[str] | None = None) -> int:
    return node_main([ControllerNode], argv)


if __name__ == "__main__":
    sys.exit(main())

"""``estimator``: the estimator of ``estimator.type`` (core EstimatorBlock: ASMO, ...).

Subscribes /motor/phase_currents stamped t_k, the voltage of ``estimator.voltage_source``
(command: /controller/voltage_command, applied: /inverter/phase_voltages) and, only for an
estimator that needs it, the measured speed /motor/joint_state. Sample k runs
``predict(v_{k-1})`` then ``correct(i_k)`` (the offline order, split at the sample
boundary, so it works for either controller delay) and publishes /estimator/joint_state,
/estimator/rotor_flux stamped t_k, /estimator/rotor_resistance, /estimator/stator_current,
/estimator/stator_flux, /estimator/rotor_current stamped t_k for every ``telemetry.every``-th
k (they feed nothing in the loop), and /estimator/health when it changes.

**Health** on ``/diagnostics``: the lock-step counters of every node plus ``gate open``
and ``gate`` (the estimator's reason); WARN while the adaptation gate is closed.

**Gains while running.** The ``estimator.*`` gains (every ``estimator.`` name except
``type`` and ``voltage_source``) of an estimator that can take new gains while running
(one with ``set_params``: the ASMO) can be set through the standard parameter
services (``ros2 param set /estimator estimator.K1 9000.0``, ``set_parameters_atomically``
for several at once). A change is validated like a params file (the SPECS rule of the
name, then the cross rules and the estimator's own, e.g. the ASMO's gain condition 2 and
load-torque schedule, by building an estimator of the new set) against the running set
plus the changes accepted before it, and refused with that rule's message when it breaks
one. An accepted change is applied at the next sample boundary (after the
prediction into t_k, before the correction with i_k): the ASMO's constant vector is
rebuilt from the new parameter set, its states are kept. ``gain_changes`` lists
``(k, {name: value})`` as applied; the log says the same.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

from .. import topics as T
from ..core.errors import ParameterError
from ..core.lockstep import EstimatorBlock
from ..core.observers.base import is_lost_track
from ..core.params import SPECS, Params, check_value
from ..core.registry import make_estimator
from ..wire import JOINT, cdr_joint_state, cdr_vector3_stamped, health_message
from .base import DriveNode
from .diagnostics import OK, WARN
from .ports import Abc, One
from .runtime import node_main

# estimator gains that may change while running (structure, i.e. the type and which voltage
# topic is subscribed, may not)
RUNTIME_GAINS = frozenset(
    n
    for n in SPECS
    if n.startswith("estimator.") and n not in ("estimator.type", "estimator.voltage_source")
)


class EstimatorNode(DriveNode):
    NAME = "estimator"
    OUTPUTS = (  # every sample, the health on change only
        T.EST_JOINT_STATE,
        T.EST_ROTOR_FLUX,
        T.EST_ROTOR_RESISTANCE,
        T.EST_STATOR_CURRENT,
        T.EST_STATOR_FLUX,
        T.EST_ROTOR_CURRENT,
        T.EST_HEALTH,
    )

    def __init__(self, name: str | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        p = self.params
        self.block = EstimatorBlock(p)
        warm = EstimatorBlock(p)  # load compiled kernels and the typestore now
        warm.correct((0.0, 0.0, 0.0), 0.0)
        warm.predict((0.0, 0.0, 0.0))
        health_message(0, True, "ok")
        lim = self.limits
        self.input(T.PHASE_CURRENTS, "xyz", lim.current)
        applied = p.estimator.voltage_source == "applied"
        self.volt = self.input(
            T.PHASE_VOLTAGES if applied else T.VOLTAGE_COMMAND, "xyz", lim.voltage, offset=-1
        )
        self.k0 = 0  # the first sample: no prediction into it
        self.volt.prefill(self.k0, (0.0, 0.0, 0.0))
        if self.block.needs_speed:
            self.input(T.MOTOR_JOINT_STATE, "velocity", lim.speed)
        self.pubs = [self.output(t) for t in self.OUTPUTS]
        self.every = self.telemetry_every()
        self._health_obj: str | None = None
        self._health: tuple[bool, str] | None = None
        self.tunable = hasattr(self.block.estimator, "set_params")  # new gains while running
        self._pending: dict[str, Any] = {}  # accepted gain changes, applied at the next sample
        self.gain_changes: list[tuple[int, dict]] = []

    def start_at(self, k0: int) -> None:
        """Start at sample ``k0`` instead of 0 (before the run starts; a replayed window):
        no prediction into it, as offline."""
        self.first_sample(k0)
        self.k0 = k0
        self.volt.buf.clear()
        self.volt.prefill(k0, (0.0, 0.0, 0.0))  # offset -1: the slot of v_{k0-1}

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        if (
            not self._running_params
            or not params
            or any(p.name not in RUNTIME_GAINS for p in params)
        ):
            return super().on_set_parameters(params)
        changes = {}
        try:
            if not self.tunable:
                raise ParameterError(
                    f"estimator.type = {self.params.estimator.type!r}: its gains cannot "
                    "change while running (restart with a params file)"
                )
            for p in params:
                changes[p.name] = check_value(p.name, p.value)
            new = Params.from_flat({**self.params.flat(), **self._pending, **changes})
            make_estimator(new)  # the estimator's own rules (ASMO: gain condition 2, ...)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=f"refused: {exc}")
        self._pending.update(changes)
        return SetParametersResult(successful=True)

    def _apply_gains(self, k: int) -> None:
        changes, self._pending = self._pending, {}
        new = Params.from_flat({**self.params.flat(), **changes})
        self.block.set_params(new)
        self.params = new
        self.gain_changes.append((k, changes))
        self.get_logger().info(
            f"sample {k} (t = {k * self.dt * 1e-9:.4f} s): estimator gains "
            "applied: " + ", ".join(f"{n} = {v!r}" for n, v in changes.items())
        )

    def health(self) -> tuple[bytes, str, list]:
        if self._health is None:
            return OK, "", [("gate open", "unknown"), ("gate", "no sample yet")]
        gate_open, reason = self._health
        values = [("gate open", str(gate_open).lower()), ("gate", reason)]
        if is_lost_track(reason):
            return WARN, reason, values
        return (OK, "", values) if gate_open else (WARN, f"gate closed: {reason}", values)

    def step(self, k: int, i_abc: Abc, v_abc: Abc, w_m: One = (math.nan,)) -> None:
        if k != self.k0:
            self.block.predict(v_abc)
        if self._pending:  # sample boundary t_k
            self._apply_gains(k)
        e = self.block.correct(i_abc, w_m[0])
        t = k * self.dt
        ab, hyp = T.FRAME_AB, math.hypot
        joint, flux, rr, cur, sflux, rcur, health = self.pubs
        p, i, s, ir = e.psi_r_ab, e.i_s_ab, e.psi_s_ab, e.i_r_ab
        joint(cdr_joint_state(t, JOINT, e.theta_m, e.w_m, e.T_e))
        flux(cdr_vector3_stamped(t, ab, p.real, p.imag, hyp(p.real, p.imag)))
        if not k % self.every:  # telemetry.every: these feed nothing in the loop
            rr(cdr_vector3_stamped(t, "", e.R_r, 0.0, 0.0))
            cur(cdr_vector3_stamped(t, ab, i.real, i.imag, hyp(i.real, i.imag)))
            sflux(cdr_vector3_stamped(t, ab, s.real, s.imag, hyp(s.real, s.imag)))
            rcur(cdr_vector3_stamped(t, ab, ir.real, ir.imag, hyp(ir.real, ir.imag)))
        if e.health is not self._health_obj:  # as sim.simulate records it: on change
            if self._health != (e.gate_open, e.health):
                self._health = (e.gate_open, e.health)
                health(health_message(t, e.gate_open, e.health))
            self._health_obj = e.health


def main(argv: list[str] | None = None) -> int:
    return node_main([EstimatorNode], argv)


if __name__ == "__main__":
    sys.exit(main())

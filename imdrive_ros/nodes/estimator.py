"""``estimator``: the estimator of ``estimator.type`` (core EstimatorBlock: ASMO, ...).

Subscribes /motor/phase_currents stamped t_k, the voltage of ``estimator.voltage_source``
(command: /controller/voltage_command, applied: /inverter/phase_voltages) and, only for an
estimator that needs it, the measured speed /motor/joint_state. Sample k runs
``predict(v_{k-1})`` then ``correct(i_k)`` (the offline order, split at the sample
boundary, so it works for either controller delay) and publishes /estimator/joint_state,
/estimator/rotor_flux, /estimator/rotor_resistance, /estimator/stator_current,
/estimator/stator_flux stamped t_k, and /estimator/health when it changes.
"""

from __future__ import annotations

import math
import sys

from .. import topics as T
from ..bag import cdr_joint_state, cdr_vector3_stamped
from ..core.lockstep import EstimatorBlock
from ..recording import JOINT, health_message
from .lockstep import DriveNode, node_main


class EstimatorNode(DriveNode):
    NAME = "estimator"

    def __init__(self, name=None, **kw):
        super().__init__(name, **kw)
        p = self.params
        self.block = EstimatorBlock(p)
        warm = EstimatorBlock(p)                   # load compiled kernels and the typestore now
        warm.correct((0.0, 0.0, 0.0), 0.0)
        warm.predict((0.0, 0.0, 0.0))
        health_message(0, True, "ok")
        lim = self.limits
        self.input(T.PHASE_CURRENTS, "xyz", lim.current)
        applied = p.estimator.voltage_source == "applied"
        volt = self.input(T.PHASE_VOLTAGES if applied else T.VOLTAGE_COMMAND, "xyz",
                          lim.voltage, offset=-1)
        volt.prefill(0, (0.0, 0.0, 0.0))        # no prediction before sample 0
        if self.block.needs_speed:
            self.input(T.MOTOR_JOINT_STATE, "velocity", lim.speed)
        out = self.output
        self.pubs = [out(t) for t in (T.EST_JOINT_STATE, T.EST_ROTOR_FLUX, T.EST_ROTOR_RESISTANCE,
                                      T.EST_STATOR_CURRENT, T.EST_STATOR_FLUX, T.EST_HEALTH)]
        self._health_obj = None
        self._health = None

    def step(self, k, i_abc, v_abc, w_m=(math.nan,)) -> None:
        if k:
            self.block.predict(v_abc)
        e = self.block.correct(i_abc, w_m[0])
        t = k * self.dt
        ab, hyp = T.FRAME_AB, math.hypot
        joint, flux, rr, cur, sflux, health = self.pubs
        p, i, s = e.psi_r_ab, e.i_s_ab, e.psi_s_ab
        joint(cdr_joint_state(t, JOINT, e.theta_m, e.w_m, e.T_e))
        flux(cdr_vector3_stamped(t, ab, p.real, p.imag, hyp(p.real, p.imag)))
        rr(cdr_vector3_stamped(t, "", e.R_r, 0.0, 0.0))
        cur(cdr_vector3_stamped(t, ab, i.real, i.imag, hyp(i.real, i.imag)))
        sflux(cdr_vector3_stamped(t, ab, s.real, s.imag, hyp(s.real, s.imag)))
        if e.health is not self._health_obj:   # as sim.simulate records it: on change
            if self._health != (e.gate_open, e.health):
                self._health = (e.gate_open, e.health)
                health(health_message(t, e.gate_open, e.health))
            self._health_obj = e.health


def main(argv=None) -> int:
    return node_main([EstimatorNode], argv)


if __name__ == "__main__":
    sys.exit(main())

"""``plant``: the motor, its mechanics and the phase-current sensors (core PlantBlock).

Subscribes /inverter/phase_voltages and /drive/load_torque stamped t_k, integrates
[t_k, t_{k+1}) and publishes i_{k+1}: /motor/phase_currents, /motor/joint_state,
/motor/rotor_flux (every ``telemetry.every``-th sample) and /clock (and, with a scenario
plant option on, its truth topics of topics.TRUTH, every sample; the switched voltages of
carrier PWM one sample behind, stamped at their period's start). Sample 0 (i_0) goes out
at the start of the run. The scenario's plant events and sensor errors apply as in the
offline simulator (in a live run too: there the scenario's references and end are not used).

    plant --ros-args --params-file config/seed_motor.yaml -p scenario:=S1
"""

from __future__ import annotations

import math
import sys
from typing import Any

from .. import topics as T
from ..core.inverter import CurrentSensor
from ..core.lockstep import PlantBlock
from ..wire import JOINT, cdr_clock, cdr_joint_state, cdr_vector3_stamped
from . import run_protocol as rp
from .base import DriveNode
from .params import load_scenario_param
from .ports import Abc, One
from .runtime import node_main


class PlantNode(DriveNode):
    NAME = "plant"

    def __init__(self, name: str | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.scenario = load_scenario_param(self)
        T_s = self.params.drive.T_s
        self.samples = self.scenario.n_samples(T_s)
        sensor = CurrentSensor.from_spec(self.scenario.sensor)
        self.block = PlantBlock(self.params, sensor, self.scenario.plant)
        PlantBlock(self.params).advance((0.0, 0.0, 0.0), 0.0)  # load the compiled kernel now
        self.events = self.scenario.plant_changes(T_s, self.params.motor)
        self.input(T.PHASE_VOLTAGES, "xyz", self.limits.voltage)
        self.input(T.LOAD_TORQUE, "torque_z", self.limits.torque)
        self.pub_i = self.output(T.PHASE_CURRENTS)
        self.pub_joint = self.output(T.MOTOR_JOINT_STATE)
        self.pub_flux = self.output(T.MOTOR_ROTOR_FLUX)
        self.pub_clock = self.output(T.CLOCK)
        # the plant options' truth, only with the option on (T.TRUTH); each entry: the
        # publisher, its frame, the samples back its stamp is (the switched voltages: the
        # period that ended now, stamped at its start) and the truth fields of x, y, z
        sig = self.block.machine.truth_signals()
        self.truth = [
            (
                self.output(topic),
                frame,
                int(topic == T.SWITCHED),
                sig[x],
                sig[y],
                None if z is None else sig[z],
            )
            for topic, (_, (x, y, z), frame) in T.TRUTH.items()
            if x in sig
        ]
        self.every = self.telemetry_every()

    def last_sample(self, n: int) -> int:
        return n - 2  # the advance of the last sample is never seen

    def on_start(self) -> None:
        if self.n != self.samples and self.n != rp.LIVE:  # live: the scenario's sensor and
            # plant events, its t_end is not used
            raise ValueError(
                f"the run has {self.n} samples, this node's scenario "
                f"{self.scenario.name} {self.samples}: give both the same scenario"
            )
        self.publish(0)

    def step(self, k: int, v_abc: Abc, T_L: One) -> None:
        self.block.advance(v_abc, T_L[0])
        self.publish(k + 1)

    def publish(self, k: int) -> None:
        if k in self.events:  # together, as the offline simulator (machine.changed)
            self.block.machine.apply_changes(self.events[k])
        out = self.block.output()
        t = k * self.dt
        p = out.psi_r_ab
        self.pub_i(cdr_vector3_stamped(t, T.FRAME_ABC, *out.i_meas_abc))
        self.pub_joint(cdr_joint_state(t, JOINT, out.theta_m, out.w_m, out.T_e))
        if not k % self.every:  # telemetry.every: feeds nothing in the loop
            self.pub_flux(
                cdr_vector3_stamped(t, T.FRAME_AB, p.real, p.imag, math.hypot(p.real, p.imag))
            )
        truth = out.truth
        if truth is not None:  # None without a truth option (self.truth is empty then)
            for pub, frame, back, x, y, z in self.truth:
                if k >= back:
                    vz = 0.0 if z is None else float(truth[z])
                    stamp = (k - back) * self.dt
                    pub(cdr_vector3_stamped(stamp, frame, float(truth[x]), float(truth[y]), vz))
        self.pub_clock(cdr_clock(t))


def main(argv: list[str] | None = None) -> int:
    return node_main([PlantNode], argv)


if __name__ == "__main__":
    sys.exit(main())

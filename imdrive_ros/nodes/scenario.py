"""``scenario``: speed reference and load torque of a scenario file; owns the run.

Publishes /drive/speed_reference (JointState, velocity only) and /drive/load_torque
(WrenchStamped, torque.z) every sample: sample 0 at the start, sample k+1 when the plant's
current i_k arrives. It starts the run once every node is matched (``lockstep.nodes``)
and ends it when the plant's last current has arrived (see ``nodes/base.py``).

    scenario --ros-args --params-file config/seed_motor.yaml -p scenario:=S1
"""

from __future__ import annotations

import sys
from typing import Any

from .. import topics as T
from ..wire import JOINT, LOAD_FRAME, cdr_joint_velocity, cdr_wrench_torque_z
from .base import RunOwner
from .params import load_scenario_param
from .ports import Abc
from .runtime import node_main


class ScenarioNode(RunOwner):
    NAME = "scenario"

    def __init__(self, name: str | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        sc = self.scenario = load_scenario_param(self)
        T_s = self.params.drive.T_s
        self.run_samples, self.run_name = sc.n_samples(T_s), sc.name
        self.w_ref = sc.speed_reference_samples(T_s).tolist()
        self.T_L = sc.load_torque_samples(T_s).tolist()
        self.input(T.PHASE_CURRENTS, "xyz", self.limits.current)
        self.pub_w = self.output(T.SPEED_REFERENCE)
        self.pub_T = self.output(T.LOAD_TORQUE)

    def on_start(self) -> None:
        self.publish(0)

    def step(self, k: int, _i_abc: Abc) -> None:
        n = self.n  # set by begin(), before the first step
        if n is not None and k + 1 < n:
            self.publish(k + 1)

    def publish(self, k: int) -> None:
        self.send(k, self.w_ref[k], self.T_L[k])

    def send(self, k: int, w_ref: float, T_L: float) -> None:
        """Publish the references of sample k (stamped t_k)."""
        t = k * self.dt
        self.pub_w(cdr_joint_velocity(t, JOINT, w_ref))
        self.pub_T(cdr_wrench_torque_z(t, LOAD_FRAME, T_L))


def main(argv: list[str] | None = None) -> int:
    return node_main([ScenarioNode], argv)


if __name__ == "__main__":
    sys.exit(main())

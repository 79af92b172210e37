"""``live``: the run owner of a live run: references from command topics, paced to the wall clock.

    live --ros-args --params-file config/seed_motor.yaml -p scenario:=S1 [-p live.rate:=1.0]
    imdrive launch --live [--rate F]

Like the ``scenario`` node it publishes /drive/speed_reference and /drive/load_torque stamped
t_k every sample (sample 0 at the start, sample k+1 when the plant's i_k arrives) and owns
the run, but the run goes until stopped (``/drive/run`` samples = 0) and the values come
from two command topics, any rate, any publisher (``ros2 topic pub``, Foxglove's Publish
panel through the viewer, another node):

* ``/drive/cmd/speed`` (``std_msgs/Float64``): the mechanical speed command, rad/s;
* ``/drive/cmd/load_torque`` (``std_msgs/Float64``): the load torque command, N·m.

They are no lock-step inputs (not ports, not in the ready report: the run neither waits
for a publisher nor matches their stamps). At each sample boundary the latest command
received is taken, clamped and ramp-limited (core :class:`~imdrive_ros.core.live.LiveReferences`,
docs/design.md §7.6) and published: the references a bag records are thus all an offline
re-simulation needs. A non-finite command is refused (logged, the previous one stays).
The scenario (``scenario``) gives the plant's sensor errors and plant events only.

**Pacing.** Sample k+1 is published no earlier than ``t_go + (k+1)·T_s / live.rate`` of
wall time (at most ``live.rate`` times real time; the network may be slower). A run that
falls more than ``SLIP`` s behind that schedule is re-anchored (logged: ``behind the
wall-clock schedule``), so it never races to catch up.

**Stop.** SIGINT / SIGTERM to this node's process ends the run in order: the run gets
n = (next sample) + 2 samples (``/drive/run`` ``stopping``), every node steps up to its
last sample of it and exits 0, then the owner publishes ``ended``.
"""

from __future__ import annotations

import functools
import sys
import time
from typing import Any

from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from .. import topics as T
from ..core.live import LiveReferences
from . import run_protocol as rp
from .base import RUNNING
from .ports import Abc
from .runtime import node_main
from .scenario import ScenarioNode

CMD_SPEED, CMD_LOAD_TORQUE = T.CMD_SPEED, T.CMD_LOAD_TORQUE
CMD_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SLIP = 0.1  # s behind the schedule before it is re-anchored


class LiveNode(ScenarioNode):
    NAME = "live"

    def __init__(self, name: str | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.rate = self.node_param(
            "live.rate",
            1.0,
            "pacing: at most this multiple of real time (the wall clock)",
            lo=0.0,
            lo_open=True,
        )
        self.run_samples, self.run_name = rp.LIVE, "live"
        self.refs = LiveReferences(self.params)
        self.cmd = {CMD_SPEED: 0.0, CMD_LOAD_TORQUE: 0.0}
        self.commands = 0  # commands received (valid ones)
        self._cmd_subs = [
            self.create_subscription(Float64, t, functools.partial(self._on_cmd_msg, t), CMD_QOS)
            for t in T.COMMANDS
        ]
        self._anchor = (0, 0.0)  # (sample, wall time) of the schedule
        self.slips = 0

    def _on_cmd_msg(self, topic: str, msg: Float64) -> None:
        self._on_cmd(topic, msg.data)

    def _on_cmd(self, topic: str, value: float) -> None:
        why = LiveReferences.check(topic, value)
        if why:
            self.get_logger().warning(f"{why}; refused, the command stays {self.cmd[topic]!r}")
            return
        self.cmd[topic] = value
        self.commands += 1

    def on_start(self) -> None:
        self._anchor = (0, time.perf_counter())
        self.publish(0)

    def step(self, k: int, _i_abc: Abc) -> None:
        n = self.n  # set by begin(), before the first step
        if n == rp.LIVE or (n is not None and k + 1 < n):
            self.pace(k + 1)
            self.publish(k + 1)

    def pace(self, k: int) -> None:
        """Wait until sample k's wall time on the schedule (see the module docstring)."""
        k0, t0 = self._anchor
        due = t0 + (k - k0) * self.dt * 1e-9 / self.rate
        now = time.perf_counter()
        if now < due:
            time.sleep(due - now)
        elif now - due > SLIP:
            self._anchor = (k, now)
            self.slips += 1
            self.get_logger().warning(
                f"sample {k}: {now - due:.3f} s behind the wall-clock schedule (the network "
                f"runs slower than live.rate = {self.rate:g}x real time); re-anchored "
                f"({self.slips} time(s) so far)",
                throttle_duration_sec=5.0,
            )

    def publish(self, k: int) -> None:
        w_ref, T_L = self.refs.step(self.cmd[CMD_SPEED], self.cmd[CMD_LOAD_TORQUE])
        self.send(k, w_ref, T_L)

    def end_on_stop(self) -> bool:
        if self.state is not RUNNING or self.n != rp.LIVE:
            return False
        n = self.k + 2  # see run_protocol: every node can still reach its last sample
        self.run_samples = n
        self.run_pub.publish(rp.run_message(rp.STOPPING, n, self.dt, self.run_name))
        self.get_logger().info(
            f"stopping the live run: {n} samples (t_end = {(n - 1) * self.dt * 1e-9:.4f} s)"
        )
        self.end_at(n)
        return True

    def health(self) -> tuple[bytes, str, list]:
        values = [
            ("speed command", f"{self.cmd[CMD_SPEED]!r}"),
            ("load torque command", f"{self.cmd[CMD_LOAD_TORQUE]!r}"),
            ("commands", self.commands),
            ("schedule slips", self.slips),
            ("rate", f"{self.rate:g}"),
        ]
        return super().health()[:2] + (values,)


def main(argv: list[str] | None = None) -> int:
    return node_main([LiveNode], argv)


if __name__ == "__main__":
    sys.exit(main())

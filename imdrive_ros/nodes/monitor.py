"""The progress of a running network on one terminal line (``imdrive launch`` starts it).

    python -m imdrive_ros.nodes.monitor [--force] [--label NAME]

A light node: it subscribes to ``/drive/run`` (the run's start with the number of samples,
its end or abort) and ``/diagnostics`` (each drive node's ``sample`` about once a second of
wall time, :mod:`~imdrive_ros.nodes.diagnostics`), and draws ``samples done of total,
steps/s, ETA`` with :class:`imdrive_ros.progress.Progress` on stderr (only on a terminal,
unless ``--force``). Samples done = the smallest ``sample`` the drive nodes reported (the
lock-step is as far as its slowest node); steps/s = the slowest node's rate over its last
status period (a rate since the start would depend on when this node saw the start).
It ends by itself when the run ends or is
aborted, or on SIGINT / SIGTERM (exit code 0). It subscribes to no contract topic: the
lock-step never waits for it.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

from ..progress import Progress
from . import diagnostics as D
from . import run_protocol as rp
from .runtime import StopFlag, make_executor, use_dds_profile

SUFFIX = ": lock-step"  # the drive nodes' status names (DriveNode.diagnostic_status)


class MonitorNode(Node):
    """Follows /drive/run and /diagnostics; :meth:`draw` updates the progress line."""

    def __init__(
        self, enabled: bool | None = None, label: str = "", *, context: Context | None = None
    ) -> None:
        super().__init__("monitor", context=context)
        self.progress = Progress("launch", enabled)  # enabled None: if stderr is a terminal
        self.label = label
        self.samples: int | None = None  # of the run, from /drive/run
        self.state = "waiting"
        self.t_go: float | None = None
        self.sample: dict[str, int] = {}  # node -> its latest reported sample
        self.rate: dict[str, float] = {}  # node -> its steps/s over its last period
        self.first: tuple[float, int] | None = None  # (time, samples done) first seen
        self.create_subscription(DiagnosticArray, rp.RUN, self._on_run, rp.CONTROL_READER_QOS)
        self.create_subscription(DiagnosticArray, D.TOPIC, self._on_diagnostics, D.QOS)

    def _on_run(self, msg: DiagnosticArray) -> None:
        run = rp.parse_run(msg)
        if run is None:
            return
        if run.state == rp.RUNNING and self.state == "waiting":
            self.samples, self.state, self.t_go = run.samples, "running", time.monotonic()
            self.label = self.label or run.scenario
            self.progress = Progress(self.label, self.progress.enabled)  # time from the start
        elif run.state in (rp.ENDED, rp.ABORTED) and self.state == "running":
            self.draw(ended=run.state == rp.ENDED)
            if run.state == rp.ABORTED and self.progress.enabled:
                sys.stderr.write("\n")  # the line stays where the run stopped
            self.state = "over"
        elif run.state in (rp.ENDED, rp.ABORTED):
            self.state = "over"

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.endswith(SUFFIX):
                v = D.parse(st)
                name = st.name[: -len(SUFFIX)]
                if v.get("state") == "running" and v.get("sample", "").isdigit():
                    self.sample[name] = int(v["sample"])
                    self.rate[name] = float(v.get("steps/s") or 0.0)
                elif v.get("state") == "done":
                    self.sample[name] = self.samples or 0
                    self.rate.pop(name, None)
        if self.state == "running":
            if self.first is None and self.sample:
                self.first = (time.monotonic(), self.done())
            self.draw()

    def done(self) -> int:
        """Samples done: the slowest drive node's sample, within [0, samples] (a live run:
        unbounded)."""
        k = max(0, min(self.sample.values(), default=0))
        return k if self.samples == rp.LIVE else min(k, self.samples or 0)

    def draw(self, ended: bool = False) -> None:
        """One update of the line; ``ended``: the run ended (all samples, end of line)."""
        if self.samples == rp.LIVE:  # until stopped: the sample and the rate, no ETA
            k, rate = self.done(), min(self.rate.values(), default=0.0)
            self.progress.label = f"{self.label}: sample {k}, {rate:.0f} steps/s (live)"
            self.progress(k, k if ended else k + 1)
            return
        n = self.samples or 0
        k = n if ended else min(self.done(), n - 1)  # Progress ends the line at k = n
        if ended:  # the mean rate over what this node saw of the run
            t0, k0 = self.first or (self.t_go or time.monotonic(), 0)
            wall = time.monotonic() - t0
            rate = (k - k0) / wall if wall > 0 else 0.0
        else:
            rate = min(self.rate.values(), default=0.0)
        eta = f"{(n - k) / rate:.0f} s" if rate > 0 else "?"
        self.progress.label = f"{self.label}: {k}/{n} samples, {rate:.0f} steps/s, ETA {eta}"
        self.progress(k, n)


def main(argv: list[str] | None = None) -> int:
    stop = StopFlag().install()
    argv = sys.argv if argv is None else argv
    ap = argparse.ArgumentParser(prog="monitor", description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="draw even if stderr is not a tty")
    ap.add_argument("--label", default="", help="what the line is about (default: scenario)")
    opts = ap.parse_args(remove_ros_args(args=argv)[1:])
    use_dds_profile()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - malformed --ros-args
        print(f"monitor: {exc}", file=sys.stderr)
        return 2
    node = MonitorNode(True if opts.force else None, opts.label)
    try:
        executor = make_executor("events")
        executor.add_node(node)
        stopped = stop.wakes(Future())
        while not stop() and node.state != "over":
            executor.spin_until_future_complete(stopped, timeout_sec=0.1)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())

"""Running drive nodes: executors, the spin loop, the Fast DDS profile, the console-script body.

rclpy facts this relies on (``ros-on-pypi.md``): ``EventsExecutor.spin()`` runs no
callbacks here, so every loop is ``spin_until_future_complete`` / ``spin_once`` with a
timeout. SIGINT / SIGTERM: rclpy's own handlers would shut the context down at once, and
whatever a node publishes after that (the run owner's end of run, an abort) raises
``RCLError: publisher's context is invalid``; so :func:`node_main` takes the signals
itself (:class:`StopFlag`), the spin loop returns, and the node aborts the run (if that
cuts it short) while its context is still valid.
"""

from __future__ import annotations

import argparse
import faulthandler
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, MutableMapping, Sequence
from pathlib import Path
from types import FrameType

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.timer import Timer
from rclpy.utilities import remove_ros_args

from . import run_protocol as rp
from .base import DONE, FAILED, RUNNING, WAITING, DriveNode
from .shm import remove_stale_shm_ports

DDS_PROFILE = Path(__file__).with_name("fastdds.xml")


def make_executor(kind: str = "events", context: Context | None = None) -> Executor:
    """``events``: rclpy's EventsExecutor (driven by spin_once; its spin() runs nothing
    here); ``single``: SingleThreadedExecutor."""
    if kind == "events":
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor = {kind!r}: must be events or single")


class StopFlag:
    """SIGINT / SIGTERM: records the signal (``signum``); true once one came. A second
    signal ends the process at once (exit code 128 + its number), except a repeat of the
    first within ``REPEAT_S``: the launcher's PR_SET_PDEATHSIG is sent once per thread of
    the dead launcher that the node is reparented through (Linux ``forget_original_parent``;
    numpy's BLAS gives it two), and that repeat must not skip the abort of the run.

    The spin loop's future given to :meth:`wakes` is completed by :meth:`deliver`, called
    in the main thread only (a steady timer of :func:`spin_nodes`, every ``DELIVER_S``):
    an executor busy with a lock-step returns from ``spin_until_future_complete`` only when
    that future is done (measured: not for its timeout while callbacks keep coming).

    The signals are taken by a thread of their own (:meth:`install`: the C-level handler
    writes the signal's number to a pipe, ``signal.set_wakeup_fd``) that only records them.
    Not in a Python signal handler completing the future, as before: that one runs in the
    main thread between any two bytecodes, also while the main thread holds the future's
    non-reentrant lock (the executor in ``done()`` / ``add_done_callback``), and waited for
    that lock for ever; nor by completing the future from that thread (it schedules the
    future's callbacks on the executor from outside its thread): either left a node alive
    after its launcher was killed (the issue: 1 run in ~20 under load; the second: once
    in ~35 runs here).

    **A stop ends the process within** ``DEADLINE_S``: the first signal also arms
    faulthandler's watchdog (``dump_traceback_later(exit=True)``, a C thread that needs
    neither the GIL nor the main thread), which writes every thread's Python stack to
    stderr and ends the process (exit code 1) if it is still alive then. What follows a
    stop is bounded step by step (the abort's acknowledgements, :data:`PEER_WAIT`) except
    the teardown of the DDS participant and of the interpreter, which can block (e.g. on a
    shared-memory port of Fast DDS left locked or half made by a killed process): with no
    launcher left to SIGKILL it, such a node was an orphan for ever. A node that ends a live
    run in order on the stop (:meth:`DriveNode.end_on_stop`) calls :meth:`keep_going`."""

    REPEAT_S = 0.5
    DELIVER_S = 0.02
    DEADLINE_S = 4.0  # s from the first stop signal to the end of the process, at most

    def __init__(self) -> None:
        self.signum: int | None = None
        self._t_first = 0.0
        self._future: Future | None = None
        self.kept = False  # the process went on after the stop (keep_going)

    def __call__(self) -> bool:
        return self.signum is not None

    def handler(self, signum: int, frame: FrameType | None) -> None:
        """Record ``signum`` and arm the deadline (the signal thread; touches nothing else)."""
        if self.signum is not None:
            if signum == self.signum and time.monotonic() - self._t_first < self.REPEAT_S:
                return
            os._exit(128 + signum)
        self._t_first = time.monotonic()
        self.signum = signum
        self.arm()

    def arm(self) -> None:
        """End the process (stacks on stderr, exit code 1) if it is alive in ``DEADLINE_S``."""
        faulthandler.dump_traceback_later(self.DEADLINE_S, exit=True)

    def keep_going(self) -> None:
        """The process goes on after the stop (a live run ends in order): no deadline until
        :meth:`arm` again."""
        self.kept = True
        faulthandler.cancel_dump_traceback_later()

    def wakes(self, future: Future) -> Future:
        """Complete ``future`` too when a signal comes (now, if one came); returns it."""
        self._future = future
        self.deliver()
        return future

    def deliver(self) -> None:
        """In the main thread: complete the future of :meth:`wakes` if a signal came."""
        f = self._future
        if self.signum is not None and f is not None and not f.done():
            f.set_result(self.signum)

    def install(self) -> StopFlag:
        """Take SIGINT / SIGTERM (from the main thread): the Python handler does nothing,
        a daemon thread reads the wakeup pipe and calls :meth:`handler`. The pipe and its
        reader come first: a signal between two of these calls either keeps its default
        action (the process ends) or is recorded, never lost."""
        r, w = os.pipe()
        os.set_blocking(w, False)
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        threading.Thread(target=self._watch, args=(r,), name="signals", daemon=True).start()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, _ignore)
        return self

    def _watch(self, fd: int) -> None:
        while True:
            for signum in os.read(fd, 64):
                if signum in (signal.SIGINT, signal.SIGTERM):
                    self.handler(signum, None)


def _ignore(signum: int, frame: FrameType | None) -> None:
    """The Python-level handler of SIGINT / SIGTERM (:meth:`StopFlag.install`)."""


def end_on_signals() -> None:
    """SIGINT / SIGTERM end the process at once (their default action, by the kernel),
    until :meth:`StopFlag.install` takes them: :func:`node_main` while the nodes start, the
    recorder's main until its bag folder is made.

    A stop that comes then has no run to cut (the node has not reported ready; the others
    cannot have started one with it), and a start is slow (``rclpy.init``, the numba
    kernels, seconds under load) and runs in C most of the time: a signal recorded then
    was acted on only after the construction, and a node whose launcher was killed in that
    window outlived it for as long (issue 19's orphan race, the start-up window)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)


def spin_nodes(
    nodes: Sequence[DriveNode],
    executor: Executor,
    wall_limit: float | None = None,
    extra: Sequence[Node] = (),
    stop: Callable[[], bool] | None = None,
) -> int:
    """Spin until every node is done (0) or one failed (1); ``wall_limit`` s bounds it.

    ``extra`` nodes (a test collector, a recorder) are spun too but not waited for.
    ``stop()`` true (a :class:`StopFlag`), Ctrl-C, or the context shut down returns 130,
    except when a node ends the run in order on it (:meth:`DriveNode.end_on_stop`, the
    owner of a live run): then the loop goes on until every node is done.
    """
    for n in (*nodes, *extra):
        executor.add_node(n)
    deadline = math.inf if wall_limit is None else time.monotonic() + wall_limit
    ctx = nodes[0].context
    wake: Future | None = None
    t_failed: float | None = None
    timer: Timer | None = None
    ending = False  # a live run ends in order after a stop
    if isinstance(stop, StopFlag):  # a signal completes the wake future from here
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        timer = nodes[0].create_timer(stop.DELIVER_S, stop.deliver, clock=steady)
    try:
        while ctx.ok():
            if stop is not None and stop() and not ending:
                ending = any([n.end_on_stop() for n in nodes])
                if not ending:
                    return 130
                if isinstance(stop, StopFlag):
                    stop.keep_going()
            if wake is None or wake.done():
                wake = Future()
                for n in nodes:
                    n.wake = wake
                if isinstance(stop, StopFlag) and not ending:
                    stop.wakes(wake)
            # Many callbacks per call (the EventsExecutor's C++ loop), back every 5 ms to poll.
            executor.spin_until_future_complete(wake, timeout_sec=0.005)
            now = time.monotonic()
            for n in (*nodes, *extra):
                if hasattr(n, "poll"):
                    n.poll(now)
            failed = [n.get_name() for n in nodes if n.state is FAILED]
            if failed and t_failed is None:  # the others get their own timeout to tell
                t_failed = now  # what they miss, then they are stopped
            if (
                failed
                and t_failed is not None
                and (
                    now - t_failed > max(n.timeout for n in nodes) + 1.0
                    or all(n.state in (DONE, FAILED) for n in nodes)
                )
            ):
                for n in nodes:
                    n.fail(f"stopped because node {failed[0]} failed")
                return 1
            if all(n.state is DONE for n in nodes):
                for n in nodes:
                    n.flush()
                return 0
            if now > deadline:
                for n in nodes:
                    n.fail(f"wall-time limit of {wall_limit} s reached at sample {n.k}")
                return 1
        return 130
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if timer is not None:
            nodes[0].destroy_timer(timer)


def use_dds_profile(env: MutableMapping[str, str] | None = None) -> int:
    """Use the project's Fast DDS profile (50 ms writer heartbeat instead of 3 s, so the
    final acknowledgements, and with them the end of a run, come quickly) unless the user
    gave one, and remove the stale shared-memory ports a killed DDS process left (a
    participant opening one hangs: :mod:`.shm`); returns how many. Must run before the
    first ``rclpy.init`` of the process."""
    env = os.environ if env is None else env
    if DDS_PROFILE.is_file() and not env.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)
    return remove_stale_shm_ports()


PEER_WAIT = 1.0  # s a node stopped while waiting looks for a peer that waits for it


def _peers(nodes: Sequence[DriveNode], timeout: float) -> bool:
    """Whether a /drive/run reader outside this process is in the graph (a node that
    would wait for these ones), looking for up to ``timeout`` s (discovery)."""
    own = {n.get_name() for n in nodes}
    t_end = time.monotonic() + timeout
    while True:
        if any(i.node_name not in own for i in nodes[0].get_subscriptions_info_by_topic(rp.RUN)):
            return True
        if time.monotonic() >= t_end:
            return False
        time.sleep(0.02)


def stop_nodes(nodes: Sequence[DriveNode], signum: int) -> int:
    """The nodes of a process were stopped by signal ``signum``: the exit code.

    0 when nothing was cut short: every node had done its part of the run, or the nodes
    were waiting for a run that no other node waits for (a lone ``ros2 run``). Otherwise
    (a run going, or others waiting for these nodes to start one) every such node aborts
    the run on /drive/run, naming itself and the signal, so that the others stop at once
    and say why, and the code is 128 + ``signum`` (130 SIGINT, 143 SIGTERM)."""
    name = signal.Signals(signum).name
    cut = any(n.state is RUNNING for n in nodes) or (
        any(n.state is WAITING for n in nodes) and _peers(nodes, PEER_WAIT)
    )
    if not cut:
        return 0
    for n in nodes:
        if n.stop_by_signal(name):
            print(f"{n.get_name()}: {n.error}; the run is aborted", file=sys.stderr)
    for n in nodes:
        n.flush_control()
    return 128 + signum


def node_main(classes: Sequence[type[DriveNode]], argv: list[str] | None = None) -> int:
    """Console-script body: ``<node> [--executor events|single] --ros-args ...``.

    Exit codes: 0 the run ended, or the node was stopped by SIGINT / SIGTERM with nothing
    cut short (waiting alone, or done), 1 it failed (timeout, abort by another node, block
    error), 2 bad parameters, 3 a drive fault of a node of this process (e.g. the
    inverter's over-current trip; it aborted the run for the others), 128 + the signal
    number (130 SIGINT, 143 SIGTERM) stopped by that signal while a run went or others
    waited for it: it aborted the run for every node first (:func:`stop_nodes`). Stopped
    while the nodes are still being made: killed by that signal (:func:`end_on_signals`).
    """
    end_on_signals()  # while starting: a stop ends the process at once (no run to cut)
    argv = sys.argv if argv is None else argv
    names = "+".join(c.NAME for c in classes)
    ap = argparse.ArgumentParser(prog=names, description="imdrive lock-step node(s)")
    ap.add_argument("--executor", choices=("events", "single"), default="events")
    ap.add_argument("--wall-limit", type=float, default=None, help="stop after this many s")
    opts = ap.parse_args(remove_ros_args(args=argv)[1:])
    use_dds_profile()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - e.g. an unreadable params file
        print(f"{names}: {exc}", file=sys.stderr)
        return 2
    nodes: list[DriveNode] = []
    try:
        try:
            for cls in classes:
                nodes.append(cls())
        except Exception as exc:  # noqa: BLE001 - bad parameters, scenario, ...
            print(f"{names}: {exc}", file=sys.stderr)
            return 2
        # from here on a stop aborts the run (or the wait for it) in order: spin_nodes
        # sees the signal within StopFlag.DELIVER_S
        stop = StopFlag().install()
        code = spin_nodes(nodes, make_executor(opts.executor), opts.wall_limit, stop=stop)
        if stop.kept:
            stop.arm()  # the live run ended in order (keep_going): the teardown is bounded
        if code == 0 and stop.signum is not None:
            name = signal.Signals(stop.signum).name
            print(f"{names}: stopped by {name}: the live run ended in order", file=sys.stderr)
        if code == 130 and stop.signum is not None:
            cut = stop_nodes(nodes, stop.signum)
            if cut:
                return cut
            if not any(n.state is FAILED for n in nodes):
                print(f"{names}: stopped by {signal.Signals(stop.signum).name}", file=sys.stderr)
                return 0
            code = 1  # it had failed before the signal came
        for n in nodes:
            if n.state is FAILED:
                print(f"{n.get_name()}: {n.error}", file=sys.stderr)
        if code == 1:  # an abort must reach the others before we exit
            for n in nodes:
                n.flush_control()
        if code == 1 and any(n.faulted for n in nodes):
            return 3
        if code == 130:
            print(f"{names}: interrupted; stopped", file=sys.stderr)
            return 0
        return code
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()

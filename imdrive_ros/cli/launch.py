"""``imdrive launch``: run the drive as a ROS 2 node network on this machine (no ros2 launch).

    imdrive launch [--scenario S1] [--sensored] [--params FILE] [--record BAGDIR]
                   [--single-process] [--domain-id N] [--timeout S]
                   [--view] [--view-port P] [--progress] [--use-sim-time]
                   [--live [--rate F]]

Starts one process per node (``python -m imdrive_ros.nodes.<node>`` with this
interpreter), or all nodes in one (``--single-process``), plus the recorder with
``--record``, in a ROS domain of their own (``ROS_DOMAIN_ID``, LOCALHOST discovery; the
default a free one of 1..101, each held by a lock file for the launch's life, see
``cli.options.hold_domain``; a ``--domain-id`` held by another run is refused). The
nodes end by themselves when the scenario ends. If a node fails, the others get
``lockstep.timeout`` (+2 s) to stop by themselves (naming what they miss), then every
process still alive is stopped (SIGTERM, then SIGKILL); Ctrl-C does the same. Every
child dies with the launcher (PR_SET_PDEATHSIG), so no orphan is left.
A node that stops answering (its process stopped, SIGSTOP, or not ended by the end of the
grace) while the others only time out is named as the cause.
A drive fault (the inverter's over-current trip) aborts the run for every node at once;
its node exits with code 3 and the launcher ends with ``failed: drive fault in node ...``
and the node's message.
A node stopped by SIGINT / SIGTERM mid-run aborts the run (exit code 128 + the signal)
and is named as the one that stopped; one that exits 0 while the others neither end nor
fail within ``EARLY_END`` s more is named too.
``--view`` starts the ``viewer`` node (Foxglove WebSocket server, ``nodes/viewer.py``)
beside the network, ``--progress`` (or a terminal) the progress line
(``nodes/monitor.py``): neither is waited for and neither stops the run by dying.
``--live``: the ``live`` run owner (``nodes/live.py``) instead of the scenario node: the
references come from ``/drive/cmd/speed`` and ``/drive/cmd/load_torque`` (std_msgs/Float64,
rad/s and N·m), the run is paced to at most ``--rate`` times real time (default 1) and goes
until stopped; the scenario gives the plant's sensor errors and events only. Ctrl-C (or
SIGTERM) then ends the run in order: the launcher passes the signal to the run owner only,
every node ends at its last sample, the recorder closes the bag, exit code 0; a second
Ctrl-C stops everything at once (130).
Exit code: 0 the run ended, 1 a node failed (or a drive fault), 2 bad arguments,
130 interrupted.
"""

from __future__ import annotations

import argparse
import ctypes
import functools
import importlib.util
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from .options import (
    check_domain_id,
    check_telemetry_every,
    domain_id_option,
    hold_domain,
    load_checked_run,
    params_option,
    telemetry_every_option,
)

if TYPE_CHECKING:
    from ..core.params import Params
    from ..core.scenario import Scenario

NODES = ("scenario", "plant", "inverter", "controller", "estimator")


def add_launch_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "launch",
        help="run the drive as a ROS 2 node network (lock-step, bit for bit)",
        description="Start the plant, inverter, controller, estimator and scenario nodes "
        "(one process each, or one process with --single-process), wait for the scenario to "
        "end and shut everything down; with --record, record the run into a bag.",
    )
    p.add_argument(
        "--scenario",
        default="S1",
        help="scenario id of config/scenarios or a scenario file (default S1)",
    )
    p.add_argument(
        "--sensored",
        action="store_true",
        help="speed feedback from the measured "
        "speed (controller mode sensored); default sensorless",
    )
    params_option(p, "ROS 2 params file overlaid on config/seed_motor.yaml")
    p.add_argument(
        "--record",
        metavar="BAGDIR",
        help="record the contract topics into this new bag folder (recorder node)",
    )
    p.add_argument(
        "--single-process", action="store_true", help="all nodes in one process on one executor"
    )
    domain_id_option(
        p, "ROS_DOMAIN_ID (default: a free one of 1..101; one held by another run is refused)"
    )
    p.add_argument(
        "--timeout", type=float, default=5.0, help="lockstep.timeout of the nodes, s (default 5)"
    )
    p.add_argument("--executor", choices=("events", "single"), default="events")
    p.add_argument(
        "--view", action="store_true", help="serve the run to Foxglove (viewer node, WebSocket)"
    )
    p.add_argument(
        "--view-port", type=int, default=8765, help="port of --view (default 8765; 0 = any)"
    )
    p.add_argument(
        "--progress", action="store_true", help="show the progress line also when not a terminal"
    )
    p.add_argument("--use-sim-time", action="store_true", help="every node's clock follows /clock")
    p.add_argument(
        "--live",
        action="store_true",
        help="references from /drive/cmd/speed and /drive/cmd/load_torque (std_msgs/Float64), "
        "paced to the wall clock, until Ctrl-C",
    )
    telemetry_every_option(p)
    p.add_argument(
        "--rate",
        type=float,
        default=None,
        help="with --live: at most this multiple of real time (default 1)",
    )
    p.set_defaults(func=cmd_launch)


def _quote(value: str) -> str:
    """A string for ``-p name:=value`` (YAML single-quoted, so a path stays a string)."""
    return "'" + value.replace("'", "''") + "'"


def _die_with_parent(launcher: int) -> None:
    """In the child before exec: SIGTERM when the launcher dies (PR_SET_PDEATHSIG); if it
    died between the fork and the prctl (the signal would never come), end now."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != launcher:
        os._exit(128 + signal.SIGTERM)


FAULT = 3  # a node's exit code for a drive fault (nodes/runtime.py: node_main)
AUX = ("viewer", "monitor")  # not waited for; their death stops nothing
EARLY_END = 10.0  # s beyond the grace a node may have ended before the others do


def _stopped(rc: int) -> str | None:
    """The signal's name if ``rc`` is 128 + a signal number (a node stopped by it mid-run)."""
    try:
        return signal.Signals(rc - 128).name if rc > 128 else None
    except ValueError:
        return None


def _cause(failure: tuple[str, int]) -> int:
    """Rank of a failed node as the cause: a drive fault, a stop by a signal, a death by
    a signal, then the rest (the others' failures follow from these)."""
    rc = failure[1]
    return 0 if rc == FAULT else 1 if _stopped(rc) else 2 if rc < 0 else 3


def _describe(rc: int) -> str:
    if rc == FAULT:
        return "stopped on a drive fault (exit code 3)"
    if _stopped(rc):
        return f"was stopped by {_stopped(rc)} (exit code {rc}; it aborted the run)"
    if rc < 0:
        try:
            return f"was killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"was killed by signal {-rc}"
    return f"exited with code {rc}"


def _frozen(pid: int) -> bool:
    """Whether process ``pid`` is stopped (SIGSTOP / SIGTSTP, a debugger: state T or t)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] in ("T", "t")
    except (OSError, IndexError):
        return False


def _stop(procs: dict[str, subprocess.Popen]) -> None:
    """SIGTERM, then SIGKILL the process groups still running; reap all. (Not SIGINT
    first: a node still importing would print a KeyboardInterrupt traceback; once running,
    nodes and recorder treat both alike.)"""
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 2.0)):
        alive = [p for p in procs.values() if p.poll() is None]
        if not alive:
            return
        for p in alive:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        t_end = time.monotonic() + wait
        while time.monotonic() < t_end and any(p.poll() is None for p in alive):
            time.sleep(0.02)
    for p in procs.values():
        p.wait()


def cmd_launch(args: argparse.Namespace) -> int:
    say = lambda s: print(f"imdrive launch: {s}", file=sys.stderr, flush=True)  # noqa: E731
    run = _checked_run(args, say)
    if run is None:
        return 2
    params, scenario, rate = run

    from ..nodes.runtime import use_dds_profile

    held = hold_domain("launch", args.domain_id)  # the lock goes with this process
    if held is None:
        return 2
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(held[0])
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    stale = use_dds_profile(env)
    if stale:
        say(
            f"removed {stale} stale Fast DDS shared-memory port file(s) of /dev/shm (left by "
            "a killed DDS process; a node opening one would hang)"
        )
    files = [str(Path(f).absolute()) for f in (*scenario.params, *args.params)]
    scen = str(Path(scenario.source).absolute())
    mode = "sensored" if args.sensored else "sensorless"
    cmds, owner = _commands(args, files, scen, _ros_args(args, files, scen, mode, rate))
    what = (
        f"live run at <= {rate:g}x real time ({mode}; sensor and plant events of scenario "
        f"{scenario.name}); Ctrl-C ends it"
        if args.live
        else f"scenario {scenario.name} ({scenario.n_samples(params.drive.T_s)} samples, {mode})"
    )
    say(
        f"{what}, "
        f"{'one process' if args.single_process else 'one process per node'}, "
        f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}"
    )
    return _run_processes(args, cmds, owner, env, say)


def _checked_run(
    args: argparse.Namespace, say: Callable[[str], None]
) -> tuple[Params, Scenario, float] | None:
    """The run's params, scenario and pacing rate, every option checked before a node
    starts; None (exit 2) after saying what is wrong."""
    from ..core.errors import ParameterError
    from ..core.registry import estimator_info

    if not check_domain_id("launch", args.domain_id):
        return None
    if args.rate is not None and not args.live:
        say("--rate: only with --live")
        return None
    if not check_telemetry_every("launch", args.telemetry_every):
        return None
    rate = 1.0 if args.rate is None else args.rate
    if not rate > 0.0 or rate == float("inf"):
        say(f"--rate = {args.rate}: must be > 0 and finite (a multiple of real time)")
        return None
    try:  # as simulate checks them: a scenario the plant would refuse starts no node
        params, _, scenario = load_checked_run(args.scenario, args.params)
    except ParameterError as exc:
        say(str(exc))
        return None
    if not args.sensored and estimator_info(params.estimator.type).needs_speed:
        say(f"estimator.type = {params.estimator.type} needs the measured speed: use --sensored")
        return None
    if args.record:
        if importlib.util.find_spec("imdrive_ros.nodes.recorder") is None:
            say(
                "--record: the recorder node (imdrive_ros.nodes.recorder) is not available "
                "in this installation"
            )
            return None
        if os.path.lexists(args.record):
            say(f"--record {args.record}: already exists (bags are never overwritten)")
            return None
        Path(args.record).absolute().parent.mkdir(parents=True, exist_ok=True)
    return params, scenario, rate


def _ros_args(
    args: argparse.Namespace, files: list[str], scen: str, mode: str, rate: float
) -> list[str]:
    """The drive nodes' ``--ros-args``: the params files in order, then the run's own
    parameters (scenario, mode, lock-step timeout and peers, pacing, telemetry)."""
    wait = list(NODES[1:]) + (["recorder"] if args.record else [])
    ros = ["--ros-args"]
    for f in files:
        ros += ["--params-file", f]
    ros += [
        "-p",
        f"scenario:={_quote(scen)}",
        "-p",
        f"mode:={mode}",
        "-p",
        f"lockstep.timeout:={float(args.timeout)}",
        "-p",
        f"lockstep.nodes:=[{','.join(wait)}]",
    ]
    if args.use_sim_time:
        ros += ["-p", "use_sim_time:=true"]
    if args.live:
        ros += ["-p", f"live.rate:={float(rate)}"]
    if args.telemetry_every != 1:
        ros += ["-p", f"telemetry.every:={args.telemetry_every}"]
    return ros


def _commands(
    args: argparse.Namespace, files: list[str], scen: str, ros: list[str]
) -> tuple[dict[str, list[str]], str]:
    """(command line of each process, in start order: the recorder first; the name of
    the process that owns the run: scenario, live or the one-process container)."""
    owner = "live" if args.live else "scenario"
    py = [sys.executable, "-m"]
    cmds: dict[str, list[str]] = {}
    if args.record:
        rec = [
            "--ros-args",
            "-p",
            f"bag:={_quote(str(Path(args.record).absolute()))}",
            "-p",
            f"scenario:={_quote(scen)}",
        ]
        # the run's files, or the defaults' file: the recorder knows it is the complete set
        from ..core.scenario import default_config_dir

        rec_files = files or [str(default_config_dir() / "seed_motor.yaml")]
        rec += ["-p", "params_file:=[" + ",".join(_quote(f) for f in rec_files) + "]"]
        if args.use_sim_time:
            rec += ["-p", "use_sim_time:=true"]
        cmds["recorder"] = py + ["imdrive_ros.nodes.recorder"] + rec
    if args.single_process:
        live = ["--live"] if args.live else []
        cmds["drive_container"] = (
            py + ["imdrive_ros.nodes.container", *live, "--executor", args.executor] + ros
        )
        owner = "drive_container"
    else:
        for name in (owner, *NODES[1:]):
            cmds[name] = py + [f"imdrive_ros.nodes.{name}", "--executor", args.executor] + ros
    sim_time = ["-p", "use_sim_time:=true"] if args.use_sim_time else []
    if args.view:
        view = ["--ros-args", "-p", f"port:={args.view_port}", *sim_time]
        cmds["viewer"] = py + ["imdrive_ros.nodes.viewer"] + view
    if args.progress or sys.stderr.isatty():
        cmds["monitor"] = py + ["imdrive_ros.nodes.monitor", "--force", "--ros-args", *sim_time]
    return cmds, owner


def _run_processes(
    args: argparse.Namespace,
    cmds: dict[str, list[str]],
    owner: str,
    env: dict[str, str],
    say: Callable[[str], None],
) -> int:
    """Start every process and supervise them (:func:`_supervise`); the exit code. Ctrl-C
    in a live run asks the run owner to end it in order (again: the nodes are stopped)."""
    procs: dict[str, subprocess.Popen[bytes]] = {}
    old_term = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        for name, cmd in cmds.items():
            procs[name] = subprocess.Popen(
                cmd,
                env=env,
                start_new_session=True,
                preexec_fn=functools.partial(_die_with_parent, os.getpid()),
            )
        try:
            return _supervise(procs, args.timeout + 2.0, say, args.record, args.live)
        except KeyboardInterrupt:
            if not args.live or procs[owner].poll() is not None:
                raise
        say("stopping the live run: the run owner ends it in order (Ctrl-C again: at once)")
        procs[owner].send_signal(signal.SIGINT)
        return _supervise(procs, args.timeout + 2.0, say, args.record, args.live)
    except KeyboardInterrupt:
        say("interrupted: stopping the nodes")
        _stop(procs)
        return 130
    finally:
        _stop(procs)
        signal.signal(signal.SIGTERM, old_term)


def _supervise(
    procs: dict[str, subprocess.Popen[bytes]],
    grace: float,
    say: Callable[[str], None],
    record: str | None,
    live: bool = False,
) -> int:
    """Wait for the drive nodes; on a failure give the others ``grace`` s, stop the rest
    and name the cause: of the nodes that had exited by then, the first by :func:`_cause`
    (a node stopped by a signal may exit after the others it stopped). ``live``: the run
    ends when it is stopped, not with a scenario (the closing line says so)."""
    ended_what = "the live run was stopped" if live else "the scenario ended"
    drive = [n for n in procs if n != "recorder" and n not in AUX]
    watched = [n for n in procs if n not in AUX]
    exits: dict[str, tuple[float, int]] = {}  # node -> (when seen, exit code)
    t_fail = None
    late: dict[str, str] = {}  # drive node -> why it is the one that stopped answering
    while True:
        time.sleep(0.05)
        now = time.monotonic()
        for n, p in procs.items():
            if n not in exits and p.poll() is not None:
                exits[n] = (now, p.returncode)
                if n in AUX:
                    if p.returncode != 0:
                        say(f"{n} {_describe(p.returncode)}; the run goes on")
                elif p.returncode != 0:
                    say(f"node {n} {_describe(p.returncode)}")
        failed = {n: e for n, e in exits.items() if n in watched and e[1] != 0}
        ended = {n: e[0] for n, e in exits.items() if n in drive and e[1] == 0}
        if t_fail is None and failed:
            t_fail = now
            say(f"waiting up to {grace:.0f} s for the others to stop")
        if t_fail is not None:  # a node stopped (SIGSTOP) while the others time out
            for n in drive:
                if n not in exits and n not in late and _frozen(procs[n].pid):
                    late[n] = "its process was stopped (SIGSTOP?) while the others waited"
        early = min(ended, key=ended.__getitem__) if ended and len(ended) < len(drive) else None
        if t_fail is None and early and now - ended[early] > grace + EARLY_END:
            say(f"node {early} exited with code 0 and the others have not ended: stopping them")
            t_fail = now - grace  # the others wait for it: stop them now
        if t_fail is not None:
            if all(n in exits for n in drive) or now - t_fail > grace:
                _stop(procs)
                for n, p in procs.items():
                    if n not in exits and p.returncode != 0:
                        say(f"  {n} {_describe(p.returncode)} (stopped)")
                if not failed and all(procs[n].returncode == 0 for n in watched):
                    say(f"{ended_what}; all nodes exited cleanly (the last ones late)")
                    return 0
                if not failed:
                    say(f"failed: node {early} ended (exit code 0) before the others")
                    return 1
                if all(rc == 1 for _, rc in failed.values()):  # timeouts and aborts only
                    for n in drive:  # one that did not end within the grace is the late one
                        if n not in exits and n not in late:
                            late[n] = f"it had not ended {grace:.0f} s after the others failed"
                    if late:
                        n = next(iter(late))
                        say(
                            f"failed: node {n} stopped answering ({late[n]}); the others "
                            "timed out waiting for it"
                        )
                        return 1
                cause = min(failed, key=lambda n: (_cause((n, failed[n][1])), failed[n][0]))
                rc = failed[cause][1]
                if rc == FAULT:
                    say(
                        f"failed: drive fault in node {cause} (its message is above, "
                        f"'{cause}: sample ...')"
                    )
                else:
                    say(f"failed: node {cause} {_describe(rc)}")
                return 1
            continue
        if len(ended) == len(drive):
            if "monitor" in procs:  # let it draw the end of the run first
                try:
                    procs["monitor"].wait(timeout=2.0)
                except subprocess.TimeoutExpired:
                    pass
            if "recorder" in procs:
                _stop({"recorder": procs["recorder"]})  # SIGTERM: it drains, closes the bag
                rc = procs["recorder"].returncode
                if rc != 0:
                    say(f"failed: the recorder {_describe(rc)}")
                    return 1
                say(f"recorded {record}")
            say(f"{ended_what}; all nodes exited cleanly")
            return 0

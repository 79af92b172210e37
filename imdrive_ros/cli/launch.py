"""``imdrive launch``: run the drive as a ROS 2 node network on this machine (no ros2 launch).

    imdrive launch [--scenario S1] [--sensored] [--params FILE] [--record BAGDIR]
                   [--single-process] [--domain-id N] [--timeout S]

Starts one process per node (``python -m imdrive_ros.nodes.<node>`` with this
interpreter), or all nodes in one (``--single-process``), plus the recorder with
``--record``, in a ROS domain of their own (``ROS_DOMAIN_ID``, LOCALHOST discovery). The
nodes end by themselves when the scenario ends. If a node fails, the others get
``lockstep.timeout`` (+2 s) to stop by themselves (naming what they miss), then every
process still alive is stopped (SIGINT, SIGTERM, SIGKILL); Ctrl-C does the same. Every
child dies with the launcher (PR_SET_PDEATHSIG), so no orphan is left.
A drive fault (the inverter's over-current trip) aborts the run for every node at once;
its node exits with code 3 and the launcher ends with ``failed: drive fault in node ...``
and the node's message.
Exit code: 0 the run ended, 1 a node failed (or a drive fault), 2 bad arguments,
130 interrupted.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

NODES = ("scenario", "plant", "inverter", "controller", "estimator")


def add_launch_parser(subparsers) -> None:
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
    p.add_argument(
        "--params",
        action="append",
        default=[],
        metavar="FILE",
        help="ROS 2 params file overlaid on config/seed_motor.yaml (repeatable)",
    )
    p.add_argument(
        "--record",
        metavar="BAGDIR",
        help="record the contract topics into this new bag folder (recorder node)",
    )
    p.add_argument(
        "--single-process", action="store_true", help="all nodes in one process on one executor"
    )
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default 100 + pid %% 100)")
    p.add_argument(
        "--timeout", type=float, default=5.0, help="lockstep.timeout of the nodes, s (default 5)"
    )
    p.add_argument("--executor", choices=("events", "single"), default="events")
    p.set_defaults(func=cmd_launch)


def _quote(value: str) -> str:
    """A string for ``-p name:=value`` (YAML single-quoted, so a path stays a string)."""
    return "'" + value.replace("'", "''") + "'"


def _die_with_parent() -> None:
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


FAULT = 3  # a node's exit code for a drive fault (nodes/runtime.py: node_main)


def _describe(rc: int) -> str:
    if rc == FAULT:
        return "stopped on a drive fault (exit code 3)"
    if rc < 0:
        try:
            return f"was killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"was killed by signal {-rc}"
    return f"exited with code {rc}"


def _stop(procs: dict[str, subprocess.Popen]) -> None:
    """SIGINT, then SIGTERM, then SIGKILL the process groups still running; reap all."""
    for sig, wait in ((signal.SIGINT, 5.0), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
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


def cmd_launch(args) -> int:
    from ..core.errors import ParameterError
    from ..core.params import load_params
    from ..core.registry import estimator_info
    from ..core.scenario import load_scenario

    say = lambda s: print(f"imdrive launch: {s}", file=sys.stderr, flush=True)  # noqa: E731
    try:
        params = load_params(*args.params)
        scenario = load_scenario(
            args.scenario, n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated
        )
    except ParameterError as exc:
        say(str(exc))
        return 2
    if not args.sensored and estimator_info(params.estimator.type).needs_speed:
        say(f"estimator.type = {params.estimator.type} needs the measured speed: use --sensored")
        return 2
    if args.record:
        if importlib.util.find_spec("imdrive_ros.nodes.recorder") is None:
            say(
                "--record: the recorder node (imdrive_ros.nodes.recorder) is not available "
                "in this installation"
            )
            return 2
        if os.path.lexists(args.record):
            say(f"--record {args.record}: already exists (bags are never overwritten)")
            return 2
        Path(args.record).absolute().parent.mkdir(parents=True, exist_ok=True)

    from ..nodes.runtime import use_dds_profile

    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(
        args.domain_id if args.domain_id is not None else 100 + os.getpid() % 100
    )
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    use_dds_profile(env)
    files = [str(Path(f).absolute()) for f in args.params]
    scen = str(Path(scenario.source).absolute())
    mode = "sensored" if args.sensored else "sensorless"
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
        if files:
            rec += ["-p", "params_file:=[" + ",".join(_quote(f) for f in files) + "]"]
        cmds["recorder"] = py + ["imdrive_ros.nodes.recorder"] + rec
    if args.single_process:
        cmds["drive_container"] = (
            py + ["imdrive_ros.nodes.container", "--executor", args.executor] + ros
        )
    else:
        for name in NODES:
            cmds[name] = py + [f"imdrive_ros.nodes.{name}", "--executor", args.executor] + ros

    say(
        f"scenario {scenario.name} ({scenario.n_samples(params.drive.T_s)} samples, {mode}), "
        f"{'one process' if args.single_process else 'one process per node'}, "
        f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}"
    )
    procs: dict[str, subprocess.Popen] = {}
    old_term = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        for name, cmd in cmds.items():
            procs[name] = subprocess.Popen(
                cmd, env=env, start_new_session=True, preexec_fn=_die_with_parent
            )
        return _supervise(procs, args.timeout + 2.0, say, args.record)
    except KeyboardInterrupt:
        say("interrupted: stopping the nodes")
        _stop(procs)
        return 130
    finally:
        _stop(procs)
        signal.signal(signal.SIGTERM, old_term)


def _supervise(procs, grace: float, say, record) -> int:
    drive = [n for n in procs if n != "recorder"]
    first_failure: tuple[str, int] | None = None
    t_fail = None
    while True:
        time.sleep(0.05)
        codes = {n: p.poll() for n, p in procs.items()}
        if first_failure is None:
            bad = [(n, codes[n]) for n in procs if codes[n] not in (None, 0)]
            bad.sort(key=lambda b: b[1] != FAULT)  # a drive fault is the cause
            if bad:
                first_failure, t_fail = bad[0], time.monotonic()
                say(
                    f"node {bad[0][0]} {_describe(bad[0][1])}; waiting up to {grace:.0f} s "
                    "for the others to stop"
                )
        if first_failure is not None:
            if all(codes[n] is not None for n in drive) or time.monotonic() - t_fail > grace:
                _stop(procs)
                for n, p in procs.items():
                    if p.returncode != 0:
                        say(f"  {n} {_describe(p.returncode)}")
                fault = [n for n, p in procs.items() if p.returncode == FAULT]
                if fault:
                    say(
                        f"failed: drive fault in node {fault[0]} (its message is above, "
                        f"'{fault[0]}: sample ...')"
                    )
                else:
                    say(f"failed: node {first_failure[0]} {_describe(first_failure[1])}")
                return 1
            continue
        if all(codes[n] == 0 for n in drive):
            if "recorder" in procs:
                _stop({"recorder": procs["recorder"]})  # SIGINT: it drains and closes the bag
                rc = procs["recorder"].returncode
                if rc != 0:
                    say(f"failed: the recorder {_describe(rc)}")
                    return 1
                say(f"recorded {record}")
            say("the scenario ended; all nodes exited cleanly")
            return 0

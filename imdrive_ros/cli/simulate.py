"""``imdrive simulate`` (one scenario offline, recorded to a bag) and ``imdrive scenarios``."""

from __future__ import annotations

import argparse
import datetime
import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from ..progress import Progress
from .options import params_option, telemetry_every_option

if TYPE_CHECKING:
    from ..analysis.plotting import PlotProcess
    from ..core.params import Params
    from ..core.scenario import Scenario


def _default_out(scenario: str, sensored: bool) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    mode = "sensored" if sensored else "sensorless"
    return Path("runs") / f"{scenario}_{mode}_{stamp}"


COMPILING = "compiling kernels (first run after an install or a change, about a minute)..."


def compiling(say):
    """``core._kernels.compile_notice``: ``say`` one line when numba compiles."""
    from ..core._kernels import compile_notice

    return compile_notice(say, COMPILING)


def cmd_simulate(args: argparse.Namespace) -> int:
    from ..analysis.plotting import PlotProcess

    # forked first: the child imports matplotlib and the plot's modules (no simulator, no
    # numba: imdrive_ros.results) while this process imports numba and runs
    with PlotProcess(preload=("imdrive_ros.analysis.summary",)) as plots:
        return _simulate(args, plots)


def _simulate(args: argparse.Namespace, plots: PlotProcess) -> int:
    from ..bag.errors import os_error_text
    from ..core.errors import ParameterError
    from ..core.registry import estimator_info
    from .options import check_telemetry_every, load_checked_run

    if not check_telemetry_every("simulate", args.telemetry_every):
        return 2
    try:
        params, blocks, scenario = load_checked_run(args.scenario, args.params)
    except ParameterError as exc:
        print(f"imdrive simulate: {exc}", file=sys.stderr)
        return 2
    if not args.sensored and estimator_info(params.estimator.type).needs_speed:
        print(
            f"imdrive simulate: estimator.type = {params.estimator.type} needs the measured "
            "speed; run with --sensored or use the ASMO (estimator.type: asmo)",
            file=sys.stderr,
        )
        return 2
    out = Path(args.out) if args.out else _default_out(scenario.name, args.sensored)
    if out.exists():
        print(
            f"imdrive simulate: {out} already exists; choose another --out "
            "(bags are never overwritten)",
            file=sys.stderr,
        )
        return 2
    png = out / f"{scenario.name}.png"
    tmp = out.parent / f".{out.name}.tmp.{png.name}"  # the bag folder does not exist yet
    try:  # a folder we cannot write into is refused before the run
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp.touch()
    except OSError as exc:
        msg = f"--out {out}: cannot write there: {os_error_text(exc)}"
        print(f"imdrive simulate: {msg}", file=sys.stderr)
        return 2
    try:
        return _run_and_write(args, params, blocks, scenario, out, png, tmp, plots)
    finally:
        tmp.unlink(missing_ok=True)  # after the plot job has ended (_run_and_write): none left


def _run_and_write(
    args: argparse.Namespace,
    params: Params,
    blocks: Mapping[str, Params],
    scenario: Scenario,
    out: Path,
    png: Path,
    tmp: Path,
    plots: PlotProcess,
) -> int:
    """Run, then write the bag and the plot (its job drawn into ``tmp`` meanwhile)."""
    from ..bag.errors import os_error_text
    from ..sim import simulate

    progress = Progress(f"simulate {scenario.name}", True if args.progress else None)
    with compiling(lambda s: print(f"imdrive simulate: {s}", file=sys.stderr, flush=True)):
        result = simulate(
            params,
            scenario,
            sensored=args.sensored,
            progress=progress,
            stepwise=args.stepwise,
            blocks=blocks,
        )
    if not result.n:  # stopped at its first sample: nothing to record, the input is at fault
        print(
            f"imdrive simulate: scenario {scenario.name} cannot start, nothing written: "
            f"{result.error}",
            file=sys.stderr,
        )
        return 2
    from ..analysis.summary import plot_run
    from ..recording import write_sim_bag

    what = f"the plot {png}"
    try:
        plots.submit(plot_run, result, tmp)  # drawn while the bag is written
        what = f"the bag {out}"
        try:
            counts = write_sim_bag(
                result,
                out,
                progress=Progress("write bag", progress.enabled),
                telemetry_every=args.telemetry_every,
            )
        finally:
            plots.wait(raise_errors=False)  # the job has ended before its file is removed
        what = f"the plot {png}"
        plots.wait()  # the plot's own error, if any
        os.replace(tmp, png)
    except OSError as exc:  # a full disk, a folder that became read-only: one line
        if what.startswith("the plot"):
            kept = f"; the bag {out} is complete"
        elif out.is_dir():
            kept = f"; the part written is kept (imdrive bag reindex {out} recovers what it can)"
        else:
            kept = ""
        print(f"imdrive simulate: cannot write {what}: {os_error_text(exc)}{kept}", file=sys.stderr)
        return 2
    from ..analysis.summary import format_summary

    print(format_summary(result, str(out), counts))
    print(f"  plot: {png}")
    return 1 if result.error else 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    """List the scenarios at the motor's rated point (``--params``; per-unit files scale)."""
    from ..core.errors import ParameterError
    from ..core.params import load_params
    from ..core.scenario import list_scenarios, load_scenario

    try:
        params = load_params(*args.params)
        m = params.motor
        print(f"motor: rated {m.n_rated:g} rpm, {m.T_rated:g} N*m")
        print(f"{'id':<6} {'t_end':>7} {'max |n_ref|':>12} {'max |T_L|':>10}  description")
        for name in list_scenarios():
            sc = load_scenario(name, n_rated_rpm=m.n_rated, T_rated=m.T_rated)
            n_max = max(abs(v) for _, v in sc.speed_ref) * 30.0 / math.pi
            t_max = max(abs(v) for _, v in sc.load_torque)
            print(
                f"{name:<6} {sc.t_end:5.2f} s {n_max:8.0f} rpm {t_max:6.2f} N*m  {sc.description}"
            )
    except ParameterError as exc:
        print(f"imdrive scenarios: {exc}", file=sys.stderr)
        return 2
    return 0


def add_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser(
        "simulate",
        help="run a scenario offline and record it to a bag",
        description="Run plant, inverter, DSFOC controller and estimator in one "
        "process, sample by sample in the lock-step order, and write a rosbag2 "
        "MCAP bag, a summary and a PNG plot.",
    )
    s.add_argument(
        "--scenario",
        default="S1",
        help="scenario id of config/scenarios (S1..S6, "
        "S5a..S5g, S1pu) or a scenario file path (default S1)",
    )
    s.add_argument(
        "--sensored",
        action="store_true",
        help="speed feedback from the measured speed (the estimator still runs "
        "beside it); default: sensorless, speed feedback from the estimator",
    )
    params_option(s, "ROS 2 params file overlaid on config/seed_motor.yaml")
    telemetry_every_option(s)
    s.add_argument("--out", help="bag folder to create (default runs/<scenario>_<mode>_<time>)")
    s.add_argument("--progress", action="store_true", help="show progress even when not a tty")
    s.add_argument(
        "--stepwise",
        action="store_true",
        help="call the blocks sample by sample (as the nodes do) instead of the fused "
        "compiled loop: the same results, slower; for debugging",
    )
    s.set_defaults(func=cmd_simulate)
    sc = sub.add_parser(
        "scenarios",
        help="list the scenarios of config/scenarios at the motor's rated point",
    )
    params_option(sc, "params file overlaid on the defaults (the motor's rated point)")
    sc.set_defaults(func=cmd_scenarios)

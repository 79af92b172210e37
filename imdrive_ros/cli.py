"""``imdrive``: the project's command line (grows with the project).

imdrive simulate --scenario S1 [--sensored] [--params FILE] [--out BAGDIR]
imdrive bag info BAG
imdrive bag reindex BAG
imdrive report [--out DIR] [--params FILE] [--quick]
imdrive scenarios
"""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

from .progress import Progress


def _default_out(scenario: str, sensored: bool) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    mode = "sensored" if sensored else "sensorless"
    return Path("runs") / f"{scenario}_{mode}_{stamp}"


def cmd_simulate(args) -> int:
    from .core.errors import ParameterError
    from .core.params import load_params
    from .core.registry import estimator_info
    from .core.scenario import load_scenario
    from .recording import write_sim_bag
    from .sim import simulate
    from .summary import format_summary, plot_run

    try:
        params = load_params(*args.params)
        scenario = load_scenario(
            args.scenario, n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated
        )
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
    out.parent.mkdir(parents=True, exist_ok=True)
    progress = Progress(f"simulate {scenario.name}", True if args.progress else None)
    result = simulate(params, scenario, sensored=args.sensored, progress=progress)
    counts = write_sim_bag(result, out, progress=Progress("write bag", progress.enabled))
    png = out / f"{scenario.name}.png"
    plot_run(result, png)
    print(format_summary(result, str(out), counts))
    print(f"  plot: {png}")
    return 1 if result.error else 0


def cmd_bag_info(args) -> int:
    from .bag import BagError, read_bag

    try:
        data = read_bag(args.bag)
    except BagError as exc:
        print(f"imdrive bag info: {exc}", file=sys.stderr)
        return 2
    print(f"bag: {args.bag}")
    t_all = [td.log_ns for td in data.topics.values() if td.count]
    if t_all:
        t0 = min(int(t.min()) for t in t_all)
        t1 = max(int(t.max()) for t in t_all)
        print(
            f"duration: {(t1 - t0) * 1e-9:.4f} s  (start {t0 * 1e-9:.4f} s, end {t1 * 1e-9:.4f} s)"
        )
    print(f"messages: {sum(td.count for td in data.topics.values())}")
    print("topics:")
    for name, td in sorted(data.topics.items()):
        print(f"  {name:<32} {td.msgtype:<36} {td.count:>8}")
    if data.params_text:
        print("imdrive.params:")
        print("  " + data.params_text.strip().replace("\n", "\n  "))
    else:
        print("imdrive.params: (none)")
    print("imdrive.scenario: " + ("present" if data.scenario_text else "(none)"))
    return 0


def cmd_bag_reindex(args) -> int:
    from .bag import BagError
    from .bagtools import format_reindex, reindex

    try:
        res = reindex(args.bag)
    except BagError as exc:
        print(f"imdrive bag reindex: {exc}", file=sys.stderr)
        return 2
    print(format_reindex(res))
    return 0


def cmd_scenarios(args) -> int:
    from .core.scenario import list_scenarios, load_scenario

    for name in list_scenarios():
        sc = load_scenario(name, n_rated_rpm=1440.0, T_rated=7.2)
        print(f"{name:<6} {sc.t_end:5.2f} s  {sc.description}")
    return 0


def cmd_report(args) -> int:
    from .report import run_report

    out = (
        Path(args.out)
        if args.out
        else Path("runs") / ("report_" + datetime.datetime.now().strftime("%Y%m%d_%H%M%S"))
    )
    res = run_report(
        out,
        args.params,
        with_goal_runs=not args.quick,
        log=lambda s: print(s, file=sys.stderr, flush=True),
    )
    print(res["markdown"].split("## Plots")[0])
    print(f"written: {out / 'report.md'}, {out / 'report.json'} and one PNG per scenario")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="imdrive",
        description="Sensorless induction-motor drive "
        "(DSFOC + observers): simulation, recording, tools.",
    )
    sub = ap.add_subparsers(dest="command", required=True)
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
    s.add_argument(
        "--params",
        action="append",
        default=[],
        metavar="FILE",
        help="ROS 2 params file overlaid on config/seed_motor.yaml (repeatable)",
    )
    s.add_argument("--out", help="bag folder to create (default runs/<scenario>_<mode>_<time>)")
    s.add_argument("--progress", action="store_true", help="show progress even when not a tty")
    s.set_defaults(func=cmd_simulate)
    b = sub.add_parser("bag", help="bag tools")
    bsub = b.add_subparsers(dest="bag_command", required=True)
    bi = bsub.add_parser("info", help="topics, types, counts, duration and parameters of a bag")
    bi.add_argument("bag")
    bi.set_defaults(func=cmd_bag_info)
    br = bsub.add_parser(
        "reindex",
        help="rebuild metadata.yaml from the .mcap files; recovers "
        "the complete chunks of a killed recording (originals kept as .orig)",
    )
    br.add_argument("bag")
    br.set_defaults(func=cmd_bag_reindex)
    rp = sub.add_parser(
        "report",
        help="ASMO accuracy report over S1-S6 (sensored and sensorless), "
        "goals G1-G7; on demand, about two minutes",
        description="Runs every scenario sensored and sensorless, the G1 grid and "
        "the G5 initial-error runs; prints the table and writes report.md, "
        "report.json and PNG plots into --out.",
    )
    rp.add_argument("--out", help="folder (default runs/report_<time>)")
    rp.add_argument(
        "--params",
        action="append",
        default=[],
        metavar="FILE",
        help="params file overlaid on the defaults (repeatable)",
    )
    rp.add_argument(
        "--quick", action="store_true", help="scenarios only: skip the G1 grid and G5 runs"
    )
    rp.set_defaults(func=cmd_report)
    sc = sub.add_parser("scenarios", help="list the scenarios of config/scenarios")
    sc.set_defaults(func=cmd_scenarios)
    from .nodes.launcher import add_launch_parser

    add_launch_parser(sub)  # imdrive launch
    from .compare import add_compare_parser

    add_compare_parser(sub)  # imdrive compare
    from .replay import add_replay_parser

    add_replay_parser(sub)  # imdrive replay
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

"""``imdrive report``: the ASMO accuracy report (S1-S6, goals G1-G7; every observer on the
plant-realism scenarios S7-S9)."""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

from .options import params_option


def cmd_report(args: argparse.Namespace) -> int:
    from ..analysis.report import run_report
    from ..core.errors import ParameterError

    out = (
        Path(args.out)
        if args.out
        else Path("runs") / ("report_" + datetime.datetime.now().strftime("%Y%m%d_%H%M%S"))
    )
    from .simulate import compiling

    say = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    try:
        with compiling(lambda s: say(f"imdrive report: {s}")):
            res = run_report(
                out, args.params, with_goal_runs=not args.quick, log=say, workers=args.workers
            )
    except ParameterError as exc:
        print(f"imdrive report: {exc}", file=sys.stderr)
        return 2
    print(res.markdown.split("## Plots")[0])
    print(f"written: {out / 'report.md'}, {out / 'report.json'} and one PNG per scenario")
    return 0


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    rp = sub.add_parser(
        "report",
        help="ASMO accuracy report over S1-S6 (sensored and sensorless), "
        "goals G1-G7, every observer on S7-S9 (carrier PWM, saturation, a hot motor); "
        "about 20 s here",
        description="Runs every scenario sensored and sensorless, the G1 grid, "
        "the G5 initial-error runs and the G6 identification runs; prints the table and "
        "writes report.md, report.json and PNG plots into --out.",
    )
    rp.add_argument("--out", help="folder (default runs/report_<time>)")
    params_option(rp, "params file overlaid on the defaults")
    rp.add_argument(
        "--quick",
        action="store_true",
        help="scenarios only: skip the G1 grid, G5 and G6 identification runs",
    )
    rp.add_argument(
        "--workers",
        type=int,
        default=0,
        metavar="N",
        help="run the goal runs on the sweep engine's Dask cluster of N processes "
        "(default 0: in this process, faster for these 35 short runs)",
    )
    rp.set_defaults(func=cmd_report)

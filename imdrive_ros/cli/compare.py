"""``imdrive compare``: observers offline over bags (:mod:`imdrive_ros.analysis.compare`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..core.registry import COMPARED
from .options import params_option


def cmd_compare(args: argparse.Namespace) -> int:
    """Exit 0 when every bag was compared; 1 when a bag read with ``--accept-partial`` had
    problems (scored, flagged: each problem logged and in every output); 2 for bad
    options or when a bag was refused (the others are still compared and written; each
    refused bag is named with its reason)."""
    from ..analysis.compare import check_observers, compare
    from ..analysis.render import markdown
    from ..analysis.windows import parse_windows
    from ..core.errors import ParameterError
    from .simulate import compiling

    say = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    try:  # bad options: ValueError; anything else that is a ValueError is a bug (guard)
        wins = parse_windows(args.windows)
        obs = [o.strip() for o in args.observers.split(",") if o.strip()]
        check_observers(obs)
    except ValueError as exc:
        print(f"imdrive compare: {exc}", file=sys.stderr)
        return 2
    from ..analysis.plotting import PlotProcess
    from ..bag.errors import os_error_text

    out = Path(args.out)
    made = not out.exists()
    try:  # a folder we cannot write into is refused before any bag is read
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".imdrive-compare-probe"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        print(
            f"imdrive compare: --out {out}: cannot write there: {os_error_text(exc)}",
            file=sys.stderr,
        )
        return 2
    try:
        with (
            compiling(lambda s: say(f"imdrive compare: {s}")),
            PlotProcess(
                preload=("imdrive_ros.analysis.render",)  # the plots' modules, without numba
            ) as plots,
        ):
            res = compare(
                args.bags,
                args.out,
                obs,
                args.params,
                wins,
                True if args.progress else None,
                log=say,
                accept_partial=args.accept_partial,
                plot_process=plots,
            )
    except ParameterError as exc:
        print(f"imdrive compare: {exc}", file=sys.stderr)
        return 2
    except (
        OSError
    ) as exc:  # a full disk while the results are written: each file is whole or absent
        print(
            f"imdrive compare: cannot write the results into {out}: {os_error_text(exc)}",
            file=sys.stderr,
        )
        return 2
    finally:
        if made and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # nothing written: no empty folder left
    if res.bags:
        print(markdown(res))
        print(
            f"written: {Path(args.out) / 'metrics.json'}, {Path(args.out) / 'metrics.md'} and "
            f"{len(res.bags)} PNG plot(s)"
        )
    for f in res.failed:
        print(f"imdrive compare: not compared: {f.message}", file=sys.stderr)
    if res.failed:
        print(
            f"imdrive compare: {len(res.failed)} of {len(res.failed) + len(res.bags)} bag(s) "
            "not compared" + ("" if res.bags else "; nothing written"),
            file=sys.stderr,
        )
        return 2
    flagged = [b.name for b in res.bags if b.problems]
    if flagged:  # each problem was logged above and is in the table
        print(
            f"imdrive compare: FLAGGED (read with --accept-partial, problems listed above): "
            f"{', '.join(flagged)}: the results are not ok",
            file=sys.stderr,
        )
        return 1
    return 0


def add_compare_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``imdrive compare`` on the CLI's subparsers."""
    c = subparsers.add_parser(
        "compare",
        help="run the observers (ASMO and baselines) offline over bags and score them",
        description="Feed each bag's recorded currents and voltages to the observers of the "
        "core (no ROS), score the speed estimates against /motor/joint_state and write "
        "metrics.json, metrics.md and one PNG per bag into --out.",
    )
    c.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 folder(s)")
    c.add_argument(
        "--observers",
        default=",".join(COMPARED),
        help=f"comma-separated subset of {','.join(COMPARED)} (default: all)",
    )
    params_option(c, "params file overlaid on each bag's imdrive.params")
    c.add_argument(
        "--windows",
        metavar="LABEL:T0:T1,...",
        help="steady windows (s from the first sample) instead of the scenario's",
    )
    c.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    c.add_argument(
        "--accept-partial",
        action="store_true",
        help="score a damaged bag (what is sound of it) or one that fails the plausibility "
        "checks instead of refusing it: its problems go into every output and no status is "
        "ok; exit status 1",
    )
    c.add_argument(
        "--progress",
        action="store_true",
        help="show progress bars even when not a terminal or for short bags",
    )
    c.set_defaults(func=cmd_compare)

"""``imdrive sweep SPEC.yaml --out DIR [--workers N] [--scheduler ADDRESS] [--resume]``.

The lead wires it into ``imdrive``: ``add_sweep_parser(subparsers)``; the parser's
``func`` is :func:`cmd_sweep`. ``python -m imdrive_ros.analysis.sweep`` runs it alone.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def add_sweep_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sweep",
        help="many runs at once on Dask: a robustness map of the observers",
        description="Expand a sweep spec (config/sweeps/README.md) into cases, run them on "
        "a Dask LocalCluster (or a running scheduler) and write DIR/table/ (Parquet, one "
        "row per case), DIR/summary.md and heatmaps (PNG).",
    )
    add_sweep_arguments(p)
    return p


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", help="sweep spec YAML (e.g. config/sweeps/robustness.yaml)")
    p.add_argument("--out", help="folder for the table and outputs (required unless --dry-run)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="LocalCluster worker processes, one thread each (default: all cores; "
        "0 = run in this process, no cluster)",
    )
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="use a running Dask scheduler (tcp://host:8786)"
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the sweep in --out: skip cases in the table"
    )
    p.add_argument(
        "--restart",
        action="store_true",
        help="delete the sweep table in --out (another version or spec) and start over",
    )
    p.add_argument(
        "--batch",
        type=int,
        default=200,
        help="rows per Parquet part file (a kill loses at most one batch; default 200; "
        "a part is also written every 10 s)",
    )
    p.add_argument("--dry-run", action="store_true", help="print the case count and stop")
    p.add_argument("--no-plots", action="store_true", help="summary.md only, no PNG")
    p.add_argument("--progress", action="store_true", help="show progress even when not a tty")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from imdrive_ros.core.errors import ParameterError

    from .engine import run_sweep
    from .spec import load_spec

    def fail(msg: str) -> int:
        print(f"imdrive sweep: {msg}", file=sys.stderr)
        return 2

    if args.workers is not None and args.workers < 0:
        return fail(f"--workers = {args.workers}: must be >= 0")
    if args.batch < 1:
        return fail(f"--batch = {args.batch}: must be >= 1")
    if args.scheduler and args.workers is not None:
        return fail("--workers and --scheduler: the running cluster has its own workers; give one")
    if args.resume and args.restart:
        return fail("--resume and --restart: give one")
    try:
        spec = load_spec(args.spec)
        if not args.dry_run and not args.out:
            return fail("--out DIR is required (the folder for the table and outputs)")
        if args.dry_run:
            print(
                f"sweep {spec.name}: {spec.n_cases} cases ({spec.n_points} points x "
                f"{len(spec.observers)} observers, {spec.kind}, {spec.sampling})"
            )
            return 0
        stats = run_sweep(
            spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            restart=args.restart,
            batch=args.batch,
            progress=True if args.progress else None,
            plots=not args.no_plots,
        )
    except ParameterError as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        print(
            f"imdrive sweep: interrupted; finished cases are in {args.out}/table "
            "(--resume continues)",
            file=sys.stderr,
        )
        return 130
    out = stats["outputs"]
    print(open(out["summary"], encoding="utf-8").read().split("## ")[0].rstrip())
    print(
        f"\n{stats['ran']} cases run ({stats['refused']} refused, {stats['failed']} failed, "
        f"{stats['diverged']} diverged), "
        f"{stats['skipped']} skipped (already in the table); cluster start "
        f"{stats['startup_s']:.1f} s, run {stats['run_s']:.1f} s"
    )
    print(
        f"written: {out['summary']}, {args.out}/table/"
        + (f", {len(out['pngs'])} PNG" if out["pngs"] else "")
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m imdrive_ros.analysis.sweep", description=add_sweep_parser.__doc__
    )
    add_sweep_arguments(ap)
    args = ap.parse_args(argv)
    return args.func(args)

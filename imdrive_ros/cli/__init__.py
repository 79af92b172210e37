"""``imdrive``: the project's command line.

    imdrive simulate --scenario S1 [--sensored] [--params FILE] [--out BAGDIR] [--progress]
    imdrive scenarios [--params FILE]
    imdrive launch [--scenario S1] [--sensored] [--params FILE] [--record BAGDIR]
                   [--single-process] [--domain-id N] [--timeout S] [--executor events|single]
    imdrive compare BAG [BAG ...] [--observers asmo,mras,luenberger,ekf,smo] [--params FILE]
                    [--windows LABEL:T0:T1,...] --out DIR [--progress] [--accept-partial]
    imdrive replay BAG [--estimator NAME] [--params FILE] [--rate lockstep|FACTOR]
                   [--window T0:T1] --out OUTBAG [--domain-id N] [--timeout S]
                   [--accept-partial]
    imdrive report [--out DIR] [--params FILE] [--quick]
    imdrive bag info [--accept-partial] BAG
    imdrive bag reindex BAG
    imdrive stability [--observer NAME] [--speeds ...] [--loads ...] [--detune Rs=±10%,Rr=±30%]
                      [--sigma-i ...] [--scenario S1] --out DIR
    imdrive sweep SPEC.yaml --out DIR [--workers N] [--scheduler ADDRESS] [--resume | --restart]
    imdrive tune --observer NAME --train SPEC [...] --validate SPEC [...] [--test SPEC ...]
                 [--method es-pso|cmaes|both] [--budget N] [--seed S] --out DIR

One module per command group (argument parsing, printing, exit codes); the work itself is
done by :mod:`imdrive_ros.analysis`, :mod:`imdrive_ros.sim`, the bag tools and the nodes,
imported when a command runs, so that parsing stays cheap (benchmarks/bench_startup.py):
the command modules import only the standard library and the estimator table at parse
time, and the sweep's parser (whose package imports Dask, the simulator and numba) is
built only for ``imdrive sweep``; the others list it with its one-line help.

Exit status: 0 done; 1 the command ran but the result is not ok (a node failed, a run
stopped, a result flagged by ``--accept-partial``); 2 refused (bad options or input, one
line naming the problem; :func:`main` also turns a ``ParameterError`` a command did not
catch into that line); 3 an internal error: the last line of defence (:func:`main`)
turns any other exception a command did not handle into the one line ``imdrive <command>:
internal error: <type>: <message> (please report)`` (``IMDRIVE_TRACEBACK=1`` shows the
traceback instead); 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from ..bag.cli import add_bag_parser
from . import compare, launch, replay, report, simulate, stability, tune

SWEEP_HELP = "many runs at once on Dask: a robustness map of the observers"


def _sweep_stub(
    args: argparse.Namespace,
) -> int:  # main() builds the real parser for `imdrive sweep`
    raise SystemExit("imdrive sweep: internal error (the sweep parser was not built)")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``imdrive`` parser; ``command``: the command about to run (the sweep's full
    parser is built only for ``sweep``, or when ``command`` is None)."""
    ap = argparse.ArgumentParser(
        prog="imdrive",
        description="Sensorless induction-motor drive "
        "(DSFOC + observers): simulation, recording, tools.",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    simulate.add_parsers(sub)  # imdrive simulate, imdrive scenarios
    add_bag_parser(sub)  # imdrive bag info|reindex
    report.add_parser(sub)  # imdrive report
    launch.add_launch_parser(sub)  # imdrive launch
    compare.add_compare_parser(sub)  # imdrive compare
    replay.add_replay_parser(sub)  # imdrive replay
    stability.add_stability_parser(sub)  # imdrive stability
    tune.add_tune_parser(sub)  # imdrive tune
    if command in (None, "sweep"):
        from ..analysis.sweep.cli import add_sweep_parser

        add_sweep_parser(sub)  # imdrive sweep
    else:
        sub.add_parser("sweep", help=SWEEP_HELP).set_defaults(func=_sweep_stub)
    return ap


REFUSED = 2
INTERNAL_ERROR = 3


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), "")
    args = build_parser(command).parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - the last line of defence, not the mechanism
        from ..core.errors import ParameterError

        if os.environ.get("IMDRIVE_TRACEBACK"):
            raise
        cmd = " ".join(
            str(c) for c in (args.command, getattr(args, f"{args.command}_command", None)) if c
        )
        msg = " ".join(str(exc).split()) or "(no message)"
        if isinstance(exc, ParameterError):  # a refusal a command did not catch: still one
            print(f"imdrive {cmd}: {msg}", file=sys.stderr)  # line and exit 2
            return REFUSED
        print(
            f"imdrive {cmd}: internal error: {type(exc).__name__}: {msg} (please report)",
            file=sys.stderr,
        )
        return INTERNAL_ERROR

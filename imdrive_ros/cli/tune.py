"""``imdrive tune``: an observer's normalised gains tuned by ES-PSO or CMA-ES on sweep cases.

    imdrive tune --observer NAME --train SPEC.yaml [...] --validate SPEC.yaml [...]
                 [--test SPEC.yaml ...] [--method es-pso|cmaes|both] [--budget N] [--seed S]
                 [--popsize N] [--params FILE] [--workers N | --scheduler ADDRESS]
                 [--resume | --restart] [--progress] --out DIR

The work is :mod:`imdrive_ros.analysis.tune`, imported when the command runs (the parser
imports only the standard library).
"""

from __future__ import annotations

import argparse
import sys

from ..core.registry import TUNABLE

HELP = "tune an observer's normalised gains (ES-PSO or CMA-ES) on sweep cases"


def add_tune_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "tune",
        help=HELP,
        description="Tune one observer's normalised parameters (docs/tuning.md) on the "
        "training specs, pick the method's best on the validation specs, score the test "
        "specs (reported only). Writes DIR/params.yaml (an overlay every command takes with "
        "--params), DIR/<method>/trials/ (Parquet), DIR/scores.json|md, DIR/convergence.png.",
    )
    p.add_argument("--observer", required=True, help=f"one of {', '.join(TUNABLE)}")
    p.add_argument("--train", nargs="+", required=True, metavar="SPEC", help="sweep specs")
    p.add_argument("--validate", nargs="+", required=True, metavar="SPEC", help="sweep specs")
    p.add_argument("--test", nargs="+", default=[], metavar="SPEC", help="sweep specs")
    p.add_argument(
        "--method",
        default="es-pso",
        choices=("es-pso", "cmaes", "both"),
        help="optimiser (default es-pso; both: each with the same budget, the better on "
        "validation is params.yaml)",
    )
    p.add_argument("--budget", type=int, default=300, help="trials per method (default 300)")
    p.add_argument("--seed", type=int, default=1, help="seed of the optimiser (default 1)")
    p.add_argument("--popsize", type=int, default=10, help="candidates per generation (10)")
    p.add_argument("--params", metavar="FILE", help="base overlay: the defaults of this run")
    p.add_argument(
        "--workers", type=int, default=None, help="LocalCluster workers (default: all cores; "
        "0 = this process, no cluster)",
    )  # fmt: skip
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--restart", action="store_true", help="delete the run in --out first")
    p.add_argument("--progress", action="store_true", help="progress line even when not a tty")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=cmd_tune)
    return p


def cmd_tune(args: argparse.Namespace) -> int:
    def fail(msg: str) -> int:
        print(f"imdrive tune: {msg}", file=sys.stderr)
        return 2

    if args.budget < 1 or args.popsize < 2:
        return fail(f"--budget {args.budget}, --popsize {args.popsize}: need >= 1 and >= 2")
    if args.seed < 0:
        return fail(f"--seed = {args.seed}: must be >= 0")
    if args.workers is not None and args.workers < 0:
        return fail(f"--workers = {args.workers}: must be >= 0")
    if args.scheduler and args.workers is not None:
        return fail("--workers and --scheduler: the running cluster has its own workers; give one")
    if args.resume and args.restart:
        return fail("--resume and --restart: give one")

    from ..analysis.sweep.engine import Engine, SerialEngine
    from ..analysis.tune.run import TuneConfig, tune
    from ..core.errors import ParameterError

    methods = ("es-pso", "cmaes") if args.method == "both" else (args.method,)
    cfg = TuneConfig(
        observer=args.observer,
        train=tuple(args.train),
        validate=tuple(args.validate),
        test=tuple(args.test),
        out=args.out,
        methods=methods,
        budget=args.budget,
        seed=args.seed,
        popsize=args.popsize,
        params=args.params,
        resume=args.resume,
        restart=args.restart,
    )
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    eng = SerialEngine(log) if args.workers == 0 else Engine(args.workers, args.scheduler, log)
    try:
        with eng:
            scores = tune(cfg, eng, log, progress=True if args.progress else None)
    except ParameterError as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        print(
            f"imdrive tune: interrupted; finished generations are in {args.out} (--resume "
            "continues)",
            file=sys.stderr,
        )
        return 130
    print(open(scores["outputs"]["scores"].replace(".json", ".md"), encoding="utf-8").read())
    r = scores["run"]
    print(
        f"{r['trials_run']} trials and {r['cases_run']} cases run in {r['wall_s']:.1f} s; "
        f"written: {scores['outputs']['params']}, {args.out}/scores.md, "
        f"{scores['outputs']['plot']}"
    )
    return 0

"""``imdrive stability``: the linearised observer's poles over a speed x load grid
(:mod:`imdrive_ros.analysis.stability`; the method: docs/stability.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..core.registry import COMPARED, LINEARISED, estimator_info
from ..progress import Progress
from .options import params_option

OBSERVERS = LINEARISED  # those with a linearised map (their specs say)
DEFAULT_SPEEDS = "0:200:10,200:600:25,600:1500:50"  # rpm: finer where f_e crosses 0


def cmd_stability(args: argparse.Namespace) -> int:
    """Exit 0 when written; 2 for bad options (one line naming the option)."""
    from ..core.errors import ParameterError

    say = lambda s: print(f"imdrive stability: {s}", file=sys.stderr, flush=True)  # noqa: E731
    try:
        from ..analysis.stability import LYAPUNOV, run_stability
        from ..analysis.stability.grid import check_reachable, parse_detune, parse_values
        from ..core.params import load_params

        params = load_params(*args.params)
        m = params.motor
        no_grid = (args.speeds or "").strip().lower() == "none"
        speeds = (
            [] if no_grid else parse_values(args.speeds or DEFAULT_SPEEDS, "--speeds", m.n_rated)
        )
        loads = (
            parse_values(args.loads, "--loads", m.T_rated)
            if args.loads
            else [m.T_rated * k / 12.0 for k in range(-12, 13)]
        )
        cases = parse_detune(args.detune)
        check_reachable(params, speeds, loads, cases)
        spec = estimator_info(args.observer).spec()  # (choices: one of OBSERVERS)
        noise = spec.freeze_noise is not None  # an adaptive noise level the maps freeze
        lyap = args.observer == LYAPUNOV
        if args.sigma_i is not None and not noise:
            raise ValueError("--sigma-i: the frozen noise level is the ASMO's (its bandwidth (R4))")
        if args.scenario is not None and not lyap:
            raise ValueError("--scenario: the Lyapunov function (§3.3) is the ASMO's")
        sigmas = None
        if noise:
            prior = "" if spec.noise_prior is None else f",{spec.noise_prior(params):g}"
            text = args.sigma_i if args.sigma_i is not None else f"0{prior}"
            sigmas = parse_values(text, "--sigma-i", 1.0)
            if min(sigmas) < 0.0:
                raise ValueError(f"--sigma-i: {min(sigmas):g} A is negative")
        scenarios = []
        names = [s.strip() for s in (args.scenario or "S1").split(",") if s.strip()]
        if lyap and [n.lower() for n in names] != ["none"]:
            from ..core.scenario import load_scenario

            for name in names:
                scenarios.append(load_scenario(name, n_rated_rpm=m.n_rated, T_rated=m.T_rated))
        if no_grid and not scenarios:
            raise ValueError("--speeds none: nothing to do without a --scenario (ASMO)")
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out: {out} exists and is not a folder")
        try:  # before the grid's minutes, not after
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"--out: cannot create {out} ({exc.strerror or exc})") from None
    except (ParameterError, ValueError) as exc:
        print(f"imdrive stability: {exc}", file=sys.stderr)
        return 2
    from .simulate import compiling

    n_pts = len(cases) * len(sigmas or [None]) * len(speeds) * len(loads)
    if speeds:
        say(
            f"{args.observer}: {len(cases)} case(s) x {len(sigmas or [None])} bandwidth(s) x "
            f"{len(speeds)} speeds x {len(loads)} loads = {n_pts} points"
        )
    progress = Progress(f"stability {args.observer}", True if args.progress else None)
    with compiling(say):
        res = run_stability(
            params,
            args.observer,
            speeds,
            loads,
            cases,
            sigmas,
            scenarios,
            out,
            progress,
            lambda name: Progress(f"lyapunov {name}", progress.enabled),
        )
    print(res.markdown())
    print("written: " + ", ".join(str(f) for f in res.files))
    return 0


def add_stability_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``imdrive stability`` on the CLI's subparsers."""
    c = subparsers.add_parser(
        "stability",
        help="poles of the linearised observer over a speed x load grid (maps, root locus, "
        "Lyapunov function of the ASMO)",
        description="Linearise one sample of an observer's kernels beside a sensored drive in "
        "steady state at each (speed, load) of a grid, motoring and regenerating, for the "
        "nominal plant and detuned ones; class each point by its dominant pole (stable: "
        "max Re lambda < -0.5 1/s, unstable: > +0.5, marginal between) and write "
        "stability.json, stability.md, pole_map*.png, root_locus*.png (and for the ASMO "
        "lyapunov_<scenario>.png) into --out. Method: docs/stability.md.",
    )
    c.add_argument(
        "--observer",
        choices=OBSERVERS,
        default="asmo",
        help=f"the observer (default asmo; the compared ones: {', '.join(COMPARED)})",
    )
    params_option(c, "params file overlaid on the defaults, the observer's model")
    c.add_argument(
        "--speeds",
        metavar="LIST",
        help="speeds in rpm: values and ranges start:stop:step, a 'pu' suffix for "
        f"per unit of motor.n_rated, or none: no grid, the Lyapunov run only (default "
        f"{DEFAULT_SPEEDS})",
    )
    c.add_argument(
        "--loads",
        metavar="LIST",
        help="load torques in N m, as --speeds ('pu': of motor.T_rated; a leading minus "
        "needs the = form, --loads=-7.2:7.2:0.6; default 25 loads from -T_rated to +T_rated)",
    )
    c.add_argument(
        "--detune",
        metavar="Rs=±X%,Rr=±Y%",
        help="plants whose R_s / R_r differ from the model's, one case per sign "
        "(e.g. Rs=±10%%,Rr=±30%%; besides the nominal case)",
    )
    c.add_argument(
        "--sigma-i",
        metavar="LIST",
        help="ASMO: noise levels (A rms per phase) at which its noise estimate, hence its "
        "bandwidth w_b, is frozen (default 0,estimator.i_noise: the noise-free cap and the "
        "prior)",
    )
    c.add_argument(
        "--scenario",
        metavar="S",
        help="ASMO: scenario(s) of the Lyapunov run, comma-separated (default S1; none to skip)",
    )
    c.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    c.add_argument("--progress", action="store_true", help="show progress even when not a terminal")
    c.set_defaults(func=cmd_stability)

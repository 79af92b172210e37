"""``imdrive replay``: a bag through a live estimator node (:mod:`imdrive_ros.analysis.replay`).

Also the ``player`` console script (:func:`player_main`)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..core.registry import COMPARED
from .options import (
    DOMAIN_ID_MAX,
    check_domain_id,
    domain_id_option,
    hold_domain,
    params_option,
)


def _replay_domain(domain_id: int | None) -> tuple[int, int | None] | None:
    """The replay's domain and its lock (:func:`.options.hold_domain`, as ``launch`` holds
    its own): ``--domain-id``, else the environment's ROS_DOMAIN_ID, else a free one of
    1..101; None after one line if it is held by another run or not a domain id."""
    import os

    if not check_domain_id("replay", domain_id):
        return None
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if domain_id is None and env:
        domain_id = int(env) if env.isdigit() else -1
        if not 0 <= domain_id <= DOMAIN_ID_MAX:
            print(
                f"imdrive replay: ROS_DOMAIN_ID = {env!r}: must be an integer in "
                f"0..{DOMAIN_ID_MAX} (or give --domain-id)",
                file=sys.stderr,
            )
            return None
    return hold_domain("replay", domain_id)


def cmd_replay(args: argparse.Namespace) -> int:
    """Exit 0 replayed; 1 the replay stopped, or the input was read with --accept-partial
    and has problems (printed, and in OUTBAG's metadata); 2 refused (bad options or input)."""
    held = _replay_domain(args.domain_id)
    if held is None:
        return 2
    try:
        return _replay(args, held[0])
    finally:
        if held[1] is not None:
            import os

            os.close(held[1])  # the domain's lock (held till the nodes have ended)


def _replay(args: argparse.Namespace, domain_id: int) -> int:
    from ..analysis.inputs import CompareError
    from ..analysis.replay import ReplayError, parse_rate, parse_window, replay
    from ..core.errors import ParameterError

    try:  # bad options: ValueError; anything else that is a ValueError is a bug (guard)
        rate, window = parse_rate(args.rate), parse_window(args.window)
    except ValueError as exc:
        print(f"imdrive replay: {exc}", file=sys.stderr)
        return 2
    try:
        res = replay(
            args.bag,
            args.out,
            args.estimator,
            args.params,
            rate,
            window,
            domain_id,
            args.timeout,
            log=lambda s: print(s, file=sys.stderr, flush=True),
            accept_partial=args.accept_partial,
        )
    except (CompareError, ReplayError, ParameterError) as exc:
        print(f"imdrive replay: {exc}", file=sys.stderr)
        return 2 if not isinstance(exc, ReplayError) or "stopped:" not in str(exc) else 1
    except KeyboardInterrupt:
        return 130
    print(
        f"replayed {res['samples']} samples of {res['bag']} through the {res['estimator']} "
        f"node in {res['wall_s']:.2f} s ({res['steps_per_s']:.0f} steps/s); written: {res['out']}"
    )
    for p in res["problems"]:
        print(f"imdrive replay: FLAGGED: {p}", file=sys.stderr)
    if res["problems"]:
        print(
            f"imdrive replay: the input was read with --accept-partial and has "
            f"{len(res['problems'])} problem(s) (in {res['out']}/metadata.yaml custom_data "
            "imdrive.input_problems): the result is not ok",
            file=sys.stderr,
        )
        return 1
    return 0


def add_replay_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser] | None,
    prog_parser: argparse.ArgumentParser | None = None,
) -> argparse.ArgumentParser:
    if prog_parser is not None:
        r = prog_parser
    elif subparsers is not None:
        r = subparsers.add_parser(
            "replay",
            help="play a bag's currents and voltages through a live estimator node "
            "and record its outputs",
            description="Publish the bag's /motor/phase_currents and voltage (raw CDR, original "
            "stamps) into a live estimator node, lock-step or at a real-time factor, and record "
            "the estimator's outputs (with the played inputs) into OUTBAG.",
        )
    else:
        raise TypeError("add_replay_parser: give the subparsers or the program's parser")
    r.add_argument("bag", metavar="BAG", help="rosbag2 folder")
    r.add_argument(
        "--estimator", choices=COMPARED, help="estimator.type (default: the bag's parameters)"
    )
    params_option(r, "params file overlaid on the bag's imdrive.params")
    r.add_argument(
        "--rate",
        default="lockstep",
        metavar="lockstep|F",
        help="lockstep (default) or a real-time factor F > 0",
    )
    r.add_argument("--window", metavar="T0:T1", help="replay only T0..T1 (s from the first sample)")
    r.add_argument("--out", required=True, metavar="OUTBAG", help="bag folder to create")
    r.add_argument(
        "--accept-partial",
        action="store_true",
        help="replay a damaged bag (what is sound of it) or one that fails the plausibility "
        "checks instead of refusing it: its problems go into the output bag's metadata; "
        "exit status 1",
    )
    domain_id_option(
        r,
        "ROS_DOMAIN_ID (default: the environment's, else a free one of 1..101; one held by "
        "another run is refused)",
    )
    r.add_argument(
        "--timeout", type=float, default=None, metavar="S", help="wall-time limit of the replay, s"
    )
    r.set_defaults(func=cmd_replay)
    return r


def main(argv: Sequence[str] | None = None, prog: str = "imdrive replay") -> int:
    ap = argparse.ArgumentParser(prog=prog, description="replay a bag through the estimator node")
    add_replay_parser(None, ap)
    args = ap.parse_args(argv)
    return args.func(args)


def player_main() -> int:
    """The ``player`` console script: the same as ``imdrive replay``."""
    return main(sys.argv[1:], prog="player")

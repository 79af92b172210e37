"""The ``imdrive bag`` commands: ``info`` and ``reindex``.

``add_bag_parser(subparsers)`` adds them to the ``imdrive`` parser; ``python -m
imdrive_ros.bag.cli info BAG`` runs them alone. Exit status: 0 done, 1 ``info
--accept-partial`` read a damaged bag (the problems are printed), 2 refused (one line on
stderr naming the file and the problem), 3 an internal error (a bug: please report it).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def cmd_info(args: argparse.Namespace) -> int:
    from .errors import BagError
    from .info import format_info
    from .reader import read_bag

    try:
        data = read_bag(args.bag, accept_partial=args.accept_partial)
    except BagError as exc:
        print(f"imdrive bag info: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - the last line of defence, not the mechanism
        print(
            f"imdrive bag info: internal error: {type(exc).__name__}: "
            f"{' '.join(str(exc).split())} (please report)",
            file=sys.stderr,
        )
        return 3
    print(format_info(data))
    if data.problems:
        for p in data.problems:
            print(f"imdrive bag info: PARTIAL: {p}", file=sys.stderr)
        return 1
    return 0


def cmd_reindex(args: argparse.Namespace) -> int:
    from .errors import BagError, os_error_text
    from .reindex import format_reindex, reindex

    try:
        res = reindex(args.bag)
    except BagError as exc:
        print(f"imdrive bag reindex: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, a read-only folder: its text, never "(None)"
        print(f"imdrive bag reindex: {args.bag}: {os_error_text(exc)}", file=sys.stderr)
        return 2
    print(format_reindex(res))
    return 0


def add_bag_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """``imdrive bag info|reindex``."""
    b = subparsers.add_parser("bag", help="bag tools")
    bsub = b.add_subparsers(dest="bag_command", required=True)
    bi = bsub.add_parser(
        "info",
        help="topics, types, counts, duration, parameters and what was verified",
        description="Reads the whole bag with every check (framing, CRCs, message counts "
        "against the MCAP statistics and metadata.yaml, the copies of imdrive.params) and "
        "prints what it holds and what it verified.",
    )
    bi.add_argument("bag")
    bi.add_argument(
        "--accept-partial",
        action="store_true",
        help="read what is sound of a damaged bag (corrupt chunks skipped, counts short) "
        "and list the damage; exit status 1",
    )
    bi.set_defaults(func=cmd_info)
    br = bsub.add_parser(
        "reindex",
        help="rebuild metadata.yaml from the .mcap files; recovers "
        "the complete chunks of a killed recording (originals kept as .orig)",
    )
    br.add_argument("bag")
    br.set_defaults(func=cmd_reindex)
    return b


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="imdrive")
    add_bag_parser(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(["bag", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

"""``imdrive bag info`` and ``imdrive bag reindex``."""

from __future__ import annotations

import sys


def cmd_bag_info(args) -> int:
    from ..bag import BagError, read_bag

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
    from ..bag import BagError
    from ..bagtools import format_reindex, reindex

    try:
        res = reindex(args.bag)
    except BagError as exc:
        print(f"imdrive bag reindex: {exc}", file=sys.stderr)
        return 2
    print(format_reindex(res))
    return 0


def add_parser(sub) -> None:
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

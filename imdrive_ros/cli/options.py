"""Options several ``imdrive`` commands share, declared and checked once."""

from __future__ import annotations

import sys

# ROS 2 domain ids: 0..232 (the DDS ports 7400 + 250 * id + ... stay below 65536); above 101
# the ports of a domain reach into Linux's ephemeral port range (32768-60999), where another
# program may hold them: the ROS 2 documentation's safe range on Linux is 0..101.
DOMAIN_ID_MAX = 232
DOMAIN_ID_SAFE = 101


def params_option(p, help_text: str) -> None:
    """``--params FILE`` (repeatable, in order): params files overlaid as ``help_text`` says."""
    p.add_argument(
        "--params", action="append", default=[], metavar="FILE", help=help_text + " (repeatable)"
    )


def domain_id_option(p, help_text: str) -> None:
    """``--domain-id N``: the ROS_DOMAIN_ID of the run (checked by :func:`check_domain_id`)."""
    p.add_argument(
        "--domain-id",
        type=int,
        metavar="N",
        help=f"{help_text}; 0..{DOMAIN_ID_MAX}, 0..{DOMAIN_ID_SAFE} is safe on Linux",
    )


def check_domain_id(command: str, domain_id: int | None) -> bool:
    """False (after one line on stderr) if ``domain_id`` is outside 0..232; a warning line
    above 101 (the Linux-safe range); True otherwise (also for None: the default)."""
    if domain_id is None:
        return True
    if not 0 <= domain_id <= DOMAIN_ID_MAX:
        print(
            f"imdrive {command}: --domain-id = {domain_id}: must be an integer in "
            f"0..{DOMAIN_ID_MAX} (ROS 2 domain ids; 0..{DOMAIN_ID_SAFE} is safe on Linux)",
            file=sys.stderr,
        )
        return False
    if domain_id > DOMAIN_ID_SAFE:
        print(
            f"imdrive {command}: warning: --domain-id = {domain_id} is above "
            f"{DOMAIN_ID_SAFE}: its DDS ports may fall in Linux's ephemeral port range "
            f"(another program may hold them); 0..{DOMAIN_ID_SAFE} is safe",
            file=sys.stderr,
        )
    return True

"""Options several ``imdrive`` commands share, declared once."""

from __future__ import annotations


def params_option(p, help_text: str) -> None:
    """``--params FILE`` (repeatable, in order): params files overlaid as ``help_text`` says."""
    p.add_argument(
        "--params", action="append", default=[], metavar="FILE", help=help_text + " (repeatable)"
    )

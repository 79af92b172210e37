"""How a parameter group is declared: :class:`Group`, :func:`par` and its shorthands.

A group is a frozen dataclass of :class:`Group` whose fields are parameters: the type is
the annotation, :func:`par` gives the description and the rule, and ``prefix`` turns a
field name into its flat name (files, bags, ROS). The drive's groups (motor, drive,
inverter, controller, estimator) are declared in :mod:`.params`; each observer declares
its own in its module (``core/observers/<x>.py``), and the generator copies that
declaration into :mod:`.observer_params` (light: no kernels), which :mod:`.params`
reads (``python -m imdrive_ros.core.observers.generate``). So an observer's declaration
may use only the names that module imports: ``dataclass``, ``Group``, ``par``, ``pos``,
``nonneg``, ``condition_2``, ``ParameterError`` and ``ParamSet`` (the annotation of
``check``'s argument).

This module is light (dataclasses only) so that both can import it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

from .errors import ParameterError

# The whole parameter set, :class:`.params.Params`, as a group's :meth:`Group.check` gets
# it: not imported (params imports the groups), so typed loosely here
ParamSet = Any

# The check of one value against its rule, :func:`.params.check_value`: the table of every
# group's parameters is built by :mod:`.params` from the groups, which sets this when it
# has it (so that this module imports nothing that imports it).
validate: Callable[[str, Any], Any] | None = None


@dataclass(frozen=True)
class Spec:
    """Rule of one parameter: type, bounds (inclusive unless *_open), choices, description."""

    kind: type
    description: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None

    def rule(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.kind is bool:
            return "true or false"
        parts = []
        if self.lo is not None:
            parts.append(("> " if self.lo_open else ">= ") + f"{self.lo:g}")
        if self.hi is not None:
            parts.append(("< " if self.hi_open else "<= ") + f"{self.hi:g}")
        base = "an integer" if self.kind is int else "a finite number"
        return base + (" " + " and ".join(parts) if parts else "")


def par(
    description: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[str, ...] | None = None,
    after_baselines: bool = False,
    seed: Any = None,
) -> Any:
    """Declare a parameter field: its description and rule (the type is the annotation).

    ``after_baselines``: params files and ``imdrive.params`` list this field after the
    baselines' (the ASMO's later identification options were appended there); only the
    order of the text depends on it. ``seed``: the value the generator writes into
    ``config/seed_motor.yaml`` when the file has no line for the parameter yet (a new
    observer's); the file holds the values, never the declaration.
    """
    rule = {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "choices": choices}
    meta = {"description": description, "rule": rule, "after_baselines": after_baselines}
    return field(metadata={**meta, "seed": seed})


def pos(description: str, hi: float | None = None, **kw: Any) -> Any:
    """:func:`par` of a number > 0."""
    return par(description, lo=0.0, lo_open=True, hi=hi, **kw)


def nonneg(description: str, hi: float | None = None, **kw: Any) -> Any:
    """:func:`par` of a number >= 0."""
    return par(description, lo=0.0, hi=hi, **kw)


@dataclass(frozen=True)
class Group:
    """Base of the parameter groups: every field validated against the parameter table
    (:data:`validate`, :func:`.params.check_value`) at construction. A field's flat name (files, bags, ROS)
    is ``prefix + field name``. :meth:`check` holds the group's rules that involve other
    groups (:meth:`.params.Params.__post_init__` calls it)."""

    prefix: ClassVar[str] = ""

    def __post_init__(self) -> None:
        check = validate
        if check is None:  # pragma: no cover (params sets it on import, before any group)
            raise RuntimeError("a parameter group made before imdrive_ros.core.params loaded")
        for f in fields(self):
            check(self.prefix + f.name, getattr(self, f.name))

    def check(self, params: ParamSet) -> None:
        """Raise ParameterError if the group's values do not fit ``params`` (the rest)."""


def condition_2(prefix: str, K1: float, Phi: float, T_s: float) -> None:
    """Gain condition 2 of a current SMO (the ASMO's, the textbook SMO's): 0 < K1/Phi*T_s
    < 1, else ParameterError naming ``prefix`` + K1 and Phi."""
    if not K1 / Phi * T_s < 1.0:
        raise ParameterError(
            f"{prefix}K1 = {K1!r}, {prefix}Phi = {Phi!r}: break gain condition 2 of the "
            f"design note (0 < K1/Phi*T_s < 1; here {K1 / Phi * T_s:.3g} with "
            f"drive.T_s = {T_s!r})"
        )

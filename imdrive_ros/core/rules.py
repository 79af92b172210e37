"""The value rules every input reader applies, written once.

:func:`number` is the finite-number rule of the params files (:func:`.params.check_value`),
the scenario files (:mod:`.scenario`), the sweep specs (``analysis.sweep.spec``) and the
nodes' own parameters (``nodes.params``): a value is a number (an int or a float, never a
bool or a string), an integer when the rule wants one, finite, and within its bounds; a
value that breaks the rule is one :class:`~.errors.ParameterError` line
``"<field> = <value>: must be <rule>"``.
"""

from __future__ import annotations

import math
from typing import Any

from .errors import ParameterError


def number_hint(value: Any, kind: type = float) -> str:
    """Why ``value``, meant as a number of type ``kind``, was not read as one ("" if
    nothing can be said): a string (YAML 1.1 reads ``1e-4`` as one), or an integer given
    where a typed reader (ROS 2 parameters) wants a float."""
    if isinstance(value, str):
        return " (write floats with a dot, e.g. 1.0e-4)"
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return f" (write floats with a dot, e.g. {value}.0)"
    return ""


def number(
    field: str,
    value: Any,
    *,
    kind: type = float,
    rule: str = "a finite number",
    lo: float | None = None,
    lo_open: bool = False,
    hi: float | None = None,
    hi_open: bool = False,
) -> Any:
    """``value`` converted to ``kind`` (int or float) if it is a finite number within
    ``lo``..``hi`` (inclusive unless ``*_open``); else ``ParameterError("<field> = <value>:
    must be <rule>")`` (a string gets :func:`number_hint`)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{field} = {value!r}: must be {rule}{number_hint(value)}")
    if kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise ParameterError(f"{field} = {value!r}: must be {rule}")
        value = int(value)
    else:
        value = float(value)
    if (
        not math.isfinite(value)
        or (lo is not None and (value <= lo if lo_open else value < lo))
        or (hi is not None and (value >= hi if hi_open else value > hi))
    ):
        raise ParameterError(f"{field} = {value!r}: must be {rule}")
    return value

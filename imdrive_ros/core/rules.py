"""The value rules every input reader applies, written once.

:func:`number` is the finite-number rule of the params files (:func:`.params.check_value`),
the scenario files (:mod:`.scenario`), the sweep specs (``analysis.sweep.spec``) and the
nodes' own parameters (``nodes.params``): a value is a number (an int or a float, never a
bool or a string), an integer when the rule wants one, finite (and, for a float, within
the range of a float), and within its bounds; a value that breaks the rule is one
:class:`~.errors.ParameterError` line ``"<field> = <value>: must be <rule>"``.

:func:`check_name` is the rule of a name that becomes part of a file name (a scenario's
``name``): :data:`NAME_RULE`, so an output stays inside its folder.
"""

from __future__ import annotations

import math
import re
from typing import Any

from .errors import ParameterError

NAME_RULE = "[A-Za-z0-9_.-]{1,64}"
_NAME = re.compile(NAME_RULE)
# YAML 1.1 (PyYAML) reads a float only with a dot and, if it has an exponent, a sign:
# 1.0e-4 and 1.0e+12 are floats, 1e-4 and 1.0e12 strings.
_EXP = re.compile(r"([-+]?)([0-9][0-9_]*)?(?:\.([0-9_]*))?[eE]([-+]?)([0-9]+)")
_SHOWN = 60  # a value's text in a message is cut to about this many characters


def shown(value: Any) -> str:
    """``repr(value)`` for a message, cut to about :data:`_SHOWN` characters (a 400-digit
    integer is named by its first digits and its length)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**_SHOWN:
        if value.bit_length() > 13000:  # str() of an int this long may be refused (4300 digits)
            return f"(an integer of about {int(value.bit_length() * math.log10(2))} digits)"
        text = str(value)
        return f"{text[:12]}... ({len(text.lstrip('-'))} digits)"
    text = repr(value)
    return text if len(text) <= _SHOWN else f"{text[: _SHOWN - 12]}... ({len(text)} chars)"


def number_hint(value: Any, kind: type = float) -> str:
    """Why ``value``, meant as a number of type ``kind``, was not read as one ("" if
    nothing useful can be said): a string that reads as a number (YAML 1.1 reads
    ``1e-4`` and ``1.0e12`` as strings: the hint gives the spelling it reads as a float),
    or an integer given where a typed reader (ROS 2 parameters) wants a float."""
    if isinstance(value, str):
        text = value.strip()
        try:
            if not math.isfinite(float(text)):
                return ""
        except (ValueError, OverflowError):
            return ""
        m = _EXP.fullmatch(text)
        if m:
            sign, whole, frac, esign, exp = m.groups()
            fixed = f"{sign}{whole or '0'}.{frac or '0'}e{esign or '+'}{exp}"
            return (
                f" (YAML 1.1 reads {text} as a string: write floats with a dot and a "
                f"signed exponent, {fixed})"
            )
        return " (a string: write the number without quotes)"
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return f" (write floats with a dot, e.g. {value}.0)" if abs(value) < 10**15 else ""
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
        raise ParameterError(f"{field} = {shown(value)}: must be {rule}{number_hint(value)}")
    if kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise ParameterError(f"{field} = {shown(value)}: must be {rule}")
        value = int(value)
    try:
        value = value if kind is int else float(value)
        finite = math.isfinite(value)  # an int too large for a float overflows here
    except OverflowError:
        raise ParameterError(
            f"{field} = {shown(value)}: must be {rule} (too large: beyond the range of a float)"
        ) from None
    if (
        not finite
        or (lo is not None and (value <= lo if lo_open else value < lo))
        or (hi is not None and (value >= hi if hi_open else value > hi))
    ):
        raise ParameterError(f"{field} = {shown(value)}: must be {rule}")
    return value


def check_name(field: str, value: Any) -> str:
    """``value`` if it is a string of :data:`NAME_RULE` (it becomes part of a file name);
    else ``ParameterError("<field> = <value>: must match <rule>")``."""
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        raise ParameterError(
            f"{field} = {shown(value)}: must match {NAME_RULE} (letters, digits, _ . -; "
            "it names the output files)"
        )
    return value

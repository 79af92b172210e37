"""Errors raised by the core. Every message names the offending item, its value and the rule."""


class ParameterError(ValueError):
    """A parameter (motor, drive, controller, estimator, scenario) breaks a rule.

    The message has the form ``"<name> = <value>: <rule>"`` so a user can fix the file
    without reading code.
    """


class SignalError(ValueError):
    """A non-finite or out-of-range signal reached a block (NaN current, inf voltage, ...)."""


def check_finite(name: str, *values: float) -> None:
    """Raise :class:`SignalError` naming ``name`` if any value is NaN or infinite."""
    for v in values:
        if not (v - v == 0.0):  # fast finite test for floats (NaN and inf fail it)
            raise SignalError(f"{name} = {values!r}: must be finite (NaN or inf received)")

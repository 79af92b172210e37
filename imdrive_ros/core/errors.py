"""Errors raised by the core, and the root of the project's errors. Every message names the
offending item, its value and the rule."""


class ImdriveError(Exception):
    """The root of every error the project raises on purpose (bad input, a bag it cannot
    read, a run it refuses): one line for the user, never a traceback.

    Each error class keeps the builtin base it had (``ValueError``, ``RuntimeError``) as its
    second base, so what catches those still catches it.
    """


class ParameterError(ImdriveError, ValueError):
    """A parameter (motor, drive, controller, estimator, scenario) breaks a rule.

    The message has the form ``"<name> = <value>: <rule>"`` so a user can fix the file
    without reading code.
    """


class SignalError(ImdriveError, ValueError):
    """A non-finite or out-of-range signal reached a block (NaN current, inf voltage, ...)."""


def check_finite(name: str, *values: float) -> None:
    """Raise :class:`SignalError` naming ``name`` if any value is NaN or infinite."""
    for v in values:
        if not (v - v == 0.0):  # fast finite test for floats (NaN and inf fail it)
            raise SignalError(f"{name} = {values!r}: must be finite (NaN or inf received)")

"""Errors raised by the core, and the root of the project's errors. Every message names the
offending item, its value and the rule."""

from typing import NamedTuple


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


def nonfinite_message(name: str, values: tuple[float, ...]) -> str:
    """The text of a non-finite input ``name`` with its ``values``: the one formatter of
    :func:`check_finite` (the stepwise blocks) and of the fused loop's end on a check
    (:func:`.fused.run_drive`, from the code and values its kernel returns)."""
    return f"{name} = {values!r}: must be finite (NaN or inf received)"


def check_finite(name: str, *values: float) -> None:
    """Raise :class:`SignalError` naming ``name`` if any value is NaN or infinite."""
    for v in values:
        if not (v - v == 0.0):  # fast finite test for floats (NaN and inf fail it)
            raise SignalError(nonfinite_message(name, values))


# CPython's OverflowError text of abs() of a complex beyond the float range (the kernels
# report it as a status: observers/base.py, machine.py)
ABS_TOO_LARGE = "absolute value too large"


class BlockInputs(NamedTuple):
    """The non-finite checks of the blocks' inputs, as named in their messages (the
    stepwise blocks call :func:`check_finite` with these names; the fused loop returns
    the field's position, :data:`INPUT_CODE`, and the values)."""

    est_i: str = "estimator input i_s_ab"
    est_w: str = "estimator input w_m (measured speed; this observer needs a sensor)"
    est_v: str = "estimator input v_s_ab"
    ctl_i: str = "controller input i_s_ab"
    ctl_w: str = "controller input w_m (speed feedback)"
    ctl_w_ref: str = "controller input w_m_ref"
    ctl_psi: str = "controller input psi_r_hat"
    inv_v: str = "inverter input voltage_command"
    inv_i: str = "inverter input phase_currents (dead-time sign)"
    plant_v_ab: str = "plant input v_s_ab"
    plant_v_abc: str = "plant input v_abc"
    plant_T_L: str = "plant input T_L"


INPUT = BlockInputs()


class InputCodes(NamedTuple):
    """The position of each check of :data:`INPUT` (the fused loop's code for it)."""

    est_i: int = 0
    est_w: int = 1
    est_v: int = 2
    ctl_i: int = 3
    ctl_w: int = 4
    ctl_w_ref: int = 5
    ctl_psi: int = 6
    inv_v: int = 7
    inv_i: int = 8
    plant_v_ab: int = 9
    plant_v_abc: int = 10
    plant_T_L: int = 11


INPUT_CODE = InputCodes()
assert INPUT_CODE._fields == INPUT._fields and list(INPUT_CODE) == list(range(len(INPUT)))

"""Amplitude-invariant Clarke transform between phase (abc) and alpha-beta space vectors.

    x_ab = (2/3)·(x_a + a·x_b + a²·x_c),  a = exp(j·2π/3)

The zero-sequence component is dropped (the contract's phase voltages are taken with
respect to the motor star point, so they have none). :func:`clarke_py` and
:func:`inv_clarke_py` are the real-valued forms, compiled as ``_kernels.clarke`` and
``_kernels.inv_clarke``; :func:`abc_to_ab` and :func:`ab_to_abc` wrap them for complex
space vectors.
"""

from __future__ import annotations

SQRT3 = 3.0**0.5
_INV_SQRT3 = 1.0 / SQRT3
_HALF_SQRT3 = 0.5 * SQRT3
_TWO_THIRDS = 2.0 / 3.0


def clarke_py(x_a, x_b, x_c):
    """Phase quantities -> (alpha, beta)."""
    return _TWO_THIRDS * x_a - (x_b + x_c) / 3.0, (x_b - x_c) * _INV_SQRT3


def inv_clarke_py(x_re, x_im):
    """(alpha, beta) -> balanced phase quantities (a, b, c)."""
    h = _HALF_SQRT3 * x_im
    return (x_re, -0.5 * x_re + h, -0.5 * x_re - h)


def abc_to_ab(x_a: float, x_b: float, x_c: float) -> complex:
    """Phase quantities -> alpha-beta space vector (peak-valued)."""
    return complex(*clarke_py(x_a, x_b, x_c))


def ab_to_abc(x_ab: complex) -> tuple[float, float, float]:
    """Alpha-beta space vector -> balanced phase quantities (sum exactly representable as ~0)."""
    return inv_clarke_py(x_ab.real, x_ab.imag)

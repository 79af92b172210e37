"""Amplitude-invariant Clarke transform between phase (abc) and alpha-beta space vectors.

    x_ab = (2/3)·(x_a + a·x_b + a²·x_c),  a = exp(j·2π/3)

The zero-sequence component is dropped (the contract's phase voltages are taken with
respect to the motor star point, so they have none).
"""

from __future__ import annotations

SQRT3 = 3.0**0.5
_INV_SQRT3 = 1.0 / SQRT3
_HALF_SQRT3 = 0.5 * SQRT3
_TWO_THIRDS = 2.0 / 3.0


def abc_to_ab(x_a: float, x_b: float, x_c: float) -> complex:
    """Phase quantities -> alpha-beta space vector (peak-valued)."""
    return complex(_TWO_THIRDS * x_a - (x_b + x_c) / 3.0, (x_b - x_c) * _INV_SQRT3)


def ab_to_abc(x_ab: complex) -> tuple[float, float, float]:
    """Alpha-beta space vector -> balanced phase quantities (sum exactly representable as ~0)."""
    a = x_ab.real
    h = _HALF_SQRT3 * x_ab.imag
    return (a, -0.5 * a + h, -0.5 * a - h)

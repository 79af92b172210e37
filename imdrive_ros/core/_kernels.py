"""Compiled kernels (numba, cached on disk) with their pure-Python source as reference.

Each kernel is written once as plain Python (``*_py``) and compiled with
``numba.njit(cache=True)``: the compiled code is stored beside this file (or in
``NUMBA_CACHE_DIR``), so a node process does not recompile it on every start. Without
numba, or with ``IMDRIVE_NO_JIT=1``, the Python source runs as is. A test checks the two
give the same bits.
"""

from __future__ import annotations

import os


def rk4_machine_py(i, p, w, th, v, T_L, h, n, eta, n_p, a1, c, etaLm, kT, invJ, B, b):
    """n RK4 steps of length h of eq. (1), (2), (4) and dtheta/dt = w_m, v and T_L held.

    i = i_s_ab, p = psi_r_ab (complex), w = w_m, th = theta_m (unwrapped).
    """
    h2 = 0.5 * h
    h6 = h / 6.0
    bv = b * v
    for _ in range(n):
        q = (eta - n_p * w * 1j) * p
        k1i = c * q + bv - a1 * i
        k1p = etaLm * i - q
        k1w = (kT * (p.real * i.imag - p.imag * i.real) - T_L - B * w) * invJ
        i2 = i + h2 * k1i
        p2 = p + h2 * k1p
        w2 = w + h2 * k1w
        q = (eta - n_p * w2 * 1j) * p2
        k2i = c * q + bv - a1 * i2
        k2p = etaLm * i2 - q
        k2w = (kT * (p2.real * i2.imag - p2.imag * i2.real) - T_L - B * w2) * invJ
        i3 = i + h2 * k2i
        p3 = p + h2 * k2p
        w3 = w + h2 * k2w
        q = (eta - n_p * w3 * 1j) * p3
        k3i = c * q + bv - a1 * i3
        k3p = etaLm * i3 - q
        k3w = (kT * (p3.real * i3.imag - p3.imag * i3.real) - T_L - B * w3) * invJ
        i4 = i + h * k3i
        p4 = p + h * k3p
        w4 = w + h * k3w
        q = (eta - n_p * w4 * 1j) * p4
        k4i = c * q + bv - a1 * i4
        k4p = etaLm * i4 - q
        k4w = (kT * (p4.real * i4.imag - p4.imag * i4.real) - T_L - B * w4) * invJ
        th += h6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        i += h6 * (k1i + 2.0 * k2i + 2.0 * k3i + k4i)
        p += h6 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
        w += h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
    return i, p, w, th


JIT = False
rk4_machine = rk4_machine_py
if os.environ.get("IMDRIVE_NO_JIT", "") not in ("1", "true", "yes"):
    try:
        import numba

        rk4_machine = numba.njit(cache=True)(rk4_machine_py)
        JIT = True
    except ImportError:  # numba is optional: the Python source is the same algorithm
        pass

"""Compiled kernels (numba, cached on disk) with their pure-Python source as reference.

Each kernel is written once as plain Python (``*_py``) and compiled with
``numba.njit(cache=True)``: the compiled code is stored beside this file (or in
``NUMBA_CACHE_DIR``), so a node process does not recompile it on every start. Without
numba, or with ``IMDRIVE_NO_JIT=1``, the Python source runs as is. A test checks the two
give the same bits.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from .transforms import clarke_py, inv_clarke_py

_TWO_PI = 2.0 * math.pi


def layout(name: str, fields: str) -> Any:
    """Named layout of a kernel's float64 state or constant vector, declared once.

    Returns a namedtuple whose field values are the indices (``L.psi_re == 2``), so a kernel
    reads ``st[L.psi_re]``: numba folds the global tuple into constants (no cost against a
    bare index), CPython runs the same source. Measured here against the alternatives the
    structure issue names (numba 0.68, a 3-field step): float64 vector + layout 0.31-0.37 us
    per call from Python, a 1-element structured array 0.63-0.98 us, a numpy record 1.2 us,
    a recarray 5.4 us; in CPython (the reference sources) a structured field access costs
    ~0.8 us against ~40 ns for an index. Inside a compiled loop all are equal (3.75 ns per
    iteration). :func:`new_vector` and :func:`named` give the name-based view.
    """
    names = fields.split()
    return collections.namedtuple(name, names)(*range(len(names)))


def new_vector(lay: Any, **values: float) -> np.ndarray:
    """A float64 vector of layout ``lay`` with every field given by name (none missing)."""
    missing = [f for f in lay._fields if f not in values]
    extra = [f for f in values if f not in lay._fields]
    if missing or extra:
        raise TypeError(
            f"{type(lay).__name__}: missing {missing}, unknown {extra}"
            if extra
            else f"{type(lay).__name__}: missing {missing}"
        )
    return np.array([float(values[f]) for f in lay._fields], dtype=np.float64)


def named(lay: Any, vec: np.ndarray) -> dict[str, float]:
    """The vector ``vec`` of layout ``lay`` as ``{field: value}`` (tests, analysis)."""
    return {f: float(vec[i]) for i, f in enumerate(lay._fields)}


def wrap_angle_py(theta):
    """Wrap to [-pi, pi): ``(theta + pi) % 2pi - pi`` with Python's float ``%`` (the sign
    of the divisor; numba's ``%`` gives the same bits, tested). Inside (0, 2pi) the
    remainder is the number itself (fmod is exact), so that case skips fmod (18 ns)."""
    y = theta + math.pi
    if 0.0 < y < _TWO_PI:
        return y - math.pi
    return y % _TWO_PI - math.pi


def c_mul_py(a_re, a_im, b_re, b_im):
    """The complex product as CPython computes it (``_Py_c_prod``), on real arithmetic.

    Where the Python path multiplied complex numbers (a float operand is a complex with a
    zero imaginary part there, Python <= 3.13), the kernels call this with the same operands,
    so the zero terms and their signs come out as they did.
    """
    return a_re * b_re - a_im * b_im, a_re * b_im + a_im * b_re


def c_div_py(a_re, a_im, b_re, b_im):
    """The complex quotient a/b as CPython computes it (``_Py_c_quot``: Smith's algorithm,
    scaled by the larger part of b), on real arithmetic; b nonzero and finite."""
    abs_re = -b_re if b_re < 0 else b_re
    abs_im = -b_im if b_im < 0 else b_im
    if abs_re >= abs_im:
        ratio = b_im / b_re
        denom = b_re + b_im * ratio
        return (a_re + a_im * ratio) / denom, (a_im - a_re * ratio) / denom
    ratio = b_re / b_im
    denom = b_re * ratio + b_im
    return (a_re * ratio + a_im) / denom, (a_im * ratio - a_re) / denom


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


# DSFOC state and constants (dsfoc.py has the equations; the constants are built there)
DS = layout("DsfocState", "k tau_i x_psi x_d x_q")
DC = layout(
    "DsfocConst",
    "Lm_Lr sigma_L_s eta_L_m n_p psi_s_nom ramp_samples field_weakening k_u V_max "
    "magnetise_samples k_t k_p T_lim k_ppsi k_ipsi I_max k_i k_pc k_ic R_s advance T_s "
    "psi_floor psi_ripple w_ripple dv_dead i_band",
)
# DSFOC telemetry of the last period (the DSFOC's attributes read it)
DT = layout(
    "DsfocTelemetry", "T_ref i_d_ref i_q_ref i_d i_q psi_s_abs psi_s_ref w_e v_limited i_limited"
)


def dsfoc_step_py(st, c, i_re, i_im, w_ref, w_m, p_re, p_im, T_in, use_T_in):
    """One DSFOC period (dsfoc.py steps 1-6) on real arithmetic; mutates the state ``st``.

    Returns (v_re, v_im, T_ref, i_d_ref, i_q_ref, i_d, i_q, |psi_s|, psi_s_ref, w_e,
    v_limited, i_limited).
    """
    k = st[DS.k]
    st[DS.k] = k + 1.0
    floor = c[DC.psi_floor]
    # 1. orientation
    ps_re = c[DC.Lm_Lr] * p_re + c[DC.sigma_L_s] * i_re
    ps_im = c[DC.Lm_Lr] * p_im + c[DC.sigma_L_s] * i_im
    psi_abs = math.sqrt(ps_re * ps_re + ps_im * ps_im)  # not hypot: numba and CPython differ
    if psi_abs > 1e-9:
        u_re = ps_re / psi_abs
        u_im = ps_im / psi_abs
    else:
        u_re = 1.0
        u_im = 0.0
    i_d = i_re * u_re + i_im * u_im
    i_q = i_im * u_re - i_re * u_im
    pr2 = max(p_re * p_re + p_im * p_im, floor * floor)
    w_e = c[DC.n_p] * w_m + c[DC.eta_L_m] * (p_re * i_im - p_im * i_re) / pr2
    # 6. start-up flux ramp; 4. optional field weakening
    psi_ref = c[DC.psi_s_nom] * min(1.0, k / c[DC.ramp_samples])
    if c[DC.field_weakening] != 0.0 and w_e != 0.0:
        psi_ref = min(psi_ref, c[DC.k_u] * c[DC.V_max] / abs(w_e))
    # 7. flux excitation for R_r identification
    k_mag = c[DC.magnetise_samples]
    if c[DC.psi_ripple] != 0.0 and k >= k_mag:
        psi_ref *= 1.0 + c[DC.psi_ripple] * math.sin(c[DC.w_ripple] * (k - k_mag) * c[DC.T_s])
    # 2. speed loop (2-DOF PI)
    magnetising = k < k_mag
    freeze = False
    if use_T_in:
        T_ref = T_in
    elif magnetising:
        T_ref = 0.0
        freeze = True
    else:
        T_ref = c[DC.k_t] * w_ref - c[DC.k_p] * w_m + st[DS.tau_i]
    T_lim = c[DC.T_lim]
    if T_ref > T_lim:
        T_ref = T_lim
        freeze = True
    elif T_ref < -T_lim:
        T_ref = -T_lim
        freeze = True
    # 3. flux loop with decoupling
    e_psi = psi_ref - psi_abs
    den = max(psi_abs - c[DC.sigma_L_s] * i_d, floor)
    i_d_ref = c[DC.k_ppsi] * e_psi + st[DS.x_psi] + c[DC.sigma_L_s] * i_q * i_q / den
    I_max = c[DC.I_max]
    if i_d_ref > I_max:
        i_d_ref = I_max
    elif i_d_ref < -I_max:
        i_d_ref = -I_max
    else:
        st[DS.x_psi] += c[DC.T_s] * c[DC.k_ipsi] * e_psi
    i_q_ref = T_ref / (1.5 * c[DC.n_p] * max(psi_abs, floor))
    i_q_lim = math.sqrt(max(I_max * I_max - i_d_ref * i_d_ref, 0.0))
    i_limited = abs(i_q_ref) > i_q_lim
    if i_limited:
        i_q_ref = math.copysign(i_q_lim, i_q_ref)
        freeze = True
    if not freeze and not magnetising:
        st[DS.tau_i] += c[DC.T_s] * c[DC.k_i] * (w_ref - w_m)
    # 5. current PIs with back-EMF feed-forward, voltage limit with frozen integrators
    e_d = i_d_ref - i_d
    e_q = i_q_ref - i_q
    v_d = c[DC.k_pc] * e_d + st[DS.x_d] + c[DC.R_s] * i_d
    v_q = c[DC.k_pc] * e_q + st[DS.x_q] + c[DC.R_s] * i_q + w_e * psi_abs
    v_abs = math.sqrt(v_d * v_d + v_q * v_q)
    v_limited = v_abs > c[DC.V_max]
    if v_limited:
        sc = c[DC.V_max] / v_abs
        v_d *= sc
        v_q *= sc
    else:
        st[DS.x_d] += c[DC.T_s] * c[DC.k_ic] * e_d
        st[DS.x_q] += c[DC.T_s] * c[DC.k_ic] * e_q
    # back to alpha-beta, advanced by angle_advance*T_s*w_e
    ang = c[DC.advance] * w_e
    ca = math.cos(ang)
    sa = math.sin(ang)
    r_re = u_re * ca - u_im * sa
    r_im = u_re * sa + u_im * ca
    v_re = v_d * r_re - v_q * r_im
    v_im = v_d * r_im + v_q * r_re
    return (
        v_re,
        v_im,
        T_ref,
        i_d_ref,
        i_q_ref,
        i_d,
        i_q,
        psi_abs,
        psi_ref,
        w_e,
        v_limited,
        i_limited,
    )


def smo_switch_py(i_re, i_im, ih_re, ih_im, K1, Phi):
    """Switching term of the current SMO, eq. (8): z = K1·sat((i_s - i_hat)/Phi), the
    saturation per component (boundary layer Phi). Shared by the ASMO and the textbook SMO."""
    s_re = (i_re - ih_re) / Phi
    s_im = (i_im - ih_im) / Phi
    s_re = 1.0 if s_re > 1.0 else (-1.0 if s_re < -1.0 else s_re)
    s_im = 1.0 if s_im > 1.0 else (-1.0 if s_im < -1.0 else s_im)
    return K1 * s_re, K1 * s_im


def im_observer_heun_py(i_re, i_im, p_re, p_im, u_re, u_im, q_re, q_im, eta, w, a_s, cc, Lm, h):
    """One Heun/RK2 step of the machine model (1)-(2) as observers use it, with inputs held:

        di/dt   = -a_s·i + c·[eta·(psi - L_m·i) - j·w·psi] + u
        dpsi/dt = -eta·(psi - L_m·i) + j·w·psi + q

    (a_s = R_s/(sigma L_s); u = b·v plus the observer's current correction, q its flux
    correction). Returns the new (i_re, i_im, psi_re, psi_im). Shared by the ASMO, the
    Luenberger observer and the textbook SMO, so they are discretised alike (§3.6, §4).
    """
    r_re = eta * (p_re - Lm * i_re)
    r_im = eta * (p_im - Lm * i_im)
    a1 = -a_s * i_re + cc * (r_re + w * p_im) + u_re
    a2 = -a_s * i_im + cc * (r_im - w * p_re) + u_im
    a3 = -r_re - w * p_im + q_re
    a4 = -r_im + w * p_re + q_im
    j_re = i_re + h * a1  # Euler prediction
    j_im = i_im + h * a2
    s_re = p_re + h * a3
    s_im = p_im + h * a4
    r_re = eta * (s_re - Lm * j_re)
    r_im = eta * (s_im - Lm * j_im)
    b1 = -a_s * j_re + cc * (r_re + w * s_im) + u_re
    b2 = -a_s * j_im + cc * (r_im - w * s_re) + u_im
    b3 = -r_re - w * s_im + q_re
    b4 = -r_im + w * s_re + q_im
    hh = 0.5 * h
    return (
        i_re + hh * (a1 + b1),
        i_im + hh * (a2 + b2),
        p_re + hh * (a3 + b3),
        p_im + hh * (a4 + b4),
    )


_NO_JIT = os.environ.get("IMDRIVE_NO_JIT", "") in ("1", "true", "yes")
try:
    import numba
except ImportError:  # numba is optional: the Python source is the same algorithm
    numba = None  # type: ignore[assignment]
    _NO_JIT = True


def jit(fn: Any, inline: bool = False) -> Any:
    """``numba.njit(cache=True)(fn)``, or ``fn`` itself without numba / with IMDRIVE_NO_JIT=1.

    ``inline``: numba inlines the function's IR into compiled callers (``inline="always"``;
    the same operations in the same order, without a call: the dispatch of
    observers/blocks.py cost 29 ns per call in the fused loop otherwise, measured).
    """
    if _NO_JIT:
        return fn
    return numba.njit(cache=True, inline="always" if inline else "never")(fn)


JIT = not _NO_JIT


@contextlib.contextmanager
def compile_notice(say: Callable[[str], None], text: str) -> Iterator[None]:
    """While inside, ``say(text)`` once if numba compiles a kernel (its on-disk cache is
    missing or stale: a fresh install or changed sources); a run on a warm cache says
    nothing. Uses numba's event API ("numba:compile" fires only on a cache miss)."""
    if _NO_JIT:
        yield
        return
    from numba.core import event

    class _Once(event.Listener):
        said = False

        def on_start(self, ev: Any) -> None:
            if not self.said:
                self.said = True
                say(text)

        def on_end(self, ev: Any) -> None:
            pass

    with event.install_listener("numba:compile", _Once()):
        yield


clarke = jit(clarke_py)
inv_clarke = jit(inv_clarke_py)
wrap_angle = jit(wrap_angle_py)
c_mul = jit(c_mul_py)
c_div = jit(c_div_py)
rk4_machine = jit(rk4_machine_py)
dsfoc_step = jit(dsfoc_step_py)
im_observer_heun = jit(im_observer_heun_py)
smo_switch = jit(smo_switch_py)

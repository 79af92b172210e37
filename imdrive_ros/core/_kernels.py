"""The jit toolkit: compiled kernels (numba, cached on disk) with their pure-Python source
as reference, and the numeric primitives the kernels share.

Each kernel is written once as plain Python (``*_py``) in the module of its block (the
machine's RK4 in machine.py, the DSFOC period in dsfoc.py, each observer's in its own
module) and compiled there with :func:`jit` (``numba.njit(cache=True)``): the compiled code
is stored beside the source (or in ``NUMBA_CACHE_DIR``), so a node process does not
recompile it on every start. Without numba, or with ``IMDRIVE_NO_JIT=1``, the Python source
runs as is. This module keeps what they share: :func:`jit`, the name-based view of
the vector layouts (:func:`new_vector`, :func:`named`), the compile notice, and the
primitives below.

**Vector layouts.** A kernel's state and constants are float64 vectors; each is described
once, in the module that owns it, by a ``typing.NamedTuple`` class with ``int`` fields whose
defaults are the indices, and one module-global instance of it (``ASMO_STATE =
AsmoState()``), so a kernel reads ``st[ASMO_STATE.psi_re]`` and mypy checks the field name.
numba folds the global tuple into constants (no cost against a bare index; measured with
benchmarks/bench_sim.py and bench_observers.py against the untyped namedtuples before),
CPython runs the same source. Measured against the alternatives (numba 0.68, a 3-field
step): float64 vector + layout 0.31-0.37 us per call from Python, a 1-element structured
array 0.63-0.98 us, a numpy record 1.2 us, a recarray 5.4 us; in CPython (the reference
sources) a structured field access costs ~0.8 us against ~40 ns for an index. Inside a
compiled loop all are equal (3.75 ns per iteration).

**Bit-exactness policy** (every kernel; tests/test_kernels.py checks each kernel against
its source run by CPython, and ``test_compiled_primitives_equal_cpython`` each primitive
against CPython's own operation). A kernel computes the bits CPython computes from the
same source, so the compiled run, the Python reference and the nodes agree bit for bit:

* **CPython-exact complex arithmetic**: where the reference multiplies or divides complex
  numbers, the kernel does it on real arithmetic with :func:`c_mul` / :func:`c_div`
  (CPython's ``_Py_c_prod`` and ``_Py_c_quot``, Smith's algorithm, with the zero
  imaginary part of a float operand and its sign), not with numba's complex type;
  ``abs`` of a complex is CPython's (libm hypot) on both sides;
* **no** ``math.hypot``: CPython's own algorithm and numba's (libm) differ in the last bit;
  a magnitude is ``math.sqrt(x * x + y * y)`` (or ``abs(complex(x, y))`` where the
  reference is CPython's ``abs``);
* **integer powers by repeated products** (``x * x``, not ``x ** 2``: CPython calls libm
  ``pow``, numba expands small integer powers, the bits may differ);
* the float ``%`` is Python's (the sign of the divisor; numba's gives the same bits,
  tested: :func:`wrap_angle`).
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterator
from typing import Any, Protocol

import numpy as np

from .transforms import clarke_py, inv_clarke_py

_TWO_PI = 2.0 * math.pi


class Layout(Protocol):
    """What :func:`new_vector` and :func:`named` read of a layout: a ``typing.NamedTuple``
    instance whose fields are the indices of a kernel's float64 vector."""

    @property
    def _fields(self) -> tuple[str, ...]: ...

    def __len__(self) -> int: ...


def new_vector(lay: Layout, **values: float) -> np.ndarray:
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


def named(lay: Layout, vec: np.ndarray) -> dict[str, float]:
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
im_observer_heun = jit(im_observer_heun_py)
smo_switch = jit(smo_switch_py)

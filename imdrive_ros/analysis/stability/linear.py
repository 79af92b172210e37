"""The observer beside a sensored drive in steady state, linearised sample by sample.

**Reference.** At an operating point (mechanical speed n, load torque T_L, the stator
flux at the controller's reference) the plant is in sinusoidal steady state at a frozen
speed, fed by the zero-order-hold voltage V·e^{j w_e k T_s}: the exact discretisation of
(1)-(2) (docs/design.md §1) gives the sampled current i_k = I·e^{j w_e k T_s} it would
publish (:func:`operating_point`). That is what a sensored drive holding that point feeds
an observer running open loop beside it (``imdrive compare``: ``correct(i_k)`` then
``predict(v_k)``, the voltage stamped t_k); the plant may have other R_s, R_r than the
observer's model (detuning).

**One sample as a map.** The observers are rotation-equivariant (complex arithmetic; the
per-component saturation of the SMOs is linear inside its boundary layer, where they run),
so in the frame rotating at w_e one sample of an observer's own block kernels (correct with
the gate open, then predict; :mod:`imdrive_ros.core.observers.base`) is a time-invariant map
of its state,

    X_{k+1} = F(X_k, delta_k),    y_k = w_m_hat,   i_k = (I + delta_k)·e^{j w_e k T_s}

with X the *dynamic* fields of the kernel's named state layout (its spec's,
:func:`dynamic_fields`):
stationary-frame vectors rotated by e^{-j w_e T_s} after the step, rotation-invariant
complex pairs and reals as they are, the EKF's covariance as R·P·R' (its upper triangle);
not the fields a correction overwrites before anything reads them (``z``, the Luenberger
gains, ...), not the diagnostics (``w_b``, ``d``), not the fields a step never changes at
these settings (``eta`` without R_r adaptation, ``K2`` with g = 1). Newton's method finds
the fixed point X* (from a guess at the true state, or after running the observer for a
while on the steady-state inputs, compiled: :func:`imdrive_ros.core.fused.observer_loop`);
central differences give

    X_{k+1} - X* = A·(X_k - X*) + B·delta_k,     y_k - y* = C·(X_k - X*) + D·delta_k,

mu = eig(A) the discrete poles of the observer's error dynamics at that point and
lambda = ln(mu)/T_s their continuous equivalents (mu = 0, a pure delay, gives -inf).

**The ASMO's bandwidth.** (R1)-(R4) adapt w_b to the measured noise; here the noise
estimate sigma_ab² is frozen (its averaging rate set to 0 in a copy of the constants, the
innovation memory then has no effect and is not a state) at a stated value: 0 gives the
noise-free cap K1/(4 Phi), ``sigma_i`` (A rms per phase) the bandwidth of that noise level,
sigma_ab = sqrt(2/3)·sigma_i. w_b still follows |psi_hat| through (R4), as in the kernel.
The observer's module says how (its spec's hooks ``freeze_noise``, ``speed_bandwidth``;
``idle_fields``: the on-line R_s where (R12) cannot move it, left out).

The frequency-response helpers (:func:`freq_response`, :func:`rms_white`, ...) turn
(A, B, C, D) into noise transfer functions (docs/asmo_ripple.md §2).
"""

from __future__ import annotations

import cmath
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...core import metrics
from ...core._kernels import jit
from ...core.errors import ImdriveError
from ...core.fused import observer_loop
from ...core.observers import make_estimator
from ...core.observers.base import BASE_STATE, ESTIMATE_OUT, OK
from ...core.observers.blocks import estimator_correct, estimator_predict
from ...core.observers.spec import Field
from ...core.params import Params
from ...core.registry import LINEARISED, estimator_info
from ..run import observer_params

RPM = metrics.RPM  # rad/s -> rpm


# ---------------------------------------------------------------------- operating point
@dataclass(frozen=True)
class OperatingPoint:
    """Steady state of the plant at a frozen speed (the field names of the first round's
    ``asmo_linear.operating_point``). Complex values are at sample 0, rotor-flux frame."""

    n_rpm: float  # mechanical speed, rpm
    T_L: float  # load torque, N m (T_e = T_L + B w_m)
    T_e: float
    w_m: float
    w_r: float  # electrical rotor speed, rad/s
    w_sl: float  # slip frequency, rad/s
    w_e: float  # stator frequency, rad/s
    Psi: float  # rotor-flux magnitude (continuous steady state), Wb
    I: complex  # sampled stator current i_0, A  # noqa: E741
    psi_r: complex  # sampled rotor flux psi_r,0, Wb
    V: complex  # voltage v_0 held over [t_0, t_1), V
    I_cont: complex  # continuous steady-state current (rotor-flux frame), A
    power_sign: float  # sign of T_e·w_r: +1 motoring, -1 generating, 0

    @property
    def f_e(self) -> float:
        return self.w_e / (2.0 * math.pi)

    @property
    def regenerating(self) -> bool:
        """Air-gap power flowing back: T_e·w_e < 0 (the generating quadrants)."""
        return self.T_e * self.w_e < 0.0


def operating_point(
    plant: Params, n_rpm: float, T_L: float, psi_s: float | None = None
) -> OperatingPoint:
    """The plant ``plant.motor`` in steady state at n_rpm with T_e = T_L + B·w_m and
    |psi_s| = ``psi_s`` (default: ``controller.psi_s_nom``, what the DSFOC regulates).

    In the rotor-flux frame psi_s = A·Psi + j·sigma L_s·T_e/(k_T·Psi), A = L_m/L_r +
    sigma L_s/L_m (i_d = Psi/L_m, i_q = T_e/(k_T Psi)), so A²Psi⁴ - |psi_s|²Psi² + B² = 0 with
    B = sigma L_s·T_e/k_T: the larger root (the stable branch). ValueError beyond pull-out.
    """
    m = plant.motor
    psi_ref = plant.controller.psi_s_nom if psi_s is None else psi_s
    w_m = n_rpm * math.pi / 30.0
    w_r = m.n_p * w_m
    T_e = T_L + m.B * w_m
    sLs, k_T, eta = m.sigma_L_s, m.k_T, m.eta
    a = m.L_m / m.L_r + sLs / m.L_m
    b = sLs * T_e / k_T
    disc = psi_ref**4 - 4.0 * a * a * b * b
    if disc < 0.0:
        raise ValueError(
            f"operating point {n_rpm:g} rpm, T_L = {T_L:g} N m: beyond pull-out at "
            f"|psi_s| = {psi_ref:g} Wb (T_e = {T_e:.3g} N m)"
        )
    Psi = math.sqrt((psi_ref**2 + math.sqrt(disc)) / (2.0 * a * a))
    I_c = complex(Psi / m.L_m, T_e / (k_T * Psi))
    w_sl = eta * m.L_m * I_c.imag / Psi
    w_e = w_r + w_sl
    V = m.R_s * I_c + 1j * w_e * (m.L_m / m.L_r * Psi + sLs * I_c)
    # exact ZOH discretisation at the frozen speed: x' = M x + [b; 0] v
    M = np.array([[-m.a1, m.c * (eta - 1j * w_r)], [eta * m.L_m, -(eta - 1j * w_r)]], complex)
    T_s = plant.drive.T_s
    lam, Q = np.linalg.eig(M)
    Ph = Q @ np.diag(np.exp(lam * T_s)) @ np.linalg.inv(Q)
    Gam = np.linalg.solve(M, Ph - np.eye(2)) @ np.array([m.b, 0.0])
    X = np.linalg.solve(cmath.exp(1j * w_e * T_s) * np.eye(2) - Ph, Gam * V)
    return OperatingPoint(
        n_rpm=n_rpm,
        T_L=T_L,
        T_e=T_e,
        w_m=w_m,
        w_r=w_r,
        w_sl=w_sl,
        w_e=w_e,
        Psi=Psi,
        I=complex(X[0]),
        psi_r=complex(X[1]),
        V=V,
        I_cont=I_c,
        power_sign=math.copysign(1.0, T_e * w_r) if T_e * w_r else 0.0,
    )


def zero_frequency_speed(plant: Params, T_L: float, psi_s: float | None = None) -> float:
    """The speed (rpm) at which w_e = 0 under the load torque T_L: w_r = -w_sl (friction
    included, solved by two fixed-point steps: w_sl hardly depends on B·w_m)."""
    n = 0.0
    for _ in range(3):
        op = operating_point(plant, n, T_L, psi_s)
        n = -op.w_sl / plant.motor.n_p * RPM
    return n


def detuned(params: Params, **scale: float) -> Params:
    """``params`` with motor parameters scaled: ``detuned(p, R_s=1.1)`` (the plant of a
    detuned case: the observer keeps the nominal model)."""
    m = dataclasses.replace(
        params.motor, **{k: getattr(params.motor, k) * v for k, v in scale.items()}
    )
    return dataclasses.replace(params, motor=m)


def _one_sample_py(kind, ST, c, g0, gc, o, i_re, i_im, v_re, v_im, y):
    """For each row b of ST: correct with (i_re[b], i_im[b]) and the gate state g0, then
    predict with (v_re, v_im); y[b] = w_m_hat. Returns the first row the correction
    refused (a non-finite state), or -1."""
    for b in range(ST.shape[0]):
        st = ST[b]
        g = g0.copy()
        if estimator_correct(kind, st, c, g, gc, i_re[b], i_im[b], math.nan, o):
            return b
        y[b] = o[ESTIMATE_OUT.w_m]
        estimator_predict(kind, st, c, g, gc, v_re, v_im)
    return -1


_one_sample = jit(_one_sample_py)


# ------------------------------------------------------------------- state layouts
# the observers with a linearised map: those whose spec names its dynamic fields
OBSERVERS = LINEARISED


def dynamic_fields(p: Params, name: str) -> tuple[list[Field], dict[str, str]]:
    """(dynamic fields, {left-out field: why}) of observer ``name`` for a parameter set:
    its spec's (core/observers/<module>.py)."""
    fields_of = estimator_info(name).spec().dynamic_fields
    if fields_of is None:
        raise ValueError(f"observer {name!r}: not one of {', '.join(OBSERVERS)}")
    return fields_of(p)


class NotConverged(ImdriveError, RuntimeError):
    """No fixed point of the observer map was found at this operating point."""


class ObserverMap:
    """One sample of observer ``name`` (model ``params``) beside the plant at ``op``, in
    the synchronous frame (module docstring). ``sigma_i``: the frozen noise level of an
    observer that adapts to the noise (its spec's ``freeze_noise``: the ASMO; A rms per
    phase; 0 = the noise-free cap); ``w_b``: its spec's ``speed_bandwidth`` there (nan
    without one); the fields its spec's ``idle_fields`` names are left out."""

    def __init__(self, params: Params, name: str, op: OperatingPoint, sigma_i: float = 0.0):
        if name not in OBSERVERS:
            raise ValueError(f"observer {name!r}: not one of {', '.join(OBSERVERS)}")
        p = observer_params(params, name)
        self.params, self.name, self.op = p, name, op
        est = make_estimator(p)
        self.est = est
        self.T_s = p.drive.T_s
        self.n_p = p.motor.n_p
        self.kind = est.kind
        ev = est.vectors()
        self.c = ev.c.copy()
        self.st0 = ev.st.copy()
        self.gc = ev.gc
        g = ev.g.copy()  # the gate open (its hold already served), |psi| at nominal
        g[BASE_STATE.gate_open], g[BASE_STATE.gate_code], g[BASE_STATE.gate_count] = 1.0, OK, 0.0
        g[BASE_STATE.psi_gate] = p.psi_r_nom
        self.g0 = g
        self.sigma_i = sigma_i
        spec = estimator_info(name).spec()
        if spec.freeze_noise is not None:
            spec.freeze_noise(self.st0, self.c, sigma_i)
        # the bandwidth at the frozen noise level and |psi_hat| = |psi_r| of the point
        self.w_b = (
            math.nan
            if spec.speed_bandwidth is None
            else spec.speed_bandwidth(self.st0, self.c, abs(op.psi_r))
        )
        self._steady: dict[str, complex] = (
            {} if spec.steady_state is None else spec.steady_state(self.st0, p, op.w_e, op.psi_r)
        )
        lay = type(est).state_layout
        self.layout = lay
        self.fields, self.left_out = dynamic_fields(p, name)
        idle = {} if spec.idle_fields is None else spec.idle_fields(self.c, op.w_e, op.T_e)
        for fname, why in idle.items():
            if any(f.name == fname for f in self.fields):
                # a constant where a step cannot move it (a neutral mode otherwise)
                self.fields = [f for f in self.fields if f.name != fname]
                self.left_out[fname] = why
        names: list[str] = []
        idx: list[int] = []  # the state vector's index of each coordinate
        scale: list[float] = []
        vec: list[int] = []
        for f in self.fields:
            parts = (f.name + "_re", f.name + "_im") if f.kind in ("vec", "pair") else (f.name,)
            for j, part in enumerate(parts):
                if f.kind == "vec" and j == 0:
                    vec.append(len(idx))
                names.append(part)
                idx.append(getattr(lay, part))
                scale.append(f.scale)
        self.n_fields = len(idx)
        self.cov = spec.covariance
        if self.cov:
            nx = len(lay)
            if len(self.st0) != nx + nx * nx:
                raise ValueError(  # the one such observer: the EKF with R_r in its state
                    "the linearised map does not carry the EKF's R_r state "
                    "(estimator.ekf_eta_rate > 0, ekf.py (E6)): set it to 0"
                )
            self.tri = np.triu_indices(nx)
            self.nx = nx
            names += [f"P{r}{s}" for r, s in zip(*self.tri)]
        self.names = names
        self.idx = np.array(idx, dtype=np.int64)
        self.vec = np.array(vec, dtype=np.int64)  # positions of the re parts of "vec" fields
        self._scale = np.array(scale)
        self.ns = len(names)
        self.o = np.zeros(len(ESTIMATE_OUT))
        self._y1 = np.empty(1)
        self._ca, self._sa = math.cos(op.w_e * self.T_s), math.sin(op.w_e * self.T_s)
        self.X0: np.ndarray | None = None
        self.resid = math.nan
        self.found = ""
        self.run_note = ""

    # ------------------------------------------------------------------ the map
    def _rotation(self, angle: float) -> np.ndarray:
        """The real rotation of the EKF state (i, psi by ``angle``, w_r unchanged)."""
        ca, sa = math.cos(angle), math.sin(angle)
        Rm = np.eye(self.nx)
        for k in (0, 2):
            Rm[k : k + 2, k : k + 2] = [[ca, -sa], [sa, ca]]
        return Rm

    def load(self, X: np.ndarray, angle: float = 0.0) -> np.ndarray:
        """The kernel's state vectors for the rows of X (synchronous frame; one state for a
        1-D X), the stationary frame at ``angle`` from the synchronous one (0 at sample 0)."""
        Xb = np.atleast_2d(X)
        ST = np.tile(self.st0, (Xb.shape[0], 1))
        Xn = Xb[:, : self.n_fields].copy()
        if angle:
            ca, sa = math.cos(angle), math.sin(angle)
            re, im = Xn[:, self.vec].copy(), Xn[:, self.vec + 1].copy()
            Xn[:, self.vec], Xn[:, self.vec + 1] = ca * re - sa * im, sa * re + ca * im
        ST[:, self.idx] = Xn
        if self.cov:
            nx = self.nx
            P = np.zeros((Xb.shape[0], nx, nx))
            P[:, self.tri[0], self.tri[1]] = Xb[:, self.n_fields :]
            P[:, self.tri[1], self.tri[0]] = Xb[:, self.n_fields :]
            if angle:
                Rm = self._rotation(angle)
                P = Rm @ P @ Rm.T
            ST[:, nx:] = P.reshape(Xb.shape[0], nx * nx)
        return ST[0] if X.ndim == 1 else ST

    def extract(self, ST: np.ndarray, angle: float) -> np.ndarray:
        """X of the kernel's state vector(s) ``ST`` whose stationary frame is at ``angle``."""
        Sb = np.atleast_2d(ST)
        X = np.empty((Sb.shape[0], self.ns))
        Xn = Sb[:, self.idx]
        ca, sa = math.cos(angle), math.sin(angle)
        re, im = Xn[:, self.vec].copy(), Xn[:, self.vec + 1].copy()
        Xn[:, self.vec], Xn[:, self.vec + 1] = ca * re + sa * im, ca * im - sa * re
        X[:, : self.n_fields] = Xn
        if self.cov:
            nx = self.nx
            P = Sb[:, nx:].reshape(Sb.shape[0], nx, nx)
            Rm = self._rotation(-angle)
            X[:, self.n_fields :] = (Rm @ P @ Rm.T)[:, self.tri[0], self.tri[1]]
        return X[0] if ST.ndim == 1 else X

    def step_batch(self, X: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One sample for each row of X with the current perturbations ``delta`` (complex,
        one per row): (X_{k+1} rows, y_k = w_m_hat per row); compiled (:func:`_one_sample`)."""
        ST = self.load(X)
        i = self.op.I + np.asarray(delta, complex)
        y = np.empty(ST.shape[0])
        bad = _one_sample(
            self.kind, ST, self.c, self.g0, self.gc, self.o,
            np.ascontiguousarray(i.real), np.ascontiguousarray(i.imag),
            self.op.V.real, self.op.V.imag, y,
        )  # fmt: skip
        if bad >= 0:
            raise FloatingPointError(f"{self.name}: the correction refused the state")
        return self.extract(ST, self.op.w_e * self.T_s), y

    def step(self, X: np.ndarray, delta: complex = 0j) -> tuple[np.ndarray, float]:
        """(X_{k+1}, y_k = w_m_hat) for X_k and the current perturbation ``delta``."""
        if self.cov:
            Xn, y = self.step_batch(X[None, :], np.array([delta]))
            return Xn[0], float(y[0])
        st = self.st0.copy()  # the batch path for one state, without its 2-D overheads
        st[self.idx] = X
        i = self.op.I + delta
        y = self._y1
        bad = _one_sample(
            self.kind, st[None, :], self.c, self.g0, self.gc, self.o,
            np.array([i.real]), np.array([i.imag]), self.op.V.real, self.op.V.imag, y,
        )  # fmt: skip
        if bad >= 0:
            raise FloatingPointError(f"{self.name}: the correction refused the state")
        Xn = st[self.idx]
        v, ca, sa = self.vec, self._ca, self._sa
        re, im = Xn[v], Xn[v + 1]
        Xn[v], Xn[v + 1] = ca * re + sa * im, ca * im - sa * re
        return Xn, float(y[0])

    def steps(self, X: np.ndarray, n: int) -> np.ndarray:
        """X after n samples of the steady-state inputs (compiled: the compare loop)."""
        st = self.load(X)
        g = self.g0.copy()
        k = np.arange(n)
        ph = np.exp(1j * self.op.w_e * self.T_s * k)
        i, v = self.op.I * ph, self.op.V * ph
        w = np.empty(n)
        psi = np.empty(n)
        rr = np.empty(n)
        gate = np.zeros(n, bool)
        done, *_ = observer_loop(
            0, n, self.kind, st, self.c, g, self.gc, self.o,
            np.ascontiguousarray(i.real), np.ascontiguousarray(i.imag),
            np.ascontiguousarray(v.real), np.ascontiguousarray(v.imag), w, psi, rr, gate,
        )  # fmt: skip
        if done < n or not np.all(np.isfinite(st)):
            self.run_note = f"diverged in a run on the steady-state inputs (sample {done})"
            raise FloatingPointError(f"{self.name}: the observer run stopped at sample {done}")
        m = min(n, int(round(1.0 / self.T_s)))
        last = w[-m:] * RPM
        closed = "" if gate[-m:].all() else ", the gate closing (|psi_hat| below its level)"
        self.run_note = (
            f"a run on the steady-state inputs: w_m_hat within {last.min():.1f}..{last.max():.1f} "
            f"rpm over its last second (true {self.op.n_rpm:g} rpm){closed}"
        )
        return self.extract(st, (self.op.w_e * self.T_s * n) % (2.0 * math.pi))

    def run(self, i_ab: np.ndarray, v_ab: np.ndarray, X: np.ndarray, angle: float) -> np.ndarray:
        """The observer open loop on recorded inputs (stationary frame: measured currents
        i_ab[k], voltages v_ab[k]) from the state X given in the synchronous frame whose
        angle to the stationary one is ``angle`` at the first sample, the gate open:
        w_m_hat per sample (NaN from where it stopped)."""
        n = len(i_ab)
        st = self.load(X, angle)
        g = self.g0.copy()
        w = np.full(n, np.nan)
        psi, rr, gate = np.empty(n), np.empty(n), np.zeros(n, bool)
        observer_loop(
            0, n, self.kind, st, self.c, g, self.gc, self.o,
            np.ascontiguousarray(i_ab.real), np.ascontiguousarray(i_ab.imag),
            np.ascontiguousarray(v_ab.real), np.ascontiguousarray(v_ab.imag), w, psi, rr, gate,
        )  # fmt: skip
        return w

    # ------------------------------------------------------------------ linearisation
    def steps_h(self, X: np.ndarray) -> np.ndarray:
        """Finite-difference steps: 1e-6 of each field's typical size (and of its value)."""
        h = 1e-6 * np.maximum(self._scale, np.abs(X[: self.n_fields]))
        if not self.cov:
            return h
        nx = self.nx
        P = np.zeros((nx, nx))
        P[self.tri] = X[self.n_fields :]
        d = np.sqrt(np.maximum(np.abs(np.diag(P)), 1e-12))
        hp = 1e-6 * np.outer(d, d)[self.tri]
        return np.concatenate([h, hp])

    def jacobian(self, X: np.ndarray, du: float = 1e-6) -> tuple[np.ndarray, ...]:
        """(A, B, C, D) at X by central differences (B, D: the current's d and q parts)."""
        n = self.ns
        h = self.steps_h(X)
        E = np.diag(h)
        rows = np.concatenate([X + E, X - E, np.tile(X, (4, 1))])
        dl = np.zeros(2 * n + 4, complex)
        dl[2 * n :] = (du, 1j * du, -du, -1j * du)
        Xn, y = self.step_batch(rows, dl)
        A = ((Xn[:n] - Xn[n : 2 * n]) / (2.0 * h)[:, None]).T
        C = (y[:n] - y[n : 2 * n]) / (2.0 * h)
        B = ((Xn[2 * n : 2 * n + 2] - Xn[2 * n + 2 :]) / (2.0 * du)).T
        D = (y[2 * n : 2 * n + 2] - y[2 * n + 2 :]) / (2.0 * du)
        return A, B, C, D

    def guess(self) -> np.ndarray:
        """The observer's state if it matched the plant exactly (Newton's start)."""
        op, p = self.op, self.params
        m = p.motor
        T_e = m.k_T * (op.psi_r.conjugate() * op.I).imag
        tau = T_e - m.B * op.w_r / m.n_p
        back = cmath.exp(-1j * op.w_e * self.T_s)  # the last sample, synchronous frame
        vals: dict[str, complex | float] = {
            "i": op.I,
            "psi": op.psi_r,
            "x": op.w_r,
            "w_r": op.w_r,
            "xi": op.w_r,
            "wef": op.w_e,
            "tef": T_e,
            "t_I": tau,
            "tau_L": tau,
            "eta": m.eta,
            "a_s": m.a_s,
            "psi_i": op.psi_r,
            "i_prev": op.I * back,
            "v": op.V * back,
        }
        vals.update(self._steady)
        X = np.zeros(self.ns)
        j = 0
        for f in self.fields:
            v = vals.get(f.name, 0.0)
            if f.kind in ("vec", "pair"):
                X[j], X[j + 1] = complex(v).real, complex(v).imag
                j += 2
            else:
                X[j] = float(v.real if isinstance(v, complex) else v)
                j += 1
        if self.cov:
            P = self.est.vectors().st[self.nx :].reshape(self.nx, self.nx).copy()
            P[-1, -1] = 1.0
            X[self.n_fields :] = P[self.tri]
        return X

    def _newton(self, X: np.ndarray, iters: int) -> tuple[np.ndarray, float]:
        """Newton's method on F(X) - X with a backtracking step (the residual, relative to
        the fields' typical sizes, must fall in the 2-norm; stops when it stalls);
        returns (X, the largest relative residual)."""
        sc = np.abs(self.steps_h(X)) * 1e6

        def resid(Y):
            r = self.step(Y)[0] - Y
            return r, float(np.linalg.norm(r / sc))

        r, res = resid(X)
        slow = 0
        for _ in range(iters):
            if res < 1e-13:
                break
            Am = self.jacobian(X)[0] - np.eye(self.ns)
            dX = np.linalg.lstsq(Am, -r, rcond=None)[0]
            for _ in range(6):
                Y = X + dX
                try:
                    rY, resY = resid(Y)
                except FloatingPointError:
                    resY = math.inf
                if resY < res:
                    break
                dX = 0.25 * dX
            else:
                break  # no step lowers the residual
            slow = slow + 1 if resY > 0.5 * res else 0
            X, r, res = Y, rY, resY
            if slow >= 3:
                break  # no convergence: the residual hardly falls
        return X, float(np.max(np.abs(r) / sc))

    def fixed_point(
        self,
        starts: Sequence[np.ndarray | Callable[[], np.ndarray | None] | None] = (),
        iters: int = 30,
        run_s: float = 8.0,
        tol: float = 1e-9,
    ) -> np.ndarray:
        """X* by Newton's method: from :meth:`guess` (the observer matching the plant),
        failing that from each of ``starts`` (a state, or a function giving one, e.g. a
        continuation of another fixed point): the equilibrium connected to the truth is
        the one sought. Failing that, from the state the observer reaches after running
        1, 2, 4, ... ``run_s`` seconds on the steady-state inputs (the EKF's covariance
        starts there), accepted only if it is stable (the run converges to it: an
        unstable equilibrium found from a wandering state says nothing about the
        observer). ``self.found`` says which; :class:`NotConverged` if none (no steady
        state there: where looked at, the observer runs into a limit cycle or diverges)."""
        best = [math.inf]

        def attempt(X: Any, how: str, stable_only: bool = False) -> np.ndarray | None:
            """The fixed point found from ``X`` (kept in self.X0), or None."""
            try:
                if callable(X):
                    X = X()
                if X is None or len(X) != self.ns:
                    return None
                X, res = self._newton(np.asarray(X, float), iters)
                if res < tol and stable_only:
                    mu = np.linalg.eigvals(self.jacobian(X)[0])
                    if np.max(np.abs(mu)) >= 1.0:
                        return None
            except (FloatingPointError, np.linalg.LinAlgError, ZeroDivisionError):
                return None
            best[0] = min(best[0], res)
            if res < tol:
                self.resid, self.X0, self.found = res, X, how
                return X
            return None

        if not self.cov and (X0 := attempt(self.guess(), "guess")) is not None:
            return X0
        for k, X in enumerate(starts):
            if X is not None and (X0 := attempt(X, f"start {k}")) is not None:
                return X0
        X = self.guess()
        t, chunk = 0.0, 1.0
        while t < run_s:
            try:
                X = self.steps(X, int(round(chunk / self.T_s)))
            except FloatingPointError:
                break  # the observer diverged on these inputs
            t += chunk
            chunk = t
            if (X0 := attempt(X, f"run {t:g} s", stable_only=True)) is not None:
                return X0
        self.resid = best[0]
        raise NotConverged(
            f"{self.name} at {self.op.n_rpm:g} rpm, T_L = {self.op.T_L:g} N m: no steady "
            f"state found (relative residual {best[0]:.2g}); {self.run_note}"
        )

    def linearise(self) -> tuple[np.ndarray, ...]:
        """(A, B, C, D) at the fixed point (found first if needed)."""
        if self.X0 is None:
            self.fixed_point()
        assert self.X0 is not None
        self.A, self.B, self.C, self.D = self.jacobian(self.X0)
        return self.A, self.B, self.C, self.D

    def poles(self) -> tuple[np.ndarray, np.ndarray]:
        """(mu, lambda = ln(mu)/T_s) of the linearised map (mu = 0 gives -inf)."""
        A = self.linearise()[0]
        mu = np.linalg.eigvals(A).astype(complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = np.log(mu) / self.T_s
        lam[mu == 0] = complex(-math.inf, 0.0)
        return mu, lam

    @property
    def w_m_hat(self) -> float:
        """w_m_hat at the fixed point (mechanical rad/s): its bias is the steady error."""
        assert self.X0 is not None
        return self.step(self.X0)[1]


# ------------------------------------------------------------------ frequency responses
def freq_response(A, B, C, D, f, T_s):
    """H[f_index, output, input] (complex) at synchronous-frame frequencies f (Hz, may be
    negative), H(z) = C (zI - A)^-1 B + D, z = e^{j 2 pi f T_s}; C, D 2-D (outputs x ...)."""
    C = np.atleast_2d(C)
    D = np.atleast_2d(D)
    n = A.shape[0]
    out = np.empty((len(f), C.shape[0], B.shape[1]), complex)
    eye = np.eye(n)
    for k, fk in enumerate(f):
        z = cmath.exp(2j * math.pi * fk * T_s)
        out[k] = C @ np.linalg.solve(z * eye - A, B) + D
    return out


def psd_white(H, sigma_ab, T_s):
    """One-sided PSD (per Hz) of each output for white isotropic noise sigma_ab per
    component: 2 sigma_ab² T_s (|H_d|² + |H_q|²)."""
    return 2.0 * sigma_ab**2 * T_s * np.sum(np.abs(H) ** 2, axis=2)


def rms_white(A, B, C, D, sigma_ab, T_s, n=4001, f_lo=0.2):
    """RMS of each output for white isotropic noise: the PSD integrated from ``f_lo`` up
    to Nyquist on a log-spaced grid (below f_lo the split of a loop into parts can be
    unbounded: two integrators of one loop)."""
    f = np.geomspace(f_lo, 0.5 / T_s, n)
    H = freq_response(A, B, C, D, f, T_s)
    S = psd_white(H, sigma_ab, T_s)
    return np.sqrt(np.trapezoid(S, f, axis=0))


def sinusoid_gain(H):
    """|H_d - j H_q| per output: the gain of a positive-sequence input phasor."""
    return np.abs(H[:, :, 0] - 1j * H[:, :, 1])

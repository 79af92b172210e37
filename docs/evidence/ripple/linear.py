"""Linearisation of the discrete prototype ASMO (asmo_proto.py) with the current as input.

As ``imdrive stability`` does for the product's observers
(imdrive_ros/analysis/stability/linear.py, which holds the general part: the operating
point and the frequency responses), the reference is the true machine at a frozen speed in
sinusoidal steady state (exact zero-order-hold discretisation, ``operating_point``); one
sample of the prototype observer (correct + predict, gate open)
is, in the frame rotating at w_e, a time-invariant map of its state. Here the *measured
current* is an input too, i_k = I·e^{j w_e k T_s}·(1) + delta_k·e^{j w_e k T_s}, with
delta the perturbation in the synchronous frame (two reals), entering all three uses of the
current (switching term, T_e_hat, w_e_hat) or a single one. Central differences give

    S_{k+1} = A S_k + B delta_k,     y_k = C S_k + D delta_k

for the outputs y = (w_r_hat, and its paths). A current-sensor noise that is white and
isotropic in the stationary frame is white and isotropic in the synchronous frame too, so

    PSD of y (one-sided, per Hz) = 2 sigma_ab² T_s (|H_d(f)|² + |H_q(f)|²),
    H(z) = C (zI - A)^-1 B + D,  z = e^{j 2 pi f T_s},

and a positive-sequence sinusoid A_n·e^{j 2 pi f_n t} in the stationary-frame currents gives
an output sinusoid at f_n - f_e of amplitude |H_d - j H_q|·A_n.
"""

from __future__ import annotations

import cmath
import dataclasses

import asmo_proto as P
import numpy as np

from imdrive_ros.analysis.stability import linear as _lin
from imdrive_ros.analysis.stability.linear import (  # noqa: F401 (used by the scripts)
    freq_response,
    psd_white,
    rms_white,
    sinusoid_gain,
)

S = P.S
ROT = {0: ("i", "p", "zf"), 1: ("i", "p", "q")}
REAL = {0: ("x", "xc", "tau", "wr"), 1: ("x", "ti", "tau", "wr", "wef", "tef")}
INV_C = {0: ("k2",), 1: ("m", "ml", "k2")}  # complex, rotation-invariant
OUTPUTS = {0: ("wr", "d_p", "x", "d_c"), 1: ("wr", "d_p", "x")}
CHANNELS = ("all", "Z", "T", "W")


def operating_point(params, n_rpm, T_L):
    """The plant's steady state as a dict (the keys the scripts read: I, V, w_e, w_r, psi_r)."""
    return dataclasses.asdict(_lin.operating_point(params, n_rpm, T_L))


class Map:
    """One sample of the prototype in the synchronous frame at ``op``."""

    def __init__(self, params, op, **opt):
        self.est = P.ProtoASMO(params, **opt)
        self.c = self.est._c
        self.law = int(self.c[P.C.law])
        self.op = op
        self.T_s = params.drive.T_s
        self.n_p = params.motor.n_p
        self.rot = cmath.exp(-1j * op["w_e"] * self.T_s)
        self.fields = []
        for n in ROT[self.law]:
            self.fields += [(n + "_re", True), (n + "_im", True)]
        for n in REAL[self.law]:
            self.fields.append((n, False))
        for n in INV_C[self.law]:
            if n == "k2" and self.c[P.C.sched] == 0.0:
                continue  # g = 1: K2 = 0, not a state
            self.fields += [(n + "_re", False), (n + "_im", False)]
        self.idx = [getattr(S, f) for f, _ in self.fields]
        self.ns = len(self.fields)
        self.st = np.zeros(len(S))

    def _load(self, X):
        st = self.st
        st[:] = 0.0
        st[S.eta] = self.est._st[S.eta]
        for j, k in enumerate(self.idx):
            st[k] = X[j]

    def step(self, X, u=(0.0, 0.0), channel="all"):
        """X_{k+1} and outputs y_k for state X_k and input delta_k = u (sync frame)."""
        self._load(X)
        st = self.st
        I_op = self.op["I"]
        V = self.op["V"]
        d = complex(u[0], u[1])
        iz = I_op + (d if channel in ("all", "Z") else 0)
        iT = I_op + (d if channel in ("all", "T") else 0)
        iW = I_op + (d if channel in ("all", "W") else 0)
        c = self.c.copy()
        P.proto_correct(st, c, iz.real, iz.imag, True, iT.real, iT.imag, iW.real, iW.imag)
        y = np.array([st[getattr(S, n)] for n in OUTPUTS[self.law]])
        P.proto_predict(st, c, V.real, V.imag)
        out = np.empty(self.ns)
        j = 0
        while j < self.ns:
            f, rot = self.fields[j]
            if rot:
                v = complex(st[self.idx[j]], st[self.idx[j + 1]]) * self.rot
                out[j], out[j + 1] = v.real, v.imag
                j += 2
            else:
                out[j] = st[self.idx[j]]
                j += 1
        return out, y

    def guess(self):
        op = self.op
        I_op, Pp = op["I"], op["psi_r"]
        X = np.zeros(self.ns)
        names = [f for f, _ in self.fields]
        X[names.index("i_re")], X[names.index("i_im")] = I_op.real, I_op.imag
        X[names.index("p_re")], X[names.index("p_im")] = Pp.real, Pp.imag
        kT = self.est.k_T
        T_e = kT * (Pp.real * I_op.imag - Pp.imag * I_op.real)
        B = self.c[P.C.B]
        X[names.index("x")] = op["w_r"]
        X[names.index("wr")] = op["w_r"]
        X[names.index("tau")] = T_e - B * op["w_r"] / self.n_p
        if self.law == 1:
            X[names.index("ti")] = X[names.index("tau")]
            X[names.index("wef")] = op["w_e"]
            X[names.index("tef")] = T_e
        return X

    def scale(self):
        sc = np.full(self.ns, 1e-6)
        for j, (f, _) in enumerate(self.fields):
            if f.startswith(("zf", "q")):
                sc[j] = 1e-4 if f.startswith("zf") else 1e-7
            elif f.startswith(("p_", "k2", "m_", "ml_")):
                sc[j] = 1e-8
        return sc

    def fixed_point(self, iters=30):
        X = self.guess()
        for _ in range(iters):
            r = self.step(X)[0] - X
            if np.max(np.abs(r)) < 1e-12:
                break
            A = self.jac(X)[0] - np.eye(self.ns)
            X = X + np.linalg.lstsq(A, -r, rcond=None)[0]
        self.X0 = X
        self.resid = float(np.max(np.abs(self.step(X)[0] - X)))
        return X

    def jac(self, X=None, channel="all", du=1e-6):
        X = self.X0 if X is None else X
        sc = self.scale()
        ny = len(OUTPUTS[self.law])
        A = np.empty((self.ns, self.ns))
        Cm = np.empty((ny, self.ns))
        for j in range(self.ns):
            Xp, Xm = X.copy(), X.copy()
            Xp[j] += sc[j]
            Xm[j] -= sc[j]
            (a, ya), (b, yb) = self.step(Xp, channel=channel), self.step(Xm, channel=channel)
            A[:, j] = (a - b) / (2 * sc[j])
            Cm[:, j] = (ya - yb) / (2 * sc[j])
        Bm = np.empty((self.ns, 2))
        Dm = np.empty((ny, 2))
        for j in range(2):
            u = np.zeros(2)
            u[j] = du
            (a, ya), (b, yb) = self.step(X, u, channel), self.step(X, -u, channel)
            Bm[:, j] = (a - b) / (2 * du)
            Dm[:, j] = (ya - yb) / (2 * du)
        return A, Bm, Cm, Dm

    def linearise(self, channel="all"):
        if not hasattr(self, "X0"):
            self.fixed_point()
        self.A, self.B, self.C, self.D = self.jac(channel=channel)
        return self.A, self.B, self.C, self.D

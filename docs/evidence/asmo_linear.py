"""Linearisation of the discrete ASMO around a steady operating point (helper module).

**First round (the ASMO's speed law before issue 9): runs only at commit 72e30cb**
(``git worktree add /tmp/r1 72e30cb``, then run it there); it reads state fields and
parameters the current ASMO no longer has. Kept, not ported, as the record of
docs/asmo_gain_choice.md (the current linearisation: imdrive_ros/analysis/stability); the
current code's evidence is listed in docs/evidence/README.md.

Used by ``pole_map.py`` and ``gain_choice.py``; run on demand, not part of the tests.

The reference is the true machine at a *frozen* speed in sinusoidal steady state, fed by a
zero-order-hold voltage V·e^{j·w_e·k·T_s} (the exact discretisation of eq. (1)-(2) for that
speed, so the measured currents i_k = X_i·e^{j·w_e·k·T_s} are what the plant would publish).
The ASMO is the real per-sample code of ``imdrive_ros.core.observers.asmo`` (the compiled
``asmo_correct`` / ``asmo_predict`` kernels, gate open). Its equations are rotation-equivariant
(complex arithmetic; the component-wise ``sat`` is linear inside the boundary layer, where
the observer stays), so in the synchronous frame rotating at w_e one sample is a
time-invariant map S_{k+1} = e^{-j·w_e·T_s}·F(S_k; X_i, V) of the observer state

    S = (i_hat, psi_hat, z_f  [complex, 2 reals each], x, x_c, tau_L_hat, w_r_hat)  (10 reals)
        (+ K2 [complex] for the hybrid gain, whose K2 is low-passed, i.e. a state)

(z, and K2 of the other choices, are recomputed from S inside each correction; eta_hat is
constant with lambda_eta = 0; the constant vector is restored before every sample, since
the optional R_s estimate writes into it). Its fixed point is found by Newton's method and its Jacobian by central
differences; mu = eig(dF/dS) are the discrete poles of the observer-error dynamics with
the true machine as the reference, lambda = ln(mu)/T_s their continuous equivalents.

``continuous_model`` is the hand-derived counterpart (design note (9)-(12), §3.4, inside the
boundary layer z = (K1/Phi)·e_i), stated in docs/asmo_gain_choice.md §2.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from imdrive_ros.core.observers import asmo as A
from imdrive_ros.core.params import Params

NS = 10


# ------------------------------------------------------------------ operating point
def operating_point(params: Params, n_rpm: float, T_L: float) -> dict:
    """Steady state of the machine at mechanical speed n_rpm (frozen) with T_e = T_L + B·w_m.

    The stator-flux magnitude is the controller's reference psi_s_nom (the DSFOC regulates
    |psi_s_hat|, equal to |psi_s| at the estimator's equilibrium).
    """
    m = params.motor
    psi_s_ref = params.controller.psi_s_nom
    w_m = n_rpm * math.pi / 30.0
    w_r = m.n_p * w_m
    T_e = T_L + m.B * w_m
    sLs, k_T, eta = m.sigma_L_s, m.k_T, m.eta

    def psi_s_abs(Psi):
        i_d, i_q = Psi / m.L_m, T_e / (k_T * Psi)
        return abs(m.L_m / m.L_r * Psi + sLs * complex(i_d, i_q))

    lo, hi = 0.05, 1.0
    for _ in range(100):  # |psi_s| increases with Psi in this range
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if psi_s_abs(mid) < psi_s_ref else (lo, mid)
    Psi = 0.5 * (lo + hi)
    i_d, i_q = Psi / m.L_m, T_e / (k_T * Psi)
    I_c = complex(i_d, i_q)
    w_sl = eta * m.L_m * i_q / Psi
    w_e = w_r + w_sl
    psi_s = m.L_m / m.L_r * Psi + sLs * I_c
    V = m.R_s * I_c + 1j * w_e * psi_s  # continuous steady state (rotor-flux frame)
    # exact ZOH discretisation at the frozen speed: x' = M x + [b; 0] v
    b = 1.0 / sLs
    cc = m.L_m / (sLs * m.L_r)
    a1 = m.R_s / sLs + cc * m.L_m * eta
    M = np.array([[-a1, cc * (eta - 1j * w_r)], [eta * m.L_m, -(eta - 1j * w_r)]], complex)
    T_s = params.drive.T_s
    lam, Q = np.linalg.eig(M)
    Phi = Q @ np.diag(np.exp(lam * T_s)) @ np.linalg.inv(Q)
    Gam = np.linalg.solve(M, (Phi - np.eye(2))) @ np.array([b, 0.0])
    X = np.linalg.solve(cmath.exp(1j * w_e * T_s) * np.eye(2) - Phi, Gam * V)
    return {
        "n_rpm": n_rpm,
        "T_L": T_L,
        "T_e": T_e,
        "w_m": w_m,
        "w_r": w_r,
        "w_sl": w_sl,
        "w_e": w_e,
        "Psi": Psi,
        "I": complex(X[0]),
        "psi_r": complex(X[1]),
        "V": V,
        "I_cont": I_c,
        "power_sign": math.copysign(1.0, T_e * w_r) if T_e * w_r else 0.0,
    }


# ------------------------------------------------------------------ discrete observer map
class DiscreteASMO:
    """One sample of the real ASMO kernels in the synchronous frame (see module docstring)."""

    def __init__(self, params: Params, sched_code: float | None = None):
        est = A.ASMO(params)
        self.c0 = est.vectors().c.copy()
        if sched_code is not None:
            self.c0[A.ASMO_CONST.flux_gain] = sched_code
        self.c = self.c0.copy()
        self.k2_state = self.c0[A.ASMO_CONST.flux_gain] == 2.0
        self.ns = NS + 2 if self.k2_state else NS
        self.eta = est.vectors().st[A.ASMO_STATE.eta]
        self.a_s = est.vectors().st[
            A.ASMO_STATE.a_s
        ]  # the nominal R_s (the on-line estimate's start)
        self.n_p = params.motor.n_p
        self.T_s = params.drive.T_s
        self.B = params.motor.B
        self.k_T = params.motor.k_T
        self.st = np.zeros(len(A.ASMO_STATE))

    def step(self, S, op, gate_open=True, out=None):
        st = self.st
        st[:] = 0.0
        (
            st[A.ASMO_STATE.i_re],
            st[A.ASMO_STATE.i_im],
            st[A.ASMO_STATE.psi_re],
            st[A.ASMO_STATE.psi_im],
        ) = S[0], S[1], S[2], S[3]
        st[A.ASMO_STATE.zf_re], st[A.ASMO_STATE.zf_im] = S[4], S[5]
        st[A.ASMO_STATE.x], st[A.ASMO_STATE.x_c], st[A.ASMO_STATE.tau_L], st[A.ASMO_STATE.w_r] = (
            S[6],
            S[7],
            S[8],
            S[9],
        )
        st[A.ASMO_STATE.eta] = self.eta
        st[A.ASMO_STATE.a_s] = self.a_s
        if self.k2_state:
            st[A.ASMO_STATE.K2_re], st[A.ASMO_STATE.K2_im] = S[10], S[11]
        self.c[:] = self.c0
        I, V = op["I"], op["V"]
        res = A.asmo_correct(st, self.c, I.real, I.imag, gate_open)
        A.asmo_predict(st, self.c, V.real, V.imag)
        rot = cmath.exp(-1j * op["w_e"] * self.T_s)
        y = np.empty(self.ns) if out is None else out
        for k, (ir, ii) in enumerate(
            (
                (A.ASMO_STATE.i_re, A.ASMO_STATE.i_im),
                (A.ASMO_STATE.psi_re, A.ASMO_STATE.psi_im),
                (A.ASMO_STATE.zf_re, A.ASMO_STATE.zf_im),
            )
        ):
            v = complex(st[ir], st[ii]) * rot
            y[2 * k], y[2 * k + 1] = v.real, v.imag
        y[6], y[7], y[8], y[9] = (
            st[A.ASMO_STATE.x],
            st[A.ASMO_STATE.x_c],
            st[A.ASMO_STATE.tau_L],
            st[A.ASMO_STATE.w_r],
        )
        if self.k2_state:
            y[10], y[11] = st[A.ASMO_STATE.K2_re], st[A.ASMO_STATE.K2_im]
        return y, res

    def guess(self, op):
        I, P = op["I"], op["psi_r"]
        T_e_hat = self.k_T * (P.real * I.imag - P.imag * I.real)
        S = [
            I.real,
            I.imag,
            P.real,
            P.imag,
            0.0,
            0.0,
            op["w_r"],
            0.0,
            T_e_hat - self.B * op["w_r"] / self.n_p,
            op["w_r"],
        ]
        return np.array(S + [0.0, 0.0] if self.k2_state else S)

    SCALE = np.array([1e-6, 1e-6, 1e-7, 1e-7, 1e-4, 1e-4, 1e-6, 1e-6, 1e-7, 1e-6, 1e-8, 1e-8])

    def jacobian(self, S, op):
        n = self.ns
        J = np.empty((n, n))
        for j in range(n):
            h = self.SCALE[j]
            Sp, Sm = S.copy(), S.copy()
            Sp[j] += h
            Sm[j] -= h
            J[:, j] = (self.step(Sp, op)[0] - self.step(Sm, op)[0]) / (2 * h)
        return J

    def fixed_point(self, op, iters=12, tol=1e-10):
        S = self.guess(op)
        for _ in range(iters):
            r = self.step(S, op)[0] - S
            if np.max(np.abs(r)) < 1e-13:
                break
            Jm = self.jacobian(S, op) - np.eye(self.ns)
            dS = np.linalg.lstsq(Jm, -r, rcond=None)[0]
            S = S + dS
            if np.all(np.abs(dS) <= tol * (1.0 + np.abs(S))):
                break
        return S

    def poles(self, op):
        """(discrete eigenvalues mu, continuous equivalents ln(mu)/T_s, fixed point S, residual)."""
        S = self.fixed_point(op)
        resid = float(np.max(np.abs(self.step(S, op)[0] - S)))
        mu = np.linalg.eigvals(self.jacobian(S, op))
        with np.errstate(divide="ignore"):
            lam = np.log(mu.astype(complex)) / self.T_s
        return mu, lam, S, resid


def hybrid_weight(w_e, w_sl, eta, lam0, kappa=0.01, bias=1.0, sig_ratio=0.2):
    """w_g of the hybrid gain (asmo.py): 1 = eq. (13), 0 = g = 1."""
    sig2 = (sig_ratio * eta) ** 2
    u_p = 0.5 * (
        1.0 + math.tanh(w_e * w_sl / (kappa * eta * eta) + bias * sig2 / (w_sl * w_sl + sig2))
    )
    return 1.0 - u_p / (1.0 + (w_e / lam0) ** 4)


# ------------------------------------------------------------------ continuous model
def continuous_model(params: Params, op: dict, gain: str, w_blend: float | None = None):
    """A matrix of the hand-linearised observer error dynamics in the synchronous frame.

    States (true minus estimate where an error): e_i, e_psi, z_f (complex) and x, x_c,
    tau_L_hat (real); w_r_hat = K_pw·eps_w + x + x_c is algebraic; the true speed is frozen,
    so Delta_w = -delta w_r_hat. With a = g·(eta - j·w_r) the equations are

      de_i/dt   = -(a1 + K1/Phi + j·w_e)·e_i + c·[(eta - j·w_r)·e_psi - j·Dw·Psi]
      de_psi/dt = -(g/c)·z - j·w_e·e_psi  (+ the e_i coupling: = -(eta - j w_r) e_psi + j Dw Psi
                  - (g-1) z/c - j w_e e_psi),   z = (K1/Phi)·e_i
      dz_f/dt   = (z - z_f)/tau_z - j·w_e·z_f
      eps_w = Re{conj(z_f)·Psi}·w_e/(max(Psi², psi_min²)·max(w_e², w_n²)),
      eps_x = Im{conj(z_f)·Psi}/max(Psi², psi_min²)
      dx/dt = K_iw·eps_w + n_p·(dT_e_hat - tau_L - B·w_r_hat/n_p)/J,  dT_e_hat = -k_T·Im{conj(e_psi)·I}
      dx_c/dt = k_x·eps_x - x_c/tau_leak,   dtau_L/dt = -k_tau·eps_w - k_taux·(k_x/K_ix)·eps_x
    """
    m, e = params.motor, params.asmo
    sLs = m.sigma_L_s
    cc = m.L_m / (sLs * m.L_r)
    eta = m.eta
    a1 = m.R_s / sLs + cc * m.L_m * eta
    lam0 = e.lambda0_ratio * eta
    w_r, w_e = op["w_r"], op["w_e"]
    g13 = (lam0 - 1j * w_e) / (eta - 1j * w_r)
    if gain == "unity":
        g = 1.0
    elif gain == "scheduled":
        g = g13
    else:  # hybrid: w_blend given, or the law of asmo.py at this point
        if w_blend is None:
            w_blend = hybrid_weight(op["w_e"], op["w_sl"], eta, lam0)
        g = 1.0 + w_blend * (g13 - 1.0)
    kz = e.K1 / e.Phi
    Psi = op["Psi"]  # rotor-flux frame: Psi real
    I = op["I_cont"]
    psi_min2 = (e.psi_min * params.psi_r_nom) ** 2
    den = max(Psi * Psi, psi_min2)
    wn2 = max(w_e * w_e, e.w_n**2)
    K_pw = e.alpha_w / cc
    K_iw = lam0 * K_pw
    kx = e.K_ix / (1.0 + (w_e / e.w_fade) ** 2)
    fx = kx / e.K_ix if e.K_ix > 0 else 0.0
    n_p, J, B = m.n_p, m.J, m.B
    # optional load-torque schedule (estimator.k_tau_hi / k_taup, if present and on)
    k_tau, k_taup = e.k_tau, 0.0
    k_tau_hi, k_taup_set = getattr(e, "k_tau_hi", 0.0), getattr(e, "k_taup", 0.0)
    if k_tau_hi > 0.0 or k_taup_set > 0.0:
        u = (abs(w_e) - e.w_tau_lo) / (e.w_tau_hi - e.w_tau_lo)
        u = min(max(u, 0.0), 1.0)
        f_tau = u * u * (3.0 - 2.0 * u)
        if k_tau_hi > k_tau:
            k_tau += (k_tau_hi - k_tau) * f_tau
        k_taup = k_taup_set * f_tau
    # real state vector: [ei_r, ei_i, ep_r, ep_i, zf_r, zf_i, x, xc, tau]
    n = 9
    Amat = np.zeros((n, n))

    def cplx_block(coef):  # multiplication by a complex number as a 2x2 real block
        return np.array([[coef.real, -coef.imag], [coef.imag, coef.real]])

    # eps_w, eps_x as rows over the state (depend on zf only)
    ew = np.zeros(n)
    ew[4] = Psi * w_e / (den * wn2)  # Re{conj(zf) Psi} = zf_r Psi
    ex = np.zeros(n)
    ex[5] = -Psi / den  # Im{conj(zf) Psi} = -zf_i Psi
    # w_r_hat row: K_pw eps_w + x + xc ; Dw = -w_r_hat perturbation
    wr = K_pw * ew
    wr[6] += 1.0
    wr[7] += 1.0
    dw = -wr
    # e_i
    Amat[0:2, 0:2] = cplx_block(-(a1 + kz + 1j * w_e))
    Amat[0:2, 2:4] = cplx_block(cc * (eta - 1j * w_r))
    jPsi = cc * (-1j) * Psi  # coefficient of Dw
    Amat[0, :] += jPsi.real * dw
    Amat[1, :] += jPsi.imag * dw
    # e_psi = -(eta - j w_r) e_psi + j Dw Psi - (g-1) z/c - j w_e e_psi
    Amat[2:4, 2:4] = cplx_block(-(eta - 1j * w_r) - 1j * w_e)
    Amat[2:4, 0:2] = cplx_block(-(g - 1.0) * kz / cc)
    Amat[2, :] += (1j * Psi).real * dw
    Amat[3, :] += (1j * Psi).imag * dw
    # z_f
    Amat[4:6, 0:2] = cplx_block(kz / e.tau_z + 0j)
    Amat[4:6, 4:6] = cplx_block(-1.0 / e.tau_z - 1j * w_e)
    # dT_e_hat = -k_T Im{conj(e_psi) I} = -k_T (ep_r I_i - ep_i I_r)
    dTe = np.zeros(n)
    dTe[2] = -m.k_T * I.imag
    dTe[3] = m.k_T * I.real
    mech = 1.0 if e.mech_ff else 0.0
    Amat[6, :] = K_iw * ew + mech * n_p / J * (dTe + k_taup * ew - B * wr / n_p)
    Amat[6, 8] += -mech * n_p / J
    Amat[7, :] = kx * ex
    Amat[7, 7] += -1.0 / e.tau_leak
    Amat[8, :] = -k_tau * ew - e.k_taux * fx * ex
    return Amat, g

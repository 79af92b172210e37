"""``imdrive stability`` (imdrive_ros/analysis/stability, docs/stability.md): the linearised
discrete observer beside a sensored drive in steady state.

1. The command finds an unstable region where one is known. The first round's (g = 1,
   ``flux_gain: unity``, unstable in low-speed regeneration under load) no longer holds on
   the current ASMO: checked at its worst points. The plain Kubota observer
   (``luen_w_lambda: 0``) is used instead: its unstable region is derived in closed form in
   ``core/observers/luenberger.py`` (regeneration with 0 < w_e/w_r < k·a_s/(a_1 + eta)),
   and the command's classes follow that boundary; the shipped rotated gain has none.
   The current ASMO's own unstable band (light regenerating load at low speed) is found
   too.
2. The numerical linearisation of the discrete kernel step agrees with an analytic
   Jacobian of the continuous observer model discretised the same way (Heun/RK2 with the
   correction held over the period): the whole Luenberger step, and the ASMO's
   current/flux part (8)-(10).
3. A point classed stable and one classed unstable behave so in a run of the kind that was
   linearised: a sensored drive (the simulator, controller on its own current model) held
   at the point, the observer open loop on its measured currents and voltage commands
   (the compare loop), started from its fixed point plus a small error along the dominant
   mode: the error decays / grows at the predicted rate.
4. The state layouts: every field left out of the linearisation is a constant, a
   diagnostic or overwritten before it is read; every field kept is read.
5. Bad options: one line, exit 2.

Run with ``-s`` to see the numbers.
"""

from __future__ import annotations

import cmath
import dataclasses
import json
import math

import numpy as np
import pytest

from imdrive_ros.analysis import experiments as X
from imdrive_ros.analysis.stability import closed as C
from imdrive_ros.analysis.stability import grid as G
from imdrive_ros.analysis.stability import linear as L
from imdrive_ros.cli import main
from imdrive_ros.cli.stability import OBSERVERS
from imdrive_ros.core._kernels import clarke
from imdrive_ros.core.observers import asmo as A
from imdrive_ros.core.observers.luenberger import speed_law_gains
from imdrive_ros.core.params import Params, load_params
from imdrive_ros.core.scenario import PlantEvent, parse_scenario
from imdrive_ros.sim import simulate

RPM = 30.0 / math.pi


@pytest.fixture(scope="module")
def params() -> Params:
    return load_params()


def stability(tmp_path, name: str, *args: str, overrides: str = "") -> dict:
    """Run the command (in this process) into tmp_path/name; its JSON."""
    argv = ["stability", "--out", str(tmp_path / name), *args]
    if overrides:
        f = tmp_path / f"{name}.yaml"
        body = "".join(f"\n      {o.strip()}" for o in overrides.split(";"))
        f.write_text(f"/**:\n  ros__parameters:\n    estimator:{body}\n")
        argv += ["--params", str(f)]
    assert main(argv) == 0
    return json.loads((tmp_path / name / "stability.json").read_text())


def points(case: dict) -> dict[tuple[float, float], dict]:
    return {(p["n_rpm"], p["T_L"]): p for p in case["points"]}


# ------------------------------------------------------------ 1. known unstable regions
def test_the_plain_kubota_observers_unstable_region_is_found_where_derived(
    tmp_path, params, capsys
):
    """luenberger.py: with Kubota's real R = k² a_s the speed law's DC gain changes sign in
    regeneration for 0 < w_e/w_r < k a_s/(a_1 + eta) (0.80). Every grid point at least
    0.1 away from that boundary (and from w_e = 0) is classed accordingly: unstable inside,
    stable outside and when motoring; the shipped gain (R rotated, w_lambda = 2 pi 10 Hz)
    has no unstable point on the same grid."""
    grid = ["--observer", "luenberger", "--speeds", "90,150,200,300,450,900"]
    loads = "--loads=-7.2,-5.4,-3.6,7.2"
    plain = stability(tmp_path, "kubota", *grid, loads, overrides="luen_w_lambda: 0.0")
    shipped = stability(tmp_path, "rotated", *grid, loads, "--progress")
    err = capsys.readouterr().err
    assert "6 speeds x 4 loads = 24 points" in err and "stability luenberger [" in err
    assert "100.0%" in err  # the progress line, forced off a terminal
    m, k = params.motor, params.luenberger.k
    bound = k * m.a_s / (m.a1 + m.eta)
    checked = {"unstable": 0, "stable": 0}
    for (n, T), p in points(plain["cases"][0]).items():
        ratio = 2.0 * math.pi * p["f_e"] / (m.n_p * n * math.pi / 30.0)
        print(f"{n:5g} rpm {T:+5.1f} N m: w_e/w_r {ratio:+.2f}  max Re {p['max_re']:+8.2f}")
        if T < 0 and 0.1 < ratio < bound - 0.1:
            assert p["class"] == "unstable", (n, T, ratio, p["max_re"])
            checked["unstable"] += 1
        elif T > 0 or ratio > bound + 0.1:
            assert p["class"] == "stable", (n, T, ratio, p["max_re"])
            checked["stable"] += 1
    assert checked["unstable"] >= 5 and checked["stable"] >= 8, checked
    assert plain["cases"][0]["summary"]["counts"]["unstable"] >= 5
    c = shipped["cases"][0]["summary"]["counts"]
    assert c["unstable"] == 0 and c["no fixed point"] == 0, c
    for run in (plain, shipped):  # f_e = 0: the speed unobservable, a pole at the origin
        zf = run["cases"][0]["zero_frequency"]
        assert len(zf) == 3 and all(abs(p["f_e"]) < 1e-6 for p in zf), zf
        assert all(p["class"] == "marginal" and abs(p["max_re"]) < 0.05 for p in zf), zf


def test_classes_have_the_margin():
    """+0.02 1/s (the first round's worst hybrid point) is marginal, not unstable."""
    cls = [G.classify(x) for x in (-0.51, -0.49, 0.02, 0.49, 0.51, math.nan)]
    assert cls == ["stable", "marginal", "marginal", "marginal", "unstable", "no fixed point"]
    assert set(OBSERVERS) == set(L.OBSERVERS)  # the CLI's choices: those with a layout


def test_asmo_g1_no_longer_unstable_under_load_but_light_regeneration_is(tmp_path):
    """The first round's pole map had g = 1 unstable at 150 and 300 rpm with rated
    regenerating load (max Re +7.7, +7.9 1/s). On the current ASMO (speed law R1-R9) those
    points are stable with g = 1 and with the shipped hybrid gain, at both frozen
    bandwidths. Both are unstable at 60 rpm under a light regenerating load (-1.2 N m,
    f_e 1.7 Hz): the R_s projection (R2), (R8) is on there (docs/stability.md). The
    command also writes the Lyapunov run of S1, and the replayed ASMO is the run's. With R_s
    a parameter (lambda_Rs 0): the on-line R_s (R12) adds its own integrator, unstable beside
    a sensored drive at 150 rpm rated regeneration (+1.78 1/s; docs/asmo_robustness.md §10.6)."""
    args = ["--speeds", "60,150,300", "--loads=-7.2,-1.2", "--sigma-i", "0,0.05"]
    unity = stability(tmp_path, "unity", *args, "--scenario", "none",
                      overrides="flux_gain: unity; lambda_Rs: 0.0")  # fmt: skip
    hybrid = stability(tmp_path, "hybrid", *args, overrides="lambda_Rs: 0.0")
    for run in (unity, hybrid):
        assert len(run["cases"]) == 2  # sigma_i 0 (the cap) and 0.05 A
        for case in run["cases"]:
            pts = points(case)
            for key in ((150.0, -7.2), (300.0, -7.2)):
                assert pts[key]["class"] == "stable", (case["sigma_i"], key, pts[key]["max_re"])
            assert pts[(60.0, -1.2)]["class"] == "unstable", pts[(60.0, -1.2)]["max_re"]
    wb = [p["w_b"] for c in hybrid["cases"] for p in c["points"]]
    assert max(wb) == pytest.approx(1250.0) and min(wb) < 400.0  # cap and the 0.05 A value
    (ly,) = hybrid["lyapunov"]
    assert ly["scenario"] == "S1" and ly["replay_max_diff_rad_s"] == 0.0
    assert ly["w_b"] == pytest.approx(1250.0)
    out = tmp_path / "hybrid"
    for f in ("pole_map_sigma0.png", "root_locus_sigma0.05.png", "lyapunov_S1.png"):
        assert (out / f).stat().st_size > 10_000, f


# ------------------------------------------------------------ 2. analytic Jacobians
def _heun_rows(Mw, dMw, x, U, h, rot, dx, dw, dU):
    """Directional derivative of one Heun step x+ = x + h f + (h²/2) M f, f = M(w) x + U
    (U held; linear f, so this is the step exactly), rotated into the synchronous frame."""
    f = Mw @ x + U
    df = Mw @ dx + dw * (dMw @ x) + dU
    d = (dx + h * df + 0.5 * h * h * (dw * (dMw @ f) + Mw @ df)) * rot
    return [d[0].real, d[0].imag, d[1].real, d[1].imag]


def _model(p: Params, eta: float, a_s: float, w: float):
    """(1)-(2) as the observers integrate them: M(w) and dM/dw on x = (i_s, psi_r)."""
    m = p.motor
    Mw = np.array(
        [[-(a_s + m.c * eta * m.L_m), m.c * (eta - 1j * w)], [eta * m.L_m, -(eta - 1j * w)]]
    )
    return Mw, np.array([[0.0, -1j * m.c], [0.0, 1j]])


def luenberger_jacobian(p: Params, op: L.OperatingPoint, X: np.ndarray):
    """Analytic (A, B) of the Luenberger step (correct (L3)-(L5), then Heun of (L1)-(L2)
    with e_i, the gains and w_r_hat held) in the synchronous frame; X = (i, psi, xi)."""
    m, lu, h = p.motor, p.luenberger, p.drive.T_s
    k, wl = lu.k, lu.w_lambda
    ih, ps, xi = complex(X[0], X[1]), complex(X[2], X[3]), X[4]
    e = op.I - ih
    D = abs(ps) ** 2
    assert D > p.flux_floor2(p.asmo.psi_min)
    eps = (e.conjugate() * ps).imag / D
    K_p, K_i = speed_law_gains(p)  # (L6)
    w = K_p * eps + xi + h * K_i * eps
    gi = (k - 1) * (m.a1 + m.eta) - 1j * (k - 1) * w
    R = k * k * m.a_s * (cmath.exp(1j * math.atan(max(-wl, min(wl, w)) / m.eta)) if wl else 1)
    gp = (R - m.a_s - gi) / m.c
    Mw, dMw = _model(p, m.eta, m.a_s, w)
    x = np.array([ih, ps])
    U = np.array([m.b * op.V + gi * e, gp * e])
    rot = cmath.exp(-1j * op.w_e * h)

    def d(dih, dps, dxi, di):
        de = di - dih
        deps = ((de.conjugate() * ps).imag + (e.conjugate() * dps).imag) / D
        deps -= eps * 2.0 * (ps.conjugate() * dps).real / D
        dxi1 = dxi + h * K_i * deps
        dw = K_p * deps + dxi1
        dgi = -1j * (k - 1) * dw
        dR = 1j * R * dw / m.eta / (1 + (w / m.eta) ** 2) if wl and abs(w) < wl else 0.0
        dU = np.array([gi * de + dgi * e, gp * de + (dR - dgi) / m.c * e])
        return _heun_rows(Mw, dMw, x, U, h, rot, np.array([dih, dps]), dw, dU) + [dxi1]

    dirs = [(1, 0, 0, 0), (1j, 0, 0, 0), (0, 1, 0, 0), (0, 1j, 0, 0), (0, 0, 1, 0)]
    return np.array([d(*u) for u in dirs]).T, np.array([d(0, 0, 0, 1), d(0, 0, 0, 1j)]).T


@pytest.mark.parametrize("w_lambda", [None, 0.0])
@pytest.mark.parametrize("n_rpm, T_L", [(300, 7.2), (150, -7.2), (30, 3.6), (1440, 0.0)])
def test_luenberger_numerical_jacobian_equals_the_analytic_one(w_lambda, n_rpm, T_L):
    """The finite-difference A and B of the kernel step (synchronous frame, at the fixed
    point) equal the analytic ones within 1e-6 of their largest entry (measured: ~1e-9), and
    so do the eigenvalues (within 1e-6 of 1)."""
    p = load_params({} if w_lambda is None else {"estimator.luen_w_lambda": w_lambda})
    op = L.operating_point(p, n_rpm, T_L)
    M = L.ObserverMap(p, "luenberger", op)
    An, Bn, _, _ = M.linearise()
    Aa, Ba = luenberger_jacobian(p, op, M.X0)
    ea = np.abs(An - Aa).max() / np.abs(Aa).max()
    eb = np.abs(Bn - Ba).max() / np.abs(Ba).max()
    mu = np.sort_complex(np.linalg.eigvals(An)) - np.sort_complex(np.linalg.eigvals(Aa))
    print(f"\n{n_rpm} rpm {T_L:+} N m: |dA| {ea:.1e}, |dB| {eb:.1e}, |dmu| {abs(mu).max():.1e}")
    assert ea < 1e-6 and eb < 1e-6 and np.abs(mu).max() < 1e-6


def asmo_current_flux_rows(p: Params, M: L.ObserverMap) -> tuple[np.ndarray, list[int]]:
    """Analytic rows of i_hat, psi_hat of the ASMO step: (8) inside the boundary layer,
    z = (K1/Phi)(i_s - i_hat), then Heun of (9)-(10) with z, K2, w_r_hat, eta_hat held
    (u = b v + z, q = K2 z). w_r_hat and K2 are the correction's outputs: their
    sensitivities to the state are differenced on the correction kernel alone."""
    m, e, h = p.motor, p.asmo, p.drive.T_s
    I = M.op.I  # noqa: E741
    X0 = M.X0

    def correct(X):
        st = M.load(X)
        A.asmo_correct(st, M.c, I.real, I.imag, True)
        return np.array([st[A.ASMO_STATE.w_r], st[A.ASMO_STATE.K2_re], st[A.ASMO_STATE.K2_im]]), st

    (w, K2r, K2i), st0 = correct(X0)
    K2 = complex(K2r, K2i)
    ii, ip = M.names.index("i_re"), M.names.index("psi_re")
    ih, ps = complex(X0[ii], X0[ii + 1]), complex(X0[ip], X0[ip + 1])
    assert max(abs((I - ih).real), abs((I - ih).imag)) < e.Phi  # inside the layer
    z = e.K1 / e.Phi * (I - ih)
    assert abs(z - complex(st0[A.ASMO_STATE.z_re], st0[A.ASMO_STATE.z_im])) < 1e-9 * e.K1
    hs = M.steps_h(X0)
    S = np.empty((3, M.ns))
    for j in range(M.ns):
        dX = np.zeros(M.ns)
        dX[j] = hs[j]
        S[:, j] = (correct(X0 + dX)[0] - correct(X0 - dX)[0]) / (2 * hs[j])
    Mw, dMw = _model(p, st0[A.ASMO_STATE.eta], st0[A.ASMO_STATE.a_s], w)
    x = np.array([ih, ps])
    U = np.array([m.b * M.op.V + z, K2 * z])
    rot = cmath.exp(-1j * M.op.w_e * h)
    rows = np.empty((4, M.ns))
    for j in range(M.ns):
        dih = {ii: 1.0, ii + 1: 1j}.get(j, 0.0)
        dps = {ip: 1.0, ip + 1: 1j}.get(j, 0.0)
        dK2 = complex(S[1, j], S[2, j])
        dz = -e.K1 / e.Phi * dih
        dU = np.array([dz, dK2 * z + K2 * dz])
        rows[:, j] = _heun_rows(Mw, dMw, x, U, h, rot, np.array([dih, dps]), S[0, j], dU)
    return rows, [ii, ii + 1, ip, ip + 1]


@pytest.mark.parametrize("flux_gain", ["hybrid", "scheduled", "unity"])
@pytest.mark.parametrize("n_rpm, T_L", [(300, 7.2), (150, -7.2), (60, -1.2)])
def test_asmo_current_flux_part_equals_the_analytic_jacobian(flux_gain, n_rpm, T_L):
    """The i_hat, psi_hat rows of the ASMO's finite-difference A (every column: the
    speed-law states enter through w_r_hat and K2) equal the analytic ones within 1e-6 of
    their largest entry (measured: ~2e-8). R_s a parameter (lambda_Rs 0: the analytic rows
    hold R_s_hat at the model's)."""
    p = load_params({"estimator.flux_gain": flux_gain, "estimator.lambda_Rs": 0.0})
    M = L.ObserverMap(p, "asmo", L.operating_point(p, n_rpm, T_L))
    An = M.linearise()[0]
    rows, idx = asmo_current_flux_rows(p, M)
    err = np.abs(An[idx] - rows).max() / np.abs(rows).max()
    print(f"\n{flux_gain} {n_rpm} rpm {T_L:+} N m: |d rows| {err:.1e}")
    assert err < 1e-6


# ------------------------------------------------------------ 3. runs beside the drive
def fit_mode(t: np.ndarray, e: np.ndarray) -> tuple[float, float]:
    """(sigma, omega) of e(t) = e^{sigma t}(a cos wt + b sin wt) + c, least squares:
    linear in (a, b, c) for given (sigma, omega); a grid, then pattern-search refinement."""

    def res(s, w):
        E = np.exp(s * t)
        Gm = np.column_stack([E * np.cos(w * t), E * np.sin(w * t), np.ones_like(t)])
        coef = np.linalg.lstsq(Gm, e, rcond=None)[0]
        return float(np.sum((Gm @ coef - e) ** 2))

    _, s, w = min((res(s, w), s, w) for s in np.linspace(-15, 15, 31) for w in range(0, 80, 2))
    ds, dw = 0.5, 1.0
    for _ in range(40):
        r, s2, w2 = min(
            (res(s + a * ds, w + b * dw), s + a * ds, w + b * dw)
            for a in (-1, 0, 1)
            for b in (-1, 0, 1)
        )
        if (s2, w2) == (s, w):
            ds, dw = 0.5 * ds, 0.5 * dw
        s, w = s2, w2
    return s, abs(w)


def beside_drive(p: Params, n_rpm: float, T_L: float, t_end: float):
    """The sensored drive (controller on its own current model) ramped to n_rpm, the load
    applied at 0.6 s: (t, measured i_ab, commanded v_ab, true w_m)."""
    text = (
        f"scenario:\n  name: beside\n  t_end: {t_end!r}\n  units: {{speed: rpm, torque: N*m}}\n"
        f"  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.5, {float(n_rpm)!r}]]\n"
        f"  load_torque: [[0.0, 0.0], [0.5, 0.0], [0.6, {float(T_L)!r}]]\n"
    )
    m = p.motor
    sc = parse_scenario(text, n_rated_rpm=m.n_rated, T_rated=m.T_rated, source="<beside>")
    r = simulate(load_params(p.flat(), {"controller.flux_source": "internal"}), sc, sensored=True)
    assert r.error is None, r.error
    s = r.signals

    def ab(x):
        return np.array([complex(*clarke(a, b, c)) for a, b, c in zip(*(s[x + y] for y in "abc"))])

    return r.t, ab("i_"), ab("v_ref_"), s["w_m"]


@pytest.mark.parametrize(
    "name, overrides, n_rpm, T_L, expect",
    [
        ("asmo", {}, 300.0, -7.2, "stable"),
        ("asmo", {}, 60.0, -1.2, "unstable"),
        ("luenberger", {"estimator.luen_w_lambda": 0.0}, 150.0, 7.2, "stable"),
        ("luenberger", {"estimator.luen_w_lambda": 0.0}, 150.0, -7.2, "unstable"),
    ],
)
def test_a_run_beside_the_drive_decays_or_grows_at_the_predicted_rate(
    name, overrides, n_rpm, T_L, expect
):
    """From 2 s on (the drive settled), the observer starts from its fixed point (rotated
    to the phase of the measured current) plus a small error along the dominant mode's
    real eigenvector (0.05 rpm of speed error); d = its speed error minus that of the run
    from the fixed point alone (which removes the drive's own residual motion). While
    |d| < 1.5 rpm (linear) the fitted e^{sigma t}-oscillation has sigma within 15 % of
    max Re lambda and omega within 10 % (+1 rad/s) of |Im lambda|; the largest |d| in the
    last quarter second of that window is > 5x (unstable) or < 1/5 (stable, the whole 2 s)
    of that in the first."""
    p = load_params(overrides)
    op = L.operating_point(p, n_rpm, T_L)
    M = L.ObserverMap(p, name, op)
    A_, _, C_, _ = M.linearise()
    mu, V = np.linalg.eig(A_)
    lam = np.log(mu.astype(complex)) / p.drive.T_s
    j = int(np.argmax(np.where(np.isfinite(lam.real), lam.real, -np.inf)))
    assert G.classify(lam[j].real) == expect
    t, i_ab, v_ab, w_m = beside_drive(p, n_rpm, T_L, 4.0)
    k0 = int(round(2.0 / p.drive.T_s))
    angle = cmath.phase(i_ab[k0] / op.I)
    v = V[:, j].real / np.linalg.norm(V[:, j].real / (M.steps_h(M.X0) * 1e6))
    amp = 0.05 / RPM / abs(C_ @ v)
    w1 = M.run(i_ab[k0:], v_ab[k0:], M.X0 + amp * v, angle)
    w0 = M.run(i_ab[k0:], v_ab[k0:], M.X0, angle)
    d = (w1 - w0) * RPM
    tt = t[k0:] - t[k0]
    big = np.flatnonzero(~(np.abs(d) < 1.5) | ~(np.abs(w0 - w_m[k0:]) * RPM < 1.5))
    k1 = int(big[0]) if big.size else len(d)
    sigma, omega = fit_mode(tt[:k1:20], d[:k1:20])
    print(
        f"\n{name} {n_rpm:g} rpm {T_L:+g} N m: predicted {lam[j].real:+.3f} "
        f"{abs(lam[j].imag):.2f}j 1/s, measured {sigma:+.3f} {omega:.2f}j over {tt[k1 - 1]:.2f} s"
    )
    assert abs(sigma - lam[j].real) <= 0.15 * abs(lam[j].real)
    assert abs(omega - abs(lam[j].imag)) <= 0.1 * abs(lam[j].imag) + 1.0
    q = int(0.25 / p.drive.T_s)  # the first and the last quarter second of the window
    ratio = np.abs(d[k1 - q : k1]).max() / np.abs(d[:q]).max()
    if expect == "unstable":
        assert ratio > 5.0
    else:
        assert k1 == len(d) and ratio < 0.2


# ------------------------------------------------------------ 4. the state layouts
@pytest.mark.parametrize("name", L.OBSERVERS)
def test_left_out_fields_are_constants_diagnostics_or_overwritten(name, params):
    """At a fixed point: perturbing a field the linearisation leaves out changes none of
    the next dynamic states, or the step never writes it (a parameter held in the state);
    every field kept influences the next state (its column of A is not zero)."""
    op = L.operating_point(params, 300.0, 3.6)
    M = L.ObserverMap(params, name, op)
    A_ = M.linearise()[0]
    assert np.all(np.abs(A_).sum(axis=0) > 0), [n for n, c in zip(M.names, A_.T) if not c.any()]
    lay = type(M.est).state_layout
    kept = set(M.idx.tolist())
    n_state = M.nx if M.cov else len(M.st0)

    def raw(st):
        ST = st[None, :].copy()
        I, V = op.I, op.V
        y = np.empty(1)
        args = (M.c, M.g0, M.gc, M.o, np.array([I.real]), np.array([I.imag]), V.real, V.imag, y)
        assert L._one_sample(M.kind, ST, *args) < 0
        return ST[0]

    st = M.load(M.X0)
    base = raw(st)
    for f in lay._fields:
        k = getattr(lay, f)
        if k in kept or k >= n_state:
            continue
        s2 = st.copy()
        s2[k] += 1e-3 * (abs(s2[k]) + 1.0)
        nxt = raw(s2)
        unread = np.array_equal(nxt[M.idx], base[M.idx])
        constant = nxt[k] == s2[k]
        assert unread or constant, f"{name}: {f} is a dynamic state left out"
        assert f in M.left_out, f"{name}: {f} left out without a reason"


# ------------------------------------------------------------ 5. bad options
@pytest.mark.parametrize(
    "args, says",
    [
        (["--detune", "Lm=+10%"], "--detune"),
        (["--detune", "Rs=10"], "--detune"),
        (["--speeds", "0:abc"], "--speeds"),
        (["--speeds", "100:0:10"], "--speeds"),
        (["--loads", "1e999"], "--loads"),
        (["--loads", "30", "--speeds", "300"], "beyond pull-out"),
        (["--observer", "mras", "--sigma-i", "0.05"], "--sigma-i"),
        (["--observer", "ekf", "--scenario", "S1"], "--scenario"),
        (["--scenario", "S99"], "scenario"),
        (["--params", "/nonexistent.yaml"], "nonexistent"),
    ],
)
def test_bad_options_give_one_line_and_exit_2(tmp_path, capsys, args, says):
    assert main(["stability", "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("imdrive stability: ") and says in err[0], err
    assert not (tmp_path / "x").exists()


def test_an_out_folder_that_cannot_be_made_is_a_bad_option(tmp_path, capsys):
    """Checked before the grid runs: --out naming a file, or a folder under a file."""
    f = tmp_path / "file"
    f.write_text("")
    for out in (f, f / "x"):
        assert main(["stability", "--observer", "luenberger", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("imdrive stability: --out: "), err


# ------------------------------------------------------------ 6. the closed sensorless loop
# The ASMO before issue 20: the leak of q fixed at w_q (and no on-line R_s: NO_RS, its
# parameter, with the projection in regeneration too, pw_motoring 0)
BEFORE_20 = {"k_l": 0.0, "pw_motoring": 0.0}
NO_RS = {"estimator.lambda_Rs": 0.0}


def _fe_mode(cm: C.ClosedLoopMap) -> tuple[float, float, int]:
    """(Re, f Hz) of the least damped mode at the stator frequency, and how many
    eigenvectors are the rotation of the whole state."""
    mu, lam, V = cm.poles()
    rot = cm.rotation_mode(V)
    fe = cm.w_e / (2 * math.pi)
    near = (
        np.isfinite(lam.real) & ~rot & (np.abs(np.abs(lam.imag) / (2 * math.pi) - fe) < 0.25 * fe)
    )
    k = int(np.argmax(np.where(near, lam.real, -np.inf)))
    assert abs(mu[rot][0] - 1.0) < 1e-6  # the symmetry: no dynamics along it
    return float(lam[k].real), float(abs(lam[k].imag) / (2 * math.pi)), int(rot.sum())


def test_closed_loop_map_predicts_the_rated_speed_oscillation_the_open_loop_misses(params):
    """1440 rpm, no load, plant R_s x0.9, the bandwidth of sigma_i = 0.05 A (w_b 350): the
    ASMO before issue 20 has a growing mode at the stator frequency in the closed
    sensorless loop, which the open-loop map beside a sensored drive (stable there) does
    not see. A closed-loop run with the same frozen bandwidth (noise free, the noise
    estimate frozen at its 0.05 A prior) grows at the predicted rate (within 15 %) and
    frequency (within 2 %). At the fixed point the estimate equals the reference (the speed
    PI integrates) and exactly one eigenvector is the rotation of the whole state."""
    params = load_params(NO_RS)
    cm = C.ClosedLoopMap(params, "asmo", 1440.0, 0.0, 0.05, {"R_s": 0.9}, BEFORE_20)
    cm.start()
    cm.fixed_point()
    re, f, n_rot = _fe_mode(cm)
    assert n_rot == 1
    assert cm.step(cm.X0, cm.w_e)[1] * RPM == pytest.approx(1440.0, abs=1e-6)
    om = L.ObserverMap(
        params, "asmo", L.operating_point(L.detuned(params, R_s=0.9), 1440.0, 0.0), 0.05
    )
    for k, v in BEFORE_20.items():
        om.c[getattr(A.ASMO_CONST, k)] = v
    lam_open = om.poles()[1]
    open_re = float(np.max(lam_open.real[np.isfinite(lam_open.real)]))
    # the run: the map's steady timeline, noise free, w_b frozen at the 0.05 A prior
    p = load_params({"estimator.tau_noise": 1.0e6}, NO_RS)
    sc, _ = X._steady_scenario(p, 1440.0, 0.0)
    sc = dataclasses.replace(sc, plant_events=(PlantEvent(0.0, "R_s", 0.9, 0.0),))
    r, _ = C.simulate_with(p, sc, BEFORE_20)
    t, e = r.t, (r.signals["w_m_hat"] - r.signals["w_m"]) * RPM
    m = (t >= 0.85) & (t < 1.15)
    chunks = e[m][: (m.sum() // 200) * 200].reshape(-1, 200)
    tc = t[m][: chunks.size].reshape(-1, 200).mean(axis=1)
    growth = np.polyfit(tc, np.log(chunks.std(axis=1)), 1)[0]
    spec = np.abs(np.fft.rfft((e[m] - e[m].mean()) * np.hanning(m.sum()), 1 << 18))
    fm = np.fft.rfftfreq(1 << 18, p.drive.T_s)[int(np.argmax(spec[1:])) + 1]
    print(
        f"\nclosed loop {re:+.2f} 1/s at {f:.2f} Hz (f_e {cm.w_e / 2 / math.pi:.2f}); open loop "
        f"{open_re:+.2f} 1/s; run: {growth:+.2f} 1/s at {fm:.2f} Hz"
    )
    assert re > 2.0 and open_re < -2.0
    assert abs(f - cm.w_e / (2 * math.pi)) < 0.02 * f
    assert abs(growth - re) < 0.15 * re and abs(fm - f) < 0.02 * f


@pytest.mark.parametrize("n_rpm", [1000.0, 1440.0])
@pytest.mark.parametrize("R_s", [0.8, 0.9, 1.1])
def test_shipped_asmo_closed_loop_is_damped_at_rated_speed_with_R_s_error(params, n_rpm, R_s):
    """The shipped ASMO (the leak of q growing with f_e, design §3.4 (R3)): the stator-
    frequency mode damped faster than 3 1/s with R_s +-10 % and -20 % at the bandwidth of
    0.05 A (before: up to +13 1/s at R_s x0.8, docs/asmo_robustness.md §3)."""
    cm = C.ClosedLoopMap(params, "asmo", n_rpm, 0.0, 0.05, {"R_s": R_s})
    cm.start()
    cm.fixed_point()
    re, _, _ = _fe_mode(cm)
    assert re < -3.0, re


def test_closed_loop_constants_by_name_and_refused_names(params):
    cm = C.ClosedLoopMap(params, "asmo", 300.0, 0.0, 0.0, None, {"k_l": 0.0})
    assert cm.est.vectors().c[A.ASMO_CONST.k_l] == 0.0
    with pytest.raises(ValueError, match="no constant 'nope'"):
        C.ClosedLoopMap(params, "asmo", 300.0, 0.0, 0.0, None, {"nope": 1.0})
    with pytest.raises(ValueError, match="covariance"):
        C.ClosedLoopMap(params, "ekf", 300.0, 0.0)

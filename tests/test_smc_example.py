"""The seed's SMC testing function (examples/smc_testing_function.py; seed-extras.md §1).

Each of the three behaviours is checked against a prediction derived here from the stated
realisation ẋ₁ = x₂, ẋ₂ = −A0 x₁ − A1 x₂ + u + d and the example's chosen numbers:

1. u = −Kx, d = 0: the modes of A − BK bound |x(t)| and its tail follows the slowest pole;
2. u = −Kx, d = A sin ωt: x₁ and x₂ oscillate with A·|G_cl(jω)| and ω·A·|G_cl(jω)|;
3. SMC, ṡ = d − M·sw(s): η-reachability (η = M − A) bounds the reaching time; after it
   |s| stays within the boundary layer φ (sat) or the sampled band (M + A)·h (sign);
   x₁ keeps a residual ≥ 100x below run 2's; sign() chatters at the step, sat() does not.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "examples" / "smc_testing_function.py"
_SPEC = importlib.util.spec_from_file_location("smc_testing_function", _PATH)
ex = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(ex)

SIGN, SAT = "SMC sign() + d", "SMC sat(s/phi) + d"
BAND = {SIGN: (ex.M + ex.D_AMP) * ex.H, SAT: ex.PHI}


@pytest.fixture(scope="module")
def runs():
    return ex.run_all()


def g_cl(omega):
    """|G_cl(jω)| = 1/|(jω)² + (A1 + k₂) jω + (A0 + k₁)| of x₁ under u = −Kx + d."""
    jw = 1j * omega
    return 1.0 / abs(jw**2 + (ex.A1 + ex.K[1]) * jw + (ex.A0 + ex.K[0]))


def test_state_feedback_decays_as_the_closed_loop_poles_predict(runs):
    t, x, _ = runs["state feedback"]
    a_cl = np.array([[0.0, 1.0], [-(ex.A0 + ex.K[0]), -(ex.A1 + ex.K[1])]])
    lam, vec = np.linalg.eig(a_cl)
    alpha = np.linalg.solve(vec, np.array(ex.X0))
    weight = np.abs(alpha) * np.linalg.norm(vec, axis=0)  # |x(t)| ≤ Σ weightᵢ·e^{λᵢt}
    slow = int(np.argmax(lam.real))
    lam_s = lam[slow].real
    assert lam_s == pytest.approx(-3.0)
    norm = np.hypot(x[:, 0], x[:, 1])

    assert np.all(norm <= 1.01 * weight.sum() * np.exp(lam_s * t))
    # the fast mode is ≤ weight_f/weight_s·e^{-t} ≈ 5 % of the slow one from t = 3 s
    tail = (t >= 3.0) & (t <= 5.0)
    envelope = weight[slow] * np.exp(lam_s * t[tail])
    assert np.all(np.abs(norm[tail] / envelope - 1.0) < 0.1)
    rate = np.polyfit(t[tail], np.log(norm[tail]), 1)[0]
    assert rate == pytest.approx(lam_s, rel=0.03)

    # |x| < 1e-3 no later than the modal bound allows, not before the slow mode alone allows
    t_hi = np.log(weight.sum() / 1e-3) / -lam_s  # 3.37 s
    t_lo = np.log(weight[slow] / 1e-3) / -lam_s  # 3.15 s less the fast mode's help
    assert 0.95 * t_lo <= ex.settling_time(t, norm, 1e-3) <= t_hi


def test_state_feedback_with_disturbance_oscillates_as_the_closed_loop_predicts(runs):
    t, x, _ = runs["state feedback + d"]
    a1 = ex.D_AMP * g_cl(ex.D_OMEGA)  # 9.64e-3
    assert ex.amplitude(t, x[:, 0]) == pytest.approx(a1, rel=0.02)
    assert ex.amplitude(t, x[:, 1]) == pytest.approx(ex.D_OMEGA * a1, rel=0.02)


@pytest.mark.parametrize("name", [SIGN, SAT])
def test_smc_reaches_the_surface_in_finite_time_and_rejects_the_disturbance(runs, name):
    t, x, _ = runs[name]
    s = ex.sliding_variable(x)
    band, s0 = BAND[name], abs(s[0])
    t_r = ex.reaching_time(t, s, band)
    # η-reachability: M − A ≤ |ṡ| ≤ M + A outside the band (nan fails both)
    assert (s0 - band) / (ex.M + ex.D_AMP) <= t_r <= s0 / (ex.M - ex.D_AMP)

    s_after = np.abs(s[t >= t_r])
    if name == SAT:
        assert s_after.max() <= ex.PHI
        # inside the layer ṡ = d − (M/φ)s: steady |s| = A/|jω + M/φ|
        lin = ex.D_AMP / abs(1j * ex.D_OMEGA + ex.M / ex.PHI)
        assert ex.amplitude(t, s) == pytest.approx(lin, rel=0.05)
        # and x₁ = s/(p + c) on the surface
        lin_x1 = lin / abs(1j * ex.D_OMEGA + ex.C)
        assert ex.amplitude(t, x[:, 0]) == pytest.approx(lin_x1, rel=0.05)
    else:
        # sampled sign(): each step moves s by (M ± d)·h, so it chatters at that scale
        assert (ex.M - ex.D_AMP) * ex.H / 2 <= s_after.max() <= 1.05 * band

    t_sf, x_sf, _ = runs["state feedback + d"]
    assert ex.amplitude(t, x[:, 0]) <= ex.amplitude(t_sf, x_sf[:, 0]) / 100


def test_boundary_layer_removes_the_chattering(runs):
    rates = {}
    for name in (SIGN, SAT):
        t, x, u = runs[name]
        rates[name] = ex.chattering(t, u, ex.reaching_time(t, ex.sliding_variable(x), BAND[name]))
    (rev_sign, tv_sign), (rev_sat, tv_sat) = rates[SIGN], rates[SAT]
    assert rev_sign >= 0.25 / ex.H  # switches at the step scale (≥ every 4th step)
    assert rev_sat <= 10.0  # follows −d smoothly: 2 reversals per period of d (1 Hz)
    assert tv_sign >= 100 * tv_sat


def test_main_writes_the_plot(tmp_path, capsys):
    path = ex.main(["--out", str(tmp_path)])
    assert path == tmp_path / "smc_testing_function.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000
    assert "t_reach" in capsys.readouterr().out

"""The ASMO's noise ripple and its fix (issue 9, docs/asmo_ripple.md §6; design §3.4,
(R1)-(R9)): goal G2 as written (design §5.4) closed and open loop, the noise-free steady
RMS, the load-step peak, the noise estimate, the lightly damped modes, R_s -10 % at 30 rpm.

"Open loop" is a *sensored* run of the simulator, its controller oriented on its own
current model on the measured speed (``controller.flux_source = internal``, so the
recording does not depend on the observer), replayed through the ASMO the way
``imdrive compare`` runs an observer: ``analysis.run.run_observer`` on the recorded
measured currents and the voltage command stamped t_k. "Closed loop" is sensorless with
the ASMO in the loop. e = w_m_hat - w_m in mechanical rpm; every figure is the signed mean
and the RMS over a steady window; the run max is the largest |e| from 0.3 s on
(``core.metrics``). Bounds are the goals; where a goal is far looser than what the fix
measures, a regression margin is stated beside it. Run with ``-s`` to see the numbers.
The compiled kernel against its Python source: tests/test_kernels.py (asmo variants).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from imdrive_ros.analysis.inputs import BagInputs, clarke
from imdrive_ros.analysis.run import run_observer
from imdrive_ros.analysis.stability import linear as L
from imdrive_ros.core import metrics
from imdrive_ros.core.inverter import CurrentSensor
from imdrive_ros.core.lockstep import Drive, EstimatorBlock
from imdrive_ros.core.observers import asmo as A
from imdrive_ros.core.params import Params, load_params
from imdrive_ros.core.scenario import (
    PlantEvent,
    Scenario,
    load_run,
    load_scenario,
    parse_scenario,
)
from imdrive_ros.sim import SimResult, simulate

RPM = metrics.RPM
N30 = 30.0 / 1440.0  # 30 rpm in p.u. of the seed motor's rated speed
N300 = 300.0 / 1440.0


@pytest.fixture(scope="module")
def params() -> Params:
    return load_params()


# ----------------------------------------------------------------------------- helpers


def scenario(p: Params, name, t_end, speed, load, windows, noise=0.0, seed=1) -> Scenario:
    """In-memory scenario, speeds and torques in p.u. of the motor's rated values."""

    def bps(pts):
        return "[" + ", ".join(f"[{float(t)!r}, {float(v)!r}]" for t, v in pts) + "]"

    win = "".join(f"\n    - {{name: {n}, t0: {a!r}, t1: {b!r}}}" for n, a, b in windows)
    text = (
        f"scenario:\n  name: {name}\n  t_end: {float(t_end)!r}\n"
        f"  units: {{speed: pu, torque: pu}}\n"
        f"  speed_reference: {bps(speed)}\n  load_torque: {bps(load)}\n"
        f"  sensor: {{noise_std: {float(noise)!r}, offset: [0.0, 0.0, 0.0], quantum: 0.0, "
        f"seed: {int(seed)}}}\n  windows:{win}\n"
    )
    return parse_scenario(
        text, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated, source=f"<{name}>"
    )


# the operating points of the goals (docs/asmo_ripple.md §1: magnetise, ramp from 0.3 s,
# load applied, a steady window >= 0.5 s after it); (speed, load, windows, t_end)
POINTS = {
    "30rpm_load": (
        [(0.0, 0.0), (0.3, 0.0), (0.8, N30)],
        [(0.0, 0.0), (1.5, 0.0), (1.5, 1.0)],
        [("steady", 2.0, 3.5)],
        3.5,
    ),
    "30rpm_regen": (
        [(0.0, 0.0), (0.3, 0.0), (0.8, N30)],
        [(0.0, 0.0), (1.5, 0.0), (1.6, -1.0)],
        [("steady", 2.5, 3.5)],
        3.5,
    ),
    "0rpm_load": ([(0.0, 0.0)], [(0.0, 0.0), (0.6, 0.0), (0.6, 1.0)], [("steady", 1.2, 2.5)], 2.5),
    "300rpm_load": (
        [(0.0, 0.0), (0.3, 0.0), (0.6, N300)],
        [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)],
        [("steady", 1.5, 2.5)],
        2.5,
    ),
    "300rpm_regen": (
        [(0.0, 0.0), (0.3, 0.0), (0.6, N300)],
        [(0.0, 0.0), (1.0, 0.0), (1.0, -1.0)],
        [("steady", 1.5, 2.5)],  # 0.5-1.5 s after the regenerating step (§3.1)
        2.5,
    ),
}


def point(p: Params, tag: str, noise: float = 0.0, seed: int = 1) -> Scenario:
    speed, load, windows, t_end = POINTS[tag]
    return scenario(p, tag, t_end, speed, load, windows, noise, seed)


def record(p: Params, sc: Scenario) -> SimResult:
    """Sensored run, the controller on its own current model (observer-independent)."""
    r = simulate(load_params(p.flat(), {"controller.flux_source": "internal"}), sc, sensored=True)
    assert r.error is None, r.error
    return r


def inputs(p: Params, r: SimResult) -> BagInputs:
    """The recording as ``imdrive compare`` reads a bag: measured currents, the command."""
    s = r.signals
    return BagInputs(
        path=Path(f"<{r.scenario.name}>"),
        name=r.scenario.name,
        params=p,
        t_ns=r.t_ns,
        t=r.t,
        i_ab=clarke(s["i_a"], s["i_b"], s["i_c"]),
        v_ab=clarke(s["v_ref_a"], s["v_ref_b"], s["v_ref_c"]),
        voltage_topic="command",
        w_m=s["w_m"],
        psi_abs=np.hypot(s["psi_r_a"], s["psi_r_b"]),
        windows=[(w.name, w.t0, w.t1) for w in r.scenario.windows],
        windows_source="scenario",
        R_r_true=None,
    )


def open_loop(p: Params, r: SimResult) -> tuple[np.ndarray, np.ndarray]:
    """(t, e in rpm) of the ASMO replayed over the sensored recording ``r``."""
    run = run_observer("asmo", inputs(p, r))
    assert run.error is None, run.error
    return r.t, (run.w_m - r["w_m"]) * RPM


def replay_states(p: Params, r: SimResult, fields) -> dict[str, np.ndarray]:
    """The same replay with the ASMO object, its state ``fields`` per sample."""
    est = A.ASMO(p)
    inp = inputs(p, r)
    out = {f: np.empty(inp.n) for f in fields}
    idx = [getattr(A.ASMO_STATE, f) for f in fields]
    for k, (i, v) in enumerate(zip(inp.i_ab.tolist(), inp.v_ab.tolist())):
        est.correct(i)
        est.predict(v)
        for f, j in zip(fields, idx):
            out[f][k] = est.vectors().st[j]
    return out


def window(t, e, sc: Scenario, name: str) -> metrics.ErrorStats:
    w = next(w for w in sc.windows if w.name == name)
    return metrics.window_stats(t, e, w.t0, w.t1)


# ------------------------------------------------------- linearised map of the product kernel
# `imdrive stability`'s map (analysis/stability/linear.py): the true machine at a frozen
# speed in sinusoidal steady state, one sample of the ASMO's block kernels (gate open) a
# time-invariant map of its state in the frame rotating at w_e, the measured current an
# input; the noise estimate is frozen, so the bandwidth (R4) is that of the level it holds.


def asmo_map(p: Params, n_rpm: float, T_L: float, sigma_ab: float) -> L.ObserverMap:
    """The linearised ASMO at (n_rpm, T_L) with sigma_ab² (A² per alpha-beta component)
    frozen in its noise estimate (the map takes the per-phase sigma_i = sqrt(3/2) sigma_ab)."""
    return L.ObserverMap(p, "asmo", L.operating_point(p, n_rpm, T_L), math.sqrt(1.5) * sigma_ab)


# ----------------------------------------------------------------------------- G2


@pytest.fixture(scope="module")
def s5g_recording(params):
    """S5g (30 rpm, rated load at 1.5 s, sigma_i = 0.05 A per phase) run sensored."""
    sc = load_scenario("S5g", n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated)
    return sc, record(params, sc)


def test_g2_closed_loop_sensorless_s5g(params):
    """G2 as written (design §5.4): 30 rpm, rated load, sigma_i = 0.05 A, sensorless: no
    loss of control, |mean e| <= 1 rpm and steady RMS <= 1 rpm (the fix measured
    +0.03 / 0.48 rpm; the shipped law -0.08 / 8.07, docs/asmo_ripple.md §5). Margin on the
    mean: <= 0.25 rpm, ~8 standard errors of a 0.5 rpm ripple's mean over 1.5 s at w_b."""
    sc = load_scenario("S5g", n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated)
    r = simulate(params, sc, sensored=False)
    assert r.error is None, r.error
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    w = window(r.t, e, sc, "loaded_30rpm")
    lost = metrics.loss_of_control_time(r.t, r["w_m"], r["w_m_ref"], params.motor.w_m_rated)
    print(f"\nG2 S5g closed loop, loaded_30rpm: mean {w.mean:+.3f} rpm, RMS {w.rms:.3f} rpm")
    assert lost is None
    assert abs(w.mean) <= 1.0 and w.rms <= 1.0  # G2
    assert abs(w.mean) <= 0.25  # regression margin (see docstring)


def test_g2_open_loop_noise_and_its_linearised_prediction(params, s5g_recording):
    """G2 open loop (issue 9 / docs/asmo_ripple.md §6 test 2): the sensored S5g run replayed
    the way compare runs an observer: |mean| <= 1 rpm, RMS <= 1 rpm (measured +0.03 /
    0.48), mean margin as closed loop. The noise RMS predicted by the linearised map at the
    same operating point (the measured sigma_hat frozen in it, white noise of the injected
    level) agrees within 15 % with the measured RMS (§4.3: 0.50 / 0.48)."""
    sc, r = s5g_recording
    t, e = open_loop(params, r)
    w = window(t, e, sc, "loaded_30rpm")
    s2 = replay_states(params, r, ("s2",))["s2"]
    m = metrics.window_mask(t, 2.0, 3.5)
    sig_hat = float(np.sqrt(np.mean(s2[m])))
    sig_ab = math.sqrt(2.0 / 3.0) * sc.sensor.noise_std  # amplitude-invariant Clarke
    M = asmo_map(params, 30.0, params.motor.T_rated, sig_hat)
    Am, Bm, Cm, Dm = M.linearise()
    pred = float(L.rms_white(Am, Bm, Cm, Dm, sig_ab, params.drive.T_s)[0]) * RPM
    print(
        f"\nG2 S5g open loop, loaded_30rpm: mean {w.mean:+.3f} rpm, RMS {w.rms:.3f} rpm; "
        f"sigma_hat {sig_hat:.4f} A (true {sig_ab:.4f}); linearised prediction {pred:.3f} rpm "
        f"(fixed-point residual {M.resid:.1e})"
    )
    assert abs(w.mean) <= 1.0 and w.rms <= 1.0  # G2 open loop
    assert abs(w.mean) <= 0.25  # regression margin
    assert M.resid < 1e-9
    assert abs(pred / w.rms - 1.0) <= 0.15  # §6 test 2


def test_g2_closed_loop_on_the_2p2kw_motor_from_its_data_only():
    """A new motor needs only its data: the 2.2 kW motor (config/motor_2p2kw.yaml, every
    ASMO gain from the seed file's rules) at the G2 point, 30 rpm, its rated load
    (14.6 N m) at 1.5 s, sigma_i = 0.05 A, sensorless: G2 met (the shipped law diverged
    there; the fix measured +0.07 / 0.81 rpm, docs/asmo_ripple.md §5)."""
    p = load_params(Path(__file__).parents[1] / "config" / "motor_2p2kw.yaml")
    n30 = 30.0 / p.motor.n_rated
    sc = scenario(
        p,
        "G2_2p2kw",
        3.5,
        [(0.0, 0.0), (0.3, 0.0), (0.8, n30)],
        [(0.0, 0.0), (1.5, 0.0), (1.5, 1.0)],
        [("loaded_30rpm", 2.0, 3.5)],
        noise=0.05,
    )
    r = simulate(p, sc, sensored=False)
    assert r.error is None, r.error
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    w = window(r.t, e, sc, "loaded_30rpm")
    print(f"\nG2 2.2 kW closed loop: mean {w.mean:+.3f} rpm, RMS {w.rms:.3f} rpm")
    assert metrics.loss_of_control_time(r.t, r["w_m"], r["w_m_ref"], p.motor.w_m_rated) is None
    assert abs(w.mean) <= 1.0 and w.rms <= 1.0  # G2


@pytest.mark.parametrize("sigma", [0.02, 0.05])
def test_noise_estimate_within_10_percent(params, sigma):
    """(R1): the noise level sigma_ab measured from the first difference of the SMO
    innovation, over the loaded steady window of the 30 rpm point (after the load step),
    within 10 % of the injected sqrt(2/3)·sigma per alpha-beta component."""
    r = record(params, point(params, "30rpm_load", noise=sigma))
    st = replay_states(params, r, ("s2", "w_b"))
    m = metrics.window_mask(r.t, 2.0, 3.5)
    sig_hat = np.sqrt(st["s2"][m])
    true = math.sqrt(2.0 / 3.0) * sigma
    print(
        f"\nsigma_i {sigma} A: sigma_hat {sig_hat.mean():.4f} A (min {sig_hat.min():.4f}, max "
        f"{sig_hat.max():.4f}), true {true:.4f} A; w_b {st['w_b'][m].mean():.0f} rad/s"
    )
    assert np.all(np.abs(sig_hat / true - 1.0) <= 0.10)


# ------------------------------------------------------------------ noise-free, open loop


@pytest.mark.parametrize("tag", list(POINTS))
def test_noise_free_steady_rms(params, tag):
    """Issue 9: noise-free steady RMS <= 0.1 rpm at 0 (loaded), 30 and 300 rpm, motoring and
    regenerating, open loop (the shipped law: 0.04-1.13 rpm, the fix <= 0.01; §5). Margin:
    RMS <= 0.03 rpm and |mean| <= 0.03 rpm (3x the largest the fix measured on either
    motor's points, 0.01; the RMS of a slow ringing would pass 0.1 at ~10x its decay).
    30rpm_regen since issue 20 part 3: the on-line R_s (R12) moves at rated regeneration
    (f_e ~ 0.3 Hz), -0.012 / 0.057 rpm measured: its RMS margin 0.086 (1.5x)."""
    sc = point(params, tag)
    t, e = open_loop(params, record(params, sc))
    w = window(t, e, sc, "steady")
    print(f"\n{tag} noise-free open loop: mean {w.mean:+.4f} rpm, RMS {w.rms:.4f} rpm")
    assert w.rms <= 0.1  # issue 9
    rms_margin = 0.086 if tag == "30rpm_regen" else 0.03
    assert w.rms <= rms_margin and abs(w.mean) <= 0.03  # regression margin


def test_noise_free_load_step_run_max(params):
    """Issue 9 / §6 test 4: the 30 rpm rated-load step, noise-free, open loop: run max
    <= 4 rpm (the fix 3.2 rpm at the cap w_b = K1/(4 Phi) = 0.84·T_rated/(J·w_b) rpm;
    the shipped law 9.6, Luenberger 10.6)."""
    sc = point(params, "30rpm_load")
    t, e = open_loop(params, record(params, sc))
    peak = metrics.run_max_abs(t, e)
    a = params.asmo
    predicted = 0.84 * params.motor.n_p * params.motor.T_rated / params.motor.J
    predicted /= a.K1 / (4.0 * a.Phi) * params.motor.n_p / RPM
    print(
        f"\n30 rpm rated-load step, noise-free: run max {peak:.3f} rpm (triple pole {predicted:.2f})"
    )
    assert peak <= 4.0


# ----------------------------------------------------------------------------- modes


@pytest.mark.parametrize(
    "n_rpm, T_pu", [(30.0, 1.0), (0.0, 1.0), (300.0, -1.0), (30.0, -1.0), (300.0, 1.0)]
)
def test_no_lightly_damped_mode_of_the_speed_loop(params, n_rpm, T_pu):
    """§3.1 (the noise-free ripple of the shipped law was the ringing of modes with
    zeta 0.05-0.22): at the points of docs/asmo_ripple.md §3.1 every pole of the linearised
    map, at the bandwidths of noise-free data (the cap) and of the prior noise (i_noise),
    other than the stationary-frame DC mode of the leaky integral q (|Im lambda| = w_e),
    has Re lambda <= -3 1/s or a damping ratio >= 0.3."""
    sig0 = A.noise_rules(params)["sigma_ab"]
    for sig in (0.0, sig0):
        M = asmo_map(params, n_rpm, T_pu * params.motor.T_rated, sig)
        lam = M.poles()[1]
        assert M.resid < 1e-9, M.resid
        w_e = M.op.w_e
        dc = np.abs(np.abs(lam.imag) - abs(w_e)) < 0.05 * abs(w_e) + 0.5
        zeta = -lam.real / np.maximum(np.abs(lam), 1e-12)
        bad = lam[~dc & (lam.real > -3.0) & (zeta < 0.3)]
        slow = lam[~dc][np.argsort(-lam[~dc].real)[:2]]
        print(
            f"\n{n_rpm:g} rpm, {T_pu:+g} T_rated, sigma_ab {sig:.3f}: slowest "
            f"{', '.join(f'{x.real:+.2f}{x.imag:+.2f}j' for x in slow)} 1/s"
        )
        assert bad.size == 0, bad


def test_ripple_after_the_regenerating_step_at_300rpm(params):
    """§3.1 as a unit test: after a rated regenerating step at 300 rpm (noise-free, open
    loop), the RMS of e over 0.5-1.5 s after the step <= 0.1 rpm (shipped law 0.79, fix
    0.004; margin <= 0.03 as the noise-free points)."""
    sc = point(params, "300rpm_regen")
    t, e = open_loop(params, record(params, sc))
    w = metrics.window_stats(t, e, 1.5, 2.5)
    print(f"\n300 rpm, -T_rated step at 1.0 s: RMS over 1.5-2.5 s {w.rms:.4f} rpm")
    assert w.rms <= 0.1 and w.rms <= 0.03


# ----------------------------------------------------------------------------- R_s


def test_rs_minus_10pct_at_30rpm_stays_bounded(params):
    """§6 test 5 (G7's hard case, docs/asmo_ripple.md §5): R_s -10 % at 30 rpm, sensorless,
    (a) S5f (rated load at 1.5 s) and (b) the same drive held 6 s at no load, where the
    shipped law folds after ~2.5 s (+134 rpm): every window's |mean| and RMS <= 10 rpm.
    Margins: S5f run max <= 63 rpm (1.5x the 42 measured; the shipped law 23), the no-load
    late window |mean| <= 2 rpm (2x the 0.85 measured)."""
    n = params.motor.n_rated
    s5f = load_scenario("S5f", n_rated_rpm=n, T_rated=params.motor.T_rated)
    hold = scenario(
        params,
        "noload_rs",
        6.0,
        [(0.0, 0.0), (0.3, 0.0), (0.8, N30)],
        [(0.0, 0.0)],
        [("early", 1.0, 1.5), ("late", 5.5, 6.0)],
    )
    hold = dataclasses.replace(hold, plant_events=(PlantEvent(0.0, "R_s", 0.9, 0.0),))
    res = {}
    for sc in (s5f, hold):
        r = simulate(params, sc, sensored=False)
        assert r.error is None, (sc.name, r.error)
        e = (r["w_m_hat"] - r["w_m"]) * RPM
        ws = {w.name: metrics.window_stats(r.t, e, w.t0, w.t1) for w in sc.windows}
        res[sc.name] = (ws, metrics.run_max_abs(r.t, e))
        print(
            f"\n{sc.name}, R_s -10 %: "
            + "; ".join(f"{k} {v.mean:+.2f} / {v.rms:.2f}" for k, v in ws.items())
            + f"; run max {res[sc.name][1]:.1f} rpm"
        )
    for ws, _ in res.values():
        for name, w in ws.items():
            assert abs(w.mean) <= 10.0 and w.rms <= 10.0, (name, w)
    assert res["S5f"][1] <= 63.0  # regression margin
    assert abs(res["noload_rs"][0]["late"].mean) <= 2.0  # regression margin


def test_rs_option_identifies_rs_on_the_new_law(params):
    """The on-line R_s estimate (R12, on by default since issue 20 part 3; design §3.4: the
    gradient on the part of z_f the speed law (R7) does not null): in S5e / S5f (R_s +-10 %
    at 30 rpm, rated load at 1.5 s) R_s_hat ends within 2 % of the plant's R_s (measured
    1.100 / 0.900) and the loaded window's |mean| <= 1 rpm (measured +0.36 / -0.38; untracked
    +2.96 / -3.72), its RMS (the load step's transient in it) <= 3.9 rpm, 1.2x the 3.25 /
    2.91 measured (untracked 3.46 / 5.97)."""
    p = params
    assert p.asmo.lambda_Rs > 0.0
    for sid, scale in (("S5e", 1.1), ("S5f", 0.9)):
        sc = load_scenario(sid, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
        est = A.ASMO(p)
        drive = Drive(p, False, CurrentSensor.from_spec(sc.sensor))
        drive.estimator = EstimatorBlock(p, estimator=est)
        r = simulate(p, sc, sensored=False, drive=drive)
        assert r.error is None, r.error
        e = (r["w_m_hat"] - r["w_m"]) * RPM
        w = window(r.t, e, sc, "loaded_30rpm")
        ratio = est.state["R_s"] / (p.motor.R_s * scale)
        print(f"\n{sid}: loaded {w.mean:+.3f} / {w.rms:.3f} rpm, R_s_hat/R_s {ratio:.4f}")
        assert abs(ratio - 1.0) <= 0.02
        assert abs(w.mean) <= 1.0 and w.rms <= 3.9


def test_shipped_rs_tracking_leaves_the_hot_motor_only_its_r_r_bias():
    """Issue 20 part 3, (R12) on by default: in the hot motor (config/scenarios/hot_motor.yaml,
    plant R_s x1.15 and R_r x1.3, 150 rpm, +-rated) R_s_hat ends within 2 % of the plant's
    (measured 1.142 of nominal, -0.7 %), and what is left in both windows is the R_r error's
    bias, (1.3 - 1)·rated slip·T_e/T_rated (Kubota; 17.7 rpm at rated torque), within 10 %
    (measured +18.09 / 18.09 and -18.21 / 18.65 rpm, mean / RMS; with R_s untracked the
    regenerating window was -24.26 / 24.26): speed and R_r are not separable there without
    excitation (docs/asmo_robustness.md §10.3)."""
    p, sc = load_run(Path(__file__).parents[1] / "config" / "scenarios" / "hot_motor.yaml")
    assert p.asmo.lambda_Rs > 0.0  # shipped on
    est = A.ASMO(p)
    drive = Drive(p, False, CurrentSensor.from_spec(sc.sensor))
    drive.estimator = EstimatorBlock(p, estimator=est)
    r = simulate(p, sc, sensored=False, drive=drive)
    assert r.error is None, r.error
    ratio = est.state["R_s"] / (1.15 * p.motor.R_s)
    slip_rpm = A.asmo_constants(p)[A.ASMO_CONST.lost_rpm]  # the rated slip, mechanical rpm
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    for w in sc.windows:
        st = metrics.window_stats(r.t, e, w.t0, w.t1)
        m = (r.t >= w.t0) & (r.t < w.t1)
        bias = 0.3 * slip_rpm * float(np.mean(r["T_e"][m])) / p.motor.T_rated
        print(f"\n{w.name}: {st.mean:+.2f} / {st.rms:.2f} rpm, R_r bias {bias:+.2f} rpm")
        assert abs(st.mean / bias - 1.0) <= 0.1, (w.name, st, bias)
        assert st.rms <= 1.1 * abs(bias)
    print(f"R_s_hat / R_s(plant) {ratio:.4f}")
    assert abs(ratio - 1.0) <= 0.02


@pytest.mark.parametrize(
    "n_rpm, load_pu, sigma, rs, mean_max, rms_max",
    [
        # rated regeneration at 60 rpm with R_s +10 %, noise free: diverged at ad45972
        # (every observer fails it); shipped +18.58 / 18.66 rpm; bounds 1.5x
        (60.0, -1.0, 0.0, 1.1, 28.0, 28.0),
        # the nominal map's worst noisy point, 30 rpm -0.5 pu (f_e ~ 0): -10.12 / 10.15 at
        # ad45972, shipped -4.89 / 4.92 rpm; bounds 1.5x
        (30.0, -0.5, 0.05, 1.0, 7.4, 7.4),
    ],
)
def test_low_speed_regeneration_on_the_map_with_rs_tracked(
    n_rpm, load_pu, sigma, rs, mean_max, rms_max
):
    """Issue 20 part 3 on the robustness map's own cases (config/sweeps/robustness.yaml
    restricted to one point, the spec's timeline and window): with R_s tracked (R12) and the
    projection off in regeneration beyond its torque margin (R2'), the low-speed
    regenerating band holds (docs/asmo_robustness.md §10.2): no divergence (|e| <= 300 rpm
    from 0.3 s), steady |mean| and RMS within 1.5x of the measured."""
    import yaml

    from imdrive_ros.analysis.sweep.case import params_of, scenario_of
    from imdrive_ros.analysis.sweep.spec import expand, parse_spec

    path = Path(__file__).parents[1] / "config" / "sweeps" / "robustness.yaml"
    doc = yaml.safe_load(path.read_text())
    sw = doc["sweep"]
    sw["observers"] = ["asmo"]
    sw["axes"].update(
        speed_rpm=[n_rpm], load_pu=[load_pu], noise_std=[sigma], plant_R_s=[rs], plant_R_r=[1.0]
    )
    (case,) = expand(parse_spec(yaml.safe_dump(doc), str(path), path.parent))
    p = params_of(case.params_text)
    sc = scenario_of(case, p)
    r = simulate(p, sc, sensored=False)
    assert r.error is None, r.error
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    assert metrics.divergence_time(r.t, e) is None
    w = sc.windows[0]
    st = metrics.window_stats(r.t, e, w.t0, w.t1)
    print(
        f"\n{n_rpm:g} rpm {load_pu:+g} pu R_s x{rs:g} sigma {sigma:g}: {st.mean:+.2f} / {st.rms:.2f} rpm"
    )
    assert abs(st.mean) <= mean_max and st.rms <= rms_max

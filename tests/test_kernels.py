"""Every compiled kernel equals its Python source, bit for bit, over real closed-loop data.

The kernels (``machine.rk4_machine``, ``dsfoc.dsfoc_step``, ``smo_switch``, ``im_observer_heun``,
the machine step, the inverter, the sensor, the dead-time compensation, the controller on
the wire, the adaptation gate and the estimate, the correct/predict kernels and blocks of
the ASMO, current model, MRAS, Luenberger observer, EKF and textbook SMO, and the fused
loops of ``core/fused.py``) are plain Python compiled by numba. The reference is the Python source as it runs
with ``IMDRIVE_NO_JIT=1``: this file, run as a script in a subprocess with that variable
set, replays the same recorded inputs through the same classes and writes every output and
state per sample; the test compares them with the compiled run of this process. Nothing is
compiled in the subprocess (it asserts so), so a helper kernel called from inside another
one is compared as well.

Inputs, recorded from closed-loop runs of the simulator (seed motor, defaults):

* ``noisy``: sensorless (the ASMO in the loop), sigma = 0.05 A current noise per phase,
  magnetisation with the gate closed, the gate opening, a ramp to 600 rpm and a rated load
  step; then the inverter off (zero voltage and current) for 0.2 s, so the flux decays and
  every observer's gate closes again;
* ``regen``: sensored, 60 rpm with the rated load driving the shaft (regeneration at
  f_e near 0), noise-free.

Each kernel runs on both, with parameter variants that switch on its other branches; the
test checks that those branches ran (gate open and closed, eta_hat and R_s_hat moving,
voltage and current limits binding, the dead time, the trip, ...), so it cannot pass on an
idle path. The closed loops themselves (every recorded signal of the simulator, fused and
stepwise) are compared the same way, and the ASMO replay is checked to reproduce the
closed loop's recorded estimate.

Where the Python source stands for a CPython operation whose bits numba might not
reproduce (complex arithmetic, ``%``, ``round``, ``abs`` of a complex, ``x ** 2``,
``cmath.exp``), :func:`test_compiled_primitives_equal_cpython` compares the compiled
kernel with CPython's own operation on random and edge-case arguments, and
:func:`test_current_model_equals_its_complex_form` the current model with the complex
expression it was first written in.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imdrive_ros.analysis.run import run_observer
from imdrive_ros.core import _kernels
from imdrive_ros.core.dsfoc import DSFOC
from imdrive_ros.core.inverter import CurrentSensor, Inverter, dead_time_compensation
from imdrive_ros.core.machine import InductionMachine
from imdrive_ros.core.params import load_params
from imdrive_ros.core.registry import make_estimator
from imdrive_ros.core.scenario import parse_scenario
from imdrive_ros.core.transforms import abc_to_ab

RATED = {"n_rated_rpm": 1440.0, "T_rated": 7.2}
TRAJECTORIES = {
    "noisy": (
        False,
        0.2,  # s of inverter-off tail
        """scenario:
  name: kernels_noisy
  t_end: 0.45
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.35, 600.0]]
  load_torque: [[0.0, 0.0], [0.38, 0.0], [0.38, 7.2]]
  sensor: {noise_std: 0.05, seed: 3}
""",
    ),
    "regen": (
        True,
        0.0,
        """scenario:
  name: kernels_regen
  t_end: 0.6
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.35, 60.0]]
  load_torque: [[0.0, 0.0], [0.4, 0.0], [0.45, -7.2]]
""",
    ),
}
# observer variants: (estimator.type, overrides) that switch on the kernels' branches
OBSERVERS = {
    "asmo": ("asmo", {}),
    "asmo_scheduled_Rs": (
        "asmo",
        {"estimator.flux_gain": "scheduled", "estimator.lambda_Rs": 50.0},
    ),
    "asmo_unity_plain": ("asmo", {"estimator.flux_gain": "unity", "estimator.mech_ff": False}),
    # a ripple target so low that the bandwidth (R4) sits on its floor lambda0
    "asmo_slow": ("asmo", {"estimator.ripple_rpm": 0.01}),
    "asmo_eta_16b": ("asmo", {"estimator.lambda_eta": 2000.0, "estimator.eta_T_min": 0.1}),
    "asmo_eta_in_phase": (
        "asmo",
        {
            "estimator.lambda_eta": 2000.0,
            "estimator.eta_law": "in_phase",
            "estimator.eta_rate_max": 0.25,
            "estimator.eta_eps_max": 5.0,
            "estimator.eta_w_min": 10.0,
        },
    ),
    "mras": ("mras", {}),
    "luenberger": ("luenberger", {}),
    "luenberger_kubota": ("luenberger", {"estimator.luen_w_lambda": 0.0}),
    "ekf": ("ekf", {}),
    "smo": ("smo", {}),
    "smo_g": ("smo", {"estimator.smo_g": 1.5, "estimator.smo_rho_p": 0.17}),
    "current_model": ("current_model", {}),
}
COMPARED = ("asmo", "mras", "luenberger", "ekf", "smo")  # the compare replay's observers
# DSFOC variants, replayed on each trajectory's controller inputs
CONTROLLERS = {
    "dsfoc": {},
    "dsfoc_limits": {"inverter.V_dc": 120.0, "controller.I_max": 6.0},
    "dsfoc_fw_ripple": {
        "controller.field_weakening": True,
        "inverter.V_dc": 150.0,
        "controller.psi_ripple": 0.1,
        "controller.angle_advance": 0.5,
    },
    "dsfoc_torque_mode": {},  # the speed loop bypassed: T_ref given
    "controller_dead_time": {  # on the wire (step_abc), with the dead-time compensation
        "inverter.t_d": 3.0e-6,
        "controller.dead_time_comp": True,
    },
}
# inverter variants: dead time and device drop with a current band; a trip level that the
# run reaches (I_max 3 A: trips at 3.9 A)
INVERTERS = {
    "inverter": {},
    "inverter_dead_time": {"inverter.t_d": 3.0e-6, "inverter.V_on": 1.2, "inverter.i_band": 0.3},
    "inverter_trip": {"controller.I_max": 3.0},
}


def record_inputs(path: Path) -> None:
    """Run the closed loops (compiled) and save their recorded inputs to ``path``."""
    p = load_params()
    arrays = {}
    for key, (sensored, tail, _) in TRAJECTORIES.items():
        r = closed_loop(key)
        n_tail = int(round(tail / p.drive.T_s))
        for name in SIGNALS:
            x = r[name]
            if name.startswith(("i_a", "i_b", "i_c", "v_ref", "v_a", "v_b", "v_c")):
                x = np.concatenate([x, np.zeros(n_tail)])  # inverter off
            else:  # speeds and the recorded estimates held over the tail
                x = np.concatenate([x, np.full(n_tail, x[-1])])
            arrays[f"{key}/{name}"] = x
        arrays[f"{key}/sensored"] = np.array([float(sensored)])
        arrays[f"{key}/n_run"] = np.array([float(r.n)])
    np.savez(path, **arrays)


SIGNALS = (
    "i_a i_b i_c v_ref_a v_ref_b v_ref_c v_a v_b v_c w_m w_m_ref T_L w_m_hat "
    "psi_r_hat_a psi_r_hat_b i_s_hat_a i_s_hat_b R_r_hat T_ref"
).split()


def closed_loop(key: str, stepwise: bool = False):
    """The closed-loop run of trajectory ``key`` (simulator: every block in the loop)."""
    from imdrive_ros.sim import simulate

    sensored, _, text = TRAJECTORIES[key]
    sc = parse_scenario(text, **RATED, source=key)
    r = simulate(load_params(), sc, sensored=sensored, stepwise=stepwise)
    assert r.error is None, r.error
    return r


def _complex(a, b) -> list[complex]:
    return [complex(x, y) for x, y in zip(a.tolist(), b.tolist())]


def run_kernels(inputs: Path) -> dict[str, np.ndarray]:
    """Replay the recorded inputs through every kernel; per sample outputs and states."""
    data = np.load(inputs)
    out: dict[str, np.ndarray] = {}
    for key in TRAJECTORIES:
        d = {name.split("/", 1)[1]: data[name] for name in data.files if name.startswith(key)}
        n_run = int(d["n_run"][0])
        sensored = bool(d["sensored"][0])
        i_abc = [tuple(x) for x in np.column_stack([d["i_a"], d["i_b"], d["i_c"]]).tolist()]
        i_ab = [abc_to_ab(*x) for x in i_abc]
        v_ref = [
            abc_to_ab(*x)
            for x in np.column_stack([d["v_ref_a"], d["v_ref_b"], d["v_ref_c"]]).tolist()
        ]
        v_app = [abc_to_ab(*x) for x in np.column_stack([d["v_a"], d["v_b"], d["v_c"]]).tolist()]
        w_m = d["w_m"].tolist()
        w_fb = w_m if sensored else d["w_m_hat"].tolist()
        psi_hat = _complex(d["psi_r_hat_a"], d["psi_r_hat_b"])

        # the whole closed loop (plant, inverter, controller, the ASMO in or beside the loop),
        # the fused loop and step by step
        for name, stepwise in (("closed_loop", False), ("closed_loop_stepwise", True)):
            r = closed_loop(key, stepwise)
            out[f"{key}/{name}"] = np.column_stack([r.signals[n] for n in sorted(r.signals)])

        # inverter and sensor on the run's commands and currents
        v_ref_abc = np.column_stack([d["v_ref_a"], d["v_ref_b"], d["v_ref_c"]]).tolist()
        for name, over in INVERTERS.items():
            pi = load_params(over)
            inv = Inverter(pi.inverter, pi.drive.T_s, pi.controller.I_max)
            rows = []
            for k in range(len(i_abc)):
                v = inv.step(tuple(v_ref_abc[k]), i_abc[k])
                rows.append((*v, float(inv.limited), float(inv.tripped)))
            out[f"{key}/{name}"] = np.array(rows)
        sensor = CurrentSensor(noise_std=0.05, offset=(0.02, -0.01, 0.005), quantum=0.01, seed=9)
        out[f"{key}/sensor"] = np.array([sensor.measure(x) for x in i_abc])
        band = load_params().inverter.i_band
        out[f"{key}/dead_time_comp"] = np.array(
            [dead_time_compensation(x, 4.8, band) for x in i_abc]
        )

        # plant: RK4 over the applied voltage and load of the run
        p = load_params()
        mach = InductionMachine(p.motor, substeps=2)
        rows = []
        T_L = d["T_L"].tolist()
        for k in range(n_run):
            mach.step(v_app[k], T_L[k], p.drive.T_s)
            i, s = mach.i_s_ab, mach.psi_r_ab
            rows.append((i.real, i.imag, s.real, s.imag, mach.w_m, mach.theta_m))
        out[f"{key}/rk4_machine"] = np.array(rows)

        # controller
        w_ref = d["w_m_ref"].tolist()
        T_ref = d["T_ref"].tolist()
        for name, over in CONTROLLERS.items():
            ctl = DSFOC(load_params(over))
            rows = []
            for k in range(n_run):
                T_in = T_ref[k] if name == "dsfoc_torque_mode" else None
                if name == "controller_dead_time":
                    v = abc_to_ab(*ctl.step_abc(i_abc[k], i_ab[k], w_ref[k], w_fb[k], psi_hat[k]))
                else:
                    v = ctl.step(i_ab[k], w_ref[k], w_fb[k], psi_hat[k], T_in)
                rows.append(
                    (v.real, v.imag, ctl.T_ref, ctl.i_d_ref, ctl.i_q_ref, ctl.i_d, ctl.i_q)
                    + (ctl.psi_s_abs, ctl.psi_s_ref, ctl.w_e, ctl.v_limited, ctl.i_limited)
                    + tuple(ctl._st.tolist())
                )
            out[f"{key}/{name}"] = np.array(rows)

        # the two helper kernels on the recorded observer signals
        a = load_params().asmo
        m = p.motor
        b = 1.0 / m.sigma_L_s
        cc = m.L_m / (m.sigma_L_s * m.L_r)
        i_hat = _complex(d["i_s_hat_a"], d["i_s_hat_b"])
        eta = (d["R_r_hat"] / m.L_r).tolist()
        w_r = (d["w_m_hat"] * m.n_p).tolist()
        rows = []
        heun = []
        for k in range(len(i_ab)):
            z = _kernels.smo_switch(
                i_ab[k].real, i_ab[k].imag, i_hat[k].real, i_hat[k].imag, a.K1, a.Phi
            )
            rows.append(z)
            heun.append(
                _kernels.im_observer_heun(
                    i_hat[k].real,
                    i_hat[k].imag,
                    psi_hat[k].real,
                    psi_hat[k].imag,
                    b * v_ref[k].real + z[0],
                    b * v_ref[k].imag + z[1],
                    0.3 * z[0] - 0.1 * z[1],
                    0.3 * z[1] + 0.1 * z[0],
                    eta[k],
                    w_r[k],
                    m.R_s * b,
                    cc,
                    m.L_m,
                    p.drive.T_s,
                )
            )
        out[f"{key}/smo_switch"] = np.array(rows)
        out[f"{key}/im_observer_heun"] = np.array(heun)

        # observers: correct with i_k, predict with the command stamped t_k
        for name, (kind, over) in OBSERVERS.items():
            obs = make_estimator(load_params({"estimator.type": kind, **over}))
            rows = []
            for k in range(len(i_ab)):
                e = obs.correct(i_ab[k], w_m[k])
                if kind == "ekf":
                    st = obs._x.tolist() + obs._P.ravel().tolist()
                else:
                    st = obs.vectors().st.tolist()
                diag = [getattr(obs, x) for x in ("w_e", "dw", "u", "eps") if hasattr(obs, x)]
                rows.append(
                    [e.w_m, e.theta_m, e.T_e, e.R_r, float(e.gate_open)]
                    + [
                        x
                        for c in (e.psi_r_ab, e.i_s_ab, e.i_r_ab, e.psi_s_ab)
                        for x in (c.real, c.imag)
                    ]
                    + diag
                    + st
                )
                obs.predict(v_ref[k])
            out[f"{key}/{name}"] = np.array(rows)

        # the compare replay (compiled loop) of each observer on the currents and commands
        rows = []
        for name in COMPARED:
            run = run_observer(name, bag_inputs(name, i_ab, v_ref))
            rows += [run.w_m, run.psi_abs, run.R_r, run.gate.astype(float)]
        out[f"{key}/observer_loop"] = np.column_stack(rows)
    return out


def bag_inputs(name: str, i_ab: list[complex], v_ab: list[complex]):
    """BagInputs of a replay over the given currents and voltages (no bag needed)."""
    from imdrive_ros.analysis.inputs import BagInputs

    n = len(i_ab)
    t_ns = np.arange(n, dtype=np.int64) * 100_000
    return BagInputs(
        Path("<trajectory>"), "trajectory", load_params({"estimator.type": name}), t_ns,
        t_ns * 1e-9, np.array(i_ab), np.array(v_ab), "command", None, None, [], "none", None,
    )  # fmt: skip


def _run_python_sources(inputs: Path, result: Path) -> None:
    env = {**os.environ, "IMDRIVE_NO_JIT": "1"}
    subprocess.run(
        [sys.executable, __file__, str(inputs), str(result)], env=env, check=True, timeout=900
    )


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    if not _kernels.JIT:
        pytest.skip("numba kernels disabled (IMDRIVE_NO_JIT or no numba): nothing to compare")
    tmp = tmp_path_factory.mktemp("kernels")
    inputs, result = tmp / "inputs.npz", tmp / "python.npz"
    record_inputs(inputs)
    compiled = run_kernels(inputs)
    _run_python_sources(inputs, result)
    python = dict(np.load(result))
    return compiled, python


KERNELS = [
    "closed_loop",
    "closed_loop_stepwise",
    "rk4_machine",
    *CONTROLLERS,
    *INVERTERS,
    "sensor",
    "dead_time_comp",
    "smo_switch",
    "im_observer_heun",
    *OBSERVERS,
    "observer_loop",
]


@pytest.mark.parametrize("trajectory", list(TRAJECTORIES))
@pytest.mark.parametrize("kernel", KERNELS)
def test_compiled_kernel_equals_python_source_bit_for_bit(both, trajectory, kernel):
    compiled, python = both
    key = f"{trajectory}/{kernel}"
    c, p = compiled[key], python[key]
    assert c.shape == p.shape and c.shape[0] > 4000, (key, c.shape, p.shape)
    assert np.all(np.isfinite(c)), key  # nothing diverged: the arithmetic is compared
    if c.tobytes() != p.tobytes():
        rows, cols = np.nonzero(c.view(np.int64) != p.view(np.int64))
        pytest.fail(
            f"{key}: {len(rows)} values differ, first at sample {rows[0]} column {cols[0]}: "
            f"compiled {c[rows[0], cols[0]]!r}, Python {p[rows[0], cols[0]]!r}"
        )


def test_the_replays_exercise_every_branch(both):
    """The inputs switch on what the kernels branch on (else equality would prove little)."""
    compiled, _ = both
    n_p = 2
    # the ASMO replay is the closed loop: it reproduces the recorded estimate
    inputs = closed_loop("noisy")
    asmo = compiled["noisy/asmo"][: inputs.n]
    assert asmo[:, 0].tobytes() == inputs["w_m_hat"].tobytes()
    assert asmo[:, 5].tobytes() == inputs["psi_r_hat_a"].tobytes()
    for traj in TRAJECTORIES:
        for name in OBSERVERS:
            gate = compiled[f"{traj}/{name}"][:, 4]
            assert gate.sum() > 1500, (traj, name)  # adaptation ran
            if traj == "noisy":  # closed during magnetisation and again after the stop
                assert gate[0] == 0.0 and gate[-1] == 0.0, (traj, name)
        ctl = compiled[f"{traj}/dsfoc_limits"]
        assert ctl[:, 10].sum() > 100 and ctl[:, 11].sum() > 10, traj  # v and i limits bind
        fw = compiled[f"{traj}/dsfoc_fw_ripple"]
        nominal = compiled[f"{traj}/dsfoc"]
        assert np.any(fw[:, 8] != nominal[:, 8]), traj  # ripple/field weakening on psi_s_ref
        sw = np.abs(compiled[f"{traj}/smo_switch"])
        assert np.any((sw > 0) & (sw < load_params().asmo.K1)), traj  # in the boundary layer
    # saturated switching (|e_i| > Phi) at the stop
    assert np.any(np.abs(compiled["noisy/smo_switch"]) == load_params().asmo.K1)
    noisy = compiled["noisy/asmo_eta_16b"]
    assert np.ptp(noisy[:, 3]) > 0.0  # R_r_hat (eta_hat) adapted
    in_phase = compiled["noisy/asmo_eta_in_phase"]
    assert np.ptp(in_phase[:, 3]) > 0.0
    for traj in TRAJECTORIES:
        dead = compiled[f"{traj}/inverter_dead_time"]
        assert np.any(dead[:, :3] != compiled[f"{traj}/inverter"][:, :3]), traj  # dead time
        trip = compiled[f"{traj}/inverter_trip"]
        assert 0 < trip[:, 4].sum() < len(trip) - 100, traj  # tripped part-way, then latched
        assert np.all(trip[trip[:, 4] == 1.0, :3] == 0.0), traj
        comp = np.abs(compiled[f"{traj}/dead_time_comp"])
        full = np.isclose(comp, 4.8 * 2.0 / 3.0) | np.isclose(comp, 4.8 * 4.0 / 3.0)
        assert full.any() and np.any(~full & (comp > 0.0)), traj  # full, and within the band
        sensor = compiled[f"{traj}/sensor"]
        assert np.all(np.abs(sensor / 0.01 - np.round(sensor / 0.01)) < 1e-6), traj  # quantised
        loop = compiled[f"{traj}/observer_loop"]
        assert np.all(np.isfinite(loop)) and all(
            loop[:, 4 * j + 3].sum() > 1500 for j in range(len(COMPARED))
        ), traj
    # the ASMO's state after the estimate, 4 complex outputs and 3 diagnostics
    from imdrive_ros.core.observers.asmo import ASMO_STATE

    st0 = 5 + 8 + 3
    rs = compiled["regen/asmo_scheduled_Rs"]
    assert np.ptp(rs[:, st0 + ASMO_STATE.a_s]) > 0.0  # the a_s state (R_s_hat) moved
    # the loss-of-track test (R10) both set and cleared on some replay
    lost = np.concatenate([v[:, st0 + ASMO_STATE.lost] for k, v in compiled.items() if "asmo" in k])
    assert lost.max() == 1.0 and lost.min() == 0.0
    # the ASMO's bandwidth (R4) inside its clamps on noisy data, on the cap K1/(4 Phi) on
    # noise-free data and on the floor lambda0 with a tiny ripple target
    a = load_params().asmo
    col = st0 + ASMO_STATE.w_b
    lam0 = a.lambda0_ratio * load_params().motor.eta
    cap = a.K1 / (4.0 * a.Phi)
    w_b = compiled["noisy/asmo"][:, col]
    assert np.any((w_b > 1.5 * lam0) & (w_b < 0.5 * cap))
    assert np.any(compiled["regen/asmo"][:, col] == cap)
    assert np.any(compiled["noisy/asmo_slow"][:, col] == lam0)
    regen = compiled["regen/asmo"]
    w_e = regen[:, 13]
    T_e = regen[:, 2]
    w_m = regen[:, 0]
    assert np.any(T_e * w_m * n_p < -1.0) and np.any(np.abs(w_e) < 5.0)  # regeneration, f_e ~ 0


def test_constant_vectors_stay_constant():
    """A kernel writes only its state: the constant vectors after a run equal fresh ones
    (the ASMO's R_s and R_r estimates are states, not constants; R_s pauses while the R_r
    law runs, (R12), so each has its run)."""
    sc = parse_scenario(TRAJECTORIES["regen"][2], **RATED)
    from imdrive_ros.core.inverter import CurrentSensor
    from imdrive_ros.core.lockstep import Drive
    from imdrive_ros.sim import simulate

    for field, over in (
        ("R_s", {"estimator.lambda_Rs": 50.0}),
        ("eta", {"estimator.lambda_eta": 2000.0}),
    ):
        p = load_params(over)
        drive = Drive(p, True, CurrentSensor())
        est = drive.estimator.estimator
        c0 = est.vectors().c.copy()
        x0 = est.state[field]
        ctl_c0 = drive.controller.dsfoc._c.copy()
        assert simulate(p, sc, sensored=True, drive=drive).error is None
        assert est.vectors().c.tobytes() == c0.tobytes()
        assert drive.controller.dsfoc._c.tobytes() == ctl_c0.tobytes()
        assert est.state[field] != x0, field  # it is estimated, in the state
    # set_params rebuilds the constants and keeps every state, the R_s estimate too
    st = est.vectors().st.copy()
    est.set_params(load_params({"estimator.lambda_Rs": 50.0, "estimator.K1": 9000.0}))
    assert est.vectors().st.tobytes() == st.tobytes()
    assert est.vectors().c.tobytes() != c0.tobytes()


def test_compiled_primitives_equal_cpython():
    """The operations the kernels write out by hand, or trust numba for, against CPython's
    own: complex product and quotient (c_mul, c_div), the wrap (float %), the sensor's
    round (half to even), abs of a complex (libm hypot), x ** 2 (libm pow; numba would
    fold a literal 2.0 into x*x), cmath.exp as exp·(cos, sin). Random and edge-case
    arguments; every bit must agree."""
    import cmath
    import math

    import numba

    from imdrive_ros.core.inverter import SENSOR_CONST, sensor_measure
    from imdrive_ros.core.observers.base import (
        BASE_CONST,
        abs_overflows,
        base_vectors,
        sq_overflows,
    )

    if not _kernels.JIT:
        pytest.skip("numba kernels disabled")
    rng = np.random.default_rng(11)
    n = 20000
    mag = 10.0 ** rng.uniform(-6, 6, (4, n))
    a_re, a_im, b_re, b_im = rng.standard_normal((4, n)) * mag
    edge = [0.0, -0.0, 1.0, -1.0, 0.5, -2.5, 1e-300, 1e300]
    pairs = [(x, y) for x in edge for y in edge]
    b_im[: len(pairs)] = 0.0  # a float operand is a complex with a zero imaginary part
    b_im[len(pairs) : 2 * len(pairs)] = -0.0
    a_re[: len(pairs)], a_im[: len(pairs)] = np.array(pairs).T
    b_re[b_re == 0.0] = 1.5
    bits = lambda v: np.asarray(v, dtype=np.float64).view(np.int64)  # noqa: E731
    za = [complex(x, y) for x, y in zip(a_re.tolist(), a_im.tolist())]
    zb = [complex(x, y) for x, y in zip(b_re.tolist(), b_im.tolist())]
    for kernel, op in ((_kernels.c_mul, lambda x, y: x * y), (_kernels.c_div, lambda x, y: x / y)):
        got = np.array([kernel(*p) for p in zip(a_re, a_im, b_re, b_im)])
        want = np.array([(z.real, z.imag) for z in (op(x, y) for x, y in zip(za, zb))])
        assert np.array_equal(bits(got), bits(want)), kernel
    theta = np.concatenate([rng.uniform(-20, 20, n), [math.pi, -math.pi, 0.0, -0.0, 7.0 * math.pi]])
    theta = np.concatenate([theta, np.nextafter(theta[-5:], 10.0), np.nextafter(theta[-5:], -10)])

    @numba.njit
    def wraps(x):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = _kernels.wrap_angle(x[i])
        return out

    two_pi = 2.0 * math.pi
    want = [(x + math.pi) % two_pi - math.pi for x in theta.tolist()]
    assert np.array_equal(bits(wraps(theta)), bits(want))
    q = 0.01
    i = np.concatenate([rng.standard_normal(n) * 5.0, (np.arange(-200, 200) + 0.5) * q])
    c = np.zeros(len(SENSOR_CONST))
    c[SENSOR_CONST.quantum] = q
    got = [sensor_measure(c, x, 0.0, 0.0, 0.0, 0.0, 0.0)[0] for x in i.tolist()]
    assert np.array_equal(bits(got), bits([round(x / q) * q for x in i.tolist()]))

    @numba.njit
    def abs_pow(x, y, two):
        out = np.empty((x.size, 2))
        for k in range(x.size):
            out[k, 0] = abs(complex(x[k], y[k]))
            out[k, 1] = math.pow(x[k], two)
        return out

    _, gc = base_vectors(1e-4)
    ok = np.abs(a_re) < 1e150  # beyond, CPython's x ** 2 raises (sq_overflows says so)
    got = abs_pow(a_re[ok], a_im[ok], gc[BASE_CONST.two])
    assert np.array_equal(bits(got[:, 0]), bits([abs(z) for z in np.array(za)[ok].tolist()]))
    assert np.array_equal(bits(got[:, 1]), bits([x**2 for x in a_re[ok].tolist()]))
    assert np.any(bits(got[:, 1]) != bits(a_re[ok] * a_re[ok]))  # the distinction matters
    for x in (1e300, -1e155, 1e154, math.inf, math.nan):
        try:
            x**2
            raised = False
        except OverflowError:
            raised = True
        assert sq_overflows(x, gc[BASE_CONST.two])[1] is raised, x
    for z in (complex(1.5e308, 1.5e308), complex(1e308, 1e308), complex(math.inf, 1.0)):
        try:
            abs(z)
            raised = False
        except OverflowError:
            raised = True
        assert abs_overflows(z.real, z.imag)[1] is raised, z

    @numba.njit
    def exps(x, y):
        out = np.empty((x.size, 2))
        for k in range(x.size):
            e = math.exp(x[k])
            out[k, 0] = e * math.cos(y[k])
            out[k, 1] = e * math.sin(y[k])
        return out

    x, y = -rng.uniform(0.0, 0.1, n), rng.uniform(-1.0, 1.0, n)
    want = [cmath.exp(complex(u, v)) for u, v in zip(x.tolist(), y.tolist())]
    assert np.array_equal(bits(exps(x, y)), bits([(z.real, z.imag) for z in want]))


def test_current_model_equals_its_complex_form():
    """The current model's exact step (real arithmetic in the kernel) against the complex
    expression it was first written in, over a closed-loop run's currents and speeds."""
    import cmath

    from imdrive_ros.core.observers import CurrentModelObserver

    p = load_params()
    r = closed_loop("regen")
    i_ab = (2 / 3) * r["i_a"] - (r["i_b"] + r["i_c"]) / 3.0 + 1j * ((r["i_b"] - r["i_c"]) / 3**0.5)
    obs = CurrentModelObserver(p)
    eta, L_m, T, n_p = p.motor.eta, p.motor.L_m, p.drive.T_s, p.motor.n_p
    psi, i_prev = 0j, 0j
    for k, (i, w) in enumerate(zip(i_ab.tolist(), r["w_m"].tolist())):
        e = obs.correct(i, w)
        assert e.psi_r_ab == psi and e.i_r_ab == (psi - L_m * i) / p.motor.L_r, k
        obs.predict(0j)
        A = complex(-eta, n_p * w)  # the reference: as current_model.py first had it
        phi = cmath.exp(A * T)
        G0 = (phi - 1.0) / A
        G1 = (phi - 1.0 - A * T) / (A * A)
        slope = (i - i_prev) / T
        i_prev = i
        psi = phi * psi + eta * L_m * (G0 * i + G1 * slope)
        assert obs.psi_r_ab.real.hex() == psi.real.hex(), k
        assert obs.psi_r_ab.imag.hex() == psi.imag.hex(), k
    assert abs(psi) > 0.4  # magnetised: the comparison saw the working flux


if __name__ == "__main__":  # the reference run: python tests/test_kernels.py INPUTS OUT
    if _kernels.JIT:
        sys.exit("run with IMDRIVE_NO_JIT=1: the reference is the uncompiled Python source")
    np.savez(sys.argv[2], **run_kernels(Path(sys.argv[1])))


def test_layouts_are_typed_and_dense():
    """Every vector layout is a typing.NamedTuple instance with int fields whose values are
    its indices 0..n-1 in order (the defaults are written by hand: a repeated or skipped
    index would make two fields share an entry), one global per layout class."""
    import importlib
    import typing

    mods = ["dsfoc", "fused", "inverter", "lockstep", "machine"]
    mods += [f"observers.{m}" for m in ("asmo", "base", "current_model", "ekf", "luenberger")]
    mods += ["observers.mras", "observers.smo_textbook"]
    seen = {}
    for m in mods:
        mod = importlib.import_module(f"imdrive_ros.core.{m}")
        for name, v in vars(mod).items():
            if not (isinstance(v, tuple) and hasattr(v, "_fields") and name.isupper()):
                continue
            cls = type(v)
            if cls.__module__ != mod.__name__:
                continue  # imported from its owner
            assert typing.get_type_hints(cls) == {f: int for f in cls._fields}, name
            assert tuple(v) == tuple(range(len(v))), f"{m}.{name}: indices {tuple(v)}"
            assert cls not in seen, f"{m}.{name} and {seen[cls]}: one instance per layout"
            seen[cls] = f"{m}.{name}"
    assert len(seen) == 30, sorted(seen.values())  # every layout of the core, and lockstep.STEP


_LAY: Any = None  # set in the test: a module global, as in the kernels


def _read_by_layout(st):
    return st[_LAY.psi_re] * st[_LAY.i_im]


def _read_by_index(st):
    return st[2] * st[1]


def test_numba_folds_a_global_namedtuple_layout_to_constants():
    """A kernel reading st[LAYOUT.field] through a module-global typing.NamedTuple compiles
    to the same machine code as one with bare indices (no cost for the names)."""
    global _LAY
    if not _kernels.JIT:
        pytest.skip("numba off")
    import re

    import numba

    from imdrive_ros.core.observers.asmo import ASMO_STATE

    assert (ASMO_STATE.psi_re, ASMO_STATE.i_im) == (2, 1)
    _LAY = ASMO_STATE
    code = []
    for fn in (_read_by_layout, _read_by_index):
        j = numba.njit(fn)  # not cached: compiled here
        j(np.arange(3.0))
        asm = next(iter(j.inspect_asm().values()))
        lines = [ln for ln in asm.splitlines() if ln.startswith("\t") and not ln.startswith("\t.")]
        code.append([re.sub(r"_ZN\w+|\.const\.\w+", "NAME", ln) for ln in lines])
    assert code[0] == code[1] and code[0]

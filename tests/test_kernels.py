"""Every compiled kernel equals its Python source, bit for bit, over real closed-loop data.

The kernels (``_kernels.rk4_machine``, ``dsfoc_step``, ``smo_switch``, ``im_observer_heun``
and the correct/predict kernels of the ASMO, MRAS, Luenberger observer, EKF and textbook
SMO) are plain Python compiled by numba. The reference is the Python source as it runs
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
voltage and current limits binding, ...), so it cannot pass on an idle path. The closed
loops themselves (every recorded signal of the simulator) are compared the same way, and
the ASMO replay is checked to reproduce the closed loop's recorded estimate.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imdrive_ros.core import _kernels
from imdrive_ros.core.dsfoc import DSFOC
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
    "smo_g": ("smo", {"estimator.smo_g": 1.5, "estimator.smo_K_p": 0.005}),
}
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


def closed_loop(key: str):
    """The closed-loop run of trajectory ``key`` (simulator: every block in the loop)."""
    from imdrive_ros.sim import simulate

    sensored, _, text = TRAJECTORIES[key]
    r = simulate(load_params(), parse_scenario(text, **RATED, source=key), sensored=sensored)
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
        i_ab = [abc_to_ab(*x) for x in np.column_stack([d["i_a"], d["i_b"], d["i_c"]]).tolist()]
        v_ref = [
            abc_to_ab(*x)
            for x in np.column_stack([d["v_ref_a"], d["v_ref_b"], d["v_ref_c"]]).tolist()
        ]
        v_app = [abc_to_ab(*x) for x in np.column_stack([d["v_a"], d["v_b"], d["v_c"]]).tolist()]
        w_m = d["w_m"].tolist()
        w_fb = w_m if sensored else d["w_m_hat"].tolist()
        psi_hat = _complex(d["psi_r_hat_a"], d["psi_r_hat_b"])

        # the whole closed loop (plant, inverter, controller, the ASMO in or beside the loop)
        r = closed_loop(key)
        out[f"{key}/closed_loop"] = np.column_stack([r.signals[n] for n in sorted(r.signals)])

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
                    st = obs._st.tolist()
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
    return out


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


KERNELS = ["closed_loop", "rk4_machine", *CONTROLLERS, "smo_switch", "im_observer_heun", *OBSERVERS]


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
    rs = compiled["regen/asmo_scheduled_Rs"]
    assert np.ptp(rs[:, -1]) > 0.0  # the a_s state (R_s_hat) moved
    # the ASMO's bandwidth (R4) inside its clamps on noisy data, on the cap K1/(4 Phi) on
    # noise-free data and on the floor lambda0 with a tiny ripple target
    from imdrive_ros.core.observers.asmo import AS

    a = load_params().asmo
    col = 5 + 8 + 3 + AS.w_b  # estimate, 4 complex outputs, 3 diagnostics, then the state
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
    (the ASMO's R_s estimate is a state, not a constant)."""
    p = load_params({"estimator.lambda_Rs": 50.0, "estimator.lambda_eta": 2000.0})
    sc = parse_scenario(TRAJECTORIES["regen"][2], **RATED)
    from imdrive_ros.core.inverter import CurrentSensor
    from imdrive_ros.core.lockstep import Drive
    from imdrive_ros.sim import simulate

    drive = Drive(p, True, CurrentSensor())
    est = drive.estimator.estimator
    c0 = est._c.copy()
    a_s0 = est.state["R_s"]
    ctl_c0 = drive.controller.dsfoc._c.copy()
    assert simulate(p, sc, sensored=True, drive=drive).error is None
    assert est._c.tobytes() == c0.tobytes()
    assert drive.controller.dsfoc._c.tobytes() == ctl_c0.tobytes()
    assert est.state["R_s"] != a_s0  # it is estimated, in the state
    # set_params rebuilds the constants and keeps every state, the R_s estimate too
    st = est._st.copy()
    est.set_params(load_params({"estimator.lambda_Rs": 50.0, "estimator.K1": 9000.0}))
    assert est._st.tobytes() == st.tobytes()
    assert est._c.tobytes() != c0.tobytes()


if __name__ == "__main__":  # the reference run: python tests/test_kernels.py INPUTS OUT
    if _kernels.JIT:
        sys.exit("run with IMDRIVE_NO_JIT=1: the reference is the uncompiled Python source")
    np.savez(sys.argv[2], **run_kernels(Path(sys.argv[1])))

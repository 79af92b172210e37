"""``imdrive tune`` (issue 12): the optimisers on analytic functions, the normalised gains of
the baselines, the rules a candidate must keep, determinism and resume after a kill.

The tuning runs here are tiny (0.45 s cases, a few generations) and run in this process or
one subprocess without a Dask cluster (``--workers 0``)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from imdrive_ros.analysis.tune import optim
from imdrive_ros.analysis.tune.optim import CMAES, ESPSO, Swarm, levy_steps, mantegna_sigma
from imdrive_ros.analysis.tune.run import TuneConfig, tune
from imdrive_ros.analysis.tune.space import SPACES, check_boxes
from imdrive_ros.core.params import load_params

CONFIG = Path(__file__).resolve().parents[1] / "config"

# ----------------------------------------------------------------------------- Lévy, PSO


def test_mantegna_steps_have_the_stable_laws_tail_index_and_scale():
    """Mantegna's sigma_u for beta = 1.5 (0.696575, from the closed form), and the steps'
    two-sided tail P(|L| > t) ~ C t^-beta: Hill's estimate of the index within 0.1 of beta
    and C within 6 % of the stable law's (2/pi) Gamma(beta) sin(pi beta/2) (0.39894 at
    1.5), for two exponents."""
    assert mantegna_sigma(1.5) == pytest.approx(0.696575, abs=2e-6)
    assert mantegna_sigma(1.0) == pytest.approx(1.0, abs=1e-12)  # Cauchy: u/|v|
    rng = np.random.default_rng(7)
    for beta in (1.5, 1.2):
        a = np.abs(levy_steps(rng, beta, 2_000_000))
        top = np.sort(a)[-4000:]  # the largest 0.2 %
        hill = 1.0 / np.mean(np.log(top / top[0]))
        assert hill == pytest.approx(beta, abs=0.1)
        C = 2.0 / math.pi * math.gamma(beta) * math.sin(math.pi * beta / 2.0)
        assert optim.levy_tail(beta) == pytest.approx(C)
        for t in (20.0, 50.0):
            assert np.mean(a > t) * t**beta == pytest.approx(C, rel=0.06)


def _sphere(c):
    return lambda X: np.sum((X - c) ** 2, axis=1)


def _rosenbrock(X):  # minimum 0 at x = (0.75, 0.75) of the cube
    Z = 4.0 * X - 2.0
    return 100.0 * (Z[:, 1] - Z[:, 0] ** 2) ** 2 + (1.0 - Z[:, 0]) ** 2


@pytest.mark.parametrize(
    "f, x_min, gens",
    [(_sphere(np.array([0.3, 0.8])), [0.3, 0.8], 60), (_rosenbrock, [0.75, 0.75], 200)],
)
def test_the_swarm_converges_on_analytic_functions(f, x_min, gens):
    rng = np.random.default_rng(3)
    sw = Swarm(10, 2)
    sw.update(f(sw.start(rng, np.array([0.5, 0.4]), 0.1)))
    for _ in range(gens):
        sw.update(f(sw.step(rng, sw.best())))
    assert np.allclose(sw.best(), x_min, atol=0.01)
    assert sw.P_f.min() < 1e-3


def _run(opt, f):
    seen = []
    while not opt.done:
        X = opt.ask()
        seen.append(X)
        opt.tell(f(X))
    return seen


@pytest.mark.parametrize("cls", [ESPSO, CMAES])
def test_both_methods_reach_the_minimum_of_a_small_function(cls):
    """A 3-D sphere off centre and a 2-D Rastrigin (global minimum in one of 50 basins),
    from a start in a corner: 600 evaluations find the global minimum."""
    c = np.array([0.3, 0.7, 0.55])
    opt = cls(3, 600, 10, 1, x0=[0.9, 0.1, 0.9])
    _run(opt, _sphere(c))
    assert np.allclose(opt.best_x, c, atol=0.02), opt.best_x

    def rastrigin(X):
        Z = (X - c[:2]) * 10.0
        return np.sum(Z**2 - 3.0 * np.cos(2 * np.pi * Z) + 3.0, axis=1)

    opt = cls(2, 600, 10, 1, x0=[0.9, 0.1])
    _run(opt, rastrigin)
    assert opt.best_f < 0.2 and np.allclose(opt.best_x, c[:2], atol=0.02)


@pytest.mark.parametrize("cls", [ESPSO, CMAES])
def test_a_seed_gives_the_same_candidates_whatever_else_draws_random_numbers(cls):
    f = _sphere(np.array([0.2, 0.6, 0.9, 0.4]))
    a = _run(cls(4, 120, 8, 5, x0=[0.5] * 4), f)
    np.random.seed(123)
    np.random.rand(1000)  # numpy's global generator moved in between
    b = _run(cls(4, 120, 8, 5, x0=[0.5] * 4), f)
    c = _run(cls(4, 120, 8, 6, x0=[0.5] * 4), f)
    assert len(a) == 15 and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[1], c[1])
    assert all(((x >= 0.0) & (x <= 1.0)).all() for x in a)


def test_the_es_pso_schedule_spends_the_stated_share_globally():
    sched = optim.stage_schedule(30, 10, 0.3)
    assert [s for s, _ in sched].count("levy") == 9 and len(sched) == 30
    firsts = [i for i, (s, first) in enumerate(sched) if first]
    assert firsts == [0, 3, 10, 13, 20, 23]  # three cycles: 3 Lévy then 7 PSO generations


# ----------------------------------------------------------------------------- the gains


def _motor(path=None):
    return load_params(path) if path else load_params()


def test_normalised_gains_reproduce_todays_on_the_seed_motor_and_scale_with_the_motor():
    """The shipped normalised defaults give the gains of before (Luenberger K_p 0.5, K_i
    3000; EKF R 0.0025, q_i 1e-4, q_psi 1e-9, q_w 0.01; the textbook SMO's values of
    before, rho_p = 0 and w_i = 3953, K_p 0, K_i 5; its shipped values are the tuned ones,
    docs/tuning.md) within 0.07 %, and on the 2.2 kW motor the gains its own data give:
    (L6), (E5), (T2) written out here from the motor constants of
    config/motor_2p2kw.yaml."""
    from imdrive_ros.core.observers import ekf, luenberger, smo_textbook
    from imdrive_ros.core.observers.luenberger import LUENBERGER_CONST, Luenberger

    p = _motor()
    assert luenberger.speed_law_gains(p) == pytest.approx((0.5, 3000.0), rel=7e-4)
    assert ekf.noise_covariances(p) == pytest.approx((0.0025, 1e-4, 1e-9, 0.01), rel=7e-4)
    before = {"estimator.smo_rho_p": 0.0, "estimator.smo_w_i": 3953.0}
    K_p, K_i = smo_textbook.speed_law_gains(load_params(before))
    assert K_p == 0.0 and K_i == pytest.approx(5.0, rel=7e-4)
    assert (p.smo.rho_p, p.smo.w_i) == (0.112, 7250.0)  # tuned (docs/tuning.md)
    K_p, K_i = smo_textbook.speed_law_gains(p)
    assert K_p * p.motor.c * p.smo.K1 * p.drive.T_s / p.smo.Phi == pytest.approx(0.112)
    assert K_i == pytest.approx(5.0 * 7250.0 / 3953.0, rel=7e-4)
    c = Luenberger(p).vectors().c
    assert (c[LUENBERGER_CONST.K_p], c[LUENBERGER_CONST.K_i]) == luenberger.speed_law_gains(
        p
    )  # the builder uses them

    q = _motor(CONFIG / "motor_2p2kw.yaml")
    R_s, R_r, L_s, L_r, L_m, n_p, J, T_rated = 3.7, 2.1, 0.245, 0.224, 0.224, 2, 0.015, 14.6
    sig_Ls = (1.0 - L_m**2 / (L_s * L_r)) * L_s
    c_, eta = L_m / (sig_Ls * L_r), R_r / L_r
    a1 = R_s / sig_Ls + c_ * L_m * eta
    k = 1.5
    G = c_ / (k * a1 + (k - 1.0) * eta)
    assert luenberger.speed_law_gains(q) == pytest.approx((0.1142 / G, 685.2 / G), rel=1e-12)
    psi_r = L_m / L_s * 1.04
    T = 1e-4
    want = (
        0.05**2,
        (T * 1.4 / sig_Ls) ** 2,
        (0.04724 * eta * psi_r * T) ** 2,
        (1.042 * n_p * T_rated * T / J) ** 2,
    )
    assert ekf.noise_covariances(q) == pytest.approx(want, rel=1e-12)
    w_sl = R_r * T_rated / (1.5 * n_p * psi_r**2)
    w_e = n_p * 1439.0 * math.pi / 30.0 + w_sl
    G_T = c_ * w_e * w_sl / (eta**2 + w_sl**2)
    assert smo_textbook.speed_law_gains(q)[1] == pytest.approx(7250.0 / G_T, rel=1e-12)
    # the scaling is real: half the speed-law gain on this motor, four times the q_w
    assert luenberger.speed_law_gains(q)[1] / 3000.0 == pytest.approx(2.01, abs=0.01)
    assert ekf.noise_covariances(q)[3] / 0.01 == pytest.approx(4.11, abs=0.01)


# ----------------------------------------------------------------------------- the space


def test_every_box_lies_inside_its_parameters_rule_and_holds_the_defaults():
    assert check_boxes() == []
    p = _motor()
    for sp in SPACES.values():
        u = sp.start(p)
        assert ((u > 0.0) & (u < 1.0)).all() or sp.observer == "smo", (sp.observer, u)
        ov = sp.overrides(u, p)
        for name, v in ov.items():
            assert v == pytest.approx(p.flat()[name], rel=1e-12)
        assert sp.check(ov, [p, _motor(CONFIG / "motor_2p2kw.yaml")]) is None


def test_a_candidate_breaking_a_rule_is_refused_with_the_rule_named():
    seed, big = _motor(), _motor(CONFIG / "motor_2p2kw.yaml")
    lu, asmo = SPACES["luenberger"], SPACES["asmo"]
    msg = lu.check({"estimator.luen_k": 1.95}, [seed])
    assert "estimator.luen_k = 1.95" in msg and "<= 1.85" in msg
    assert lu.check({"estimator.luen_k": 1.7}, [seed]) is None  # < 1.871 there
    msg = lu.check({"estimator.luen_k": 1.7}, [seed, big])
    assert "Luenberger sign condition (L5)" in msg and "1.621" in msg
    msg = lu.check({"estimator.luen_w_lambda": 10.0}, [seed])
    assert "rated slip frequency 12.36" in msg
    msg = asmo.check({"estimator.Phi": 20.0, "estimator.lambda0_ratio": 16.0}, [seed])
    assert "ASMO bandwidth clamp (R4)" in msg and "213.7" in msg and "125" in msg
    msg = asmo.check({"estimator.Phi": 0.9}, [seed])
    assert "condition 2" in msg  # K1/Phi*T_s = 1.11 (Params' own rule)
    msg = SPACES["smo"].check({"estimator.smo_rho_p": 1.0}, [seed])
    assert "estimator.smo_rho_p = 1.0" in msg and "< 1" in msg


# ----------------------------------------------------------------------------- tuning runs


def test_a_candidates_cases_are_those_the_sweep_expands():
    """The tuner's fast expansion of a candidate (the observer's parameter sets rebuilt with
    the overrides on top) gives the texts and keys of ``sweep.spec.expand``: on the shipped
    training and test sets (operating points, scenarios, sensored replays, plant axes, the
    2.2 kW motor), with a base overlay."""
    import glob

    from imdrive_ros.analysis.tune.run import load_set

    base = {"estimator.K1": 9000.0}
    ov = {"estimator.smo_g": 1.3, "estimator.smo_w_i": 2500.0}
    for kind in ("train", "test"):
        cs = load_set(kind, sorted(glob.glob(str(CONFIG / "tune" / f"{kind}_*.yaml"))), "smo")
        fast, slow = cs.cases(ov, base), cs.expand({**base, **ov})
        assert [(lab, c.key) for lab, c in fast] == [(lab, c.key) for lab, c in slow]
        assert [c.params_text for _, c in fast] == [c.params_text for _, c in slow]
        assert [c.key for _, c in cs.cases({}, base)] == [c.key for _, c in cs.expand(base)]


TINY = """\
scenario:
  name: tiny
  t_end: 0.45
  units: {speed: rpm, torque: N*m}
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.33, 150.0]]
  load_torque: [[0.0, 0.0], [0.36, 0.0], [0.36, 3.6]]
  sensor: {noise_std: 0.05, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 3}
  windows:
    - {name: steady, t0: 0.38, t1: 0.45}
"""


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune_sets")
    (d / "tiny.yaml").write_text(TINY)
    (d / "train.yaml").write_text(
        "sweep:\n  observers: [asmo]\n  axes: {scenario: [tiny.yaml], seed: [1, 2]}\n"
    )
    (d / "val.yaml").write_text(
        "sweep:\n  kind: sensored\n  observers: [asmo]\n  axes: {scenario: [tiny.yaml]}\n"
    )
    return d


def _cfg(sets, out, **kw):
    base = dict(
        observer="luenberger",
        train=(str(sets / "train.yaml"),),
        validate=(str(sets / "val.yaml"),),
        out=str(out),
        budget=16,
        popsize=4,
        seed=3,
    )
    base.update(kw)
    return TuneConfig(**base)


def _trials(out, method="es-pso"):
    parts = sorted((Path(out) / method / "trials").glob("gen-*.parquet"))
    rows = [r for p in parts for r in pq.read_table(p).to_pylist()]
    return [(r["trial"], r["status"], r["u"], r["objective"], r["J"]) for r in rows]


def test_a_tuning_run_is_deterministic_and_writes_its_outputs(sets, tmp_path):
    """Two runs with one seed: the same trials in the same order (coordinates, objectives,
    per-case J); both methods; the overlay reproduces its training score when run again."""
    log = []
    a = tune(_cfg(sets, tmp_path / "a", methods=("es-pso", "cmaes")), log=log.append)
    b = tune(_cfg(sets, tmp_path / "b", methods=("es-pso", "cmaes")), log=log.append)
    for m in ("es-pso", "cmaes"):
        ta, tb = _trials(tmp_path / "a", m), _trials(tmp_path / "b", m)
        assert len(ta) == 16 and ta == tb
        assert all(len(t[4]) == 2 and t[1] == "ok" for t in ta)
        assert a["methods"][m]["overrides"] == b["methods"][m]["overrides"]
        cur = a["methods"][m]["curve"]
        assert all(x >= y for x, y in zip(cur, cur[1:]))  # best so far never rises
    assert a["chosen"] in ("es-pso", "cmaes") and a["chosen"] == b["chosen"]
    for f in ("params.yaml", "scores.json", "scores.md", "convergence.png", "tune.json"):
        assert (tmp_path / "a" / f).is_file()
    # every set score states the mean and the RMS of e (and J is made of them)
    for s in (a["default"], *a["methods"].values()):
        for st in ("train", "validate"):
            sc, cs = s[st], s[st]["cases"]
            assert sc["steady_mean"] == pytest.approx(np.mean([abs(c["e_mean"]) for c in cs]))
            assert sc["steady_rms"] == pytest.approx(np.mean([c["e_rms"] for c in cs]))
            assert sc["J"] == pytest.approx(sc["steady_rms"] + 0.1 * sc["run_max"])
            assert 0.0 <= sc["steady_mean"] <= sc["steady_rms"]
    md = (tmp_path / "a" / "scores.md").read_text()
    assert "mean |signed mean of e| / mean RMS of e" in md
    # the overlay as --params: its cases score what the trial table says
    from imdrive_ros.analysis.tune.run import params_overlay

    ov = params_overlay(tmp_path / "a" / "params.yaml")
    best = a["methods"][a["chosen"]]
    assert ov == best["overrides"] and set(ov) == set(SPACES["luenberger"].params)
    c = tune(_cfg(sets, tmp_path / "c", budget=4, params=str(tmp_path / "a" / "params.yaml")))
    assert c["default"]["train"]["J"] == best["train"]["J"]


def test_refused_candidates_are_counted_not_run(sets, tmp_path, monkeypatch):
    """A box reaching past a rule (luen_k up to 1.95 > 1.85): those candidates are refused
    with the rule, never run (no case rows), and counted."""
    import dataclasses

    from imdrive_ros.analysis.tune import space

    sp = space.SPACES["luenberger"]
    dims = (dataclasses.replace(sp.dims[0], lo=1.84, hi=1.95),) + sp.dims[1:]
    monkeypatch.setitem(space.SPACES, "luenberger", dataclasses.replace(sp, dims=dims))
    s = tune(_cfg(sets, tmp_path / "r", budget=12, seed=4))
    t = _trials(tmp_path / "r")
    refused = [x for x in t if x[1] == "refused"]
    assert refused and s["methods"]["es-pso"]["refused"] == len(refused)
    assert all(math.isnan(x[3]) and x[4] == [] for x in refused)
    assert any(
        "estimator.luen_k" in r and "<= 1.85" in r for r in s["methods"]["es-pso"]["refused_rules"]
    )
    man = json.loads((tmp_path / "r" / "tune.json").read_text())
    ran = man["runs"][0]["cases_run"]
    assert ran == 2 * (len(t) - len(refused)) + 2 + 1 + 1  # trials + defaults + validation


def test_resume_after_sigkill_gives_the_same_result(sets, tmp_path):
    """``imdrive tune`` killed (SIGKILL) mid-run and resumed: the same trials as an
    uninterrupted run, and no case run again beyond the generation in flight."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    args = [
        sys.executable, "-m", "imdrive_ros.cli", "tune", "--observer", "luenberger",
        "--train", str(sets / "train.yaml"), "--validate", str(sets / "val.yaml"),
        "--budget", "60", "--popsize", "4", "--seed", "3", "--workers", "0",
    ]  # fmt: skip
    full = tmp_path / "full"
    r = subprocess.run([*args, "--out", str(full)], env=env, capture_output=True, timeout=300)
    assert r.returncode == 0, r.stderr.decode()[-2000:]
    cut = tmp_path / "cut"
    proc = subprocess.Popen([*args, "--out", str(cut)], env=env, stderr=subprocess.DEVNULL)
    gens = cut / "es-pso" / "trials"
    t0 = time.monotonic()
    while len(list(gens.glob("gen-*.parquet"))) < 3 and time.monotonic() - t0 < 200:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    done = len(list(gens.glob("gen-*.parquet")))
    assert 3 <= done < 15, "the run was not killed mid-way"
    r = subprocess.run(
        [*args, "--out", str(cut)], env=env, capture_output=True, timeout=300
    )  # no --resume: refused, one line, nothing changed
    assert r.returncode == 2 and b"--resume to continue" in r.stderr
    r = subprocess.run(
        [*args, "--out", str(cut), "--resume"], env=env, capture_output=True, timeout=300
    )
    assert r.returncode == 0, r.stderr.decode()[-2000:]
    assert _trials(cut) == _trials(full)
    assert (cut / "params.yaml").read_text() == (full / "params.yaml").read_text()
    man_full = json.loads((full / "tune.json").read_text())
    man_cut = json.loads((cut / "tune.json").read_text())
    n_full = man_full["runs"][0]["cases_run"]
    resumed = man_cut["runs"][-1]
    assert resumed["finished"] and not man_cut["runs"][0]["finished"]
    per_gen = 4 * 2
    assert resumed["cases_run"] <= n_full - done * per_gen - 2 + per_gen


def test_bad_input_is_one_line(sets, tmp_path, capsys):
    """An unknown observer, a budget below one generation, a resume of another run: one
    line naming the problem, exit 2."""
    from imdrive_ros.cli import main

    base = ["tune", "--train", str(sets / "train.yaml"), "--validate", str(sets / "val.yaml"),
            "--workers", "0", "--popsize", "4"]  # fmt: skip
    for extra, want in (
        (["--observer", "current_model", "--out", str(tmp_path / "x")], "no search space"),
        (["--observer", "ekf", "--budget", "2", "--out", str(tmp_path / "x")], "--budget = 2"),
    ):
        assert main(base + extra) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and want in err and err.startswith("imdrive tune: "), err
    assert main(base + ["--observer", "mras", "--budget", "4", "--out", str(tmp_path / "m")]) == 0
    capsys.readouterr()
    out = ["--observer", "mras", "--budget", "4", "--seed", "9", "--out", str(tmp_path / "m")]
    assert main(base + out + ["--resume"]) == 2
    err = capsys.readouterr().err
    assert "holds another tuning run (seed differ" in err and err.count("\n") == 1


def test_a_set_score_counts_cases_without_a_run_apart_from_diverged():
    """Issue 19, item 6: a refused or failed case (no run) is 1000 in J (the penalty) but
    never reported as diverged."""
    from imdrive_ros.analysis.sweep.spec import Case
    from imdrive_ros.analysis.tune.outputs import score_cell
    from imdrive_ros.analysis.tune.run import set_score

    base = {"e_mean": 0.5, "e_rms": 1.0, "run_max": 10.0, "f_e_hz": 5.0, "error": None}
    base.update(win_names=["w"], win_rms=[1.0], win_mean=[0.5], win_f_e_hz=[5.0])
    rows = [
        {**base, "status": "ok", "J": 2.0},
        {**base, "status": "diverged", "J": 1000.0},
        {**base, "status": "refused", "J": 1000.0, "error": "scenario.plant_events: ..."},
        {**base, "status": "failed", "J": 1000.0, "error": "ZeroDivisionError: x"},
    ]
    c = Case(0, "sensorless", "asmo", (), "", "", None)
    sc = set_score([("t", c, r) for r in rows])
    assert (sc["n"], sc["n_bad"], sc["n_no_run"]) == (4, 3, 2)
    assert sc["J"] == pytest.approx((2.0 + 3000.0) / 4) and sc["steady_rms"] == 1.0
    assert score_cell(sc).endswith("(0.500 / 1.000 / 10.00, 1/4 diverged, 2/4 without a run)")

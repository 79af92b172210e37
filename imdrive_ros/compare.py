"""``imdrive compare``: the observers of the core, run offline over recorded bags, scored.

    imdrive compare BAG [BAG ...] [--observers asmo,mras,luenberger,ekf,smo]
                    [--params FILE] [--windows LABEL:T0:T1,...] --out DIR

For each bag the recorded inputs are fed to each observer exactly as the estimator node
would see them (no ROS needed): per sample k, ``correct(i_k)`` with the measured phase
currents of ``/motor/phase_currents`` stamped t_k, then ``predict(v_k)`` with the voltage
stamped t_k from the topic named by ``estimator.voltage_source`` (``command`` ->
``/controller/voltage_command``, ``applied`` -> ``/inverter/phase_voltages``; the other one
if that topic is missing). Samples are matched by header stamp; a voltage missing at a
stamp is taken as the last one before it (zero before the first).

Parameters: the bag's ``imdrive.params`` over the project defaults (names this version
does not know are dropped and listed), then each ``--params`` file. The motor data of the
contract (``motor.R_s, R_r, L_s, L_r, L_m, n_p, J, B``, ``drive.T_s``, ``inverter.V_dc``)
must come from the bag or a ``--params`` file: the seed motor's defaults are never taken
for an unknown motor (refused, naming what is missing).

Bad input (one rule set, :func:`clean_stamps`, shared with ``imdrive replay``; the bag is
only read, never changed): a truncated/corrupted MCAP, a folder that is not a bag,
missing ``/motor/phase_currents`` or both voltage topics, missing/malformed
``imdrive.params`` or a value breaking a rule are refused with the reason. Current
stamps out of order are sorted by stamp and counted (a note); exact duplicates (same
stamp, same values) are dropped and counted; duplicates with *different* values are
refused (which measurement is true is unknown). A sample time that disagrees with
``drive.T_s`` by more than 1 % (median step) is refused, and so is a gap (a step over
1.5 T_s) or a step under 0.5 T_s, naming the first one: the observers integrate each
step with ``drive.T_s``, and a filled-in current would be a measurement nobody made.
Voltage messages get the same sort/duplicate rules; a voltage missing at a current
stamp is held from the last earlier one and counted (as before). The estimate of
``/motor/joint_state`` (mechanical speed) is the ground truth; a bag without it is still
run, and its metrics say that the speed error was not scored.

Steady windows (times in s from the bag's first current sample): ``--windows`` if given,
else the scenario's windows (``imdrive.scenario``), else detected where the speed
reference and load torque (or, without them, the true speed) hold still.

Writes into DIR: ``metrics.json`` (per bag and observer: rmse_rpm, mean_rpm, mean_abs_rpm,
max_abs_rpm of w_m_hat - w_m over the run and per window, the R_r estimate error where
R_r is estimated, samples processed, compute time per sample), ``metrics.md`` (the same
as tables) and one PNG per bag (speed true and estimated, speed error, rotor-flux
magnitude with the true one where recorded, R_r_hat).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import topics as T
from .core.registry import COMPARED, ESTIMATORS

OBSERVERS = COMPARED
LABELS = {name: e.label for name, e in ESTIMATORS.items()}
RPM = 30.0 / math.pi
PROGRESS_AFTER_S = 3.0  # bags longer than this (recorded time) get a progress bar
_CHUNK = 8192

_TWO_THIRDS = 2.0 / 3.0
_INV_SQRT3 = 1.0 / 3.0**0.5


def clarke(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Vectorised :func:`imdrive_ros.core.transforms.abc_to_ab` (the same operations, so
    the same bits as the scalar transform the nodes and the simulator use)."""
    return (_TWO_THIRDS * a - (b + c) / 3.0) + 1j * ((b - c) * _INV_SQRT3)


@dataclass
class BagInputs:
    """What one bag gives the comparison: inputs, truth (or None), windows, notes."""

    path: Path
    name: str
    params: object
    t_ns: np.ndarray  # stamps of the current samples
    t: np.ndarray  # s from the first current sample
    i_ab: np.ndarray
    v_ab: np.ndarray
    voltage_topic: str
    w_m: np.ndarray | None  # ground truth (mechanical rad/s) or None
    psi_abs: np.ndarray | None  # true |psi_r| or None
    windows: list[tuple[str, float, float]]
    windows_source: str
    R_r_true: np.ndarray | None  # plant R_r per sample (from the scenario) or None
    notes: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(self.t_ns.size)

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if self.n else 0.0


class CompareError(RuntimeError):
    """A bag cannot be compared: the message names the bag and the reason."""


def parse_windows(text: str | None) -> list[tuple[str, float, float]] | None:
    """``LABEL:T0:T1,LABEL:T0:T1`` -> [(label, t0, t1)]; None for no option."""
    if not text:
        return None
    out = []
    for item in text.split(","):
        parts = item.strip().split(":")
        if len(parts) != 3:
            raise ValueError(f"--windows item {item!r}: want LABEL:T0:T1 (times in s)")
        try:
            t0, t1 = float(parts[1]), float(parts[2])
        except ValueError:
            raise ValueError(f"--windows item {item!r}: T0 and T1 must be numbers (s)") from None
        if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
            raise ValueError(f"--windows item {item!r}: want finite T0 < T1")
        out.append((parts[0] or f"w{len(out) + 1}", t0, t1))
    return out


REQUIRED_PARAMS = (
    "motor.R_s",
    "motor.R_r",
    "motor.L_s",
    "motor.L_r",
    "motor.L_m",
    "motor.n_p",
    "motor.J",
    "motor.B",
    "drive.T_s",
    "inverter.V_dc",
)


def _bag_params(params_text: str | None, params_files, notes: list[str]):
    from .core.errors import ParameterError
    from .core.params import SPECS, load_params, parse_params_text, read_params_file

    flat = parse_params_text(params_text, "imdrive.params") if params_text else {}
    unknown = sorted(k for k in flat if k not in SPECS)
    if unknown:
        notes.append("imdrive.params names unknown to this version, ignored: " + ", ".join(unknown))
        flat = {k: v for k, v in flat.items() if k in SPECS}
    given = set(flat)
    for f in params_files:
        given |= set(read_params_file(f))
    missing = [k for k in REQUIRED_PARAMS if k not in given]
    if missing:
        where = (
            "the bag has no imdrive.params (metadata.yaml custom_data, the MCAP metadata "
            "record 'imdrive' or imdrive.yaml)"
            if not params_text
            else "imdrive.params lacks " + ", ".join(missing)
        )
        raise ParameterError(
            f"{where}: the observers need the motor data "
            f"({', '.join(missing)}); give them with --params FILE"
        )
    if not params_text:
        notes.append("no imdrive.params in the bag: motor data from --params, the rest defaults")
    return load_params(flat, *params_files)


def clean_stamps(
    t_ns: np.ndarray, values: np.ndarray, what: str, T_s_ns: int | None, notes: list[str]
) -> np.ndarray:
    """Indices (into the arrays in bag order) of the samples to use, in stamp order.

    Sorts by stamp (out-of-order messages counted in ``notes``), drops exact duplicates
    (counted), refuses duplicates with different values; with ``T_s_ns`` also refuses a
    sample time other than drive.T_s (> 1 % on the median step), gaps (> 1.5 T_s) and
    steps < 0.5 T_s, naming the first. Raises :class:`CompareError` (without the bag path).
    """
    n = t_ns.size
    back = int(np.count_nonzero(t_ns[1:] < t_ns[:-1])) if n > 1 else 0
    order = np.argsort(t_ns, kind="stable")
    st = t_ns[order]
    if back:
        notes.append(f"{what}: {back} message(s) out of stamp order: sorted by stamp")
    dup = np.flatnonzero(st[1:] == st[:-1]) + 1 if n > 1 else np.zeros(0, np.int64)
    if dup.size:
        vals = values[order]
        differ = np.flatnonzero(
            np.any(vals[dup] != vals[dup - 1], axis=-1)
            if vals.ndim > 1
            else vals[dup] != vals[dup - 1]
        )
        if differ.size:
            j = dup[differ[0]]
            raise CompareError(
                f"{what}: {differ.size} duplicated stamp(s) with different "
                f"values, first at stamp {int(st[j])} ns ({vals[j - 1].tolist()} "
                f"and {vals[j].tolist()}): cannot tell which is the measurement"
            )
        notes.append(f"{what}: {dup.size} duplicated message(s) (same stamp, same values) dropped")
        keep = np.ones(n, bool)
        keep[dup] = False
        order, st = order[keep], st[keep]
    if T_s_ns is not None and st.size > 1:
        d = np.diff(st)
        med = float(np.median(d))
        if abs(med - T_s_ns) > 0.01 * T_s_ns:
            raise CompareError(
                f"{what}: the stamps are {med * 1e-9:.6g} s apart (median) but "
                f"drive.T_s = {T_s_ns * 1e-9:.6g} s: the observers integrate "
                "with drive.T_s; give the bag's sample time with --params "
                f"(drive: {{T_s: {med * 1e-9:.6g}}})"
            )
        bad = np.flatnonzero((d > 1.5 * T_s_ns) | (d < 0.5 * T_s_ns))
        if bad.size:
            j = bad[0]
            kind = "gap" if d[j] > 1.5 * T_s_ns else "step shorter than T_s/2"
            miss = f", {int(round(d[j] / T_s_ns)) - 1} sample(s) missing" if kind == "gap" else ""
            raise CompareError(
                f"{what}: {bad.size} irregular step(s); first a {kind} from "
                f"stamp {int(st[j])} ns to {int(st[j + 1])} ns ({d[j] * 1e-9:.6g} s"
                f" for drive.T_s = {T_s_ns * 1e-9:.6g} s{miss}, at t = "
                f"{(st[j] - st[0]) * 1e-9:.6g} s): refused, a filled-in sample "
                "would be a measurement nobody made (cut the bag with "
                "--window before the gap for replay)"
            )
        off = int(np.count_nonzero(d != T_s_ns))
        if off:
            notes.append(
                f"{what}: {off} step(s) differ from drive.T_s (max |error| "
                f"{int(np.max(np.abs(d - T_s_ns)))} ns): the observers use drive.T_s"
            )
    return order


def _hold_index(src_t: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of the last src stamp <= each t (-1 before the first)."""
    return np.searchsorted(src_t, t, side="right") - 1


def _at_stamps(td, names, t_ns):
    """Fields of topic ``td`` at the stamps ``t_ns`` (held from the last earlier stamp)."""
    order = np.argsort(td.t_ns, kind="stable")
    st = td.t_ns[order]
    idx = _hold_index(st, t_ns)
    ok = idx >= 0
    exact = int(np.count_nonzero(st[np.maximum(idx, 0)] == t_ns))
    cols = []
    for n in names:
        v = td.fields[n][order]
        out = np.zeros(t_ns.size)
        out[ok] = v[idx[ok]]
        cols.append(out)
    return cols, exact


def _detect_windows(t, signals, min_len=0.4, settle=0.5):
    """Steady windows where every signal of ``signals`` holds (to 1e-9 of its range)."""
    if not signals or t.size < 2:
        return []
    change = np.zeros(t.size, bool)
    for s in signals:
        tol = 1e-9 * max(float(np.max(np.abs(s))), 1.0)
        change[1:] |= np.abs(np.diff(s)) > tol
    starts = np.concatenate(([0], np.flatnonzero(change)))
    ends = np.concatenate((starts[1:] - 1, [t.size - 1]))
    out = []
    for a, b in zip(starts, ends):
        t0, t1 = float(t[a]), float(t[b])
        if t1 - t0 < min_len:
            continue
        w0 = t0 + max(settle, 0.5 * (t1 - t0))
        if t1 - w0 >= 0.1:
            out.append((w0, t1))
    return out


def _detect_from_speed(t, w, rated_w):
    """Steady windows of the true speed: |w(t) - w(t - 0.1 s)| < 0.2 % of rated, >= 0.3 s."""
    if t.size < 10:
        return []
    T = float(np.median(np.diff(t)))
    lag = max(int(round(0.1 / T)), 1)
    if w.size <= lag:
        return []
    steady = np.zeros(w.size, bool)
    steady[lag:] = np.abs(w[lag:] - w[:-lag]) < 0.002 * rated_w
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate(([0], steady.astype(np.int8), [0]))))
    for a, b in zip(edges[::2], edges[1::2]):
        if t[b - 1] - t[a] >= 0.3:
            out.append((float(t[a]) + 0.1, float(t[b - 1])))
    return out


def load_inputs(path, params_files=(), windows=None) -> BagInputs:
    """Read one bag into :class:`BagInputs` (see the module docstring for the rules)."""
    from .bag import BagError, read_bag
    from .core.errors import ParameterError
    from .core.scenario import parse_scenario

    path = Path(path)
    want = [
        T.PHASE_CURRENTS,
        T.VOLTAGE_COMMAND,
        T.PHASE_VOLTAGES,
        T.MOTOR_JOINT_STATE,
        T.MOTOR_ROTOR_FLUX,
        T.SPEED_REFERENCE,
        T.LOAD_TORQUE,
    ]
    try:
        data = read_bag(path, topics=want)
    except BagError as exc:
        raise CompareError(str(exc)) from None
    notes: list[str] = []
    try:
        params = _bag_params(data.params_text, params_files, notes)
    except ParameterError as exc:
        raise CompareError(f"{path}: parameters: {exc}") from None
    cur = data.topics.get(T.PHASE_CURRENTS)
    if cur is None or cur.count == 0:
        raise CompareError(f"{path}: no {T.PHASE_CURRENTS} messages: nothing to replay")
    cvals = np.column_stack([cur.fields[k] for k in ("x", "y", "z")])
    try:
        order = clean_stamps(cur.t_ns, cvals, T.PHASE_CURRENTS, params.drive.T_s_ns, notes)
    except CompareError as exc:
        raise CompareError(f"{path}: {exc}") from None
    t_ns = cur.t_ns[order]
    i_ab = clarke(*(cur.fields[k][order] for k in ("x", "y", "z")))
    # voltage per estimator.voltage_source, else the other topic
    first = T.VOLTAGE_COMMAND if params.estimator.voltage_source == "command" else T.PHASE_VOLTAGES
    other = T.PHASE_VOLTAGES if first == T.VOLTAGE_COMMAND else T.VOLTAGE_COMMAND
    vtopic = next(
        (tp for tp in (first, other) if tp in data.topics and data.topics[tp].count), None
    )
    if vtopic is None:
        raise CompareError(
            f"{path}: neither {T.VOLTAGE_COMMAND} nor {T.PHASE_VOLTAGES} has "
            "messages: the observers need the voltage"
        )
    if vtopic != first:
        notes.append(
            f"estimator.voltage_source = {params.estimator.voltage_source} but the bag "
            f"has no {first}: used {vtopic}"
        )
    vd = data.topics[vtopic]
    try:
        vorder = clean_stamps(
            vd.t_ns, np.column_stack([vd.fields[k] for k in ("x", "y", "z")]), vtopic, None, notes
        )
    except CompareError as exc:
        raise CompareError(f"{path}: {exc}") from None
    vd = dataclasses.replace(
        vd,
        t_ns=vd.t_ns[vorder],
        log_ns=vd.log_ns[vorder],
        fields={k: v[vorder] for k, v in vd.fields.items()},
    )
    (va, vb, vc), exact = _at_stamps(vd, ("x", "y", "z"), t_ns)
    if exact < t_ns.size:
        notes.append(
            f"{vtopic}: {t_ns.size - exact} of {t_ns.size} current stamps without a "
            "voltage of the same stamp (held the last earlier one)"
        )
    v_ab = clarke(va, vb, vc)
    t = (t_ns - t_ns[0]) * 1e-9
    w_m = psi_abs = None
    js = data.topics.get(T.MOTOR_JOINT_STATE)
    if js is not None and js.count and "velocity" in js.fields:
        (w_m,), _ = _at_stamps(js, ("velocity",), t_ns)
    else:
        notes.append(f"no {T.MOTOR_JOINT_STATE}: no ground truth, speed error not scored")
    fl = data.topics.get(T.MOTOR_ROTOR_FLUX)
    if fl is not None and fl.count:
        (pa, pb), _ = _at_stamps(fl, ("x", "y"), t_ns)
        psi_abs = np.hypot(pa, pb)
    scenario = None
    if data.scenario_text:
        try:
            scenario = parse_scenario(
                data.scenario_text,
                n_rated_rpm=params.motor.n_rated,
                T_rated=params.motor.T_rated,
                source="imdrive.scenario",
            )
        except ParameterError as exc:
            notes.append(f"imdrive.scenario not usable ({exc})")
    # plant R_r from the scenario (the bag's motor.* is the nominal model)
    R_r_true = None
    if scenario is not None:
        k = np.rint(t / params.drive.T_s).astype(np.int64)
        scale = scenario.plant_scale_samples("R_r", params.drive.T_s)
        if scale is None:
            R_r_true = np.full(t.size, params.motor.R_r)
        else:
            R_r_true = params.motor.R_r * scale[np.clip(k, 0, scale.size - 1)]
    if windows:
        wins, src = list(windows), "--windows"
    elif scenario is not None and scenario.windows:
        wins, src = [(w.name, w.t0, w.t1) for w in scenario.windows], "imdrive.scenario"
    else:
        ref = data.topics.get(T.SPEED_REFERENCE)
        load = data.topics.get(T.LOAD_TORQUE)
        sig = []
        if ref is not None and ref.count:
            sig.append(_at_stamps(ref, ("velocity",), t_ns)[0][0])
        if load is not None and load.count:
            sig.append(_at_stamps(load, ("torque_z",), t_ns)[0][0])
        if sig:
            spans, src = _detect_windows(t, sig), "detected (speed reference / load torque hold)"
        elif w_m is not None:
            spans, src = (
                _detect_from_speed(t, w_m, params.motor.w_m_rated),
                "detected (true speed steady)",
            )
        else:
            spans, src = [], "none (no reference, no ground truth)"
        wins = []
        for a, b in spans:
            m = (t >= a) & (t <= b)
            lvl = (
                sig[0][m].mean() * RPM if sig else (w_m[m].mean() * RPM if w_m is not None else 0.0)
            )
            wins.append((f"steady{len(wins) + 1}_{lvl:.0f}rpm", a, b))
    name = path.name or str(path)
    return BagInputs(
        path, name, params, t_ns, t, i_ab, v_ab, vtopic, w_m, psi_abs, wins, src, R_r_true, notes
    )


def observer_params(params, name: str):
    """``params`` with ``estimator.type = name`` (validated again)."""
    return dataclasses.replace(params, estimator=dataclasses.replace(params.estimator, type=name))


def run_observer(name: str, inp: BagInputs, progress=None) -> dict:
    """Run observer ``name`` over the bag's inputs. Returns arrays and timing.

    ``progress(k, n)`` is called between chunks of samples. A failure part-way (a
    diverged state) keeps the samples computed so far (the rest NaN) and names the error.
    """
    from .core.observers import make_estimator

    p = observer_params(inp.params, name)
    warm = make_estimator(p)  # load the compiled kernels outside the timed loop
    warm.correct(0j, math.nan)
    warm.predict(0j)
    obs = make_estimator(p)
    n = inp.n
    i_list = inp.i_ab.tolist()
    v_list = inp.v_ab.tolist()
    w = np.full(n, np.nan)
    psi = np.full(n, np.nan)
    rr = np.full(n, np.nan)
    gate = np.zeros(n, bool)
    correct, predict = obs.correct, obs.predict
    nan = math.nan
    error = None
    k = 0
    t0 = time.perf_counter()
    try:
        for a in range(0, n, _CHUNK):
            for k in range(a, min(a + _CHUNK, n)):
                e = correct(i_list[k], nan)
                predict(v_list[k])
                w[k] = e.w_m
                psi[k] = abs(e.psi_r_ab)
                rr[k] = e.R_r
                gate[k] = e.gate_open
            if progress is not None:
                progress(k + 1, n)
    except (ValueError, FloatingPointError, ZeroDivisionError, OverflowError) as exc:
        error = f"stopped at sample {k} (t = {inp.t[k]:.4f} s): {exc}"
        w[k:] = psi[k:] = rr[k:] = np.nan
    compute = time.perf_counter() - t0
    done = n if error is None else k
    if progress is not None and error is not None:
        progress(n, n)  # close the bar
    varies = bool(np.isfinite(rr).any() and np.nanmax(rr) != np.nanmin(rr))
    estimates_rr = varies or (name == "asmo" and p.asmo.lambda_eta > 0.0)
    return {
        "w_m": w,
        "psi_abs": psi,
        "R_r": rr,
        "gate": gate,
        "samples": done,
        "compute_s": compute,
        "error": error,
        "estimates_R_r": estimates_rr,
    }


def _speed_stats(err_rpm: np.ndarray) -> dict:
    e = err_rpm[np.isfinite(err_rpm)]
    diverged = e.size < err_rpm.size
    if e.size == 0:
        return {
            "rmse_rpm": None,
            "mean_rpm": None,
            "mean_abs_rpm": None,
            "max_abs_rpm": None,
            "n": 0,
            "nonfinite": int(err_rpm.size),
        }
    out = {
        "rmse_rpm": float(np.sqrt(np.mean(e * e))),
        "mean_rpm": float(e.mean()),
        "mean_abs_rpm": float(np.abs(e).mean()),
        "max_abs_rpm": float(np.abs(e).max()),
        "n": int(e.size),
    }
    if diverged:
        out["nonfinite"] = int(err_rpm.size - e.size)
    return out


def _finite(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def score(inp: BagInputs, name: str, run: dict) -> dict:
    """Metrics of one observer on one bag (JSON-ready; None where not defined)."""
    n = max(inp.n, 1)
    out = {
        "observer": name,
        "label": LABELS.get(name, name),
        "samples": run["samples"],
        "compute_s": run["compute_s"],
        "us_per_sample": run["compute_s"] / max(run["samples"], 1) * 1e6,
        "samples_per_s": run["samples"] / run["compute_s"] if run["compute_s"] > 0 else None,
        "error": run["error"],
        "ground_truth": inp.w_m is not None,
    }
    g = run["gate"]
    opened = np.flatnonzero(g)
    out["gate"] = {
        "first_open_s": float(inp.t[opened[0]]) if opened.size else None,
        "open_fraction": float(np.count_nonzero(g) / n),
    }
    w_hat = run["w_m"] * RPM
    wins = {}
    if inp.w_m is not None:
        err = w_hat - inp.w_m * RPM
        out["speed"] = _speed_stats(err)
        for label, t0, t1 in inp.windows:
            m = (inp.t >= t0) & (inp.t <= t1)
            wins[label] = {"t0": t0, "t1": t1, **_speed_stats(err[m])}
    else:
        out["speed"] = {
            "note": f"no {T.MOTOR_JOINT_STATE} in the bag: no ground truth, speed error not scored",
            "mean_estimate_rpm": _finite(np.nanmean(w_hat)) if np.isfinite(w_hat).any() else None,
        }
        for label, t0, t1 in inp.windows:
            m = (inp.t >= t0) & (inp.t <= t1)
            ww = w_hat[m]
            wins[label] = {
                "t0": t0,
                "t1": t1,
                "n": int(m.sum()),
                "mean_estimate_rpm": _finite(np.nanmean(ww)) if np.isfinite(ww).any() else None,
                "note": "no ground truth",
            }
    out["windows"] = wins
    if inp.psi_abs is not None:
        m = (inp.psi_abs > 0.5 * inp.params.psi_r_nom) & np.isfinite(run["psi_abs"])
        if m.any():
            rel = (run["psi_abs"][m] / inp.psi_abs[m] - 1.0) * 100.0
            out["flux"] = {
                "rms_mag_err_pct": float(np.sqrt(np.mean(rel * rel))),
                "max_abs_mag_err_pct": float(np.abs(rel).max()),
            }
    rr = run["R_r"]
    rinfo = {"estimated": run["estimates_R_r"]}
    fin = np.isfinite(rr)
    if fin.any():
        last = np.flatnonzero(fin)[-1]
        rinfo["final_ohm"] = float(rr[last])
        if run["estimates_R_r"] and inp.R_r_true is not None:
            rel = (rr[fin] - inp.R_r_true[fin]) / inp.R_r_true[fin] * 100.0
            rinfo.update(
                true_final_ohm=float(inp.R_r_true[last]),
                error_final_pct=float(rel[-1]),
                mean_abs_error_pct=float(np.abs(rel).mean()),
            )
        elif run["estimates_R_r"]:
            rinfo["note"] = "true R_r unknown (no imdrive.scenario)"
    out["R_r"] = rinfo
    return out


def _fmt(x, spec=".2f") -> str:
    return "–" if x is None else format(x, spec)


def markdown(results: dict) -> str:
    lines = [
        "# Observer comparison",
        "",
        "Speed error e = w_m_hat - w_m, mechanical rpm (estimate minus true). Observers run "
        "offline from the core on each bag's recorded currents and voltages.",
        "",
    ]
    for bag in results["bags"]:
        lines += [
            f"## {bag['name']}",
            "",
            f"{bag['samples']} samples, {bag['duration_s']:.3f} s; voltage from "
            f"`{bag['voltage_topic']}`; windows: {bag['windows_source']}.",
            "",
        ]
        for note in bag["notes"]:
            lines.append(f"- note: {note}")
        if bag["notes"]:
            lines.append("")
        obs = bag["observers"]
        wnames = [w[0] for w in bag["windows"]]
        if bag["ground_truth"]:
            head = ["observer", "RMSE", "mean", "mean abs", "max abs"]
            head += [f"{w} mean / max" for w in wnames]
            head += ["R_r err %", "µs/sample", "status"]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "---|" * len(head))
            for m in obs.values():
                s = m["speed"]
                row = [
                    m["label"],
                    _fmt(s["rmse_rpm"]),
                    _fmt(s["mean_rpm"]),
                    _fmt(s["mean_abs_rpm"]),
                    _fmt(s["max_abs_rpm"]),
                ]
                for w in wnames:
                    ws = m["windows"][w]
                    row.append(f"{_fmt(ws['mean_rpm'])} / {_fmt(ws['max_abs_rpm'])}")
                rr = m["R_r"]
                row.append(_fmt(rr.get("error_final_pct")) if rr["estimated"] else "not est.")
                row.append(_fmt(m["us_per_sample"]))
                row.append("ok" if m["error"] is None else "FAILED: " + m["error"])
                lines.append("| " + " | ".join(row) + " |")
        else:
            lines.append(
                f"**No ground truth** (`{T.MOTOR_JOINT_STATE}` missing): speed error "
                "not scored; mean estimated speed per window shown."
            )
            lines.append("")
            head = (
                ["observer", "mean estimate (rpm)"]
                + [f"{w} (rpm)" for w in wnames]
                + ["µs/sample", "status"]
            )
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "---|" * len(head))
            for m in obs.values():
                row = [m["label"], _fmt(m["speed"]["mean_estimate_rpm"], ".1f")]
                row += [_fmt(m["windows"][w]["mean_estimate_rpm"], ".1f") for w in wnames]
                row += [
                    _fmt(m["us_per_sample"]),
                    "ok" if m["error"] is None else "FAILED: " + m["error"],
                ]
                lines.append("| " + " | ".join(row) + " |")
        lines += ["", f"![{bag['name']}]({bag['plot']})", ""]
    lines.append(
        "RMSE/mean/max in rpm over the whole bag and per window (mean / max abs); "
        "µs/sample = wall time of the offline loop per sample (correct + predict + "
        "storing the outputs)."
    )
    return "\n".join(lines) + "\n"


def plot_bag(inp: BagInputs, runs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    step = max(1, inp.n // 20000)
    t = inp.t[::step]
    fig, ax = plt.subplots(4, 1, figsize=(11, 11), sharex=True)
    if inp.w_m is not None:
        ax[0].plot(t, inp.w_m[::step] * RPM, "k", lw=2.0, label="true")
    for name, r in runs.items():
        ax[0].plot(t, r["w_m"][::step] * RPM, lw=1.0, label=LABELS.get(name, name))
        if inp.w_m is not None:
            ax[1].plot(
                t, (r["w_m"][::step] - inp.w_m[::step]) * RPM, lw=0.8, label=LABELS.get(name, name)
            )
        ax[2].plot(t, r["psi_abs"][::step], lw=0.8, label=LABELS.get(name, name))
        ax[3].plot(t, r["R_r"][::step], lw=0.8, label=LABELS.get(name, name))
    if inp.psi_abs is not None:
        ax[2].plot(t, inp.psi_abs[::step], "k", lw=1.5, label="true")
    if inp.R_r_true is not None:
        ax[3].plot(t, inp.R_r_true[::step], "k--", lw=1.2, label="plant")
    ax[0].set_ylabel("speed, rpm")
    if inp.w_m is not None:
        ax[1].set_ylabel("w_m_hat - w_m, rpm")
        finite = [np.abs((r["w_m"] - inp.w_m) * RPM) for r in runs.values()]
        finite = np.concatenate([f[np.isfinite(f)] for f in finite]) if finite else np.array([])
        if finite.size:  # zoom on the steady errors, not the divergences
            lim = max(float(np.percentile(finite, 99)) * 1.5, 1.0)
            ax[1].set_ylim(-lim, lim)
    else:
        ax[1].text(
            0.5,
            0.5,
            "no ground truth (/motor/joint_state missing)",
            ha="center",
            va="center",
            transform=ax[1].transAxes,
        )
    for a, t0, t1 in inp.windows:
        for x in ax:
            x.axvspan(t0, t1, color="0.9", zorder=0)
    ax[2].set_ylabel("|psi_r|, Wb")
    ax[3].set_ylabel("R_r_hat, ohm")
    ax[3].set_xlabel("t, s (from the first current sample)")
    for x in ax:
        x.grid(True, alpha=0.3)
        if x.get_legend_handles_labels()[1]:
            x.legend(loc="best", fontsize=7)
    ax[0].set_title(inp.name)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _json_clean(x):
    """NaN/inf -> None (JSON has no NaN), numpy scalars -> Python."""
    if isinstance(x, dict):
        return {k: _json_clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_clean(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "bag"


def compare(
    bags,
    out,
    observers=OBSERVERS,
    params_files=(),
    windows=None,
    progress: bool | None = None,
    log=None,
) -> dict:
    """Run ``observers`` over each bag; write metrics.json, metrics.md and the PNGs into ``out``.

    Returns the results dict (what metrics.json holds). ``progress``: True/False forces
    the progress bar on/off; None shows it on a terminal for bags longer than
    ``PROGRESS_AFTER_S``.
    """
    from .progress import Progress

    bad = [o for o in observers if o not in OBSERVERS]
    if bad:
        raise ValueError(f"--observers {','.join(bad)}: unknown; choose from {','.join(OBSERVERS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {
        "observers": list(observers),
        "params_files": [str(p) for p in params_files],
        "bags": [],
    }
    used = set()
    for bag in bags:
        if log:
            log(f"reading {bag}")
        inp = load_inputs(bag, params_files, windows)
        stem = _safe(inp.name)
        while stem in used:
            stem += "_"
        used.add(stem)
        long_bag = inp.duration > PROGRESS_AFTER_S
        runs, per_obs = {}, {}
        for name in observers:
            pb = None
            if progress or (progress is None and long_bag):
                pb = Progress(f"{inp.name}: {name:<10}", True if progress else None)
            runs[name] = run_observer(name, inp, pb)
            per_obs[name] = score(inp, name, runs[name])
            if log:
                m = per_obs[name]
                s = m["speed"]
                what = (
                    f"RMSE {_fmt(s['rmse_rpm'])} rpm, max {_fmt(s['max_abs_rpm'])} rpm"
                    if m["ground_truth"]
                    else "no ground truth"
                )
                log(
                    f"  {name:<10} {m['samples']} samples, {m['us_per_sample']:.2f} µs/sample, {what}"
                    + ("" if m["error"] is None else f"  [{m['error']}]")
                )
        png = f"{stem}.png"
        plot_bag(inp, runs, out / png)
        results["bags"].append(
            {
                "name": inp.name,
                "path": str(inp.path),
                "samples": inp.n,
                "duration_s": inp.duration,
                "T_s": inp.params.drive.T_s,
                "voltage_topic": inp.voltage_topic,
                "ground_truth": inp.w_m is not None,
                "true_flux": inp.psi_abs is not None,
                "windows": [list(w) for w in inp.windows],
                "windows_source": inp.windows_source,
                "notes": inp.notes,
                "plot": png,
                "observers": per_obs,
            }
        )
    (out / "metrics.json").write_text(
        json.dumps(_json_clean(results), indent=2, allow_nan=False) + "\n", encoding="utf-8"
    )
    (out / "metrics.md").write_text(markdown(results), encoding="utf-8")
    return results


def cmd_compare(args) -> int:
    from .core.errors import ParameterError

    try:
        wins = parse_windows(args.windows)
        obs = [o.strip() for o in args.observers.split(",") if o.strip()]
        res = compare(
            args.bags,
            args.out,
            obs,
            args.params,
            wins,
            True if args.progress else None,
            log=lambda s: print(s, file=sys.stderr, flush=True),
        )
    except (CompareError, ParameterError, ValueError) as exc:
        print(f"imdrive compare: {exc}", file=sys.stderr)
        return 2
    print(markdown(res))
    print(
        f"written: {Path(args.out) / 'metrics.json'}, {Path(args.out) / 'metrics.md'} and "
        f"{len(res['bags'])} PNG plot(s)"
    )
    return 0


def add_compare_parser(subparsers) -> None:
    """Register ``imdrive compare`` on the CLI's subparsers."""
    c = subparsers.add_parser(
        "compare",
        help="run the observers (ASMO and baselines) offline over bags and score them",
        description="Feed each bag's recorded currents and voltages to the observers of the "
        "core (no ROS), score the speed estimates against /motor/joint_state and write "
        "metrics.json, metrics.md and one PNG per bag into --out.",
    )
    c.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 folder(s)")
    c.add_argument(
        "--observers",
        default=",".join(OBSERVERS),
        help=f"comma-separated subset of {','.join(OBSERVERS)} (default: all)",
    )
    c.add_argument(
        "--params",
        action="append",
        default=[],
        metavar="FILE",
        help="params file overlaid on each bag's imdrive.params (repeatable)",
    )
    c.add_argument(
        "--windows",
        metavar="LABEL:T0:T1,...",
        help="steady windows (s from the first sample) instead of the scenario's",
    )
    c.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    c.add_argument(
        "--progress",
        action="store_true",
        help="show progress bars even when not a terminal or for short bags",
    )
    c.set_defaults(func=cmd_compare)

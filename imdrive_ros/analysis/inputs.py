"""Bag -> arrays: what one bag gives the observers (``imdrive compare`` and ``imdrive replay``).

Per sample k the observers get the measured phase currents of ``/motor/phase_currents``
stamped t_k and the voltage stamped t_k from the topic named by
``estimator.voltage_source`` (``command`` -> ``/controller/voltage_command``, ``applied``
-> ``/inverter/phase_voltages``; the other one if that topic is missing). Samples are
matched by header stamp; a voltage missing at a stamp is held from the last earlier one
(counted in a note).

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
Voltage messages get the same sort/duplicate rules.

A topic that starts after the first current sample is never filled in before its first
stamp: current samples before the first voltage are not used (the observers start at
the first current sample that has a voltage; a note counts the samples left out), and
samples before the first ``/motor/joint_state`` (``/motor/rotor_flux``) have no truth
(NaN: not scored; a note counts them). After its first stamp a truth topic is held from
its last earlier stamp, like the voltage, with the voltage's stamp rules (sorted and
counted, exact duplicates dropped, conflicting ones refused; current stamps without a
truth message of that stamp counted in a note). The decimation rule: ``/motor/rotor_flux``
is a telemetry topic (``topics.TELEMETRY``, docs/design.md §7.2); recorded every N-th
sample (``telemetry.every`` = N, seen as a median stamp step of exactly N·T_s) it is
taken at its own stamps only, NaN (not scored) between them, never held. ``/motor/joint_state`` (mechanical speed) is
the ground truth; a bag without it is still run, and its metrics say that the speed
error was not scored.

Times ``t`` are in s from the bag's first current sample (also when the first samples
are not used), so that a scenario's windows stay where they were recorded.

Plausibility before scoring (:func:`plausibility`, issue 14), on every message of the
topics used, before anything runs:

* currents, the voltage used and the truth (``/motor/joint_state`` velocity,
  ``/motor/rotor_flux``) finite;
* the current magnitude max(|i_a|, |i_b|, |i_c|, |i_s|) (|i_s| the amplitude-invariant
  space vector, the inverter's trip measure) at most ``inverter.trip_ratio ×
  controller.I_max`` when ``controller.I_max`` is given (the bag's ``imdrive.params`` or a
  ``--params`` file: the inverter trips above it and the run ends), otherwise at most
  ``inverter.V_dc / motor.R_s`` (more than the inverter can drive through the stator);
* phase voltages |v_x| at most ``inverter.V_dc`` (phase-to-neutral of a two-level
  inverter stays within 2/3 V_dc; the DSFOC command within V_dc/√3 plus dead-time
  compensation);
* the true speed |w_m| at most π/(n_p·T_s) (an electrical frequency above the Nyquist
  frequency of the sampling) and the true |psi_r| at most L_m times the current bound
  (by (2), d|psi_r|/dt ≤ η·(L_m·|i_s| − |psi_r|): the rotor flux never exceeds L_m·|i_s|);
* the stamps regular (:func:`clean_stamps`, refused when not).

A bag that breaks a value rule is refused naming the topic, the count, the first stamp,
the value and the bound; with ``accept_partial=True`` (``--accept-partial``) it is read and
scored instead, the broken rules (and the reader's damage, ``BagData.problems``) listed in
``BagInputs.problems``: every output shows them and no status is "ok". What was checked,
with the largest value found, is stated in ``BagInputs.checks``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import topics as T
from ..bag import BagData, BagError, TopicData, read_bag
from ..core.errors import ImdriveError, ParameterError
from ..core.params import SPECS, Params, load_node_params, parse_params_text, read_params_file
from ..core.scenario import Scenario, parse_scenario
from .windows import choose_windows

_TWO_THIRDS = 2.0 / 3.0
_INV_SQRT3 = 1.0 / 3.0**0.5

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


class CompareError(ImdriveError, RuntimeError):
    """A bag cannot be compared: the message names the bag and the reason."""


def clarke(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Vectorised :func:`imdrive_ros.core.transforms.abc_to_ab` (the same operations, so
    the same bits as the scalar transform the nodes and the simulator use). Non-finite
    values give non-finite results quietly (flagged by :func:`plausibility`)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return (_TWO_THIRDS * a - (b + c) / 3.0) + 1j * ((b - c) * _INV_SQRT3)


@dataclass
class BagInputs:
    """What one bag gives the comparison: inputs, truth (or None), windows, notes."""

    path: Path
    name: str
    params: Params
    t_ns: np.ndarray  # stamps of the current samples used
    t: np.ndarray  # s from the bag's first current sample
    i_ab: np.ndarray
    v_ab: np.ndarray
    voltage_topic: str
    w_m: np.ndarray | None  # ground truth (mechanical rad/s; NaN = no truth yet) or None
    psi_abs: np.ndarray | None  # true |psi_r| (NaN = no truth yet) or None
    windows: list[tuple[str, float, float]]
    windows_source: str
    R_r_true: np.ndarray | None  # plant R_r per sample (from the scenario) or None
    notes: list[str] = field(default_factory=list)
    # damage accepted with accept_partial (the reader's, broken plausibility rules): the
    # result is flagged; empty for a sound bag
    problems: list[str] = field(default_factory=list)
    checks: list[str] = field(default_factory=list)  # what was verified (plausibility, stamps)

    @property
    def n(self) -> int:
        return int(self.t_ns.size)

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if self.n else 0.0

    @property
    def scored(self) -> np.ndarray | None:
        """Samples with a true speed (where the speed error is defined), or None."""
        return None if self.w_m is None else np.isfinite(self.w_m)


def bag_params(
    params_text: str | None,
    params_files: Sequence[str | os.PathLike[str]],
    notes: list[str],
    given_out: set[str] | None = None,
) -> Params:
    """The bag's ``imdrive.params`` over the defaults, then ``params_files`` (see above).
    ``given_out``: a set that receives the names given (not defaults)."""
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
    if given_out is not None:
        given_out |= given
    # the estimator's parameters as the network gives them (a /controller section of a
    # --params file is the controller's alone): what the estimator node of a replay gets
    return load_node_params(("estimator",), *params_files, base=flat)["estimator"]


@dataclass
class Plausibility:
    """What :func:`plausibility` checked (a line per topic: the rule, its source and the
    largest value found) and the rules broken (a line each: topic, count, first stamp,
    value, bound)."""

    checks: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)


def current_bound(params: Params, I_max_given: bool) -> tuple[float, str]:
    """The largest plausible current magnitude, A, and where it comes from (module docstring)."""
    inv = params.inverter
    if I_max_given:
        i_max = params.controller.I_max
        return inv.trip_ratio * i_max, (
            f"inverter.trip_ratio × controller.I_max = {inv.trip_ratio:g} × {i_max:g} A: "
            "the inverter trips above it"
        )
    return inv.V_dc / params.motor.R_s, (
        f"inverter.V_dc / motor.R_s = {inv.V_dc:g} V / {params.motor.R_s:g} Ω: more than "
        "the inverter can drive through the stator"
    )


def _rule(
    res: Plausibility,
    topic: str,
    td: TopicData,
    cols: Iterable[str],
    mag: np.ndarray,
    label: str,
    bound: float,
    source: str,
    unit: str,
) -> None:
    """One topic: ``cols`` finite and ``mag`` (per message) at most ``bound``."""
    vals = np.column_stack([td.fields[c] for c in cols])
    fin = np.isfinite(vals).all(axis=1)

    def first(mask: np.ndarray) -> int:
        idx = np.flatnonzero(mask)
        return int(idx[np.argmin(td.t_ns[idx])])

    if not fin.all():
        j = first(~fin)
        what = ", ".join(
            f"{c} = {float(vals[j, i])!r}"
            for i, c in enumerate(cols)
            if not np.isfinite(vals[j, i])
        )
        res.failures.append(
            f"{topic}: {np.count_nonzero(~fin)} message(s) with a non-finite {label}, first "
            f"at stamp {int(td.t_ns[j])} ns ({what})"
        )
    over = fin & (mag > bound)
    if over.any():
        j = first(over)
        res.failures.append(
            f"{topic}: {np.count_nonzero(over)} message(s) with {label} above "
            f"{bound:.6g} {unit} ({source}), first at stamp {int(td.t_ns[j])} ns "
            f"({mag[j]:.6g} {unit}; largest {mag[fin].max():.6g} {unit})"
        )
    largest = f"{mag[fin].max():.6g} {unit}" if fin.any() else "none finite"
    res.checks.append(
        f"{topic}: {label} finite and at most {bound:.6g} {unit} ({source}): "
        f"{td.count} message(s), largest {largest}"
    )


def plausibility(
    params: Params, topics: dict[str, TopicData], voltage_topic: str, I_max_given: bool
) -> Plausibility:
    """The value rules of the module docstring over every message of the currents, the
    voltage topic used and the truth topics present (``topics``: ``BagData.topics``)."""
    res = Plausibility()
    i_lim, i_src = current_bound(params, I_max_given)
    cur = topics[T.PHASE_CURRENTS]
    ia, ib, ic = (cur.fields[k] for k in ("x", "y", "z"))
    with np.errstate(invalid="ignore", over="ignore"):
        mag = np.maximum.reduce([np.abs(ia), np.abs(ib), np.abs(ic), np.abs(clarke(ia, ib, ic))])
        _rule(res, T.PHASE_CURRENTS, cur, "xyz", mag, "current magnitude", i_lim, i_src, "A")
        vd = topics[voltage_topic]
        vmag = np.max(np.abs(np.column_stack([vd.fields[k] for k in "xyz"])), axis=1)
        V_dc = params.inverter.V_dc
        src = f"inverter.V_dc = {V_dc:g} V: a two-level inverter's phase voltages stay within it"
        _rule(res, voltage_topic, vd, "xyz", vmag, "phase voltage", V_dc, src, "V")
        js = topics.get(T.MOTOR_JOINT_STATE)
        if js is not None and js.count and "velocity" in js.fields:
            w_lim = math.pi / (params.motor.n_p * params.drive.T_s)
            src = (
                f"π/(motor.n_p·drive.T_s) = π/({params.motor.n_p}·{params.drive.T_s:g} s): "
                "an electrical frequency above the Nyquist frequency of the sampling"
            )
            w = np.abs(js.fields["velocity"])
            _rule(res, T.MOTOR_JOINT_STATE, js, ("velocity",), w, "true speed", w_lim, src, "rad/s")
        fl = topics.get(T.MOTOR_ROTOR_FLUX)
        if fl is not None and fl.count:
            psi_lim = params.motor.L_m * i_lim
            src = (
                f"motor.L_m × the current bound = {params.motor.L_m:g} H × {i_lim:.6g} A: "
                "by (2) |psi_r| never exceeds L_m·|i_s|"
            )
            psi = np.hypot(fl.fields["x"], fl.fields["y"])
            _rule(res, T.MOTOR_ROTOR_FLUX, fl, "xyz", psi, "true |psi_r|", psi_lim, src, "Wb")
    return res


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


@dataclass
class Held:
    """Fields of a topic at given stamps: held from its last stamp <= each stamp."""

    cols: list[np.ndarray]  # NaN before the topic's first stamp
    before: int  # stamps before the topic's first stamp (no value)
    exact: int  # stamps that have a message of exactly that stamp


def at_stamps(td: TopicData, names: Sequence[str], t_ns: np.ndarray) -> Held:
    """Fields ``names`` of topic ``td`` at the sorted stamps ``t_ns``: held from the last
    earlier (or equal) stamp of the topic, NaN before its first stamp (never zero)."""
    order = np.argsort(td.t_ns, kind="stable")
    st = td.t_ns[order]
    idx = np.searchsorted(st, t_ns, side="right") - 1
    ok = idx >= 0
    exact = int(np.count_nonzero(ok & (st[np.maximum(idx, 0)] == t_ns)))
    cols = []
    for n in names:
        out = np.full(t_ns.size, np.nan)
        out[ok] = td.fields[n][order][idx[ok]]
        cols.append(out)
    return Held(cols, int(t_ns.size - np.count_nonzero(ok)), exact)


def _cleaned(
    td: TopicData, what: str, notes: list[str], cols: Sequence[str] = ("x", "y", "z")
) -> TopicData:
    """``td`` in stamp order, exact duplicates dropped (the rules of :func:`clean_stamps`
    on the fields ``cols``)."""
    order = clean_stamps(td.t_ns, np.column_stack([td.fields[k] for k in cols]), what, None, notes)
    return dataclasses.replace(
        td,
        t_ns=td.t_ns[order],
        log_ns=td.log_ns[order],
        fields={k: v[order] for k, v in td.fields.items()},
    )


def decimation(td: TopicData, T_s_ns: int) -> int:
    """N > 1 if the stamps of ``td`` (a topic of ``topics.TELEMETRY``) are every N-th sample
    of ``T_s_ns`` (median step exactly N·T_s: a run with ``telemetry.every`` = N), else 1."""
    if td.count < 2:
        return 1
    step = int(np.median(np.diff(np.sort(td.t_ns))))
    n = round(step / T_s_ns)
    return n if n > 1 and step == n * T_s_ns else 1


def _truth_at(
    topic: str,
    td: TopicData,
    cols: Sequence[str],
    t_ns: np.ndarray,
    t: np.ndarray,
    notes: list[str],
    T_s_ns: int = 0,
) -> list[np.ndarray]:
    """Truth topic ``topic`` at the current stamps ``t_ns``: the stamp rules of the voltage
    (sorted, exact duplicates dropped, conflicting ones refused: raises CompareError),
    held from its last earlier stamp, NaN before its first (not scored); each departure
    is counted in a note. A decimated telemetry topic (:func:`decimation`, with
    ``T_s_ns``) is taken at its own stamps only: NaN (not scored) between them, never
    held. Returns the columns ``cols``."""
    td = _cleaned(td, topic, notes, cols)
    every = decimation(td, T_s_ns) if T_s_ns and topic in T.TELEMETRY else 1
    h = at_stamps(td, cols, t_ns)
    if every > 1:
        off = ~np.isin(t_ns, td.t_ns)
        for c in h.cols:
            c[off] = np.nan
        notes.append(
            f"{topic}: every {every}th sample (telemetry.every = {every}): scored at its "
            f"{h.exact} stamps only"
        )
        return h.cols
    if h.before:
        notes.append(
            f"{topic} starts at t = {t[h.before]:.6g} s: the {h.before} sample(s) "
            "before it have no truth (not scored)"
            if h.before < t.size
            else f"{topic}: no message at or after the current samples (not scored)"
        )
    held = t_ns.size - h.before - h.exact
    if held:
        notes.append(
            f"{topic}: {held} of {t_ns.size - h.before} current stamps without a message of "
            "the same stamp (held the last earlier one)"
        )
    return h.cols


INPUT_TOPICS = (
    T.PHASE_CURRENTS,
    T.VOLTAGE_COMMAND,
    T.PHASE_VOLTAGES,
    T.MOTOR_JOINT_STATE,
    T.MOTOR_ROTOR_FLUX,
    T.SPEED_REFERENCE,
    T.LOAD_TORQUE,
)


def load_inputs(
    path: str | os.PathLike[str],
    params_files: Sequence[str | os.PathLike[str]] = (),
    windows: Sequence[tuple[str, float, float]] | None = None,
    *,
    accept_partial: bool = False,
) -> BagInputs:
    """Read one bag into :class:`BagInputs` (see the module docstring for the rules)."""
    return read_inputs(path, params_files, windows, accept_partial=accept_partial)[0]


def read_inputs(
    path: str | os.PathLike[str],
    params_files: Sequence[str | os.PathLike[str]] = (),
    windows: Sequence[tuple[str, float, float]] | None = None,
    *,
    accept_partial: bool = False,
    raw: Iterable[str] = (),
) -> tuple[BagInputs, BagData]:
    """:func:`load_inputs` and the :class:`~imdrive_ros.bag.BagData` it was made from
    (``raw``: topics whose CDR payloads it keeps, for ``imdrive replay``)."""
    path = Path(path)
    try:
        data = read_bag(path, topics=INPUT_TOPICS, accept_partial=accept_partial, raw=raw)
    except BagError as exc:
        raise CompareError(str(exc)) from None
    notes: list[str] = []
    problems = list(data.problems)
    given: set[str] = set()
    try:
        params = bag_params(data.params_text, params_files, notes, given)
    except ParameterError as exc:
        raise CompareError(f"{path}: parameters: {exc}") from None
    cur = data.topics.get(T.PHASE_CURRENTS)
    if cur is None or cur.count == 0:
        raise CompareError(f"{path}: no {T.PHASE_CURRENTS} messages: nothing to replay")
    vtopic, first = _voltage_topic(path, params, data.topics)
    pl = plausibility(params, data.topics, vtopic, "controller.I_max" in given)
    if pl.failures and not accept_partial:
        more = f" (and {len(pl.failures) - 1} more rule(s) broken)" if len(pl.failures) > 1 else ""
        raise CompareError(
            f"{path}: implausible input, not a measurement of this drive: {pl.failures[0]}"
            f"{more}; refused (--accept-partial scores it, flagged)"
        )
    problems += [f"implausible: {f}" for f in pl.failures]
    t_ns, i_ab = _currents(path, cur, params.drive.T_s_ns, notes)
    checks = pl.checks + [
        f"{T.PHASE_CURRENTS}: stamps in order or sorted, duplicates only exact, median step "
        "within 1 % of drive.T_s, every step within 0.5-1.5 drive.T_s (clean_stamps)"
    ]
    t_ns0 = int(t_ns[0])
    if vtopic != first:
        notes.append(
            f"estimator.voltage_source = {params.estimator.voltage_source} but the bag "
            f"has no {first}: used {vtopic}"
        )
    use, v_ab = _voltages(path, data.topics[vtopic], vtopic, t_ns, notes)
    t_ns, i_ab = t_ns[use], i_ab[use]
    t = (t_ns - t_ns0) * 1e-9
    w_m, psi_abs = _truths(path, data.topics, t_ns, t, params.drive.T_s_ns, notes)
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
    R_r_true = None if scenario is None else _plant_R_r(scenario, params, t)
    signals = []  # speed reference / load torque, for detected windows
    for tp, fname in ((T.SPEED_REFERENCE, "velocity"), (T.LOAD_TORQUE, "torque_z")):
        td = data.topics.get(tp)
        if td is not None and td.count:
            signals.append(at_stamps(td, (fname,), t_ns).cols[0])
    wins, src = choose_windows(t, windows, scenario, signals, w_m, params.motor.w_m_rated)
    name = path.name or str(path)
    inp = BagInputs(
        path, name, params, t_ns, t, i_ab, v_ab, vtopic, w_m, psi_abs, wins, src, R_r_true,
        notes, problems, checks,
    )  # fmt: skip
    return inp, data


def _voltage_topic(path: Path, params: Params, topics: dict[str, TopicData]) -> tuple[str, str]:
    """(the voltage topic used, the one ``estimator.voltage_source`` asks for): that one,
    else the other one when only it has messages."""
    first = T.VOLTAGE_COMMAND if params.estimator.voltage_source == "command" else T.PHASE_VOLTAGES
    other = T.PHASE_VOLTAGES if first == T.VOLTAGE_COMMAND else T.VOLTAGE_COMMAND
    vtopic = next((tp for tp in (first, other) if tp in topics and topics[tp].count), None)
    if vtopic is None:
        raise CompareError(
            f"{path}: neither {T.VOLTAGE_COMMAND} nor {T.PHASE_VOLTAGES} has "
            "messages: the observers need the voltage"
        )
    return vtopic, first


def _currents(
    path: Path, cur: TopicData, T_s_ns: int, notes: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, i_ab) of the current samples, by the stamp rules of :func:`clean_stamps`."""
    cvals = np.column_stack([cur.fields[k] for k in ("x", "y", "z")])
    try:
        order = clean_stamps(cur.t_ns, cvals, T.PHASE_CURRENTS, T_s_ns, notes)
    except CompareError as exc:
        raise CompareError(f"{path}: {exc}") from None
    return cur.t_ns[order], clarke(*(cur.fields[k][order] for k in ("x", "y", "z")))


def _voltages(
    path: Path, td: TopicData, vtopic: str, t_ns: np.ndarray, notes: list[str]
) -> tuple[slice, np.ndarray]:
    """(the current samples that have a voltage, v_ab at them): the voltage held from its
    last earlier stamp; the samples before its first message are not used."""
    try:
        vd = _cleaned(td, vtopic, notes)
    except CompareError as exc:
        raise CompareError(f"{path}: {exc}") from None
    volt = at_stamps(vd, ("x", "y", "z"), t_ns)
    if volt.before >= t_ns.size:
        raise CompareError(
            f"{path}: {vtopic} starts at stamp {int(vd.t_ns[0])} ns, after the last current "
            f"sample ({int(t_ns[-1])} ns): no sample has a voltage"
        )
    use = slice(volt.before, None)  # the current samples that have a voltage
    if volt.before:
        notes.append(
            f"{vtopic} starts {volt.before} sample(s) after {T.PHASE_CURRENTS} (at t = "
            f"{(int(t_ns[volt.before]) - int(t_ns[0])) * 1e-9:.6g} s): the current samples "
            "before it are not used (the observers start there)"
        )
    n = t_ns[use].size
    if volt.exact < n:
        notes.append(
            f"{vtopic}: {n - volt.exact} of {n} current stamps without a "
            "voltage of the same stamp (held the last earlier one)"
        )
    return use, clarke(*(c[use] for c in volt.cols))


def _truths(
    path: Path,
    topics: dict[str, TopicData],
    t_ns: np.ndarray,
    t: np.ndarray,
    T_s_ns: int,
    notes: list[str],
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(true w_m, true |psi_r|) at the current stamps, each None without its topic."""
    w_m = psi_abs = None
    js = topics.get(T.MOTOR_JOINT_STATE)
    fl = topics.get(T.MOTOR_ROTOR_FLUX)
    try:
        if js is not None and js.count and "velocity" in js.fields:
            (w_m,) = _truth_at(T.MOTOR_JOINT_STATE, js, ("velocity",), t_ns, t, notes)
        else:
            notes.append(f"no {T.MOTOR_JOINT_STATE}: no ground truth, speed error not scored")
        if fl is not None and fl.count:
            psi_abs = np.hypot(
                *_truth_at(T.MOTOR_ROTOR_FLUX, fl, ("x", "y"), t_ns, t, notes, T_s_ns)
            )
    except CompareError as exc:
        raise CompareError(f"{path}: {exc}") from None
    return w_m, psi_abs


def _plant_R_r(scenario: Scenario, params: Params, t: np.ndarray) -> np.ndarray:
    """The plant's R_r at each sample, from the scenario's plant scale (the bag's motor.*
    is the nominal model)."""
    k = np.rint(t / params.drive.T_s).astype(np.int64)
    scale = scenario.plant_scale_samples("R_r", params.drive.T_s)
    if scale is None:
        return np.full(t.size, params.motor.R_r)
    return params.motor.R_r * scale[np.clip(k, 0, scale.size - 1)]

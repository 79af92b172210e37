"""Test scenarios: speed reference, load torque, plant deviations, sensor errors, windows.

A scenario file ``config/scenarios/<ID>.yaml`` holds one mapping ``scenario:`` with

- ``name``, ``description``: the id and what the run tests; the name must match
  ``[A-Za-z0-9_.-]{1,64}`` (it names the output files; default: the file stem, other
  characters replaced by ``_``).
- ``t_end`` (s): run length from the start of magnetisation, t = 0; at most
  :data:`MAX_SAMPLES` samples (``t_end / T_s + 1``), and every time of the file at most
  :data:`MAX_TIME_S` (docs/design.md §7.5).
- ``units``: ``{speed: rpm | rad/s | pu, torque: N*m | pu}`` (default rpm and N*m); ``pu``
  is per unit of ``motor.n_rated`` (rpm) and ``motor.T_rated`` (N*m).
- ``speed_reference``, ``load_torque``: breakpoints ``[t, value]``, the first at t = 0,
  times non-decreasing, linear in between, held after the last. Two breakpoints with the
  same time make a step; the later value applies from that time on (right-continuous).
  T_L > 0 opposes positive rotation; the value stamped t_k holds over [t_k, t_{k+1}).
- ``plant_events``: ``{t, param, scale, ramp}``: from t on the plant's ``param`` (R_s, R_r,
  L_s, L_r, L_m, J, B) moves linearly over ``ramp`` s (0 = a step) from its present scale to
  ``nominal * scale``. The controller and estimators keep the nominal model.
- ``sensor``: ``{noise_std (A), offset [a, b, c] (A), quantum (A, 0 = none), seed}`` per phase.
- ``windows``: named steady windows ``{name, t0, t1}`` (s) for the metrics.
- ``load_steps``: load-step times (s) for dip/recovery metrics; default: the steps of
  ``load_torque`` that increase |T_L|.
- ``plant``: the plant's truth beyond the nameplate model (docs/design.md §1.1-1.2; each
  off when absent; ``imdrive.params`` stays the model the controller and observers use):
  ``saturation: {S, psi, drop}``: L_s(psi_s) = L_su/(1 + (beta·|psi_s|)^S), beta such that
  L_s(psi) = (1 - drop)·L_su; ``thermal: {R_th_s, R_th_r (K/W), tau_s, tau_r (s),
  tau_scale, theta_s0, theta_r0 (K, initial rises), alpha_s, alpha_r (1/K; default copper
  and aluminium)}``.
- ``params``: params overlays (files, relative to the scenario's folder or config/) the
  scenario runs with, under the user's own ``--params`` (:func:`load_run`).

Samples are k = 0..N-1 at t_k = k*round(T_s*1e9) ns, t_end included; every comparison of a
sample time with a breakpoint is done in integer nanoseconds, so breakpoints are exact.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from .config import PathLike, read_text, safe_yaml, scenario_path, yaml_error
from .config import default_config_dir as default_config_dir  # re-exported for callers
from .config import list_scenarios as list_scenarios  # re-exported for callers
from .errors import ParameterError
from .rules import check_name, number

if TYPE_CHECKING:
    from .params import MotorParams, Params

PLANT_PARAMS = ("R_s", "R_r", "L_s", "L_r", "L_m", "J", "B")
SPEED_UNITS = ("rpm", "rad/s", "pu")
TORQUE_UNITS = ("N*m", "pu")
_KEYS = (
    "name",
    "description",
    "t_end",
    "units",
    "speed_reference",
    "load_torque",
    "plant_events",
    "sensor",
    "windows",
    "load_steps",
    "plant",
    "params",
)
ALPHA_CU = 0.00393  # 1/K, copper at 20 °C (IEC 60028: 1/254.5 K)
ALPHA_AL = 0.00403  # 1/K, aluminium at 20 °C (cast rotor cage)
_RPM = 2.0 * math.pi / 60.0
# Caps, checked before anything is allocated (README "Limits", docs/design.md §7):
MAX_SAMPLES = 2_000_000  # samples of one run (t_end / T_s + 1): ~0.6 GB of recorded signals
MAX_TIME_S = 1.0e6  # any time or duration of a scenario (s); its ns stamps stay in int64


@dataclass(frozen=True)
class PlantEvent:
    """From ``t`` the plant's ``param`` moves to nominal*``scale`` linearly over ``ramp`` s."""

    t: float
    param: str
    scale: float
    ramp: float = 0.0


@dataclass(frozen=True)
class SensorSpec:
    """Phase-current sensor errors (A): Gaussian noise, per-phase offset, quantisation step."""

    noise_std: float
    offset: tuple[float, float, float]
    quantum: float
    seed: int


@dataclass(frozen=True)
class Window:
    """A named steady window [t0, t1] (s) over which the metrics average."""

    name: str
    t0: float
    t1: float


@dataclass(frozen=True)
class Saturation:
    """Main-flux saturation, eq. (S3): L_s(psi_s) = L_su/(1 + (beta·|psi_s|)^S)."""

    S: int
    beta: float  # 1/Wb


@dataclass(frozen=True)
class Thermal:
    """First-order stator and rotor temperature rises over the nameplate's temperature,
    eq. (T1)-(T3); the plant's time constants are tau·tau_scale."""

    R_th_s: float  # K/W
    R_th_r: float
    tau_s: float  # s
    tau_r: float
    tau_scale: float = 1.0
    theta_s0: float = 0.0  # K
    theta_r0: float = 0.0
    alpha_s: float = ALPHA_CU  # 1/K
    alpha_r: float = ALPHA_AL


@dataclass(frozen=True)
class PlantSpec:
    """The scenario's ``plant`` options (None: off)."""

    saturation: Saturation | None = None
    thermal: Thermal | None = None
    pwm: str | None = None  # carrier PWM: "single" or "double" update (None: averaged)


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _dt_ns(T_s: float) -> int:
    T_s = number("drive.T_s", T_s, rule="a finite number > 0", lo=0.0, lo_open=True)
    dt = int(round(T_s * 1e9))
    if dt <= 0:
        raise ParameterError(f"drive.T_s = {T_s!r}: must be at least 1 ns")
    return dt


def _eval_pwl(bp_ns: np.ndarray, bp_v: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    """Piecewise-linear, right-continuous at steps, held after the last breakpoint."""
    i = np.searchsorted(bp_ns, t_ns, side="right") - 1  # last breakpoint at or before t
    i = np.clip(i, 0, len(bp_ns) - 1)
    j = np.minimum(i + 1, len(bp_ns) - 1)
    span = (bp_ns[j] - bp_ns[i]).astype(np.float64)
    frac = np.zeros(len(t_ns))
    ok = span > 0  # j > i and t < bp[j] (bp[i] is the last <= t), so bp[j] > bp[i]
    frac[ok] = (t_ns[ok] - bp_ns[i[ok]]).astype(np.float64) / span[ok]
    return bp_v[i] + (bp_v[j] - bp_v[i]) * frac


@dataclass(frozen=True)
class Scenario:
    """A validated scenario in SI units (rad/s mechanical, N*m, s). See the module docstring."""

    name: str
    description: str
    t_end: float
    speed_ref: tuple[tuple[float, float], ...]
    load_torque: tuple[tuple[float, float], ...]
    plant_events: tuple[PlantEvent, ...]
    sensor: SensorSpec
    windows: tuple[Window, ...]
    load_steps: tuple[float, ...]
    text: str
    source: str
    plant: PlantSpec = PlantSpec()
    params: tuple[Path, ...] = ()  # params overlays (resolved paths)

    def n_samples(self, T_s: float) -> int:
        """Number of samples k = 0..N-1 (t_end included); more than :data:`MAX_SAMPLES`
        is refused (ParameterError) before any array of the run is allocated."""
        _dt_ns(T_s)
        n = int(round(self.t_end / T_s)) + 1
        if n > MAX_SAMPLES:
            raise ParameterError(
                f"scenario.t_end = {self.t_end!r}: {n} samples at drive.T_s = {T_s!r}, over "
                f"the cap of {MAX_SAMPLES} samples per run (t_end / T_s + 1)"
            )
        return n

    def sample_times_ns(self, T_s: float) -> np.ndarray:
        """Sample stamps t_k = k*round(T_s*1e9) ns (int64)."""
        return np.arange(self.n_samples(T_s), dtype=np.int64) * np.int64(_dt_ns(T_s))

    def _samples(self, bps: tuple[tuple[float, float], ...], T_s: float) -> np.ndarray:
        bp_ns = np.array([_ns(t) for t, _ in bps], dtype=np.int64)
        bp_v = np.array([v for _, v in bps], dtype=np.float64)
        return _eval_pwl(bp_ns, bp_v, self.sample_times_ns(T_s))

    def speed_reference_samples(self, T_s: float) -> np.ndarray:
        """Mechanical speed reference w_m_ref (rad/s) at every t_k."""
        return self._samples(self.speed_ref, T_s)

    def load_torque_samples(self, T_s: float) -> np.ndarray:
        """Load torque T_L (N*m) at every t_k; it holds over [t_k, t_{k+1})."""
        return self._samples(self.load_torque, T_s)

    def plant_changes(self, T_s: float, nominal: MotorParams) -> dict[int, list[tuple[str, float]]]:
        """{sample k: [(param, plant value from t_k on), ...]} for the plant events.

        ``nominal`` is the motor's nominal MotorParams. The offline simulator and the plant
        node apply exactly these changes, at the start of sample k, before its output.
        """
        changes: dict[int, list[tuple[str, float]]] = {}
        for name in PLANT_PARAMS:
            scale = self.plant_scale_samples(name, T_s)
            if scale is None:
                continue
            base = getattr(nominal, name)
            for k in np.flatnonzero(np.diff(scale, prepend=1.0) != 0.0).tolist():
                changes.setdefault(k, []).append((name, base * float(scale[k])))
        return changes

    def plant_scale_samples(self, param: str, T_s: float) -> np.ndarray | None:
        """Plant/nominal ratio of ``param`` at every t_k, or None if no event touches it."""
        if param not in PLANT_PARAMS:
            raise ParameterError(f"param = {param!r}: must be one of {', '.join(PLANT_PARAMS)}")
        evs = sorted((e for e in self.plant_events if e.param == param), key=lambda e: e.t)
        if not evs:
            return None
        bp = [(0, 1.0)]  # (ns, scale)
        for e in evs:
            t0 = _ns(e.t)
            ns = np.array([b[0] for b in bp], dtype=np.int64)
            now = float(_eval_pwl(ns, np.array([b[1] for b in bp]), np.array([t0]))[0])
            bp = [b for b in bp if b[0] < t0] + [(t0, now), (t0 + _ns(e.ramp), e.scale)]
        return _eval_pwl(
            np.array([b[0] for b in bp], dtype=np.int64),
            np.array([b[1] for b in bp], dtype=np.float64),
            self.sample_times_ns(T_s),
        )


# ---------------------------------------------------------------- parsing and validation


def _num(field: str, v: Any) -> float:
    return float(number(field, v))


def _time(field: str, v: Any, rule: str = "a number >= 0 (s)", lo_open: bool = False) -> float:
    """A time or duration: a number in [0, MAX_TIME_S] s (``lo_open``: > 0)."""
    rule = f"{rule}, at most {MAX_TIME_S:g} s"
    return float(number(field, v, rule=rule, lo=0.0, lo_open=lo_open, hi=MAX_TIME_S))


def _mapping(field: str, v: Any, known: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise ParameterError(f"{field} = {v!r}: must be a mapping with keys {', '.join(known)}")
    bad = [k for k in v if k not in known]
    if bad:
        raise ParameterError(
            f"{field}.{bad[0]} = {v[bad[0]]!r}: unknown key; known keys: {', '.join(known)}"
        )
    return v


def _list(field: str, v: Any) -> list[Any]:
    if not isinstance(v, list):
        raise ParameterError(f"{field} = {v!r}: must be a list")
    return v


def _breakpoints(field: str, raw: Any, scale: float) -> tuple[tuple[float, float], ...]:
    raw = _list(field, raw)
    if not raw:
        raise ParameterError(f"{field} = []: needs at least one breakpoint [0.0, value]")
    out: list[tuple[float, float]] = []
    for i, bp in enumerate(raw):
        f = f"{field}[{i}]"
        if not (isinstance(bp, list) and len(bp) == 2):
            raise ParameterError(f"{f} = {bp!r}: must be a pair [t (s), value]")
        try:
            t, v = _time(f, bp[0], "a time >= 0 (s)"), _num(f, bp[1])
        except ParameterError as exc:  # report the whole pair
            raise ParameterError(f"{f} = {bp!r}: {str(exc).split(': ', 1)[1]}") from None
        if i == 0 and t != 0.0:
            raise ParameterError(f"{f} = {bp!r}: the first breakpoint must be at t = 0.0")
        if out and _ns(t) < _ns(out[-1][0]):
            raise ParameterError(f"{f} = {bp!r}: breakpoint times must not decrease")
        if len(out) >= 2 and _ns(t) == _ns(out[-1][0]) == _ns(out[-2][0]):
            raise ParameterError(f"{f} = {bp!r}: at most two breakpoints may share a time (a step)")
        out.append((t, v * scale))
    return tuple(out)


def _in_range(field: str, t: float, t_end: float) -> float:
    if not 0.0 <= t <= t_end:
        raise ParameterError(f"{field} = {t!r}: must be within [0, t_end = {t_end}]")
    return t


def parse_scenario(
    text: str, *, n_rated_rpm: float, T_rated: float, source: str = "<string>"
) -> Scenario:
    """Parse and validate scenario YAML text; values are converted to SI."""
    for f, v in (("motor.n_rated", n_rated_rpm), ("motor.T_rated", T_rated)):
        if _num(f, v) <= 0:
            raise ParameterError(f"{f} = {v!r}: must be > 0")
    try:
        doc = safe_yaml(text)
    except yaml.YAMLError as exc:
        raise ParameterError(
            f"scenario file = {source}: not valid YAML: {yaml_error(exc)}"
        ) from None
    doc = _mapping(f"top level of {source}", doc, ("scenario",))
    if "scenario" not in doc:
        raise ParameterError(
            f"scenario = (missing) in {source}: the file needs a 'scenario:' mapping"
        )
    s = _mapping("scenario", doc["scenario"], _KEYS)
    for k in ("t_end", "speed_reference"):
        if k not in s:
            raise ParameterError(f"scenario.{k} = (missing): required key")

    if "name" in s:
        name = check_name("scenario.name", s["name"])
    else:  # the file stem, made to fit the rule of a name
        name = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(source).stem)[:64] or "scenario"
    desc = s.get("description", "")
    if not isinstance(desc, str):
        raise ParameterError(f"scenario.description = {desc!r}: must be a string")
    t_end = _time("scenario.t_end", s["t_end"], "a number > 0 (s)", lo_open=True)

    w_scale, t_scale = _unit_scales(s, n_rated_rpm, T_rated)
    speed = _breakpoints("scenario.speed_reference", s["speed_reference"], w_scale)
    load = _breakpoints("scenario.load_torque", s.get("load_torque", [[0.0, 0.0]]), t_scale)

    events = _plant_events(s, t_end)
    sensor = _sensor(s)
    windows = _windows(s, t_end)
    steps = _load_steps(s, load, t_end)

    return Scenario(
        name,
        desc,
        t_end,
        speed,
        load,
        events,
        sensor,
        windows,
        steps,
        text,
        source,
        _plant(s.get("plant", {})),
        _overlays(s.get("params", []), source),
    )


def _unit_scales(s: dict, n_rated_rpm: float, T_rated: float) -> tuple[float, float]:
    """The SI factors of the file's speed and torque units (``scenario.units``)."""
    units = _mapping("scenario.units", s.get("units", {}), ("speed", "torque"))
    su, tu = units.get("speed", "rpm"), units.get("torque", "N*m")
    if su not in SPEED_UNITS:
        raise ParameterError(
            f"scenario.units.speed = {su!r}: must be one of {', '.join(SPEED_UNITS)}"
        )
    if tu not in TORQUE_UNITS:
        raise ParameterError(
            f"scenario.units.torque = {tu!r}: must be one of {', '.join(TORQUE_UNITS)}"
        )
    w_scale = {"rpm": _RPM, "rad/s": 1.0, "pu": n_rated_rpm * _RPM}[su]
    return w_scale, T_rated if tu == "pu" else 1.0


def _plant_events(s: dict, t_end: float) -> tuple[PlantEvent, ...]:
    """``scenario.plant_events``, each checked."""
    events = []
    for i, e in enumerate(_list("scenario.plant_events", s.get("plant_events", []))):
        f = f"scenario.plant_events[{i}]"
        e = _mapping(f, e, ("t", "param", "scale", "ramp"))
        for k in ("t", "param", "scale"):
            if k not in e:
                raise ParameterError(f"{f}.{k} = (missing): required key")
        if e["param"] not in PLANT_PARAMS:
            raise ParameterError(
                f"{f}.param = {e['param']!r}: must be one of {', '.join(PLANT_PARAMS)}"
            )
        t = _in_range(f"{f}.t", _num(f"{f}.t", e["t"]), t_end)
        sc, rp = _num(f"{f}.scale", e["scale"]), _time(f"{f}.ramp", e.get("ramp", 0.0))
        if sc <= 0:
            raise ParameterError(f"{f}.scale = {sc!r}: must be > 0")
        events.append(PlantEvent(t, e["param"], sc, rp))
    return tuple(events)


def _sensor(s: dict) -> SensorSpec:
    """``scenario.sensor``: noise, offset, quantisation and seed, each checked."""
    sr = _mapping(
        "scenario.sensor", s.get("sensor", {}), ("noise_std", "offset", "quantum", "seed")
    )
    noise = _num("scenario.sensor.noise_std", sr.get("noise_std", 0.0))
    quantum = _num("scenario.sensor.quantum", sr.get("quantum", 0.0))
    for k, v in (("noise_std", noise), ("quantum", quantum)):
        if v < 0:
            raise ParameterError(f"scenario.sensor.{k} = {v!r}: must be >= 0")
    off = sr.get("offset", [0.0, 0.0, 0.0])
    if not (isinstance(off, list) and len(off) == 3):
        raise ParameterError(f"scenario.sensor.offset = {off!r}: must be a list of 3 numbers (A)")
    off = tuple(_num(f"scenario.sensor.offset[{i}]", v) for i, v in enumerate(off))
    seed = sr.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"scenario.sensor.seed = {seed!r}: must be a non-negative integer")
    return SensorSpec(noise, off, quantum, seed)


def _windows(s: dict, t_end: float) -> tuple[Window, ...]:
    """``scenario.windows``: named, unique, within [0, t_end], t0 < t1."""
    windows, names = [], set()
    for i, w in enumerate(_list("scenario.windows", s.get("windows", []))):
        f = f"scenario.windows[{i}]"
        w = _mapping(f, w, ("name", "t0", "t1"))
        for k in ("name", "t0", "t1"):
            if k not in w:
                raise ParameterError(f"{f}.{k} = (missing): required key")
        if not isinstance(w["name"], str) or not w["name"] or w["name"] in names:
            raise ParameterError(f"{f}.name = {w['name']!r}: must be a non-empty, unique string")
        names.add(w["name"])
        t0 = _in_range(f"{f}.t0", _num(f"{f}.t0", w["t0"]), t_end)
        t1 = _in_range(f"{f}.t1", _num(f"{f}.t1", w["t1"]), t_end)
        if not t0 < t1:
            raise ParameterError(f"{f} = {w!r}: t0 must be < t1")
        windows.append(Window(w["name"], t0, t1))
    return tuple(windows)


def _load_steps(s: dict, load: tuple, t_end: float) -> tuple[float, ...]:
    """``scenario.load_steps``, or the times where the load torque steps up in magnitude."""
    if "load_steps" in s:
        return tuple(
            _in_range(f"scenario.load_steps[{i}]", _num(f"scenario.load_steps[{i}]", t), t_end)
            for i, t in enumerate(_list("scenario.load_steps", s["load_steps"]))
        )
    return tuple(
        b[0]
        for a, b in zip(load, load[1:])
        if _ns(a[0]) == _ns(b[0]) and abs(b[1]) > abs(a[1]) and b[0] <= t_end
    )


def _positive(field: str, v: Any) -> float:
    x = _num(field, v)
    if not x > 0:
        raise ParameterError(f"{field} = {v!r}: must be > 0")
    return x


def _plant(raw: Any) -> PlantSpec:
    """The ``plant`` mapping (module docstring)."""
    p = _mapping("scenario.plant", raw, ("saturation", "thermal", "pwm"))
    sat = th = None
    if "saturation" in p:
        f = "scenario.plant.saturation"
        m = _mapping(f, p["saturation"], ("S", "psi", "drop"))
        for k in ("S", "psi", "drop"):
            if k not in m:
                raise ParameterError(f"{f}.{k} = (missing): required key")
        S = m["S"]
        if isinstance(S, bool) or not isinstance(S, int) or not 1 <= S <= 20:
            raise ParameterError(f"{f}.S = {S!r}: must be an integer from 1 to 20")
        psi = _positive(f"{f}.psi", m["psi"])
        drop = _num(f"{f}.drop", m["drop"])
        if not 0.0 <= drop < 1.0:
            raise ParameterError(f"{f}.drop = {drop!r}: must be >= 0 and < 1")
        # L_su/(1 + (beta psi)^S) = (1 - drop) L_su  <=>  (beta psi)^S = drop/(1 - drop)
        sat = Saturation(S, (drop / (1.0 - drop)) ** (1.0 / S) / psi)
    if "thermal" in p:
        f = "scenario.plant.thermal"
        keys = tuple(Thermal.__dataclass_fields__)
        m = _mapping(f, p["thermal"], keys)
        for k in keys[:4]:
            if k not in m:
                raise ParameterError(f"{f}.{k} = (missing): required key")
        v = {k: _num(f"{f}.{k}", m[k]) for k in m}
        for k in ("R_th_s", "R_th_r", "tau_s", "tau_r", "tau_scale"):
            if k in v and not v[k] > 0:
                raise ParameterError(f"{f}.{k} = {m[k]!r}: must be > 0")
        for k in ("theta_s0", "theta_r0", "alpha_s", "alpha_r"):
            if k in v and not v[k] >= 0:
                raise ParameterError(f"{f}.{k} = {m[k]!r}: must be >= 0")
        th = Thermal(**v)
    pwm = p.get("pwm")
    if pwm is not None and pwm not in ("single", "double"):
        raise ParameterError(f"scenario.plant.pwm = {pwm!r}: must be one of single, double")
    return PlantSpec(sat, th, pwm)


def _overlays(raw: Any, source: str) -> tuple[Path, ...]:
    """The ``params`` overlays, each found beside the scenario file or in config/."""
    out = []
    for i, name in enumerate(_list("scenario.params", raw)):
        f = f"scenario.params[{i}]"
        if not isinstance(name, str) or not name:
            raise ParameterError(f"{f} = {name!r}: must be a params file name")
        here = Path(source).parent / name
        path = here if here.is_file() else default_config_dir() / name
        if not path.is_file():
            raise ParameterError(
                f"{f} = {name!r}: no such file beside the scenario ({here.parent}) "
                f"or in {default_config_dir()}"
            )
        out.append(path)
    return tuple(out)


# ---------------------------------------------------------------- files


def load_scenario(
    name_or_path: PathLike,
    *,
    n_rated_rpm: float,
    T_rated: float,
    config_dir: PathLike | None = None,
) -> Scenario:
    """Load a scenario by id ("S1", "s5a": case-insensitive) or by file path (the file is
    found and read by :mod:`.config`)."""
    p = scenario_path(name_or_path, config_dir)
    try:
        text = read_text(p)
    except OSError as exc:
        raise ParameterError(
            f"scenario file = {str(p)!r}: cannot be read ({exc.strerror})"
        ) from None
    return parse_scenario(text, n_rated_rpm=n_rated_rpm, T_rated=T_rated, source=str(p))


def replace_plant(sc: Scenario, plant: PlantSpec) -> Scenario:
    """``sc`` with the plant options ``plant`` (tests, benchmarks)."""
    return dataclasses.replace(sc, plant=plant)


def load_run(name_or_path: PathLike, *sources: Any) -> tuple[Params, Scenario]:
    """The params and the scenario of a run: the defaults, the scenario's ``params``
    overlays, then ``sources`` (the user's ``--params``, which win), and the scenario
    parsed at the rated point of those params."""
    from .params import load_params

    params = load_params(*sources)
    sc = load_scenario(name_or_path, n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated)
    if sc.params:
        params = load_params(*sc.params, *sources)
        m = params.motor
        sc = load_scenario(name_or_path, n_rated_rpm=m.n_rated, T_rated=m.T_rated)
    return params, sc

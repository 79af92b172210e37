"""Sweep specs: read and validate a spec YAML, expand it into cases defined by text alone.

The format is documented in ``config/sweeps/README.md``. A spec names the kind of run, the
observers, the axes (lists or ranges), full factorial or seeded Monte-Carlo sampling and,
for operating-point sweeps, the steady-point timeline of
:func:`imdrive_ros.analysis.experiments.steady_timeline`. Validation follows the params files: every
bad key or value is one :class:`~imdrive_ros.core.errors.ParameterError` line naming it
(``<file>: sweep.axes.noise_std[1] = -0.1: must be a number >= 0``).

:func:`expand` turns a spec into :class:`Case` objects. A case holds everything a run needs
as text (the resolved params YAML of ``Params.to_yaml()``, the scenario YAML, the sensor
seed, the kind, the observer; for bags the bag's path and content digest), so a worker
needs nothing else, and its key (a SHA-256 of that text, the axis values and
``imdrive_ros.__version__``) identifies the case across runs (``--resume``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from imdrive_ros import __version__
from imdrive_ros.analysis.experiments import T_RELEASE, steady_timeline
from imdrive_ros.core.config import read_text, safe_yaml, yaml_error
from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.params import (
    SPECS,
    Params,
    check_value,
    overlay_yaml,
    parse_params_text,
    read_whole_params_file,
)
from imdrive_ros.core.registry import ESTIMATORS
from imdrive_ros.core.rules import number
from imdrive_ros.core.scenario import PLANT_PARAMS, default_config_dir, load_scenario
from imdrive_ros.core.scenario import _plant as _scenario_plant

KINDS = ("sensorless", "sensored", "bags")
# The cap of cases of one sweep (points x observers), checked on the spec before any case,
# range value or draw is made (README "Limits", docs/design.md §7.5): a case holds its
# params and scenario texts (~8 KB), so 100 000 cases are ~1 GB in the parent process.
MAX_CASES = 100_000
_TOP = (
    "name",
    "description",
    "kind",
    "params",
    "set",
    "observers",
    "drive_estimator",
    "timeline",
    "sampling",
    "plant",
    "axes",
)
_TIMELINE = {  # key: (default, lower bound, bound open) — steady_timeline's keywords
    "ramp_rpm_s": (2880.0, 0.0, True),
    "t_load_ramp": (0.1, 0.0, False),
    "t_settle": (0.8, 0.0, False),
    "t_window": (0.4, 0.0, True),
}
SPEED_AXES = ("speed_rpm", "speed_pu")
LOAD_AXES = ("load_Nm", "load_pu")
SENSOR_AXES = ("noise_std", "offset_a", "offset_b", "offset_c", "quantum", "seed")
PLANT_AXES = tuple(f"plant_{p}" for p in PLANT_PARAMS)
# the scenario's plant options (docs/design.md §1.1-1.3) as axes: carrier PWM, saturation
# on/off, the thermal model's initial rises and time-constant scale
PLANT_OPTION_AXES = (
    "plant_pwm",
    "plant_saturation",
    "plant_theta_s0",
    "plant_theta_r0",
    "plant_tau_scale",
)
PWM_MODES = ("average", "single", "double")  # average: the cycle-averaged inverter (off)
# What an option axis turns on when sweep.plant does not give it: the seed motor's stated
# assumptions (config/seed_motor.yaml; scenarios S8, S9): S = 7, L_s 10 % below L_su at
# 0.605 Wb; a 1.5 kW TEFC motor's thermal resistances (K/W) and time constants (s).
SEED_SATURATION = {"S": 7, "psi": 0.605, "drop": 0.1}
SEED_THERMAL = {"R_th_s": 0.55, "R_th_r": 1.6, "tau_s": 1200.0, "tau_r": 1800.0}
FILE_AXES = ("motor", "scenario", "bag")
# value rule of each named axis: (type, lower bound or None, bound open, rule text)
_RULES: dict[str, tuple[type, float | None, bool, str]] = {
    **{a: (float, None, False, "a finite number") for a in SPEED_AXES + LOAD_AXES},
    "noise_std": (float, 0.0, False, "a number >= 0 (A)"),
    "quantum": (float, 0.0, False, "a number >= 0 (A)"),
    **{a: (float, None, False, "a finite number (A)") for a in SENSOR_AXES[1:4]},
    "seed": (int, 0.0, False, "an integer >= 0"),
    **{a: (float, 0.0, True, "a number > 0 (plant / model ratio)") for a in PLANT_AXES},
    "plant_pwm": (str, None, False, f"one of {', '.join(PWM_MODES)}"),
    "plant_saturation": (bool, None, False, "true or false"),
    "plant_theta_s0": (float, 0.0, False, "a number >= 0 (K, initial rise)"),
    "plant_theta_r0": (float, 0.0, False, "a number >= 0 (K, initial rise)"),
    "plant_tau_scale": (float, 0.0, True, "a number > 0 (thermal time-constant scale)"),
    **{a: (str, None, False, "a file path") for a in FILE_AXES},
}
_RULES["scenario"] = (str, None, False, "a scenario id (S1, ...) or a scenario file path")
_RULES["bag"] = (str, None, False, "a bag folder path")


def digest(*parts: str) -> str:
    """SHA-256 (hex) of text parts, each terminated by a NUL."""
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode())
        h.update(b"\0")
    return h.hexdigest()


@dataclass(frozen=True)
class Axis:
    """One axis: explicit ``values`` (a list or a gridded range), or for Monte-Carlo
    sampling a continuous range ``lo``..``hi`` (log-uniform if ``log``)."""

    name: str
    kind: type
    values: tuple | range | None
    lo: float | None = None
    hi: float | None = None
    log: bool = False

    @property
    def grid(self) -> tuple[Any, ...] | range:
        """The axis's values (a continuous Monte-Carlo range has none: ValueError)."""
        if self.values is None:
            raise ValueError(f"axis {self.name}: a continuous range has no list of values")
        return self.values

    def draw(self, rng: np.random.Generator) -> Any:
        if self.values is not None:
            return self.values[int(rng.integers(len(self.values)))]
        u = float(rng.random())
        lo, hi = self.lo, self.hi
        if lo is None or hi is None:
            raise ValueError(f"axis {self.name}: neither values nor a range")
        if self.log:
            return math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * u)
        return lo + (hi - lo) * u


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec. ``text`` is the file as read; ``source`` its path."""

    name: str
    description: str
    kind: str
    observers: tuple[str, ...]
    drive_estimator: str | None
    params_files: tuple[str, ...]
    overrides: tuple[tuple[str, Any], ...]
    timeline: tuple[tuple[str, float], ...]
    sampling: str
    n_draws: int
    draw_seed: int
    axes: tuple[Axis, ...]
    source: str
    base_dir: str
    text: str
    plant: tuple[tuple[str, Any], ...] = ()  # sweep.plant: every case's plant options

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def n_points(self) -> int:
        """Points of the axis space (cases per observer)."""
        if self.sampling == "monte_carlo":
            return self.n_draws
        return math.prod(len(a.grid) for a in self.axes)

    @property
    def n_cases(self) -> int:
        return self.n_points * len(self.observers)


@dataclass(frozen=True)
class Case:
    """One run, defined by text alone (see the module docstring). ``axes`` are the column
    values, in spec order. For ``sensored`` the drive runs with ``drive_params_text`` (the
    estimator in the loop) and ``observer`` is replayed beside it with ``params_text``; for
    ``bags`` ``params_text`` is the overlay on the bag's own ``imdrive.params``."""

    index: int
    kind: str
    observer: str
    axes: tuple[tuple[str, Any], ...]
    params_text: str
    scenario_text: str
    seed: int | None
    drive_params_text: str = ""
    bag: str = ""
    bag_digest: str = ""
    version: str = __version__
    key: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not self.key:
            object.__setattr__(self, "key", case_key(self))

    @property
    def group(self) -> str:
        """Cases of one group share their expensive part (a sensored drive run, a bag)."""
        if self.kind == "sensored":
            return "drive:" + digest(self.drive_params_text, self.scenario_text)[:24]
        if self.kind == "bags":
            return "bag:" + self.bag_digest[:24]
        return "case:" + self.key


def case_key(c: Case) -> str:
    """SHA-256 of the case's full definition and the project version (``__version__``)."""
    head = json.dumps(
        [c.version, c.kind, c.observer, sorted(c.axes), c.seed, c.bag, c.bag_digest],
        sort_keys=True,
        default=repr,
    )
    return digest(head, c.params_text, c.scenario_text, c.drive_params_text)


# ----------------------------------------------------------------------------- parsing


class _Src:
    """Error prefix and path resolution for one spec file."""

    def __init__(self, source: str, base_dir: Path):
        self.source = source
        self.base_dir = base_dir

    def err(self, msg: str) -> ParameterError:
        return ParameterError(f"{self.source}: {msg}")

    def path(self, field: str, value: object, what: str = "file") -> Path:
        """A path relative to the spec's folder, else the working directory, else the
        project's config folder."""
        if not isinstance(value, str) or not value:
            raise self.err(f"{field} = {value!r}: must be a {what} path")
        p = Path(value).expanduser()
        tries = [p] if p.is_absolute() else [self.base_dir / p, Path.cwd() / p]
        if not p.is_absolute():
            try:
                tries.append(default_config_dir() / p)
            except ParameterError:
                pass
        for t in tries:
            if t.is_dir() if what == "folder" else t.is_file():
                return t.resolve()
        raise self.err(
            f"{field} = {value!r}: no such {what} (looked in the spec's folder, "
            "the working directory and the config folder)"
        )


def _number(
    src: _Src, f: str, v: Any, kind: type, lo: float | None, lo_open: bool, rule: str
) -> Any:
    if kind is bool:
        if not isinstance(v, bool):
            raise src.err(f"{f} = {v!r}: must be {rule}")
        return v
    if kind is str:
        if (
            not isinstance(v, str)
            or not v
            or (f.startswith("sweep.axes.plant_pwm") and v not in PWM_MODES)
        ):
            raise src.err(f"{f} = {v!r}: must be {rule}")
        return v
    try:
        return number(f, v, kind=kind, rule=rule, lo=lo, lo_open=lo_open)
    except ParameterError as exc:
        raise src.err(str(exc)) from None


def _cap(src: _Src, f: str, value: object, n: float, what: str = "the range has {} values") -> None:
    """Refuse an axis (or draws) of more than MAX_CASES values before they are made."""
    if n > MAX_CASES:
        size = "too many to count" if math.isinf(n) else f"{n:.6g}"
        raise src.err(
            f"{f} = {value!r}: {what.format(size)}, over the cap of {MAX_CASES} cases "
            "per sweep (analysis.sweep.spec.MAX_CASES)"
        )


def _axis(src: _Src, name: str, raw: Any, sampling: str) -> Axis:
    f = f"sweep.axes.{name}"
    kind, check = _axis_rule(src, name, raw)
    if isinstance(raw, dict):
        return _range_axis(src, name, raw, kind, check, sampling)
    vals = raw if isinstance(raw, list) else [raw]
    if not vals:
        raise src.err(f"{f} = []: needs at least one value")
    out = tuple(check(f"{f}[{i}]" if isinstance(raw, list) else f, v) for i, v in enumerate(vals))
    if len(set(out)) != len(out):
        raise src.err(f"{f} = {raw!r}: values must be unique")
    return Axis(name, kind, out)


def _axis_rule(src: _Src, name: str, raw: Any) -> tuple[type, Callable[[str, Any], Any]]:
    """(value type, ``check(field, value)``) of axis ``name``: a parameter of the params
    files (its rule in SPECS) or one of the sweep's own axes (``_RULES``)."""
    f = f"sweep.axes.{name}"
    if "." in name:  # a parameter of the params files
        if name == "estimator.type":
            raise src.err(f"{f}: the observers are given by sweep.observers")
        if name not in SPECS:
            try:
                check_value(name, raw)
            except ParameterError as exc:
                raise src.err(f"sweep.axes.{exc}") from None

        def check_param(fi: str, v: Any) -> Any:
            try:
                return check_value(name, v)
            except ParameterError as exc:
                raise src.err(f"{fi}{str(exc)[len(name) :]}") from None

        return SPECS[name].kind, check_param
    if name in _RULES:
        kind, lo, lo_open, rule = _RULES[name]

        def check_own(fi: str, v: Any) -> Any:
            return _number(src, fi, v, kind, lo, lo_open, rule)

        return kind, check_own
    known = ", ".join(
        SPEED_AXES + LOAD_AXES + SENSOR_AXES + PLANT_AXES + PLANT_OPTION_AXES + FILE_AXES
    )
    raise src.err(
        f"{f} = {raw!r}: unknown axis; known: {known}, or any parameter name "
        "of config/seed_motor.yaml (e.g. controller.dead_time_comp)"
    )


def _range_axis(
    src: _Src,
    name: str,
    raw: dict[str, Any],
    kind: type,
    check: Callable[[str, Any], Any],
    sampling: str,
) -> Axis:
    """An axis given as a range: from, to and num (linear or log) or step; without either,
    a continuous range drawn by monte_carlo sampling."""
    f = f"sweep.axes.{name}"
    bad = [k for k in raw if k not in ("from", "to", "num", "step", "log")]
    if bad:
        raise src.err(
            f"{f}.{bad[0]} = {raw[bad[0]]!r}: unknown key; a range has "
            "from, to and num or step (optional log: true)"
        )
    if kind not in (int, float):
        raise src.err(f"{f} = {raw!r}: a range needs a numeric axis; give a list")
    for k in ("from", "to"):
        if k not in raw:
            raise src.err(f"{f}.{k} = (missing): a range needs from and to")
    a, b = check(f"{f}.from", raw["from"]), check(f"{f}.to", raw["to"])
    log = raw.get("log", False)
    if not isinstance(log, bool):
        raise src.err(f"{f}.log = {log!r}: must be true or false")
    if log and not (a > 0 and b > 0):
        raise src.err(f"{f} = {raw!r}: a log range needs from and to > 0")
    if "num" in raw and "step" in raw:
        raise src.err(f"{f} = {raw!r}: give num or step, not both")
    if kind is int:
        if "num" in raw or log:
            raise src.err(f"{f} = {raw!r}: an integer range is from..to (optional step)")
        st = _number(src, f"{f}.step", raw.get("step", 1), int, 0.0, True, "an integer > 0")
        if b < a:
            raise src.err(f"{f} = {raw!r}: to must be >= from")
        _cap(src, f, raw, (b - a) // st + 1)
        return Axis(name, kind, range(a, b + 1, st))
    if "num" in raw:
        n = _number(src, f"{f}.num", raw["num"], int, 0.0, True, "an integer > 0")
        _cap(src, f"{f}.num", n, n)
        pts = np.geomspace(a, b, n) if log else np.linspace(a, b, n)
        return Axis(name, kind, tuple(check(f, float(v)) for v in pts))
    if "step" in raw:
        st = _number(src, f"{f}.step", raw["step"], float, 0.0, True, "a number > 0")
        if log:
            raise src.err(f"{f} = {raw!r}: a log range takes num, not step")
        if b < a:
            raise src.err(f"{f} = {raw!r}: to must be >= from with a step")
        span = (b - a) / st  # inf when b - a overflows: over the cap like any huge count
        _cap(src, f"{f}.step", st, math.inf if not math.isfinite(span) else span + 1)
        n = int(math.floor(span + 1e-9)) + 1
        return Axis(name, kind, tuple(check(f, a + i * st) for i in range(n)))
    if sampling != "monte_carlo":
        raise src.err(
            f"{f} = {raw!r}: a range needs num or step in factorial "
            "sampling (continuous ranges are for monte_carlo)"
        )
    if not b > a:
        raise src.err(f"{f} = {raw!r}: to must be > from")
    return Axis(name, kind, None, a, b, log)


def _sweep_mapping(src: _Src, text: str) -> dict[str, Any]:
    """The ``sweep:`` mapping of a spec's YAML, with only known keys."""
    try:
        doc = safe_yaml(text)
    except yaml.YAMLError as exc:
        raise src.err(f"not valid YAML ({yaml_error(exc)})") from None
    if not isinstance(doc, dict) or list(doc) != ["sweep"] or not isinstance(doc["sweep"], dict):
        raise src.err("top level: the file must hold one mapping 'sweep:'")
    s = doc["sweep"]
    bad = [k for k in s if k not in _TOP]
    if bad:
        raise src.err(f"sweep.{bad[0]} = {s[bad[0]]!r}: unknown key; known keys: {', '.join(_TOP)}")
    return s


def _observers(src: _Src, s: dict[str, Any], kind: str) -> tuple[list[str], str | None]:
    """``sweep.observers`` (scored: each estimates the speed) and, for a sensored sweep,
    ``sweep.drive_estimator`` (the one in the loop; None for the other kinds)."""
    obs = s.get("observers")
    if not isinstance(obs, list) or not obs:
        raise src.err(
            f"sweep.observers = {obs!r}: must be a non-empty list of {', '.join(ESTIMATORS)}"
        )
    for i, o in enumerate(obs):
        if o not in ESTIMATORS:
            raise src.err(f"sweep.observers[{i}] = {o!r}: must be one of {', '.join(ESTIMATORS)}")
        if ESTIMATORS[o].needs_speed:
            raise src.err(
                f"sweep.observers[{i}] = {o!r}: runs on the measured speed and estimates "
                "none, so there is no speed error to score (as sweep.drive_estimator of a "
                "sensored sweep it orients the drive)"
            )
    if len(set(obs)) != len(obs):
        raise src.err(f"sweep.observers = {obs!r}: names must be unique")
    drive_est = None
    if kind == "sensored":
        drive_est = s.get("drive_estimator", "asmo")
        if drive_est not in ESTIMATORS:
            raise src.err(
                f"sweep.drive_estimator = {drive_est!r}: must be one of {', '.join(ESTIMATORS)}"
            )
    elif "drive_estimator" in s:
        raise src.err(f"sweep.drive_estimator = {s['drive_estimator']!r}: only for kind: sensored")
    return obs, drive_est


def _parameters(
    src: _Src, s: dict[str, Any]
) -> tuple[tuple[str, ...], tuple[tuple[str, Any], ...]]:
    """(params files, each read once here; the ``sweep.set`` overrides, validated)."""
    pf = s.get("params", [])
    if not isinstance(pf, list):
        pf = [pf]
    params_files = tuple(str(src.path(f"sweep.params[{i}]", p)) for i, p in enumerate(pf))
    for i, p in enumerate(params_files):
        read_whole_params_file(p, f"sweep.params[{i}]")  # fails here, naming the file
    raw_set = s.get("set", {}) or {}
    if not isinstance(raw_set, dict):
        raise src.err(f"sweep.set = {raw_set!r}: must be a mapping of parameter names")
    flat_set = parse_params_text(yaml.safe_dump({"/**": {"ros__parameters": raw_set}}))
    overrides = []
    for k, v in flat_set.items():
        if k == "estimator.type":
            raise src.err("sweep.set.estimator.type: the observers are given by sweep.observers")
        try:
            overrides.append((k, check_value(k, v)))
        except ParameterError as exc:
            raise src.err(f"sweep.set.{exc}") from None
    return params_files, tuple(overrides)


def _plant(src: _Src, s: dict[str, Any], kind: str) -> dict[str, Any]:
    """``sweep.plant``: every case's plant options, by the scenario's own rules."""
    raw_plant = s.get("plant", {}) or {}
    try:  # the scenario's plant mapping, checked by the scenario's own rules
        _scenario_plant(raw_plant)
    except ParameterError as exc:
        raise src.err(f"sweep.{str(exc).removeprefix('scenario.')}") from None
    if raw_plant and kind == "bags":
        raise src.err(f"sweep.plant = {raw_plant!r}: not for kind: bags (the recording fixes it)")
    return raw_plant


def _sampling(src: _Src, s: dict[str, Any]) -> tuple[str, int, int]:
    """``sweep.sampling``: (mode, number of draws, draw seed); 0, 0 for factorial."""
    samp = s.get("sampling", {"mode": "factorial"})
    if not isinstance(samp, dict):
        raise src.err(
            f"sweep.sampling = {samp!r}: must be a mapping {{mode: factorial}} or "
            "{mode: monte_carlo, n: N, seed: S}"
        )
    bad = [k for k in samp if k not in ("mode", "n", "seed")]
    if bad:
        raise src.err(
            f"sweep.sampling.{bad[0]} = {samp[bad[0]]!r}: unknown key; known: mode, n, seed"
        )
    mode = samp.get("mode", "factorial")
    if mode not in ("factorial", "monte_carlo"):
        raise src.err(f"sweep.sampling.mode = {mode!r}: must be factorial or monte_carlo")
    n_draws, draw_seed = 0, 0
    if mode == "monte_carlo":
        if "n" not in samp:
            raise src.err("sweep.sampling.n = (missing): monte_carlo needs the number of draws")
        n_draws = _number(src, "sweep.sampling.n", samp["n"], int, 0.0, True, "an integer > 0")
        _cap(src, "sweep.sampling.n", n_draws, n_draws, "{} draws")
        draw_seed = _number(
            src, "sweep.sampling.seed", samp.get("seed", 0), int, 0.0, False, "an integer >= 0"
        )
    else:
        for k in ("n", "seed"):
            if k in samp:
                raise src.err(f"sweep.sampling.{k} = {samp[k]!r}: only for mode: monte_carlo")
    return mode, n_draws, draw_seed


def _axes(
    src: _Src, s: dict[str, Any], kind: str, mode: str, n_draws: int, n_observers: int
) -> tuple[Axis, ...]:
    """``sweep.axes``: each axis, the set of them for ``kind``, the number of cases under
    the cap, and the files and folders the motor, bag and scenario axes name."""
    raw_axes = s.get("axes", {})
    if not isinstance(raw_axes, dict) or not raw_axes:
        raise src.err(f"sweep.axes = {raw_axes!r}: must be a non-empty mapping of axes")
    axes = tuple(_axis(src, str(k), v, mode) for k, v in raw_axes.items())
    _check_axis_set(src, kind, [a.name for a in axes])
    points = n_draws if mode == "monte_carlo" else math.prod(len(a.grid) for a in axes)
    if points * n_observers > MAX_CASES:
        raise src.err(
            f"sweep: {points} points x {n_observers} observers = {points * n_observers} cases, "
            f"over the cap of {MAX_CASES} cases per sweep (analysis.sweep.spec.MAX_CASES); "
            "split the spec"
        )
    for a in axes:
        if a.name in ("motor", "bag", "scenario"):
            what = "folder" if a.name == "bag" else "file"
            for i, v in enumerate(a.grid):
                if (
                    a.name == "scenario"
                    and isinstance(v, str)
                    and not (v.endswith((".yaml", ".yml")) or "/" in v)
                ):
                    continue  # an id, checked when expanded
                src.path(f"sweep.axes.{a.name}[{i}]", v, what)
    return axes


def _timeline(src: _Src, s: dict[str, Any], names: list[str]) -> tuple[tuple[str, float], ...]:
    """``sweep.timeline`` of an operating-point sweep: every key of ``_TIMELINE``, given
    or its default."""
    tl = s.get("timeline", {}) or {}
    op_mode = any(n in names for n in SPEED_AXES)
    if not isinstance(tl, dict):
        raise src.err(f"sweep.timeline = {tl!r}: must be a mapping of {', '.join(_TIMELINE)}")
    if tl and not op_mode:
        raise src.err("sweep.timeline: only for operating-point sweeps (speed_rpm / speed_pu)")
    timeline = []
    for k in tl:
        if k not in _TIMELINE:
            raise src.err(
                f"sweep.timeline.{k} = {tl[k]!r}: unknown key; known: {', '.join(_TIMELINE)}"
            )
    for k, (dflt, lo, lo_open) in _TIMELINE.items():
        unit = "rpm/s" if k == "ramp_rpm_s" else "s"
        rule = f"a number {'>' if lo_open else '>='} {lo:g} ({unit})"
        v = _number(src, f"sweep.timeline.{k}", tl.get(k, dflt), float, lo, lo_open, rule)
        timeline.append((k, v))
    return tuple(timeline)


def parse_spec(
    text: str, source: str = "<spec>", base_dir: str | os.PathLike[str] | None = None
) -> SweepSpec:
    """Parse and validate spec YAML text (paths relative to ``base_dir``)."""
    src = _Src(source, Path(base_dir) if base_dir is not None else Path.cwd())
    s = _sweep_mapping(src, text)
    name = s.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise src.err(f"sweep.name = {name!r}: must be a non-empty string")
    desc = s.get("description", "")
    if not isinstance(desc, str):
        raise src.err(f"sweep.description = {desc!r}: must be a string")
    kind = s.get("kind", "sensorless")
    if kind not in KINDS:
        raise src.err(f"sweep.kind = {kind!r}: must be one of {', '.join(KINDS)}")
    obs, drive_est = _observers(src, s, kind)
    params_files, overrides = _parameters(src, s)
    raw_plant = _plant(src, s, kind)
    mode, n_draws, draw_seed = _sampling(src, s)
    axes = _axes(src, s, kind, mode, n_draws, len(obs))
    timeline = _timeline(src, s, [a.name for a in axes])
    return SweepSpec(
        name,
        desc,
        kind,
        tuple(obs),
        drive_est,
        params_files,
        overrides,
        timeline,
        mode,
        n_draws,
        draw_seed,
        axes,
        source,
        str(src.base_dir),
        text,
        tuple(raw_plant.items()),
    )


def _check_axis_set(src: _Src, kind: str, names: list[str]) -> None:
    speed = [n for n in names if n in SPEED_AXES]
    load = [n for n in names if n in LOAD_AXES]
    if len(speed) > 1 or len(load) > 1:
        two = speed if len(speed) > 1 else load
        raise src.err(f"sweep.axes.{two[1]}: give one of {' or '.join(two)}, not both")
    if kind == "bags":
        if "bag" not in names:
            raise src.err("sweep.axes.bag = (missing): kind: bags needs the bag folders")
        for n in names:
            if n != "bag" and "." not in n:
                raise src.err(
                    f"sweep.axes.{n}: not an axis of kind: bags (the recorded data "
                    "fixes it); bags take bag and parameter names"
                )
        return
    if "bag" in names:
        raise src.err("sweep.axes.bag: only for kind: bags")
    if "scenario" in names:
        if speed or load:
            raise src.err(
                f"sweep.axes.{(speed + load)[0]}: give either scenario or the "
                "speed/load axes (a scenario fixes its own speed and load)"
            )
    elif not speed:
        raise src.err(
            "sweep.axes.speed_rpm = (missing): a closed-loop sweep needs "
            "speed_rpm or speed_pu (operating points) or scenario"
        )
    if "plant_L_m" in names:
        for n in ("plant_L_s", "plant_L_r"):
            if n in names:
                raise src.err(
                    f"sweep.axes.{n}: plant_L_m already moves L_s and L_r "
                    "(leakage held); give one or the other"
                )


def load_spec(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and validate a spec file."""
    p = Path(path)
    try:
        text = read_text(p)
    except OSError as exc:
        raise ParameterError(f"sweep spec = {str(p)!r}: cannot be read ({exc.strerror})") from None
    return parse_spec(text, str(p), p.resolve().parent)


# ----------------------------------------------------------------------------- expansion


def _points(spec: SweepSpec) -> Iterator[tuple[Any, ...]]:
    """Axis value tuples in spec order: factorial (first axis outermost) or seeded draws."""
    if spec.sampling == "monte_carlo":
        rng = np.random.default_rng(spec.draw_seed)
        for _ in range(spec.n_draws):
            yield tuple(a.draw(rng) for a in spec.axes)
    else:
        yield from itertools.product(*(a.grid for a in spec.axes))


def bag_digest(folder: Path) -> str:
    """SHA-256 over the names and bytes of every file in a bag folder."""
    h = hashlib.sha256()
    for f in sorted(p for p in Path(folder).rglob("*") if p.is_file()):
        h.update(str(f.relative_to(folder)).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


class _ParamsCache:
    """Resolved Params (and their text) per distinct overlay chain."""

    def __init__(self, src: _Src, spec: SweepSpec) -> None:
        self.src = src
        self.files: dict[str, dict[str, Any]] = {}
        self.base = [self._file(p) for p in spec.params_files]
        self.set = dict(spec.overrides)
        self.cache: dict[str, tuple[Params, str]] = {}

    def _file(self, path: str) -> dict[str, Any]:
        if path not in self.files:
            self.files[path] = read_whole_params_file(path, "sweep params file")
        return self.files[path]

    def get(
        self, motor: str | None, dotted: dict[str, Any], extra: dict[str, Any], where: str
    ) -> tuple[Params, str]:
        layers = list(self.base)
        if motor is not None:
            layers.append(self._file(str(self.src.path("sweep.axes.motor", motor))))
        layers += [self.set, dotted, extra]
        ck = json.dumps([motor, sorted(dotted.items()), sorted(extra.items())], default=repr)
        if ck not in self.cache:
            from imdrive_ros.core.params import load_params

            try:
                p = load_params(*layers)
            except ParameterError as exc:
                raise self.src.err(f"case {where}: {exc}") from None
            self.cache[ck] = (p, p.to_yaml())
        return self.cache[ck]


def _plant_options(spec: SweepSpec, vals: dict) -> dict:
    """The scenario ``plant`` mapping of a point: ``sweep.plant``, then the option axes
    (``plant_pwm`` average = off; ``plant_saturation`` on = sweep.plant's curve or the seed
    motor's; a thermal axis turns the thermal model on with sweep.plant's constants or the
    seed motor's, the axis value replacing its ``theta_s0``, ``theta_r0`` or ``tau_scale``)."""
    opts = {k: (dict(v) if isinstance(v, dict) else v) for k, v in spec.plant}
    if "plant_pwm" in vals:
        opts.pop("pwm", None)
        if vals["plant_pwm"] != "average":
            opts["pwm"] = vals["plant_pwm"]
    if "plant_saturation" in vals:
        sat = opts.pop("saturation", None) or dict(SEED_SATURATION)
        if vals["plant_saturation"]:
            opts["saturation"] = sat
    th = {a[len("plant_") :]: vals[a] for a in PLANT_OPTION_AXES[2:] if a in vals}
    if th:
        opts["thermal"] = {**(opts.get("thermal") or SEED_THERMAL), **th}
    return opts


def _op_scenario(
    spec: SweepSpec,
    vals: dict[str, Any],
    p: Params,
    sensor: dict[str, Any],
    plant: dict[str, Any],
    opts: dict[str, Any],
) -> str:
    m = p.motor
    tl_kw = dict(spec.timeline)
    if "speed_pu" in vals:
        speed = vals["speed_pu"] * m.n_rated
    else:
        speed = vals["speed_rpm"]
    unit, load = ("pu", vals["load_pu"]) if "load_pu" in vals else ("N*m", vals.get("load_Nm", 0.0))
    tl = steady_timeline(speed, **tl_kw)
    doc = {
        "name": f"op_{speed:g}rpm_{load:g}{'pu' if unit == 'pu' else 'Nm'}".replace("+", ""),
        "description": f"sweep operating point: {speed:g} rpm, load {load:g} {unit} "
        "(imdrive_ros.analysis.experiments.steady_timeline)",
        "t_end": tl["t1"],
        "units": {"speed": "rpm", "torque": unit},
        "speed_reference": [[0.0, 0.0], [T_RELEASE, 0.0], [tl["t_ramp_end"], speed]],
        "load_torque": [[0.0, 0.0], [tl["t_load0"], 0.0], [tl["t_load1"], load]],
        "plant_events": [{"t": 0.0, "param": k, "scale": v, "ramp": 0.0} for k, v in plant.items()],
        "sensor": {
            "noise_std": sensor.get("noise_std", 0.0),
            "offset": [sensor.get(f"offset_{x}", 0.0) for x in "abc"],
            "quantum": sensor.get("quantum", 0.0),
            "seed": sensor.get("seed", 1),
        },
        "windows": [{"name": "steady", "t0": tl["t0"], "t1": tl["t1"]}],
        "load_steps": [],
    }
    if opts:
        doc["plant"] = opts
    return yaml.safe_dump({"scenario": doc}, sort_keys=False, default_flow_style=None)


def _file_scenario(
    src: _Src, ident: str, sensor: dict, plant: dict, opts: dict, cache: dict
) -> str:
    if ident not in cache:
        s = (
            str(src.path("sweep.axes.scenario", ident))
            if ident.endswith((".yaml", ".yml")) or "/" in ident
            else ident
        )
        try:
            sc = load_scenario(s, n_rated_rpm=1.0, T_rated=1.0)  # text and windows only
        except ParameterError as exc:
            raise src.err(f"sweep.axes.scenario: {exc}") from None
        if not sc.windows:
            raise src.err(
                f"sweep.axes.scenario = {ident!r}: the scenario has no windows; "
                "the steady metrics need at least one"
            )
        cache[ident] = sc
    sc = cache[ident]
    if not sensor and not plant and not opts:
        return sc.text
    doc = yaml.safe_load(sc.text)
    body = doc["scenario"]
    if sensor:
        sr = dict(body.get("sensor", {}) or {})
        off = list(sr.get("offset", [0.0, 0.0, 0.0]))
        for i, x in enumerate("abc"):
            if f"offset_{x}" in sensor:
                off[i] = sensor[f"offset_{x}"]
        sr["offset"] = off
        for k in ("noise_std", "quantum", "seed"):
            if k in sensor:
                sr[k] = sensor[k]
        body["sensor"] = sr
    if plant:
        events = list(body.get("plant_events", []) or [])
        have = {e.get("param") for e in events if isinstance(e, dict)}
        for k, v in plant.items():
            if k in have:
                raise src.err(
                    f"sweep.axes.plant_{k}: scenario {ident!r} already has a plant event on {k}"
                )
            events.append({"t": 0.0, "param": k, "scale": v, "ramp": 0.0})
        body["plant_events"] = events
    if opts:
        have_opts = dict(body.get("plant", {}) or {})
        for k in opts:
            if k in have_opts:
                raise src.err(
                    f"sweep: plant.{k} (sweep.plant or a plant option axis): scenario "
                    f"{ident!r} already has plant.{k}"
                )
        body["plant"] = {**have_opts, **opts}
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def expand(spec: SweepSpec, overrides: dict[str, Any] | None = None) -> list[Case]:
    """The spec's cases, observers innermost. ``overrides`` (dotted parameter names) go on
    top of every observer's parameters, not the sensored drive's (for tuning)."""
    src = _Src(spec.source, Path(spec.base_dir))
    pc = _ParamsCache(src, spec)
    extra = {}
    for k, v in (overrides or {}).items():
        extra[k] = check_value(k, v)
    scen_cache: dict = {}
    bags: dict[str, tuple[str, str]] = {}
    cases: list[Case] = []
    names = spec.axis_names
    for vals_t in _points(spec):
        vals = dict(zip(names, vals_t))
        where = ", ".join(f"{k} = {v!r}" for k, v in vals.items())
        dotted = {k: v for k, v in vals.items() if "." in k}
        sensor = {k: vals[k] for k in SENSOR_AXES if k in vals}
        motor = vals.get("motor")
        if spec.kind == "bags":
            b = vals["bag"]
            if b not in bags:
                found = src.path("sweep.axes.bag", b, "folder")
                bags[b] = (str(found), bag_digest(found))
            folder, dig = bags[b]
            flat = {**{k: v for f in pc.base for k, v in f.items()}, **pc.set, **dotted}
            for obs in spec.observers:
                text = overlay_yaml({**flat, **extra, "estimator.type": obs})
                cases.append(
                    Case(
                        len(cases),
                        "bags",
                        obs,
                        tuple(vals.items()),
                        text,
                        "",
                        None,
                        bag=folder,
                        bag_digest=dig,
                    )
                )
            continue
        p0, _ = pc.get(motor, dotted, {"estimator.type": spec.observers[0]}, where)
        plant = {}
        for k in PLANT_PARAMS:
            sc = vals.get(f"plant_{k}")
            if sc is not None and sc != 1.0:
                plant[k] = sc
        if "L_m" in plant:  # leakage inductances held: L_s, L_r move with L_m
            d = (plant["L_m"] - 1.0) * p0.motor.L_m
            plant["L_s"] = (p0.motor.L_s + d) / p0.motor.L_s
            plant["L_r"] = (p0.motor.L_r + d) / p0.motor.L_r
        opts = _plant_options(spec, vals)
        if "scenario" in vals:
            stext = _file_scenario(src, vals["scenario"], sensor, plant, opts, scen_cache)
        else:
            stext = _op_scenario(spec, vals, p0, sensor, plant, opts)
        seed = sensor.get("seed")
        if seed is None:  # the scenario file's own seed, or the default of 1
            seed = scen_cache[vals["scenario"]].sensor.seed if "scenario" in vals else 1
        drive_text = ""
        if spec.kind == "sensored":
            _, drive_text = pc.get(motor, dotted, {"estimator.type": spec.drive_estimator}, where)
        for obs in spec.observers:
            _, ptext = pc.get(motor, dotted, {**extra, "estimator.type": obs}, where)
            cases.append(
                Case(
                    len(cases),
                    spec.kind,
                    obs,
                    tuple(vals.items()),
                    ptext,
                    stext,
                    seed,
                    drive_params_text=drive_text,
                )
            )
    return cases


def cases_digest(cases: list[Case]) -> str:
    """One hash of a case list (its sorted keys): the identity of a sweep for --resume."""
    return digest(*sorted(c.key for c in cases))

"""The pole map: the linearised observer (:mod:`.linear`) over a speed x load grid, for the
nominal plant and detuned ones, each point classed with margin.

Classes (the dominant pole: max Re lambda over the continuous equivalents
lambda = ln(mu)/T_s of the discrete poles mu):

- **stable**: max Re lambda < -MARGIN (errors decay with a time constant under 2 s);
- **unstable**: max Re lambda > +MARGIN;
- **marginal**: in between (neither decays nor grows measurably within seconds; where the
  speed is unobservable, f_e = 0 under load, the observers sit here);
- **no fixed point**: no steady state with the gate open was found there (Newton's method
  from the observer matching the plant, along the detuning from the nominal plant's, and
  from runs on the steady-state inputs); the point's note says what such a run does: a
  limit cycle, divergence, or the gate closing (the flux estimate collapsing).

The grid is (speed, load torque) with T_e = T_L + B·w_m at the controller's stator-flux
reference; speeds >= 0 and loads of both signs cover the four quadrants (the equations are
symmetric under conjugation: -n with -T_L mirrors n with T_L): motoring (T_L > 0),
regenerating (T_L < 0 above the line w_e = 0, n = -w_sl/n_p) and, below that line, plugging
(w_e < 0). Per regenerating load the point exactly at w_e = 0 is computed too.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ...core.params import Params
from .linear import RPM, NotConverged, ObserverMap, detuned, operating_point, zero_frequency_speed

MARGIN = 0.5  # 1/s
STABLE, MARGINAL, UNSTABLE, NO_FIXED_POINT = "stable", "marginal", "unstable", "no fixed point"
CLASSES = (STABLE, MARGINAL, UNSTABLE, NO_FIXED_POINT)
CLASS_RULES = {
    STABLE: f"max Re lambda < -{MARGIN} 1/s",
    MARGINAL: f"-{MARGIN} <= max Re lambda <= +{MARGIN} 1/s",
    UNSTABLE: f"max Re lambda > +{MARGIN} 1/s",
    NO_FIXED_POINT: "no steady state with the gate open found (Newton's method from the "
    "truth, along the detuning, from runs): where looked at, a run on the steady-state inputs "
    "ends in a limit cycle, diverges, or closes the gate",
}


def classify(max_re: float) -> str:
    if not math.isfinite(max_re):
        return NO_FIXED_POINT
    if max_re < -MARGIN:
        return STABLE
    if max_re > MARGIN:
        return UNSTABLE
    return MARGINAL


# ------------------------------------------------------------------ option parsing
def parse_values(text: str, what: str, unit: float) -> list[float]:
    """``"0:200:10,250,300:1500:100"``: values and inclusive ranges ``start:stop:step``;
    a ``pu`` suffix on an item scales it by ``unit``. ValueError naming ``what``."""
    out: list[float] = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        scale = 1.0
        if item.lower().endswith("pu"):
            scale, item = unit, item[:-2]
        parts = item.split(":")
        try:
            nums = [float(x) for x in parts]
        except ValueError:
            raise ValueError(
                f"{what}: {item!r} is not a number or a range start:stop:step"
            ) from None
        if not all(math.isfinite(x) for x in nums):
            raise ValueError(f"{what}: {item!r} is not finite")
        if len(nums) == 1:
            out.append(nums[0] * scale)
        elif len(nums) == 3 and nums[2] > 0 and nums[1] >= nums[0]:
            a, b, s = nums
            n = int(math.floor((b - a) / s + 1e-9)) + 1
            if n > 10000:
                raise ValueError(f"{what}: {item!r} has {n} values (at most 10000)")
            out += [round(a + k * s, 9) * scale for k in range(n)]
        else:
            raise ValueError(
                f"{what}: {item!r} is not a range start:stop:step with stop >= start, step > 0"
            )
    if not out:
        raise ValueError(f"{what}: no values in {text!r}")
    return sorted(set(out))


DETUNE_NAMES = {"rs": "R_s", "r_s": "R_s", "rr": "R_r", "r_r": "R_r"}
_DETUNE = re.compile(r"^\s*([A-Za-z_]+)\s*=\s*(±|\+-|\+/-|\+|-)?\s*([0-9.]+)\s*%\s*$")


@dataclass(frozen=True)
class Case:
    """A plant against the observer's (nominal) model: ``scale`` of motor parameters."""

    name: str
    scale: dict[str, float] = field(default_factory=dict)


def parse_detune(text: str | None) -> list[Case]:
    """``"Rs=±10%,Rr=±30%"`` -> the nominal case and one case per sign and parameter (the
    plant's R_s or R_r that much above/below the model's). ValueError on a bad item."""
    cases = [Case("nominal")]
    if not text:
        return cases
    for item in text.split(","):
        if not item.strip():
            continue
        mt = _DETUNE.match(item)
        if not mt or mt.group(1).lower() not in DETUNE_NAMES:
            raise ValueError(
                f"--detune: {item.strip()!r} is not NAME=±X% with NAME Rs or Rr "
                "(e.g. Rs=±10%,Rr=-30%)"
            )
        name = DETUNE_NAMES[mt.group(1).lower()]
        sign = mt.group(2) or "±"
        pct = float(mt.group(3))
        if not 0.0 < pct < 100.0:
            raise ValueError(f"--detune: {item.strip()!r}: the percentage must be in (0, 100)")
        signs = (1.0, -1.0) if sign in ("±", "+-", "+/-") else ((1.0,) if sign == "+" else (-1.0,))
        label = name.replace("_", "")
        for s in signs:
            case = Case(f"{label}{'+' if s > 0 else '-'}{pct:g}%", {name: 1.0 + s * pct / 100.0})
            if case not in cases:
                cases.append(case)
    return cases


def check_reachable(
    params: Params, speeds: Sequence[float], loads: Sequence[float], cases: Sequence[Case]
) -> None:
    """ValueError naming ``--loads`` if a (speed, load) of the grid is beyond pull-out at
    the controller's stator flux for one of the cases' plants (not a finding about the
    observer: the drive cannot hold that point). Pull-out depends on T_e = T_L + B·w_m
    alone, monotonic in the speed: the lowest and the highest speed are checked."""
    ends = sorted({min(speeds), max(speeds)}) if speeds else []
    for case in cases:
        plant = detuned(params, **case.scale)
        for T in sorted(loads, key=abs, reverse=True):
            for n in ends:
                try:
                    operating_point(plant, n, T)
                except ValueError as exc:
                    raise ValueError(f"--loads: {exc} ({case.name} plant)") from None


# ------------------------------------------------------------------ the grid
@dataclass
class Point:
    n_rpm: float
    T_L: float
    T_e: float = math.nan
    f_e: float = math.nan
    regenerating: bool = False
    max_re: float = math.nan
    cls: str = NO_FIXED_POINT
    dominant: complex = complex(math.nan, math.nan)
    lam: np.ndarray = field(default_factory=lambda: np.empty(0, complex))
    bias_rpm: float = math.nan  # w_m_hat - w_m at the fixed point
    w_b: float = math.nan  # the spec's speed_bandwidth (the ASMO's (R4)) at the point
    residual: float = math.nan
    note: str = ""
    found: str = ""  # how the fixed point was found (ObserverMap.fixed_point)
    X: np.ndarray | None = None  # the fixed point (a start for the neighbours)

    def as_json(self, eigen: bool = True) -> dict:
        d = {
            "n_rpm": self.n_rpm,
            "T_L": self.T_L,
            "T_e": self.T_e,
            "f_e": self.f_e,
            "regenerating": self.regenerating,
            "max_re": self.max_re,
            "class": self.cls,
            "dominant": [self.dominant.real, self.dominant.imag],
            "bias_rpm": self.bias_rpm,
            "residual": self.residual,
            "found": self.found,
        }
        if math.isfinite(self.w_b):
            d["w_b"] = self.w_b
        if self.note:
            d["note"] = self.note
        if eigen:
            d["eigenvalues"] = [[float(f"{z.real:.6g}"), float(f"{z.imag:.6g}")] for z in self.lam]
        return d


def point(
    model: Params,
    plant: Params,
    name: str,
    n_rpm: float,
    T_L: float,
    sigma_i: float,
    starts: Sequence[np.ndarray | Callable[[], np.ndarray | None] | None] = (),
) -> Point:
    """The linearised observer ``name`` (model ``model``) beside ``plant`` at one point;
    ``starts``: states (or functions giving one) to start Newton's method from when the
    observer's own guess fails (:meth:`.linear.ObserverMap.fixed_point`)."""
    pt = Point(n_rpm, T_L)
    try:
        op = operating_point(plant, n_rpm, T_L)
    except ValueError as exc:
        pt.note = str(exc)
        return pt
    pt.T_e, pt.f_e, pt.regenerating = op.T_e, op.f_e, op.regenerating
    M = ObserverMap(model, name, op, sigma_i)
    try:
        M.fixed_point(starts)
        _, lam = M.poles()
    except NotConverged as exc:
        pt.note, pt.residual = str(exc), M.resid
        return pt
    pt.residual, pt.found, pt.X = M.resid, M.found, M.X0
    fin = lam[np.isfinite(lam)]
    lam = np.where(np.isfinite(lam), lam, complex(-math.inf, 0.0))
    pt.lam = lam[np.argsort(-lam.real)]
    k = int(np.argmax(fin.real))
    pt.dominant = complex(fin[k])
    pt.max_re = float(fin[k].real)
    pt.cls = classify(pt.max_re)
    pt.bias_rpm = (M.w_m_hat - op.w_m) * RPM
    pt.w_b = M.w_b  # nan unless the observer's spec has a speed_bandwidth (the ASMO)
    return pt


def continuation(
    model: Params,
    case: Case,
    name: str,
    n_rpm: float,
    T_L: float,
    sigma_i: float,
    X_nominal: np.ndarray | None,
    steps: int = 5,
) -> Callable[[], np.ndarray | None]:
    """A start for a detuned case: the nominal plant's fixed point carried along the
    detuning in ``steps`` steps (the branch connected to the truth), or None where the
    branch ends (a fold)."""

    def run() -> np.ndarray | None:
        X = X_nominal
        if X is None or not case.scale:
            return None
        for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
            plant = detuned(model, **{k: 1.0 + s * (v - 1.0) for k, v in case.scale.items()})
            M = ObserverMap(model, name, operating_point(plant, n_rpm, T_L), sigma_i)
            X, res = M._newton(X, 30)
            if not res < 1e-9:
                return None
        return X

    return run


@dataclass
class CaseResult:
    case: Case
    sigma_i: float | None  # ASMO: the frozen noise level (None for the baselines)
    plant: Params
    grid: list[list[Point]]  # [speed][load]
    zero_frequency: list[Point]  # per load with T_L < 0: the point at w_e = 0

    @property
    def tag(self) -> str:
        s = "" if self.sigma_i is None else f", sigma_i {self.sigma_i:g} A"
        return self.case.name + s

    def max_re(self) -> np.ndarray:
        return np.array([[p.max_re for p in row] for row in self.grid])

    def summary(self) -> dict:
        pts = [p for row in self.grid for p in row]
        counts = {c: sum(p.cls == c for p in pts) for c in CLASSES}
        fin = [p for p in pts if math.isfinite(p.max_re)]
        worst = max(fin, key=lambda p: p.max_re) if fin else None
        out: dict = {"points": len(pts), "counts": counts}
        if worst is not None:
            out["worst"] = {"n_rpm": worst.n_rpm, "T_L": worst.T_L, "max_re": worst.max_re}
        for cls in (UNSTABLE, MARGINAL):
            sel = [p for p in pts if p.cls == cls]
            if sel:
                out[cls + "_range"] = {
                    "n_rpm": [min(p.n_rpm for p in sel), max(p.n_rpm for p in sel)],
                    "T_L": [min(p.T_L for p in sel), max(p.T_L for p in sel)],
                    "f_e": [min(p.f_e for p in sel), max(p.f_e for p in sel)],
                }
        zf = [p for p in self.zero_frequency if math.isfinite(p.max_re)]
        if zf:
            out["zero_frequency_max_re"] = [min(p.max_re for p in zf), max(p.max_re for p in zf)]
        return out


def run_grid(
    params: Params,
    name: str,
    speeds: Sequence[float],
    loads: Sequence[float],
    cases: Sequence[Case],
    sigmas: Sequence[float | None],
    progress: Callable[[int, int], None] | None = None,
) -> list[CaseResult]:
    """Every case x sigma over the grid (``progress(k, n)`` after each point). Where the
    observer's own guess fails, Newton's method starts from the first case's fixed point
    at the same point carried along the detuning, then from where the observer runs to
    (:meth:`.linear.ObserverMap.fixed_point`)."""
    total = len(cases) * len(sigmas) * (len(speeds) + 1) * len(loads)
    done = 0
    out: list[CaseResult] = []
    first: dict[float | None, CaseResult] = {}
    for case in cases:
        plant = detuned(params, **case.scale)
        for sig in sigmas:
            s = 0.0 if sig is None else sig
            ref = first.get(sig)
            grid = [[Point(n, T) for T in loads] for n in speeds]
            for j, T in enumerate(loads):
                for i, n in enumerate(speeds):
                    nom = ref.grid[i][j].X if ref else None
                    starts = [continuation(params, case, name, n, T, s, nom)]
                    grid[i][j] = point(params, plant, name, n, T, s, starts)
                    done += 1
                    if progress is not None:
                        progress(done, total)
            zf = []
            for j, T in enumerate(loads):
                if T < 0.0:
                    try:
                        n0 = zero_frequency_speed(plant, T)
                    except ValueError:
                        n0 = math.nan
                    if math.isfinite(n0):
                        i = int(np.argmin(np.abs(np.asarray(speeds) - n0)))
                        zf.append(point(params, plant, name, n0, T, s, [grid[i][j].X]))
                done += 1
                if progress is not None:
                    progress(done, total)
            res = CaseResult(case, sig, plant, grid, zf)
            first.setdefault(sig, res)
            out.append(res)
    return out

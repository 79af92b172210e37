"""Search spaces of ``imdrive tune``: each observer's normalised parameters, log-scaled,
and the rules a candidate must keep before it runs.

Every coordinate is a normalised quantity from which the observer's gains follow with the
motor data (docs/design.md §3.7 for the ASMO, §4 for the baselines), so a value found on
one motor means the same on another. A :class:`Dim` maps the unit interval onto its box
[lo, hi] (geometrically with ``log``, the default; linearly for a coordinate whose box
starts at 0); every box lies inside the parameter's rule in ``core.params.SPECS``
(tested). The shared parameters (the gate, ``psi_min``, ``tau_z``, ``K1``) are left out:
they belong to more than one observer.

| observer | coordinates (box) | parameter |
|---|---|---|
| asmo | kappa = K1*T_s/Phi (0.1-0.9), lambda0_ratio (1-16), ripple_rpm (0.1-5), i_noise (0.01-0.25 A), tau_noise (0.01-1 s), w_n (2 pi 1-20 Hz) | Phi = K1*T_s/kappa, the others themselves |
| luenberger | luen_k (1.05-1.85), luen_w_lambda (2 pi 2.5-40 Hz), luen_w_s (100-5000 rad/s), luen_rho_p (0.005-2) | themselves (L4)-(L6) |
| ekf | ekf_v_noise (0.1-20 V), ekf_eta_noise (0.002-1), ekf_a_noise (0.05-20) | themselves (E5); ekf_i_noise stays the sensor's datum (only Q/R matters) |
| smo | smo_g (0.5-2), smo_w_i (300-50000 rad/s), smo_rho_p (0-0.5, linear) | themselves (T2) |
| mras | mras_w_c (2 pi 0.2-10 Hz), mras_alpha_w (15-1500 1/s) | themselves |

Rules (:meth:`Space.check`): each value against its rule in the table, then the rules
between parameters that ``Params`` enforces when it is built (gain condition 2,
``tau_noise >= T_s``), on every distinct parameter set of the training cases (each motor),
then the observer's stability conditions there:

- asmo: the bandwidth floor lambda0 = lambda0_ratio*eta_nom must not exceed the cap
  K1/(4 Phi) (R4: the clamp would be empty);
- luenberger: k < (a_1 + eta)/a_s, the sign condition of the speed law's DC gain at speed,
  and w_lambda > the rated slip frequency (both (L5) of ``luenberger.py``);
- smo: rho_p < 1 (the one-sample algebraic loop, in the rule table).

A candidate that breaks one is refused before it runs, with the rule named, and counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.params import SPECS, Params, check_value

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Dim:
    """One coordinate: its box [lo, hi] (``log``: geometric) and the parameter it sets.

    ``to_param(value, base)`` gives the parameter's value for a coordinate value (identity
    unless the coordinate is derived, e.g. kappa -> Phi); ``from_param(base)`` the
    coordinate of a parameter set (for the start point: the defaults)."""

    name: str
    param: str
    lo: float
    hi: float
    log: bool = True
    doc: str = ""
    to_param: Callable[[float, Params], float] | None = field(default=None, compare=False)
    from_param: Callable[[Params], float] | None = field(default=None, compare=False)

    def value(self, u: float) -> float:
        """The coordinate's value at u in [0, 1]."""
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)

    def unit(self, v: float) -> float:
        """u in [0, 1] of a coordinate value (clipped to the box)."""
        if self.log:
            u = (math.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        else:
            u = (v - self.lo) / (self.hi - self.lo)
        return min(max(u, 0.0), 1.0)

    def param_value(self, v: float, base: Params) -> float:
        return v if self.to_param is None else self.to_param(v, base)

    def coordinate(self, base: Params) -> float:
        if self.from_param is not None:
            return self.from_param(base)
        return float(base.flat()[self.param])


def _kappa_to_phi(kappa: float, p: Params) -> float:
    return p.asmo.K1 * p.drive.T_s / kappa


def _phi_to_kappa(p: Params) -> float:
    return p.asmo.K1 * p.drive.T_s / p.asmo.Phi


def _asmo_rules(p: Params) -> str | None:
    lam0 = p.asmo.lambda0_ratio * p.motor.eta
    cap = p.asmo.K1 / (4.0 * p.asmo.Phi)
    if not lam0 <= cap:
        return (
            f"ASMO bandwidth clamp (R4): floor lambda0 = lambda0_ratio*eta = {lam0:.4g} 1/s "
            f"exceeds the cap K1/(4 Phi) = {cap:.4g} rad/s"
        )
    return None


def _luenberger_rules(p: Params) -> str | None:
    m, lu = p.motor, p.luenberger
    k_max = (m.a1 + m.eta) / m.a_s
    if not lu.k < k_max:
        return (
            f"Luenberger sign condition (L5): k = {lu.k:.4g} must be < (a_1 + eta)/a_s = "
            f"{k_max:.4g} for this motor"
        )
    w_sl = m.R_r * m.T_rated / (1.5 * m.n_p * p.psi_r_nom**2)
    if not lu.w_lambda > w_sl:
        return (
            f"Luenberger sign condition (L5): w_lambda = {lu.w_lambda:.4g} rad/s must exceed "
            f"the rated slip frequency {w_sl:.4g} rad/s"
        )
    return None


_RULES: dict[str, Callable[[Params], str | None]] = {
    "asmo": _asmo_rules,
    "luenberger": _luenberger_rules,
}


@dataclass(frozen=True)
class Space:
    """The search space of one observer (see the module docstring)."""

    observer: str
    dims: tuple[Dim, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dims)

    @property
    def params(self) -> tuple[str, ...]:
        return tuple(d.param for d in self.dims)

    def values(self, u: Sequence[float]) -> dict[str, float]:
        """Coordinate values (by dim name) at u in the unit cube."""
        return {d.name: d.value(x) for d, x in zip(self.dims, u)}

    def overrides(self, u: Sequence[float], base: Params) -> dict[str, Any]:
        """The parameter overrides (flat names) of the candidate at u."""
        return {d.param: d.param_value(d.value(x), base) for d, x in zip(self.dims, u)}

    def start(self, base: Params) -> np.ndarray:
        """The unit coordinates of a parameter set (the defaults: the start point)."""
        return np.array([d.unit(d.coordinate(base)) for d in self.dims])

    def check(self, overrides: dict[str, Any], bases: Iterable[Params]) -> str | None:
        """None, or the first rule the candidate breaks (one line naming it)."""
        for k, v in overrides.items():
            try:
                check_value(k, v)
            except ParameterError as exc:
                return f"parameter rule: {exc}"
        rule = _RULES.get(self.observer)
        for b in bases:
            try:
                p = Params.from_flat({**b.flat(), **overrides})
            except ParameterError as exc:
                return f"parameter rule: {exc}"
            msg = rule(p) if rule is not None else None
            if msg:
                return msg
        return None


def _d(name: str, lo: float, hi: float, doc: str, log: bool = True) -> Dim:
    return Dim(name, f"estimator.{name}", lo, hi, log, doc)


SPACES: dict[str, Space] = {
    "asmo": Space(
        "asmo",
        (
            Dim(
                "kappa",
                "estimator.Phi",
                0.1,
                0.9,
                True,
                "K1*T_s/Phi, the current SMO's gain per sample inside the layer (condition 2: < 1)",
                _kappa_to_phi,
                _phi_to_kappa,
            ),
            _d("lambda0_ratio", 1.0, 16.0, "flux-error pole of (13) and bandwidth floor, x eta"),
            _d("ripple_rpm", 0.1, 5.0, "target RMS of the noise ripple (R4), rpm"),
            _d("i_noise", 0.01, 0.25, "prior of the noise estimate (R1), A rms per phase"),
            _d("tau_noise", 0.01, 1.0, "averaging time of the noise estimate (R1), s"),
            _d("w_n", TWO_PI * 1.0, TWO_PI * 20.0, "corner of the R_s projection (R2), rad/s"),
        ),
    ),
    "luenberger": Space(
        "luenberger",
        (
            _d("luen_k", 1.05, 1.85, "observer poles at k x the motor's (L4)"),
            _d("luen_w_lambda", TWO_PI * 2.5, TWO_PI * 40.0, "saturation of the rotation (L5)"),
            _d("luen_w_s", 100.0, 5000.0, "speed-law rate (L6), rad/s"),
            _d("luen_rho_p", 0.005, 2.0, "speed-law proportional share (L6)"),
        ),
    ),
    "ekf": Space(
        "ekf",
        (
            _d("ekf_v_noise", 0.1, 20.0, "voltage model error over a sample (E5), V rms"),
            _d("ekf_eta_noise", 0.002, 1.0, "flux model error as a relative eta error (E5)"),
            _d("ekf_a_noise", 0.05, 20.0, "speed random walk, x rated acceleration (E5)"),
        ),
    ),
    "smo": Space(
        "smo",
        (
            _d("smo_g", 0.5, 2.0, "fixed flux gain g (10)"),
            _d("smo_w_i", 300.0, 50000.0, "integral rate at the rated point (T2), rad/s"),
            _d("smo_rho_p", 0.0, 0.5, "one-sample loop gain of K_p (T2)", log=False),
        ),
    ),
    "mras": Space(
        "mras",
        (
            _d("mras_w_c", TWO_PI * 0.2, TWO_PI * 10.0, "LPI / high-pass corner, rad/s"),
            _d("mras_alpha_w", 15.0, 1500.0, "speed-loop bandwidth K_p, 1/s"),
        ),
    ),
}


def space_for(observer: str) -> Space:
    """The search space of ``observer`` (a one-line error for an unknown name)."""
    if observer not in SPACES:
        raise ParameterError(
            f"--observer = {observer!r}: no search space; one of {', '.join(SPACES)}"
        )
    return SPACES[observer]


def check_boxes() -> list[str]:
    """Every box end against its parameter's rule (for the tests): the problems found."""
    bad = []
    for sp in SPACES.values():
        for d in sp.dims:
            if d.param not in SPECS:
                bad.append(f"{sp.observer}.{d.name}: {d.param} is not a parameter")
                continue
            if d.to_param is not None:
                continue  # derived (kappa): its rule is condition 2, checked per candidate
            for v in (d.lo, d.hi):
                try:
                    check_value(d.param, v)
                except ParameterError as exc:
                    bad.append(f"{sp.observer}.{d.name}: box end {v}: {exc}")
    return bad

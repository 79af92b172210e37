"""Search spaces of ``imdrive tune``: each observer's normalised parameters, log-scaled,
and the rules a candidate must keep before it runs.

Every coordinate is a normalised quantity from which the observer's gains follow with the
motor data (docs/design.md §3.7 for the ASMO, §4 for the baselines), so a value found on
one motor means the same on another. A :class:`Dim` maps the unit interval onto its box
[lo, hi] (geometrically with ``log``, the default; linearly for a coordinate whose box
starts at 0); every box lies inside the parameter's rule in ``core.params.SPECS``
(tested). Not searched: the adaptation gate (common to every observer), and each current
SMO's ``K1``, ``tau_z`` and each speed law's flux floor ``psi_min`` (every observer's own
parameters since issue 17: searching one moves no other observer).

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

Each observer declares its coordinates (:class:`~imdrive_ros.core.observers.spec.Dim`)
and its rules in its own module (``SPEC.tune``, ``SPEC.tune_rule``); this module makes the
spaces of them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.observers.spec import Dim, dim
from imdrive_ros.core.params import SPECS, Params, check_value
from imdrive_ros.core.registry import TUNABLE, estimator_info

__all__ = ["SPACES", "Dim", "Space", "check_boxes", "dim", "space_for"]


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
        rule = estimator_info(self.observer).spec().tune_rule
        for b in bases:
            try:
                p = Params.from_flat({**b.flat(), **overrides})
            except ParameterError as exc:
                return f"parameter rule: {exc}"
            msg = rule(p) if rule is not None else None
            if msg:
                return msg
        return None


# each observer's space, from its spec (core/observers/<module>.py: ``SPEC.tune``)
SPACES: dict[str, Space] = {n: Space(n, estimator_info(n).spec().tune) for n in TUNABLE}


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

"""What an observer module declares about itself, once: its :class:`ObserverSpec`.

Each observer module under ``core/observers/`` ends its kernels with one ``SPEC`` and
builds its class on it (``class X(ObserverBase, spec=SPEC)``). Everything else reads the
specs: the registry (name, label, needs the measured speed, compared by default: the
light table :mod:`._index`, generated), the fused loops' dispatch (:mod:`.blocks`,
generated), the stability maps (the dynamic state fields and the hooks for what an
observer must set or leave out there: its frozen noise estimate, its speed bandwidth, its
idle fields), ``imdrive tune`` (the search
space and its rules) and the CLI's observer choices. ``python -m
imdrive_ros.core.observers.generate`` writes the generated files from the specs; a test
checks they are current (docs/design.md, "Adding an observer").

This module is light: it imports no kernels (numba), so the registry and the parameters
can describe the observers without loading them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from .._kernels import Layout
    from ..groups import Group
    from ..params import Params


@dataclass(frozen=True)
class Field:
    """A dynamic field of a kernel's state layout (the linearised maps of
    analysis/stability): ``name`` (``i`` = ``i_re``/``i_im`` for the complex kinds), ``kind``
    ("vec": a stationary-frame vector, rotated into the synchronous frame; "pair": a
    rotation-invariant complex; "real"), and the size of a typical value (finite-difference
    steps are 1e-6 of it)."""

    name: str
    kind: str
    scale: float


@dataclass(frozen=True)
class Dim:
    """One coordinate of an observer's search space (``imdrive tune``): its box [lo, hi]
    (``log``: geometric) and the parameter (flat name) it sets.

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


def dim(name: str, lo: float, hi: float, doc: str, log: bool = True) -> Dim:
    """A coordinate that is the parameter ``estimator.<name>`` itself."""
    return Dim(name, f"estimator.{name}", lo, hi, log, doc)


# dynamic fields of a parameter set: (the fields, {left-out field: why})
FieldsOf = Callable[["Params"], tuple[list[Field], dict[str, str]]]
# the stability maps' hooks (ObserverSpec): (st, c, sigma_i) -> None, the noise estimate
# frozen in place; (st, c, |psi|) -> w_b; (c, w_e, T) -> {idle dynamic field: why}
FreezeNoise = Callable[["np.ndarray", "np.ndarray", float], None]
SpeedBandwidth = Callable[["np.ndarray", "np.ndarray", float], float]
IdleFields = Callable[["np.ndarray", float, float], dict[str, str]]
# (st, params, w_e, psi_r) -> {state field: its steady value}: the state a linearisation
# starts from where the plain match with the plant does not give it (e.g. a filter's)
SteadyState = Callable[["np.ndarray", "Params", float, complex], dict[str, complex]]


@dataclass(frozen=True)
class ObserverSpec:
    """One observer, as its module declares it (module docstring).

    ``correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)`` and ``predict_block(st, c,
    g, gc, v_re, v_im)`` are its compiled block kernels (observers/base.py); ``st`` and
    ``c`` are laid out by ``state_layout`` and ``const_layout``. ``dynamic_fields``: the
    state fields the linearised map (analysis/stability/linear.py) perturbs, None for an
    observer without one; ``no_closed_loop``: why the closed-loop map cannot carry its
    state ("": it can; the EKF's covariance it cannot). ``tune``: its search space, ``tune_rule`` the stability
    conditions a candidate must keep (a one-line reason, or None).

    The stability maps' hooks, each None for an observer with nothing of the kind (the
    baselines): ``freeze_noise(st, c, sigma_i)`` freezes an adaptive noise estimate in a
    state and constant vector, in place, at sigma_i (A rms per phase; 0: noise free), the
    maps' ``sigma_i`` (None: the observer has no noise level to freeze);
    ``speed_bandwidth(st, c, psi_abs)`` the speed estimate's bandwidth (rad/s) the
    correction computes from that state at |psi_hat| = psi_abs (None: the maps report
    nan); ``idle_fields(c, w_e, T)`` the dynamic fields a step cannot move at a steady
    point of stator frequency w_e (electrical rad/s) and torque T (N m) under the
    constants c, each with why (they are left out of the maps: a neutral mode otherwise;
    None: none); ``steady_state(st, params, w_e, psi_r)`` marks the state vector ``st``
    as running (in place) and returns the steady values of the fields the linearised map's
    start cannot take from the plant alone, at stator frequency w_e and rotor flux psi_r
    (synchronous frame; None: the plant's match is the whole start). ``params``: its
    parameter group (a :class:`~..groups.Group` declared in its module; ``Params.<name>``;
    None: it has none), which the generator copies into :mod:`..observer_params`.
    ``noise_prior(params)``: the current noise (A rms per phase) it is designed for, the
    maps' second ``sigma_i`` beside 0 (with ``freeze_noise``); ``estimates_R_r(params)``:
    whether it adapts R_r with these parameters, even where the estimate does not move
    (None: when its R_r estimate varies); ``covariance``: its state vector ends with the
    covariance of its layout's fields (an EKF's P, nx x nx), which the linearised map
    carries as its upper triangle."""

    name: str  # estimator.type
    label: str  # how tables and plots name it
    needs_speed: bool  # true: runs on the measured speed (sensored drives only)
    compared: bool  # one of the observers `imdrive compare` runs by default
    cls: str  # its class's name in its module
    state_layout: Layout
    const_layout: Layout
    correct_block: Any
    predict_block: Any
    dynamic_fields: FieldsOf | None = None
    no_closed_loop: str = ""
    tune: tuple[Dim, ...] = ()
    tune_rule: Callable[[Params], str | None] | None = field(default=None, compare=False)
    freeze_noise: FreezeNoise | None = field(default=None, compare=False)
    speed_bandwidth: SpeedBandwidth | None = field(default=None, compare=False)
    idle_fields: IdleFields | None = field(default=None, compare=False)
    steady_state: SteadyState | None = field(default=None, compare=False)
    params: type[Group] | None = None
    noise_prior: Callable[[Params], float] | None = field(default=None, compare=False)
    estimates_R_r: Callable[[Params], bool] | None = field(default=None, compare=False)
    covariance: bool = False

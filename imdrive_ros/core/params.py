"""Parameters: each one declared once, as a field of its group with its rule and description.

Parameter files are ROS 2 parameter files (``/**: ros__parameters:``), nested
(``motor: {R_s: 1.54}``) or dotted (``motor.R_s: 1.54``). The complete defaults are the
seed-motor file ``config/seed_motor.yaml``; any other file overlays them. The values live
only in the YAML files.

Declaration: every parameter is one dataclass field (name, type annotation, and
:func:`~.groups.par` with its rule and description; :mod:`.groups`). From these fields come the validated
dataclasses, the table :data:`SPECS` (flat name -> :class:`Spec`; :func:`check_value`
validates against it and the ROS nodes turn it into parameter descriptors), the flat names
of files and bags and the text of :meth:`Params.to_yaml`.

Groups: ``motor``, ``drive``, ``inverter``, ``controller``, the common estimator settings
``estimator`` (type, voltage source, adaptation gate), declared here, and one group per
observer (``asmo``, ``mras``, ``luenberger``, ``ekf``, ``smo``: the registry's names),
declared in the observer's module and copied by the generator into
:mod:`.observer_params`, which this module reads (no kernels loaded). The flat names
in files and bags are those of the contract: a group's prefix plus the field name, e.g.
``params.asmo.K1`` is ``estimator.K1`` and ``params.mras.w_c`` is ``estimator.mras_w_c``.

Rules between parameters: the motor's own (L_m < L_s, L_m <= L_r) when a
:class:`MotorParams` is made, so that a plant changed during a run is checked too; every
other one (gain condition 2, the noise averaging time) in its group's
:meth:`~.groups.Group.check`, which :meth:`Params.__post_init__` calls.

Derived quantities (sigma, time constants, controller gains) are computed from these
values by the formulas of docs/design.md (§1, §2), never stored twice.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, get_type_hints

import yaml

from . import groups
from . import observer_params as obs
from .config import PathLike, default_config_dir, read_text, safe_yaml, yaml_error
from .errors import ParameterError
from .groups import Group, Spec, nonneg, par, pos
from .registry import ESTIMATORS
from .rules import number, shown

# --------------------------------------------------------------------------- groups


@dataclass(frozen=True)
class MotorParams(Group):
    """T-equivalent circuit and mechanics (§1): what controller and estimators believe.
    Derived constants as properties."""

    prefix = "motor."
    R_s: float = pos("stator resistance, ohm")
    R_r: float = pos("rotor resistance referred to the stator, ohm")
    L_s: float = pos("stator self-inductance, H")
    L_r: float = pos("rotor self-inductance, H")
    L_m: float = pos("magnetising inductance, H (L_m < L_s, L_m <= L_r)")
    n_p: int = par("pole pairs", lo=1, hi=64)
    J: float = pos("inertia of motor and load, kg m^2")
    B: float = nonneg("viscous friction, N m s/rad")
    n_rated: float = pos("rated speed, rpm (per-unit base of scenarios)")
    T_rated: float = pos("rated torque, N m (per-unit base of scenarios)")

    def __post_init__(self) -> None:
        Group.__post_init__(self)
        if not self.L_m < self.L_s:
            raise ParameterError(f"motor.L_m = {self.L_m!r}: must be < motor.L_s = {self.L_s!r}")
        if not self.L_m <= self.L_r:
            raise ParameterError(f"motor.L_m = {self.L_m!r}: must be <= motor.L_r = {self.L_r!r}")

    @property
    def sigma(self) -> float:
        return 1.0 - self.L_m**2 / (self.L_s * self.L_r)

    @property
    def sigma_L_s(self) -> float:
        return self.sigma * self.L_s

    @property
    def eta(self) -> float:
        """eta = R_r / L_r = 1/T_r."""
        return self.R_r / self.L_r

    @property
    def b(self) -> float:
        """b = 1/(sigma L_s), eq. (1)."""
        return 1.0 / self.sigma_L_s

    @property
    def c(self) -> float:
        """c = L_m/(sigma L_s L_r), eq. (1)."""
        return self.L_m / (self.sigma_L_s * self.L_r)

    @property
    def a_s(self) -> float:
        """R_s/(sigma L_s), the stator part of a1."""
        return self.R_s / self.sigma_L_s

    @property
    def a1(self) -> float:
        """a1 = R_s/(sigma L_s) + c·L_m·eta, eq. (1)."""
        return self.a_s + self.c * self.L_m * self.eta

    @property
    def k_T(self) -> float:
        """(3/2)·n_p·L_m/L_r, eq. (3)."""
        return 1.5 * self.n_p * self.L_m / self.L_r

    @property
    def w_m_rated(self) -> float:
        return self.n_rated * math.pi / 30.0


@dataclass(frozen=True)
class DriveParams(Group):
    """Drive timing and plant integration."""

    prefix = "drive."
    T_s: float = par("control / sampling period, s", lo=1e-6, hi=1e-2)
    plant_substeps: int = par("RK4 substeps of the plant per period", lo=1, hi=64)

    @property
    def T_s_ns(self) -> int:
        """Sample period in integer nanoseconds; stamps are k·T_s_ns (docs/design.md §7)."""
        return int(round(self.T_s * 1e9))


@dataclass(frozen=True)
class InverterParams(Group):
    prefix = "inverter."
    V_dc: float = pos("DC-link voltage, V")
    t_d: float = nonneg("dead time, s (voltage error V_dc*t_d/T_s per pole)", hi=1e-5)
    V_on: float = nonneg("device on-state drop, V", hi=10.0)
    i_band: float = pos("current band around zero where the dead-time sign is linear, A")
    trip_ratio: float = par(
        "over-current trip level as a multiple of controller.I_max", lo=1.0, lo_open=True, hi=10.0
    )

    @property
    def V_max(self) -> float:
        """Linear-range (SVPWM) voltage limit V_dc/sqrt(3), peak."""
        return self.V_dc / math.sqrt(3.0)


@dataclass(frozen=True)
class ControllerParams(Group):
    """DSFOC controller (§2); its gains follow from these bandwidths."""

    prefix = "controller."
    psi_s_nom: float = pos("stator-flux reference, Wb peak")
    I_max: float = pos("current-reference limit, A peak")
    alpha_s: float = pos("speed-loop bandwidth alpha_s, rad/s")
    alpha_i: float = pos("speed-loop integral bandwidth alpha_i (design: alpha_s/4), rad/s")
    alpha_psi: float = pos("flux-loop bandwidth, rad/s")
    alpha_c: float = pos("current-loop bandwidth, rad/s")
    T_max_pu: float = pos("torque-reference limit, multiple of motor.T_rated")
    pullout_margin: float = par("fraction of the pull-out torque allowed", lo=0.1, hi=1.0)
    psi_ramp: float = nonneg("stator-flux reference ramp time at start-up, s")
    t_magnetise: float = nonneg("torque held at zero from the start for this time, s")
    delay: int = par("computation delay in samples (1 = DSP-like default, 0 = ideal)", lo=0, hi=1)
    angle_advance: float = nonneg(
        "rotation of the voltage by angle_advance*T_s*w_e (1.5 compensates delay + ZOH)", hi=3.0
    )
    dead_time_comp: bool = par(
        "add the dead-time voltage (by measured current sign) to the command"
    )
    field_weakening: bool = par("psi_s_ref = min(psi_s_nom, k_u*V_max/|w_e|)")
    k_u: float = par("field-weakening voltage margin", lo=0.5, hi=1.0)
    psi_ripple: float = par(
        "flux-reference ripple amplitude, fraction of psi_s_ref (R_r identification; 0 = off)",
        lo=0.0,
        hi=0.3,
    )
    psi_ripple_hz: float = pos("flux-reference ripple frequency, Hz")
    flux_source: str = par(
        "orientation flux: the estimator's psi_r_hat or the "
        "controller's own current model on its speed feedback",
        choices=("estimator", "internal"),
    )


@dataclass(frozen=True)
class EstimatorParams(Group):
    """Estimator selection and the settings every observer shares (the gate of §3.6)."""

    prefix = "estimator."
    type: str = par("estimator run beside / for the controller", choices=tuple(ESTIMATORS))
    voltage_source: str = par("voltage fed to the estimator", choices=("command", "applied"))
    psi_gate: float = par("adaptation gate, fraction of the nominal rotor flux", lo=0.05, hi=0.95)
    gate_hysteresis: float = par("gate hysteresis, fraction of the gate level", lo=0.0, hi=0.5)
    gate_hold: float = nonneg("time the flux must stay above the gate before it opens, s")


# --------------------------------------------------------------------------- the set


@dataclass(frozen=True)
class Params:
    """The complete, validated parameter set of a run."""

    motor: MotorParams
    drive: DriveParams
    inverter: InverterParams
    controller: ControllerParams
    estimator: EstimatorParams
    # --- generated from the observer specs (python -m imdrive_ros.core.observers.generate): do not edit
    asmo: obs.AsmoParams
    mras: obs.MrasParams
    luenberger: obs.LuenbergerParams
    ekf: obs.EkfParams
    smo: obs.SmoParams
    # --- end of the generated table

    def __post_init__(self) -> None:
        """The rules that tie parameters together (besides the motor's own): each group's
        :meth:`~.groups.Group.check` (gain condition 2, the noise averaging time, ...)."""
        for f in fields(self):
            getattr(self, f.name).check(self)

    @classmethod
    def from_flat(cls, flat: Mapping[str, Any]) -> Params:
        """Build from a flat dotted mapping that holds every name of :data:`SPECS`."""
        groups: dict[str, dict[str, Any]] = {g: {} for g in _GROUPS}
        for name, value in flat.items():
            value = check_value(name, value)
            group, fname = _WHERE[name]
            groups[group][fname] = value
        missing = sorted(set(SPECS) - set(flat))
        if missing:
            raise ParameterError(f"missing parameters: {', '.join(missing)}")
        made: dict[str, Any] = {g: _GROUPS[g](**kw) for g, kw in groups.items()}
        return cls(**made)

    def flat(self) -> dict[str, Any]:
        """``{flat name: value}`` in the order of the params files."""
        return {name: getattr(getattr(self, g), f) for name, (g, f) in _WHERE.items()}

    def to_yaml(self) -> str:
        """The complete parameter set as a ROS 2 params file (stored as imdrive.params)."""
        nested: dict[str, dict[str, Any]] = {}
        for name, value in self.flat().items():
            g, _, f = name.partition(".")
            nested.setdefault(g, {})[f] = value
        return yaml.safe_dump({"/**": {"ros__parameters": nested}}, sort_keys=False)

    @property
    def psi_r_nom(self) -> float:
        """No-load rotor flux for the stator-flux reference: psi_r = (L_m/L_r)·psi_s."""
        return self.motor.L_m / self.motor.L_s * self.controller.psi_s_nom

    def flux_floor2(self, psi_min: float) -> float:
        """(psi_min·psi_r_nom)²: a speed law's squared flux floor (psi_min: its fraction)."""
        return (psi_min * self.psi_r_nom) ** 2


# The tables derived from the declarations: the group classes by attribute of Params, each
# flat name's (group, field) in the order of the params files, and each flat name's Spec.
_GROUPS: dict[str, type[Group]] = {f.name: get_type_hints(Params)[f.name] for f in fields(Params)}


def _declarations() -> tuple[dict[str, tuple[str, str]], dict[str, Spec]]:
    first: list[tuple[str, tuple[str, str]]] = []
    last: list[tuple[str, tuple[str, str]]] = []
    specs: dict[str, Spec] = {}
    for g, cls in _GROUPS.items():
        hints = get_type_hints(cls)
        for f in fields(cls):
            name = cls.prefix + f.name
            specs[name] = Spec(hints[f.name], f.metadata["description"], **f.metadata["rule"])
            (last if f.metadata["after_baselines"] else first).append((name, (g, f.name)))
    where = dict(first + last)
    return where, {name: specs[name] for name in where}


_WHERE, SPECS = _declarations()
"""SPECS: every parameter's flat name -> :class:`Spec`, in the order of the params files."""


# --------------------------------------------------------------------------- validation


def check_value(name: str, value: Any, spec: Spec | None = None) -> Any:
    """Validate one value against its rule, :data:`SPECS` ``[name]`` or ``spec`` (a name
    outside the table, e.g. a node's own parameter); return it converted to its type."""
    spec = SPECS.get(name) if spec is None else spec
    if spec is None:
        known = sorted(k for k in SPECS if k.split(".")[0] == name.split(".")[0])
        raise ParameterError(
            f"{name} = {shown(value)}: unknown parameter (known in this group: "
            f"{', '.join(known) or ', '.join(sorted(SPECS))})"
        )
    rule = spec.rule()
    if spec.kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{name} = {shown(value)}: must be {rule}")
        return value
    if spec.kind is str:
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise ParameterError(f"{name} = {shown(value)}: must be {rule}")
        return value
    return number(
        name,
        value,
        kind=spec.kind,
        rule=rule,
        lo=spec.lo,
        lo_open=spec.lo_open,
        hi=spec.hi,
        hi_open=spec.hi_open,
    )


groups.validate = check_value  # every group's values checked against the table (groups.py)


# --------------------------------------------------------------------------- files and text


def _nest_keys(tree: Mapping[str, Any], prefix: str = "", where: str = "") -> dict[str, Any]:
    """Flatten nested and dotted keys into one dotted mapping; a name given twice (a nested
    and a dotted key of one section) is refused (``where`` prefixes the message)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            for k, v in _nest_keys(value, name + ".", where).items():
                if k in out:
                    _twice(where, k, v)
                out[k] = v
        else:
            if name in out:
                _twice(where, name, value)
            out[name] = value
    return out


def _twice(where: str, name: str, value: Any) -> None:
    raise ParameterError(
        f"{where}{name} = {shown(value)}: given twice in one section (as a nested and a "
        "dotted key); give it once"
    )


def overlay_yaml(flat: Mapping[str, Any], header: str = "") -> str:
    """A ROS 2 params file (a ``--params`` overlay) holding the dotted ``flat`` values,
    nested by group, with ``header`` as leading comment lines."""
    nested: dict[str, dict[str, Any]] = {}
    for k, v in flat.items():
        g, _, f = k.partition(".")
        nested.setdefault(g, {})[f] = v
    body = yaml.safe_dump({"/**": {"ros__parameters": nested}}, sort_keys=False)
    return "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines()) + body


def parse_params_sections(text: str, source: str = "<text>") -> dict[str, dict[str, Any]]:
    """A ROS 2 params file text by section: ``{node key: {dotted name: value}}`` in file
    order, the key fully qualified as rcl does (``controller`` reads ``/controller``)."""
    try:
        doc = safe_yaml(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{source}: not valid YAML ({yaml_error(exc)})") from None
    if not isinstance(doc, Mapping) or not doc:
        raise ParameterError(f"{source}: not a ROS 2 params file (want '/**: ros__parameters:')")
    sections: dict[str, dict[str, Any]] = {}
    for node, section in doc.items():
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ParameterError(f"{source}: section {node!r} has no 'ros__parameters' mapping")
        body = section["ros__parameters"] or {}
        if not isinstance(body, Mapping):
            raise ParameterError(f"{source}: {node}.ros__parameters is not a mapping")
        key = str(node) if str(node).startswith("/") else f"/{node}"
        sections.setdefault(key, {}).update(_nest_keys(body, where=f"{source}: "))
    return sections


def parse_params_text(text: str, source: str = "<text>") -> dict[str, Any]:
    """Read a ROS 2 params file text into a flat ``{dotted name: value}`` dict.

    Accepts ``/**`` and node-name sections (all merged in file order; for what one node
    gets, see :func:`load_node_params`).
    """
    return _merged(parse_params_sections(text, source))


def _merged(sections: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Every section's values in one flat dict, later sections winning (file order)."""
    flat: dict[str, Any] = {}
    for body in sections.values():
        flat.update(body)
    return flat


def read_params_file(path: PathLike) -> dict[str, Any]:
    """:func:`parse_params_text` of a file (read by :mod:`.config`)."""
    return parse_params_text(_params_file_text(path), str(path))


def read_whole_params_file(path: PathLike, where: str) -> dict[str, Any]:
    """:func:`read_params_file` of a file whose values every block takes (a sweep or tune
    case runs one parameter set for the whole drive): a section of one node (``/controller``)
    is refused, naming ``where`` and the section, since the network gives it to that node
    alone and a case cannot."""
    sections = parse_params_sections(_params_file_text(path), str(path))
    nodes = [k for k in sections if k not in ALL_NODES]
    if nodes:
        raise ParameterError(
            f"{where} = {path}: section {nodes[0]} applies to one node, and a case runs one "
            "parameter set for every block: put its values under /** (or run the node "
            "network, imdrive launch, which gives each node its section)"
        )
    return _merged(sections)  # /** and /* only


def _params_file_text(path: PathLike) -> str:
    try:
        return read_text(path)
    except OSError as exc:
        raise ParameterError(f"params file {path}: {exc.strerror}") from None


def load_params(
    *sources: PathLike | Mapping[str, Any] | None, defaults_text: str | None = None
) -> Params:
    """Defaults (``config/seed_motor.yaml``) overlaid by each source in order.

    A source is a path, or a dict of dotted overrides. ``defaults_text`` replaces the
    default file (used by tests). Every section of a file is applied (a node's too); the
    parameters of one node, as the node network gives them, are :func:`load_node_params`.
    """
    if defaults_text is None:
        flat = read_params_file(default_config_dir() / "seed_motor.yaml")
    else:
        flat = parse_params_text(defaults_text, "<defaults>")
    for src in sources:
        if src is None:
            continue
        if isinstance(src, Mapping):
            flat.update(_nest_keys(src))
        else:
            flat.update(read_params_file(src))
    return Params.from_flat(flat)


ALL_NODES = ("/**", "/*")  # the wildcard sections that apply to every node (root namespace)


def load_node_params(
    nodes: tuple[str, ...],
    *sources: PathLike | Mapping[str, Any] | None,
    base: Mapping[str, Any] | None = None,
) -> dict[str, Params]:
    """The parameters of each node of ``nodes`` (in the root namespace) as the ROS 2 node
    network gives them: the sections of the defaults and of the files merged by section
    key across files (``--params-file`` in order: a later file's value of a key replaces
    an earlier one's), then a node gets, in the order the keys first appear, the sections
    ``/**``, ``/*`` and ``/<node>``; dicts of dotted overrides (``-p``) come last, for every
    node. A section of another node (``/recorder``) is no block's. ``base``: a whole
    parameter set (a recording's ``imdrive.params``) given to every node as the first
    ``--params-file`` after the defaults. (docs/design.md §7.3.)"""
    files: list[PathLike] = [default_config_dir() / "seed_motor.yaml"]
    files += [s for s in sources if s is not None and not isinstance(s, Mapping)]
    layers = [parse_params_sections(_params_file_text(f), str(f)) for f in files]
    if base is not None:
        layers.insert(1, {ALL_NODES[0]: _nest_keys(base)})
    merged: dict[str, dict[str, Any]] = {}
    for sections in layers:
        for key, body in sections.items():
            merged.setdefault(key, {}).update(body)
    out: dict[str, Params] = {}
    for node in nodes:
        flat: dict[str, Any] = {}
        for key, body in merged.items():
            if key in ALL_NODES or key == f"/{node}":
                flat.update(body)
        for s in sources:
            if isinstance(s, Mapping):
                flat.update(_nest_keys(s))
        try:
            out[node] = Params.from_flat(flat)
        except ParameterError as exc:
            if f"/{node}" not in merged:
                raise
            raise ParameterError(f"section /{node}: {exc}") from None
    return out


BLOCKS = ("plant", "inverter", "controller", "estimator", "scenario")  # nodes with a block


def run_params(blocks: Mapping[str, Params]) -> Params:
    """The parameter set of a run whose blocks have their own (:func:`load_node_params`
    of :data:`BLOCKS`): motor and drive from the plant (the true motor), each other group
    from its block. The blocks must share ``drive.T_s`` and ``controller.delay`` (the
    inverter and the estimator follow the controller's delay), else a ParameterError."""
    for name, get in (
        ("drive.T_s", lambda p: p.drive.T_s),
        ("controller.delay", lambda p: p.controller.delay),
    ):
        values = {node: get(p) for node, p in blocks.items()}
        if len(set(values.values())) > 1:
            given = ", ".join(f"{v!r} for /{n}" for n, v in values.items())
            raise ParameterError(
                f"{name} differs between the nodes ({given}): the nodes must share it "
                "(give it in the /** section)"
            )
    plant, est = blocks["plant"], blocks["estimator"]
    return replace(  # the estimator's groups and every observer's from the estimator
        est,
        motor=plant.motor,
        drive=plant.drive,
        inverter=blocks["inverter"].inverter,
        controller=blocks["controller"].controller,
    )


def params_from_text(text: str, source: str = "imdrive.params") -> Params:
    """Params stored in a bag (possibly only motor.*, drive.T_s, inverter.V_dc) over defaults."""
    return load_params(parse_params_text(text, source))

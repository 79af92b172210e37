"""Parameters: one table of every name with its rule and description, validated dataclasses.

Parameter files are ROS 2 parameter files (``/**: ros__parameters:``), nested
(``motor: {R_s: 1.54}``) or dotted (``motor.R_s: 1.54``). The complete defaults are the
seed-motor file ``config/seed_motor.yaml``; any other file overlays them. The table
:data:`SPECS` holds each name's type, range and description (the ROS nodes turn it into
parameter descriptors); the values live only in the YAML files.

Derived quantities (sigma, time constants, controller gains) are computed from these
values by the formulas of the design note (§1, §2), never stored twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import yaml

from .errors import ParameterError
from .registry import ESTIMATORS


@dataclass(frozen=True)
class Spec:
    """Rule of one parameter: type, bounds (inclusive unless *_open), choices, description."""

    kind: type
    description: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None

    def rule(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.kind is bool:
            return "true or false"
        parts = []
        if self.lo is not None:
            parts.append(("> " if self.lo_open else ">= ") + f"{self.lo:g}")
        if self.hi is not None:
            parts.append(("< " if self.hi_open else "<= ") + f"{self.hi:g}")
        base = "an integer" if self.kind is int else "a finite number"
        return base + (" " + " and ".join(parts) if parts else "")


def _pos(desc: str, hi: float | None = None) -> Spec:
    return Spec(float, desc, lo=0.0, lo_open=True, hi=hi)


def _nonneg(desc: str, hi: float | None = None) -> Spec:
    return Spec(float, desc, lo=0.0, hi=hi)


SPECS: dict[str, Spec] = {
    # Motor: nominal T-equivalent circuit (what controller and estimators believe).
    "motor.R_s": _pos("stator resistance, ohm"),
    "motor.R_r": _pos("rotor resistance referred to the stator, ohm"),
    "motor.L_s": _pos("stator self-inductance, H"),
    "motor.L_r": _pos("rotor self-inductance, H"),
    "motor.L_m": _pos("magnetising inductance, H (L_m < L_s, L_m <= L_r)"),
    "motor.n_p": Spec(int, "pole pairs", lo=1, hi=64),
    "motor.J": _pos("inertia of motor and load, kg m^2"),
    "motor.B": _nonneg("viscous friction, N m s/rad"),
    "motor.n_rated": _pos("rated speed, rpm (per-unit base of scenarios)"),
    "motor.T_rated": _pos("rated torque, N m (per-unit base of scenarios)"),
    # Drive timing and plant integration.
    "drive.T_s": Spec(float, "control / sampling period, s", lo=1e-6, hi=1e-2),
    "drive.plant_substeps": Spec(int, "RK4 substeps of the plant per period", lo=1, hi=64),
    # Inverter.
    "inverter.V_dc": _pos("DC-link voltage, V"),
    "inverter.t_d": _nonneg("dead time, s (voltage error V_dc*t_d/T_s per pole)", hi=1e-5),
    "inverter.V_on": _nonneg("device on-state drop, V", hi=10.0),
    "inverter.i_band": _pos("current band around zero where the dead-time sign is linear, A"),
    "inverter.trip_ratio": Spec(
        float,
        "over-current trip level as a multiple of controller.I_max",
        lo=1.0,
        lo_open=True,
        hi=10.0,
    ),
    # DSFOC controller (§2).
    "controller.psi_s_nom": _pos("stator-flux reference, Wb peak"),
    "controller.I_max": _pos("current-reference limit, A peak"),
    "controller.alpha_s": _pos("speed-loop bandwidth alpha_s, rad/s"),
    "controller.alpha_i": _pos("speed-loop integral bandwidth alpha_i (design: alpha_s/4), rad/s"),
    "controller.alpha_psi": _pos("flux-loop bandwidth, rad/s"),
    "controller.alpha_c": _pos("current-loop bandwidth, rad/s"),
    "controller.T_max_pu": _pos("torque-reference limit, multiple of motor.T_rated"),
    "controller.pullout_margin": Spec(
        float, "fraction of the pull-out torque allowed", lo=0.1, hi=1.0
    ),
    "controller.psi_ramp": _nonneg("stator-flux reference ramp time at start-up, s"),
    "controller.t_magnetise": _nonneg("torque held at zero from the start for this time, s"),
    "controller.delay": Spec(
        int, "computation delay in samples (1 = DSP-like default, 0 = ideal)", lo=0, hi=1
    ),
    "controller.angle_advance": _nonneg(
        "rotation of the voltage by angle_advance*T_s*w_e (1.5 compensates delay + ZOH)", hi=3.0
    ),
    "controller.dead_time_comp": Spec(
        bool, "add the dead-time voltage (by measured current sign) to the command"
    ),
    "controller.field_weakening": Spec(bool, "psi_s_ref = min(psi_s_nom, k_u*V_max/|w_e|)"),
    "controller.k_u": Spec(float, "field-weakening voltage margin", lo=0.5, hi=1.0),
    "controller.psi_ripple": Spec(
        float,
        "flux-reference ripple amplitude, fraction of psi_s_ref (R_r identification; 0 = off)",
        lo=0.0,
        hi=0.3,
    ),
    "controller.psi_ripple_hz": _pos("flux-reference ripple frequency, Hz"),
    "controller.flux_source": Spec(
        str,
        "orientation flux: the estimator's psi_r_hat or the "
        "controller's own current model on its speed feedback",
        choices=("estimator", "internal"),
    ),
    # Estimator selection and common settings.
    "estimator.type": Spec(
        str,
        "estimator run beside / for the controller",
        choices=tuple(ESTIMATORS),
    ),
    "estimator.voltage_source": Spec(
        str, "voltage fed to the estimator", choices=("command", "applied")
    ),
    "estimator.psi_gate": Spec(
        float, "adaptation gate, fraction of the nominal rotor flux", lo=0.05, hi=0.95
    ),
    "estimator.gate_hysteresis": Spec(
        float, "gate hysteresis, fraction of the gate level", lo=0.0, hi=0.5
    ),
    "estimator.gate_hold": _nonneg("time the flux must stay above the gate before it opens, s"),
    # ASMO (design note §3, defaults §3.7)
    "estimator.K1": _pos("current-SMO switching gain K1, A/s (condition 1: >~3e3)"),
    "estimator.Phi": _pos("boundary layer Phi, A (condition 2: 0 < K1/Phi*T_s < 1)"),
    "estimator.flux_gain": Spec(
        str,
        "rotor-flux SMO gain: scheduled = eq. (13), unity = g = 1, "
        "hybrid = g = 1 at low-frequency motoring blended smoothly "
        "into (13) elsewhere (docs/asmo_gain_choice.md)",
        choices=("scheduled", "unity", "hybrid"),
    ),
    "estimator.lambda0_ratio": _pos("flux-error pole of eq. (13), lambda0 = ratio * eta_nom"),
    "estimator.alpha_w": _pos(
        "speed-law bandwidth alpha_w, rad/s: K_pw = alpha_w/c, K_iw = lambda0*K_pw"
    ),
    "estimator.w_n": _pos("projection-gain floor w_n, rad/s (electrical)"),
    "estimator.tau_z": _pos("low-pass of z on the adaptation path, s"),
    "estimator.K_ix": _nonneg("cross-channel gain K_ix (0 = no cross channel)"),
    "estimator.w_fade": _pos("cross-channel fade frequency, rad/s (electrical)"),
    "estimator.tau_leak": _pos("cross-channel leak time constant, s"),
    "estimator.mech_ff": Spec(
        bool, "mechanical feed-forward p(T_e - tau_L - B w_m)/J in the speed law"
    ),
    "estimator.k_tau": _nonneg("load-torque estimate gain on eps_w"),
    "estimator.k_taux": _nonneg("load-torque estimate gain on eps_x"),
    "estimator.psi_min": Spec(
        float, "flux floor of the speed law, fraction of the nominal rotor flux", lo=0.05, hi=1.0
    ),
    "estimator.lambda_eta": _nonneg("rotor-resistance adaptation gain of (16b), 0 = off"),
    "estimator.eta_min": Spec(
        float, "lower clamp of eta_hat, fraction of nominal", lo=0.05, hi=1.0
    ),
    "estimator.eta_max": Spec(
        float, "upper clamp of eta_hat, fraction of nominal", lo=1.0, hi=20.0
    ),
    # load-torque schedule and identification window (docs/asmo_adaptation.md)
    "estimator.k_tau_hi": _nonneg(
        "load-torque gain on eps_w where the speed is observable: "
        "k_tau + max(k_tau_hi - k_tau, 0)*f(|w_e_hat|) (0 = k_tau "
        "everywhere)"
    ),
    "estimator.k_taup": _nonneg(
        "proportional load-torque term k_taup*f(|w_e_hat|)*eps_w in the "
        "mechanical feed-forward (0 = off)"
    ),
    "estimator.w_tau_lo": _pos(
        "schedule f of k_tau_hi/k_taup: 0 below this |w_e_hat|, rad/s (electrical)"
    ),
    "estimator.w_tau_hi": _pos(
        "schedule f of k_tau_hi/k_taup: 1 above this |w_e_hat|, rad/s (electrical; > w_tau_lo)"
    ),
    "estimator.eta_w_min": _nonneg(
        "R_r identification window: adapt eta_hat only while "
        "|w_e_hat| >= eta_w_min, rad/s (0 = always)"
    ),
    "estimator.eta_T_min": _nonneg(
        "R_r identification window: adapt eta_hat only while "
        "|T_e_hat| >= eta_T_min*motor.T_rated (0 = always)"
    ),
    # baselines of design note §4 (estimator.type mras | luenberger | ekf | smo)
    "estimator.mras_w_c": _pos("MRAS: corner of the low-pass integrator and high-pass, rad/s"),
    "estimator.mras_alpha_w": _pos("MRAS: speed-law bandwidth K_p = alpha_w, 1/s (K_i = eta*K_p)"),
    "estimator.luen_k": Spec(
        float, "Luenberger: observer poles at k times the motor poles", lo=1.0, hi=1.85
    ),
    "estimator.luen_w_lambda": _nonneg(
        "Luenberger: regeneration gain modification, rotation "
        "angle atan(sat(w_r_hat, w_lambda)/eta), rad/s "
        "(electrical; 0 = plain Kubota gains)"
    ),
    "estimator.luen_K_p": _nonneg("Luenberger: speed-law proportional gain, rad/s per A"),
    "estimator.luen_K_i": _nonneg("Luenberger: speed-law integral gain, rad/s^2 per A"),
    "estimator.ekf_R": _pos("EKF: current-measurement variance, A^2"),
    "estimator.ekf_q_i": _pos("EKF: process noise of the currents, A^2 per sample"),
    "estimator.ekf_q_psi": _pos("EKF: process noise of the rotor flux, Wb^2 per sample"),
    "estimator.ekf_q_w": _pos("EKF: random walk of w_r, (rad/s)^2 per sample"),
    "estimator.smo_g": _pos("textbook SMO: fixed real flux gain g (K2 = (g - 1) K1/c)"),
    "estimator.smo_K_p": _nonneg("textbook SMO: cross-product law proportional gain"),
    "estimator.smo_K_i": _nonneg("textbook SMO: cross-product law integral gain, 1/s"),
    "estimator.eta_law": Spec(
        str,
        "R_r law regressor: 16b = Im{conj(z_f)(L_m i_s - psi_hat)}; "
        "in_phase = only the part of (L_m i_s - psi_hat) along psi_hat "
        "(needs the flux ripple)",
        choices=("16b", "in_phase"),
    ),
    "estimator.eta_eps_max": _nonneg(
        "R_r identification window: adapt eta_hat only while "
        "|eps_w| <= eta_eps_max, i.e. no speed-estimate transient "
        "(0 = always)"
    ),
    "estimator.eta_rate_max": _nonneg(
        "slew limit of eta_hat in the R_r law, fraction of the "
        "nominal eta per second (0 = no limit)"
    ),
    "estimator.lambda_Rs": _nonneg(
        "on-line R_s estimate from the cross product eps_x, "
        "convergence rate 1/s (0 = off; R_s_hat kept within "
        "0.5-1.5 motor.R_s)"
    ),
    "estimator.Rs_w_max": _pos("R_s estimate only while |w_e_hat| <= Rs_w_max, rad/s (electrical)"),
}


def _nest_keys(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested and dotted keys into one dotted mapping."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_nest_keys(value, name + "."))
        else:
            out[name] = value
    return out


def parse_params_text(text: str, source: str = "<text>") -> dict[str, Any]:
    """Read a ROS 2 params file text into a flat ``{dotted name: value}`` dict.

    Accepts ``/**`` and node-name sections (all merged in file order).
    """
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{source}: not valid YAML ({exc})") from None
    if not isinstance(doc, Mapping) or not doc:
        raise ParameterError(f"{source}: not a ROS 2 params file (want '/**: ros__parameters:')")
    flat: dict[str, Any] = {}
    for node, section in doc.items():
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ParameterError(f"{source}: section {node!r} has no 'ros__parameters' mapping")
        body = section["ros__parameters"] or {}
        if not isinstance(body, Mapping):
            raise ParameterError(f"{source}: {node}.ros__parameters is not a mapping")
        flat.update(_nest_keys(body))
    return flat


def read_params_file(path) -> dict[str, Any]:
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise ParameterError(f"params file {path}: {exc.strerror}") from None
    return parse_params_text(text, str(path))


def check_value(name: str, value: Any, spec: Spec | None = None) -> Any:
    """Validate one value against its rule, :data:`SPECS` ``[name]`` or ``spec`` (a name
    outside the table, e.g. a node's own parameter); return it converted to its type."""
    spec = SPECS.get(name) if spec is None else spec
    if spec is None:
        known = sorted(k for k in SPECS if k.split(".")[0] == name.split(".")[0])
        raise ParameterError(
            f"{name} = {value!r}: unknown parameter (known in this group: "
            f"{', '.join(known) or ', '.join(sorted(SPECS))})"
        )
    rule = spec.rule()
    if spec.kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{name} = {value!r}: must be {rule}")
        return value
    if spec.kind is str:
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise ParameterError(f"{name} = {value!r}: must be {rule}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = " (write floats with a dot, e.g. 1.0e-4)" if isinstance(value, str) else ""
        raise ParameterError(f"{name} = {value!r}: must be {rule}{hint}")
    if spec.kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise ParameterError(f"{name} = {value!r}: must be {rule}")
        value = int(value)
    else:
        value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} = {value!r}: must be {rule}")
    lo, hi = spec.lo, spec.hi
    if lo is not None and (value <= lo if spec.lo_open else value < lo):
        raise ParameterError(f"{name} = {value!r}: must be {rule}")
    if hi is not None and (value >= hi if spec.hi_open else value > hi):
        raise ParameterError(f"{name} = {value!r}: must be {rule}")
    return value


# --------------------------------------------------------------------------- dataclasses


class _Group:
    """Base of the parameter groups: every field validated against SPECS at construction."""

    group = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            check_value(f"{self.group}.{f.name}", getattr(self, f.name))


@dataclass(frozen=True)
class MotorParams(_Group):
    """T-equivalent circuit and mechanics (§1). Derived constants as properties."""

    group = "motor"
    R_s: float
    R_r: float
    L_s: float
    L_r: float
    L_m: float
    n_p: int
    J: float
    B: float
    n_rated: float
    T_rated: float

    def __post_init__(self) -> None:
        _Group.__post_init__(self)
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
    def k_T(self) -> float:
        """(3/2)·n_p·L_m/L_r, eq. (3)."""
        return 1.5 * self.n_p * self.L_m / self.L_r

    @property
    def w_m_rated(self) -> float:
        return self.n_rated * math.pi / 30.0


@dataclass(frozen=True)
class DriveParams(_Group):
    group = "drive"
    T_s: float
    plant_substeps: int

    @property
    def T_s_ns(self) -> int:
        """Sample period in integer nanoseconds; stamps are k·T_s_ns (interfaces.md)."""
        return int(round(self.T_s * 1e9))


@dataclass(frozen=True)
class InverterParams(_Group):
    group = "inverter"
    V_dc: float
    t_d: float
    V_on: float
    i_band: float
    trip_ratio: float

    @property
    def V_max(self) -> float:
        """Linear-range (SVPWM) voltage limit V_dc/sqrt(3), peak."""
        return self.V_dc / math.sqrt(3.0)


@dataclass(frozen=True)
class ControllerParams(_Group):
    group = "controller"
    psi_s_nom: float
    I_max: float
    alpha_s: float
    alpha_i: float
    alpha_psi: float
    alpha_c: float
    T_max_pu: float
    pullout_margin: float
    psi_ramp: float
    t_magnetise: float
    delay: int
    angle_advance: float
    dead_time_comp: bool
    field_weakening: bool
    k_u: float
    psi_ripple: float
    psi_ripple_hz: float
    flux_source: str


@dataclass(frozen=True)
class EstimatorParams(_Group):
    group = "estimator"
    type: str
    voltage_source: str
    psi_gate: float
    gate_hysteresis: float
    gate_hold: float
    K1: float
    Phi: float
    flux_gain: str
    lambda0_ratio: float
    alpha_w: float
    w_n: float
    tau_z: float
    K_ix: float
    w_fade: float
    tau_leak: float
    mech_ff: bool
    k_tau: float
    k_taux: float
    psi_min: float
    lambda_eta: float
    eta_min: float
    eta_max: float
    k_tau_hi: float
    k_taup: float
    w_tau_lo: float
    w_tau_hi: float
    eta_w_min: float
    eta_T_min: float
    mras_w_c: float
    mras_alpha_w: float
    luen_k: float
    luen_w_lambda: float
    luen_K_p: float
    luen_K_i: float
    ekf_R: float
    ekf_q_i: float
    ekf_q_psi: float
    ekf_q_w: float
    smo_g: float
    smo_K_p: float
    smo_K_i: float
    eta_law: str
    eta_eps_max: float
    eta_rate_max: float
    lambda_Rs: float
    Rs_w_max: float


_GROUPS = {
    "motor": MotorParams,
    "drive": DriveParams,
    "inverter": InverterParams,
    "controller": ControllerParams,
    "estimator": EstimatorParams,
}


@dataclass(frozen=True)
class Params:
    """The complete, validated parameter set of a run."""

    motor: MotorParams
    drive: DriveParams
    inverter: InverterParams
    controller: ControllerParams
    estimator: EstimatorParams

    def __post_init__(self) -> None:
        """Rules that tie groups together."""
        e, T_s = self.estimator, self.drive.T_s
        if not e.K1 / e.Phi * T_s < 1.0:
            raise ParameterError(
                f"estimator.K1 = {e.K1!r}, estimator.Phi = {e.Phi!r}: break gain condition 2 "
                f"of the design note (0 < K1/Phi*T_s < 1; here {e.K1 / e.Phi * T_s:.3g} with "
                f"drive.T_s = {T_s!r})"
            )

    @classmethod
    def from_flat(cls, flat: Mapping[str, Any]) -> "Params":
        """Build from a flat dotted mapping that holds every name of :data:`SPECS`."""
        groups: dict[str, dict[str, Any]] = {g: {} for g in _GROUPS}
        for name, value in flat.items():
            value = check_value(name, value)
            group, _, field = name.partition(".")
            groups[group][field] = value
        missing = sorted(set(SPECS) - set(flat))
        if missing:
            raise ParameterError(f"missing parameters: {', '.join(missing)}")
        return cls(**{g: _GROUPS[g](**kw) for g, kw in groups.items()})

    def flat(self) -> dict[str, Any]:
        out = {}
        for g in _GROUPS:
            obj = getattr(self, g)
            for f in fields(obj):
                out[f"{g}.{f.name}"] = getattr(obj, f.name)
        return out

    def to_yaml(self) -> str:
        """The complete parameter set as a ROS 2 params file (stored as imdrive.params)."""
        nested: dict[str, dict[str, Any]] = {}
        for name, value in self.flat().items():
            g, _, f = name.partition(".")
            nested.setdefault(g, {})[f] = value
        return yaml.safe_dump({"/**": {"ros__parameters": nested}}, sort_keys=False)

    @property
    def psi_r_nom(self) -> float:
        """No-load rotor flux for the stator-flux reference: psi_r = (L_m/L_s)·psi_s."""
        return self.motor.L_m / self.motor.L_s * self.controller.psi_s_nom


def load_params(*sources, defaults_text: str | None = None) -> Params:
    """Defaults (``config/seed_motor.yaml``) overlaid by each source in order.

    A source is a path, or a dict of dotted overrides. ``defaults_text`` replaces the
    default file (used by tests).
    """
    if defaults_text is None:
        from .scenario import default_config_dir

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


def params_from_text(text: str, source: str = "imdrive.params") -> Params:
    """Params stored in a bag (possibly only motor.*, drive.T_s, inverter.V_dc) over defaults."""
    return load_params(parse_params_text(text, source))

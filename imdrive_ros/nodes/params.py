"""ROS parameters of the drive nodes, from the core's parameter table.

:func:`declare_drive_params` declares every name of :data:`imdrive_ros.core.params.SPECS`
with a ``ParameterDescriptor`` (:func:`descriptor`: description, the rule as
``additional_constraints``, ``FloatingPointRange`` / ``IntegerRange`` from the bounds; an
open bound ``> lo`` becomes ``nextafter(lo)``), defaults from ``config/seed_motor.yaml``,
and builds the validated :class:`~imdrive_ros.core.params.Params`. So ``--ros-args
--params-file config/X.yaml`` works and a bad value stops the node at start with
``name = value: must be <rule>`` (exit code 2).

A node's own parameters (``lockstep.*``, ``mode``, ``scenario``) get a
:class:`~imdrive_ros.core.params.Spec` of the same kind, and every value, at start or set
while running, is validated by the one core function
:func:`~imdrive_ros.core.params.check_value`. A string-array parameter
(``lockstep.nodes``) is checked by its ROS type alone.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import Any, Literal, Protocol, overload

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from ..core.errors import ParameterError
from ..core.params import SPECS, Params, Spec, check_value, read_params_file
from ..core.rules import number_hint
from ..core.scenario import Scenario, default_config_dir, load_scenario


class ParamNode(Protocol):
    """What :func:`declare` needs of a node: rclpy's declaration and the validation
    callback the node registered (:meth:`DriveNode.on_set_parameters`), removed to read a
    value it refused."""

    def declare_parameter(
        self, name: str, value: Any = None, descriptor: ParameterDescriptor | None = None
    ) -> Parameter: ...

    def remove_on_set_parameters_callback(
        self, callback: Callable[[list[Parameter]], SetParametersResult]
    ) -> None: ...

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult: ...


class ScenarioParamNode(Protocol):
    """What :func:`load_scenario_param` needs: a node parameter and the drive's Params."""

    params: Params

    def node_param(self, name: str, default: Any, description: str, **rule: Any) -> Any: ...


_BIG = sys.float_info.max
_I64 = 2**63 - 1
_ROS_TYPES = {
    float: Parameter.Type.DOUBLE,
    int: Parameter.Type.INTEGER,
    str: Parameter.Type.STRING,
    bool: Parameter.Type.BOOL,
}


def descriptor(spec: Spec) -> ParameterDescriptor:
    """ROS parameter descriptor of a rule: description, rule text and the range."""
    d = ParameterDescriptor(description=spec.description, additional_constraints=spec.rule())
    if spec.lo is None and spec.hi is None or spec.kind not in (int, float):
        return d
    if spec.kind is float:
        lo = -_BIG if spec.lo is None else float(spec.lo)
        hi = _BIG if spec.hi is None else float(spec.hi)
        lo = math.nextafter(lo, math.inf) if spec.lo_open else lo
        hi = math.nextafter(hi, -math.inf) if spec.hi_open else hi
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    else:
        lo = -_I64 if spec.lo is None else int(spec.lo) + int(spec.lo_open)
        hi = _I64 if spec.hi is None else int(spec.hi) - int(spec.hi_open)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


def node_spec(default: Any, description: str, **rule: Any) -> Spec | None:
    """The rule of a node's own parameter from its default's type and ``rule`` (the
    :class:`Spec` fields ``lo``, ``hi``, ``lo_open``, ``hi_open``, ``choices``); None for a
    string array, which its ROS type checks."""
    if isinstance(default, (list, tuple)):
        return None
    return Spec(type(default), description, **rule)


def check(name: str, value: Any, spec: Spec | None = None) -> Any:
    """Validate a value of ``name``: a SPECS name, or a node's own of rule ``spec`` (None
    for a string array: nothing beyond its ROS type). Raises ParameterError."""
    if spec is None and name not in SPECS:
        return list(value)
    return check_value(name, value, spec)


def declare(
    node: ParamNode, name: str, default: Any, spec: Spec | None, description: str = ""
) -> Any:
    """Declare one parameter; a refused value becomes ``ParameterError(name = value: rule)``.

    ``default`` may be a ``Parameter.Type``: then only an override sets the value (None
    without one)."""
    desc = descriptor(spec) if spec is not None else ParameterDescriptor(description=description)
    try:
        return node.declare_parameter(name, default, desc).value
    except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
        value = _refused_value(node, name)
        if value is None:
            value = default
        check(name, value, spec)  # raises the rule's message when it applies
        if spec is None:
            raise ParameterError(f"{name} = {value!r}: refused, must be a string array") from None
        kind = spec.kind.__name__
        hint = number_hint(value, spec.kind)
        raise ParameterError(
            f"{name} = {value!r}: refused, must be {spec.rule()} (type {kind}{hint}; {exc})"
        ) from None


def _refused_value(node: ParamNode, name: str) -> Any:
    """The value the node was given for ``name`` and refused by its type or range.

    rclpy 7.1 has no public getter of a node's parameter overrides (the value is only in
    the exception's text), so the name is declared once more, untyped and unranged, with
    the node's validation callback removed: the node is being refused anyway."""
    node.remove_on_set_parameters_callback(node.on_set_parameters)
    return node.declare_parameter(name, None, ParameterDescriptor(dynamic_typing=True)).value


def declare_drive_params(node: ParamNode) -> Params:
    """Declare every SPECS parameter (defaults: config/seed_motor.yaml) and build Params;
    a name without a default there is set only by a params file (or ``-p``)."""
    defaults = read_params_file(default_config_dir() / "seed_motor.yaml")
    flat = {}
    for name, spec in SPECS.items():
        default = check_value(name, defaults[name]) if name in defaults else _ROS_TYPES[spec.kind]
        value = declare(node, name, default, spec)
        if value is not None:
            flat[name] = value
    return Params.from_flat(flat)


@overload
def load_scenario_param(node: ScenarioParamNode, required: Literal[True] = True) -> Scenario: ...
@overload
def load_scenario_param(node: ScenarioParamNode, required: bool) -> Scenario | None: ...
def load_scenario_param(node: ScenarioParamNode, required: bool = True) -> Scenario | None:
    """Declare ``scenario`` (id of config/scenarios or a file) and load it (not
    ``required``: None when not given)."""
    name = node.node_param(
        "scenario", "", "scenario id of config/scenarios (S1, S5a, ...) or a scenario file path"
    )
    if not name and not required:
        return None
    if not name:
        raise ParameterError(
            "scenario = '': required, a scenario id (S1) or a file path "
            "(--ros-args -p scenario:=S1)"
        )
    p = node.params
    return load_scenario(name, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)

"""Parameter declaration for every node: described parameters, configuration dataclasses <->
parameters, and the refusal of names no node declared.

`declare_dataclass(node, Cls, prefix)` declares one parameter per field of a configuration
made with highway_sim.validation.param: default, description, the valid values in words
(additional_constraints) and, where the field has a lower and an upper bound, the numeric
range, so `ros2 param describe` shows them; `read_dataclass` reads them back into a dict for
`Cls.from_dict` / `Cls(**...)`, whose validation names a bad parameter.
`declare_parameters(node, {name: (default, description)})` declares a plain table.
"""

from __future__ import annotations

import math
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException, ParameterUninitializedException
from rclpy.parameter import Parameter

from highway_sim.validation import FieldSpec, field_specs

_ARRAY_TYPES = {
    bool: Parameter.Type.BOOL_ARRAY,
    int: Parameter.Type.INTEGER_ARRAY,
    float: Parameter.Type.DOUBLE_ARRAY,
    str: Parameter.Type.STRING_ARRAY,
}


def descriptor(
    description: str, dynamic_typing: bool = False, spec: FieldSpec | None = None
) -> ParameterDescriptor:
    """A parameter's descriptor; with `spec`, a configuration field's valid values too.
    dynamic_typing lets any type through to the node's own validation (SimConfig names the
    parameter; rclpy would reject `speed:=30` as an int)."""
    d = ParameterDescriptor(description=description, dynamic_typing=dynamic_typing)
    if spec is None:
        return d
    if spec.rule != spec.type_rule:  # the type itself `ros2 param describe` shows anyway
        d.additional_constraints = spec.rule
    bounds = spec.closed_range()
    if bounds is not None and spec.kind is float:
        low, high = (float(b) for b in bounds)
        d.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    elif bounds is not None and spec.kind is int:
        low = spec.ge if spec.ge is not None else math.floor(spec.gt) + 1
        high = spec.le if spec.le is not None else math.ceil(spec.lt) - 1
        d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return d


def declare_parameters(
    node, specs: dict[str, tuple[Any, str]], dynamic_typing: bool = False
) -> dict[str, Any]:
    """Declare each `name: (default, description)`; returns name -> the value it got."""
    for name, (default, description) in specs.items():
        node.declare_parameter(name, default, descriptor(description, dynamic_typing))
    return {name: node.get_parameter(name).value for name in specs}


def _fields(config, exclude: tuple[str, ...]) -> list[FieldSpec]:
    """The declarable fields; `config` may be an instance, whose values are the defaults
    (e.g. the learner settings a controller configuration chooses)."""
    return [s for s in field_specs(config) if s.name not in exclude and s.kind is not None]


def _declare(node, name: str, spec: FieldSpec, desc: ParameterDescriptor) -> None:
    default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
    if default == [] and not desc.dynamic_typing:
        node.declare_parameter(name, _ARRAY_TYPES[spec.item], desc)  # [] has no type
        return
    try:
        node.declare_parameter(name, default, desc)
    except InvalidParameterValueException:
        if not (desc.floating_point_range or desc.integer_range):
            raise
        # outside the range: declared without it, so the configuration's own check refuses
        # the value with the message every other bad value gets (naming rule and parameter)
        desc.floating_point_range, desc.integer_range = [], []
        node.declare_parameter(name, default, desc)


def declare_dataclass(
    node, cls, prefix: str = "", exclude: tuple[str, ...] = (), dynamic_typing: bool = False
) -> None:
    """One described parameter per field of configuration `cls` (a class or an instance)."""
    owner = cls.__name__ if isinstance(cls, type) else type(cls).__name__
    for spec in _fields(cls, exclude):
        desc = descriptor(spec.doc or f"{owner}.{spec.name}", dynamic_typing, spec)
        _declare(node, prefix + spec.name, spec, desc)


def read_dataclass(node, cls, prefix: str = "", exclude: tuple[str, ...] = ()) -> dict:
    """name -> value of each parameter declare_dataclass declared (lists as tuples; a single
    value where a list is declared, as dynamic typing lets through, as a one-item tuple)."""
    values = {}
    for spec in _fields(cls, exclude):
        try:
            value = node.get_parameter(prefix + spec.name).value
        except ParameterUninitializedException:
            value = spec.default  # an array declared by type alone and not set
        if spec.kind is tuple:
            value = tuple(value) if isinstance(value, list | tuple) else (value,)
        values[spec.name] = value
    return values


# Parameters every rclpy node has without declaring them.
ROS_OWN_PARAMETERS = ("use_sim_time", "start_type_description_service")


def refuse_unknown_parameters(node, see: str = "docs/parameters.md", also=()) -> None:
    """rclpy silently ignores overrides (-p, params files) of undeclared names, so a typo
    (`spead`) would run with the default: raise ValueError naming them. Call it after the
    node has declared every parameter; ``also``: names another node composed in the same
    process declares (a process-wide `-p` reaches every node in it)."""
    overrides = getattr(node, "_parameter_overrides", {})  # rclpy: this node's overrides
    known = set(ROS_OWN_PARAMETERS) | set(also)
    unknown = sorted(n for n in overrides if not node.has_parameter(n) and n not in known)
    if unknown:
        raise ValueError(f"unknown parameter(s) {', '.join(unknown)} (see {see})")

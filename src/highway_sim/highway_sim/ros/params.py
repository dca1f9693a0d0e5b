"""Parameter declaration for every node: described parameters, dataclass <-> parameters, and
the refusal of names no node declared.

`declare_parameters(node, {name: (default, description)})` declares a table and returns the
values; `declare_dataclass(node, Cls, prefix)` declares one parameter per field (default = the
field's default; tuples become arrays); `read_dataclass` reads them back into a dict for
`Cls.from_dict` / `Cls(**...)`, whose validation names the bad parameter.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor


def descriptor(description: str, dynamic_typing: bool = False) -> ParameterDescriptor:
    """A parameter's descriptor. dynamic_typing lets any type through to the node's own
    validation (SimConfig names the parameter; rclpy would reject `speed:=30` as an int)."""
    return ParameterDescriptor(description=description, dynamic_typing=dynamic_typing)


def declare_parameters(
    node, specs: dict[str, tuple[Any, str]], dynamic_typing: bool = False
) -> dict[str, Any]:
    """Declare each `name: (default, description)`; returns name -> the value it got."""
    for name, (default, description) in specs.items():
        node.declare_parameter(name, default, descriptor(description, dynamic_typing))
    return {name: node.get_parameter(name).value for name in specs}


def field_defaults(cls, exclude: tuple[str, ...] = ()) -> dict[str, Any]:
    """name -> default of each field; `cls` may be an instance, whose values are then the
    defaults (e.g. the learner settings a controller config chooses)."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        if not isinstance(cls, type):
            default = getattr(cls, f.name)
        elif f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            continue
        if isinstance(default, tuple):
            default = list(default)
        out[f.name] = default
    return out


def declare_dataclass(node, cls, prefix: str = "", exclude: tuple[str, ...] = ()) -> None:
    owner = cls.__name__ if isinstance(cls, type) else type(cls).__name__
    for name, default in field_defaults(cls, exclude).items():
        node.declare_parameter(
            prefix + name,
            default,
            ParameterDescriptor(description=f"{owner}.{name}"),
        )


def read_dataclass(node, cls, prefix: str = "", exclude: tuple[str, ...] = ()) -> dict:
    values = {}
    for name, default in field_defaults(cls, exclude).items():
        value = node.get_parameter(prefix + name).value
        if isinstance(default, list):
            value = tuple(value)
        values[name] = value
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

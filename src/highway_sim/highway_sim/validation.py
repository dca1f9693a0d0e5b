"""Typed configuration fields and the one validator every configuration uses (no ROS import).

A configuration is a dataclass whose fields are made with `param`: the default, a description
(a leading "[unit]" is the unit) and the valid values (bounds, choices, finiteness). Its
`__post_init__` calls `validate(self, ...)`, which checks every field against its annotation
and that metadata, converts what it may (an int for a float field, an integral float for an
int field, a list for a tuple field) and raises the configuration's own error type naming the
field; only rules that tie several fields together are written out in the class.

    @dataclass
    class Gains:
        k: float = param(2.5, "[1/s] cross-track gain", ge=0.0)
        mode: str = param("fast", "fast | slow", choices=("fast", "slow"))

        def __post_init__(self) -> None:
            validate(self, "Gains.{name} must be {rule}, got {value!r}")

`field_specs(cls)` lists the same facts per field for the ROS parameter descriptors
(highway_sim.ros.params) and for docs/parameters.md (scripts/gen_parameters_doc.py).

Supported annotations: bool, int, float, str, tuple[bool | int | float | str, ...], any of
these `| None`, and a nested dataclass (checked by its own class, skipped here).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any

MESSAGE = "{name}={value!r}: must be {rule}"
_SCALARS = (bool, int, float, str)
_ITEM_NAMES = {bool: "booleans", int: "integers", float: "numbers", str: "strings"}
_META = ("doc", "ge", "gt", "le", "lt", "choices", "finite")  # what param() stores
YAML_BOOLEAN_HINT = (
    ' (YAML reads unquoted off/on/yes/no as booleans: quote it, {name}: "{example}")'
)


def param(
    default: Any = dataclasses.MISSING,
    doc: str = "",
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: Iterable | None = None,
    finite: bool = True,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with its description and valid values. Bounds apply to numbers and
    to each item of a tuple of numbers; `finite=False` lets +-inf through (NaN never)."""
    meta = {
        "doc": doc,
        "ge": ge,
        "gt": gt,
        "le": le,
        "lt": lt,
        "finite": finite,
        "choices": None if choices is None else tuple(choices),
    }
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


class FieldError(ValueError):
    """One field's value is not valid: `rule` says what it must be, `failed` the part of the
    rule it breaks (the type, finiteness, a bound or the choices)."""

    def __init__(self, spec: FieldSpec, value: Any, rule: str, failed: str | None = None):
        super().__init__(f"{spec.name}={value!r}: must be {rule}")
        self.spec, self.value, self.rule = spec, value, rule
        self.failed = rule if failed is None else failed


def _number(value: float) -> str:
    return repr(int(value)) if float(value).is_integer() and abs(value) < 1e15 else repr(value)


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """What one field holds and accepts."""

    name: str
    kind: type | None  # bool, int, float, str, tuple; None: a nested dataclass (not checked)
    item: type | None  # a tuple's item type
    optional: bool  # None is accepted too
    default: Any
    doc: str = ""
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple | None = None
    finite: bool = True
    bounded: bool = dataclasses.field(init=False, repr=False)  # any of ge, gt, le, lt

    def __post_init__(self) -> None:
        bounds = (self.ge, self.gt, self.le, self.lt)
        object.__setattr__(self, "bounded", any(b is not None for b in bounds))

    # ---- text ------------------------------------------------------------------------------
    @property
    def bounds_text(self) -> str:
        """The bounds in words: in [0, 1), > 0, >= 1, <= 0, ... or '' (none)."""
        low = (self.ge, "[", ">=") if self.ge is not None else (self.gt, "(", ">")
        high = (self.le, "]", "<=") if self.le is not None else (self.lt, ")", "<")
        if low[0] is not None and high[0] is not None:
            return f"in {low[1]}{_number(low[0])}, {_number(high[0])}{high[1]}"
        if low[0] is not None:
            return f"{low[2]} {_number(low[0])}"
        if high[0] is not None:
            return f"{high[2]} {_number(high[0])}"
        return ""

    def _scalar_rule(self, kind: type, plural: bool = False) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if kind is bool:
            return "true or false"
        if kind is str:
            return "strings" if plural else "a string"
        if kind is int:
            text = "integers" if plural else "an integer"
        else:
            text = ("finite " if self.finite else "") + ("numbers" if plural else "number")
            text = text if plural else f"a {text}"
        text = f"{text} {self.bounds_text}".rstrip()
        if kind is float and not self.finite:
            low = self.ge is not None or self.gt is not None
            high = self.le is not None or self.lt is not None
            if not (low and high):  # the infinities the bounds leave room for
                text += " or " + ("inf" if low else "-inf" if high else "±inf")
        return text

    @property
    def rule(self) -> str:
        """What a valid value is, in words (the error messages and additional_constraints)."""
        if self.kind is tuple:
            text = self._scalar_rule(self.item, plural=True)
            if self.choices is not None:
                text = f"strings, each {text}"
            text = f"a list of {text}"
        elif self.kind is None:
            return ""
        else:
            text = self._scalar_rule(self.kind)
        return f"None or {text}" if self.optional else text

    def closed_range(self) -> tuple[float, float] | None:
        """(lowest, highest) when the field has a lower and an upper bound (open bounds are
        given as their limit: the exact rule is `rule`)."""
        low = self.ge if self.ge is not None else self.gt
        high = self.le if self.le is not None else self.lt
        return None if low is None or high is None else (low, high)

    @property
    def type_rule(self) -> str:
        """The type alone, in words: "a number", "a list of strings", ..."""
        if self.kind is tuple:
            text = f"a list of {_ITEM_NAMES[self.item]}"
        else:
            text = {
                bool: "true or false",
                int: "an integer",
                float: "a number",
                str: "a string",
                None: "",
            }[self.kind]
        return f"None or {text}" if self.optional else text

    # ---- checking --------------------------------------------------------------------------
    def _in_bounds(self, v: float) -> bool:
        return (
            (self.ge is None or v >= self.ge)
            and (self.gt is None or v > self.gt)
            and (self.le is None or v <= self.le)
            and (self.lt is None or v < self.lt)
        )

    def _scalar(self, v: Any, kind: type, whole: Any, full: bool) -> Any:
        """One value of type `kind` converted; FieldError(whole) when it is not valid (`full`:
        its bounds, choices and finiteness checked too)."""
        failed = None  # the broken part of the rule
        if kind is float:
            if type(v) is not float:  # (the exact type first: the ABC check is slow)
                if isinstance(v, bool) or not isinstance(v, numbers.Real):
                    failed = "a number"
                else:
                    v = float(v)
            if failed is None and full:
                if math.isnan(v) or (self.finite and math.isinf(v)):
                    failed = "a number"
                elif self.bounded and not self._in_bounds(v):
                    failed = self.bounds_text
            if failed == "a number" and self.finite and full:
                failed = "a finite number"
        elif kind is int:
            if type(v) is not int:
                if isinstance(v, float) and v.is_integer():
                    v = int(v)  # YAML's 1e3 and JSON's 3.0 are integers here
                if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                    failed = "an integer"
                else:
                    v = int(v)
            if failed is None and full and self.bounded and not self._in_bounds(v):
                failed = self.bounds_text
        elif kind is bool:
            if not isinstance(v, bool):
                failed = "true or false"
        elif not isinstance(v, str):
            if isinstance(v, bool) and self.kind is str:
                hint = YAML_BOOLEAN_HINT.format(name=self.name, example="on" if v else "off")
                raise FieldError(self, whole, "a string" + hint)
            failed = "a string"
        elif full and self.choices is not None and v not in self.choices:
            failed = self._scalar_rule(str)
        if failed is not None:
            if not full:
                failed = self.type_rule
            elif kind is not self.kind:  # an item of a list: say what the list must be
                failed = self.rule
            raise FieldError(self, whole, self.rule if full else self.type_rule, failed)
        return v

    def coerce(self, value: Any, full: bool = True) -> Any:
        """`value` as the field holds it; FieldError when it is not valid. `full=False`: the
        type alone is checked (bounds, choices and finiteness are not)."""
        if self.kind is None or (value is None and self.optional):
            return value
        if self.kind is tuple:
            if isinstance(value, str | bytes) or not isinstance(value, list | tuple):
                raise FieldError(self, value, self.rule if full else self.type_rule)
            return tuple(self._scalar(v, self.item, value, full) for v in value)
        return self._scalar(value, self.kind, value, full)


def _kind(cls: type, name: str, annotation: Any) -> tuple[type | None, type | None, bool]:
    optional = False
    if typing.get_origin(annotation) in (types.UnionType, typing.Union):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) != 1:
            raise TypeError(f"{cls.__name__}.{name}: unsupported annotation {annotation!r}")
        annotation, optional = args[0], True
    if annotation in _SCALARS:
        return annotation, None, optional
    args = typing.get_args(annotation)
    if (
        typing.get_origin(annotation) is tuple
        and len(args) == 2
        and args[1] is Ellipsis
        and args[0] in _SCALARS
    ):
        return tuple, args[0], optional
    if dataclasses.is_dataclass(annotation):
        return None, None, optional
    raise TypeError(f"{cls.__name__}.{name}: unsupported annotation {annotation!r}")


@functools.cache
def _specs(cls: type) -> tuple[FieldSpec, ...]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        kind, item, optional = _kind(cls, f.name, hints[f.name])
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        meta = {k: v for k, v in f.metadata.items() if k in _META}
        out.append(FieldSpec(f.name, kind, item, optional, default, **meta))
    return tuple(out)


def field_specs(config: Any) -> tuple[FieldSpec, ...]:
    """Every field of a configuration class; for an instance, its values are the defaults."""
    if isinstance(config, type):
        return _specs(config)
    return tuple(
        dataclasses.replace(s, default=getattr(config, s.name)) for s in _specs(type(config))
    )


def validate(obj: Any, message: str = MESSAGE, error: type[Exception] = ValueError) -> None:
    """Check and convert every field of dataclass `obj` in place (frozen ones too); raise
    `error(message)` for the first bad one, `message` formatted with the class (owner), the
    field's name, value, rule (what it must be) and failed (the part of the rule it breaks)."""
    for spec in _specs(type(obj)):
        value = getattr(obj, spec.name)
        try:
            new = spec.coerce(value)
        except FieldError as exc:
            text = message.format(
                owner=type(obj).__name__,
                name=spec.name,
                value=value,
                rule=exc.rule,
                failed=exc.failed,
            )
            raise error(text) from None
        if new is not value:
            object.__setattr__(obj, spec.name, new)


@functools.cache
def _value_spec(kind: type, rules: tuple) -> FieldSpec:
    return FieldSpec("value", kind, None, False, dataclasses.MISSING, **dict(rules))


def check(value: Any, kind: type = float, **rules: Any) -> Any:
    """`value` as a field of type `kind` with `rules` (ge, gt, le, lt, choices, finite, as for
    param) holds it; FieldError otherwise: for file formats that are not a dataclass (track
    segments, scenario sections), so they share the fields' rules and words."""
    if rules.get("choices") is not None:
        rules["choices"] = tuple(rules["choices"])
    rules = {k: v for k, v in rules.items() if v is not None}
    return _value_spec(kind, tuple(sorted(rules.items()))).coerce(value)


def refuse_unknown(cls: type, data: Mapping, what: str, error: type[Exception] = ValueError):
    """`data` if every key names a field of `cls`; else error("unknown <what>(s): a, b")."""
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise error(f"unknown {what}(s): {', '.join(unknown)}")
    return data

"""The one validator (highway_sim.validation): field rules, conversions and the words of its
messages; every configuration a node declares is described by it; the ROS descriptors built
from the same fields."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import pytest

from highway_sim.validation import FieldError, check, field_specs, param, validate


@dataclass
class Example:
    gain: float = param(0.5, "[1/s] a gain", ge=0.0, lt=1.0)
    count: int = param(3, "a count", ge=1)
    mode: str = param("a", "a | b", choices=("a", "b"))
    flag: bool = param(True, "a flag")
    distances: tuple[float, ...] = param((1.0,), "[m] distances", ge=0.0)
    bound: float = param(math.inf, "a bound", finite=False)

    def __post_init__(self) -> None:
        validate(self, "Example.{name}={value!r}: must be {rule}")


def test_values_are_converted_to_the_declared_types():
    e = Example(gain=0, count=2.0, distances=[1, 2])
    assert (e.gain, e.count, e.distances) == (0.0, 2, (1.0, 2.0))
    assert type(e.gain) is float and type(e.count) is int
    assert Example(bound=-math.inf).bound == -math.inf


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"gain": 1.0}, "Example.gain=1.0: must be a finite number in [0, 1)"),
        ({"gain": math.nan}, "Example.gain=nan: must be a finite number in [0, 1)"),
        ({"gain": True}, "Example.gain=True: must be a finite number in [0, 1)"),
        ({"count": 1.5}, "Example.count=1.5: must be an integer >= 1"),
        ({"count": False}, "Example.count=False: must be an integer >= 1"),
        ({"mode": "c"}, "Example.mode='c': must be one of 'a', 'b'"),
        ({"flag": "yes"}, "Example.flag='yes': must be true or false"),
        ({"distances": [1.0, -1.0]}, "must be a list of finite numbers >= 0"),
        ({"distances": "1.0"}, "must be a list of finite numbers >= 0"),
        ({"bound": math.nan}, "Example.bound=nan: must be a number or ±inf"),
    ],
)
def test_a_bad_value_is_refused_naming_the_field_and_the_rule(changes, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Example(**changes)


def test_an_unquoted_yaml_boolean_for_a_string_says_to_quote_it():
    with pytest.raises(ValueError, match=r"mode=False: must be a string .*quote it, mode: \"off\""):
        Example(mode=False)


def test_failed_names_the_broken_part_and_type_only_checks_skip_values():
    spec = {s.name: s for s in field_specs(Example)}["gain"]
    with pytest.raises(FieldError) as info:
        spec.coerce(2.0)
    assert (info.value.rule, info.value.failed) == ("a finite number in [0, 1)", "in [0, 1)")
    assert spec.coerce(2.0, full=False) == 2.0  # the type alone
    with pytest.raises(FieldError, match="a number"):
        spec.coerce("x", full=False)
    assert check(3, ge=0.0) == 3.0
    with pytest.raises(FieldError) as info:
        check(-1, int, ge=0)
    assert info.value.failed == ">= 0"


def _configurations():
    from highway_sim.classic import LQRGains, PurePursuitGains, StanleyGains
    from highway_sim.config import SimConfig
    from highway_sim.dynamics import ComplexParams, SimpleParams
    from highway_sim.handcoded import HandcodedGains
    from highway_sim.traffic.baseline import TrackingPDGains
    from highway_sim.traffic.idm import IDMParams
    from highway_sim.traffic.tracking import TrackingConfig
    from ibrl_controller.bag.player import PlayConfig
    from ibrl_controller.bag.writer import WriterConfig
    from ibrl_controller.controller import ControllerConfig, ControllerNodeOptions
    from ibrl_controller.learner import LearnerConfig
    from ibrl_controller.planning import PlannerConfig
    from ibrl_controller.planning.budget import BudgetConfig
    from ibrl_controller.supervisor import SupervisorConfig

    return (
        SimConfig,
        SimpleParams,
        ComplexParams,
        HandcodedGains,
        StanleyGains,
        PurePursuitGains,
        LQRGains,
        IDMParams,
        TrackingConfig,
        TrackingPDGains,
        ControllerConfig,
        ControllerNodeOptions,
        LearnerConfig,
        SupervisorConfig,
        PlannerConfig,
        BudgetConfig,
        WriterConfig,
        PlayConfig,
    )


@pytest.mark.parametrize("cls", _configurations(), ids=lambda c: c.__name__)
def test_every_configuration_field_is_typed_described_and_its_default_valid(cls):
    for spec in field_specs(cls):
        assert spec.kind is not None or spec.name in ("learner", "supervisor"), spec.name
        assert spec.doc or spec.kind is None, f"{cls.__name__}.{spec.name} has no description"
    cls()  # the defaults pass their own rules


def test_the_ros_descriptor_carries_description_rule_and_range():
    from highway_sim.ros.params import descriptor
    from ibrl_controller.learner import LearnerConfig

    specs = {s.name: s for s in field_specs(LearnerConfig)}
    gamma = descriptor(specs["gamma"].doc, spec=specs["gamma"])
    assert gamma.description == "discount factor, per step"
    assert gamma.additional_constraints == "a finite number in [0, 1)"
    (r,) = gamma.floating_point_range
    assert (r.from_value, r.to_value, r.step) == (0.0, 1.0, 0.0)
    k = descriptor("", spec=specs["k_neighbours"])
    assert k.additional_constraints == "an integer >= 1" and not k.integer_range
    assert descriptor("", spec=specs["clip_values"]).additional_constraints == ""

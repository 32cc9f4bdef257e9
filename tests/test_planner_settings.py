"""planner_node's parameter rules without ROS: types, ranges, limit precedence, vehicle caps."""

from __future__ import annotations

import itertools
import math

import pytest

from ftop_core.planning.problem import Poi, Problem, Vehicle
from ftop_ros.parameter_sources import resolve_sampling_rate
from ftop_ros.planner_settings import (
    GRAVITY,
    PARAMETERS,
    coerce_value,
    resolve_limits,
    settings_from_parameters,
    usage,
    vehicle_limit_values,
)

DEFAULTS = {name: spec.default for name, spec in PARAMETERS.items()}
FILE = Problem(
    (Poi("a", (0.0, 0.0, 20.0), 10.0, 0.5, 40.0), Poi("b", (50.0, 0.0, 20.0), 10.0, 0.5, 40.0)),
    Vehicle(v_max=12.0, a_max=9.0, altitude=30.0, j_max=None),
    2.0,
)


def settings(**values):
    return settings_from_parameters({**DEFAULTS, **values})


@pytest.mark.parametrize(("explicit", "with_file", "value"), list(itertools.product(
    [(), ("sampling_rate_hz",), ("v_max", "problem_file")], [False, True], [0.5, 1.0, 2.0])))
def test_estimator_and_field_choose_the_sampling_rate_as_the_planner(explicit, with_file, value):
    """estimator_node and synthetic_field use resolve_sampling_rate: same rate, same source."""
    file_problem = FILE if with_file else None
    planner = resolve_limits(settings(sampling_rate_hz=value), explicit, file_problem, None)
    estimator = resolve_sampling_rate(value, explicit, file_problem)
    assert (estimator.hz, estimator.source) == (planner.sampling_rate,
                                                planner.sources["sampling_rate"])
    expected = (value, "parameter") if explicit == ("sampling_rate_hz",) else (
        (2.0, "file") if with_file else (1.0, "default"))
    assert (estimator.hz, estimator.source) == expected
    assert str(estimator) == f"{expected[0]:g} Hz ({expected[1]})"


def test_integers_are_accepted_for_doubles_and_ranges_are_enforced():
    assert coerce_value(PARAMETERS["v_max"], 10) == 10.0
    assert isinstance(coerce_value(PARAMETERS["v_max"], 10), float)
    for name, bad, words in [("v_max", -1.0, "out of range"), ("v_max", "fast", "a number"),
                             ("v_max", True, "a number"), ("a_max", math.nan, "finite"),
                             ("tour_seed", 1.5, "an integer"),
                             ("observations_method", "magic", "exact | gka"),
                             ("use_vehicle_limits", 1, "true or false")]:
        with pytest.raises(ValueError, match=words):
            coerce_value(PARAMETERS[name], bad)
    with pytest.raises(ValueError, match="j_max: must be 0"):
        settings(j_max=0.001)
    assert settings(v_max=10).values["v_max"] == 10.0
    assert settings().options.workers == 1  # never a forked pool from the node's threads


@pytest.mark.parametrize(
    ("explicit", "with_file"), list(itertools.product(
        [(), ("v_max",), ("a_max", "altitude"), ("v_max", "a_max", "j_max", "altitude",
                                                 "sampling_rate_hz")], [False, True])),
)
def test_a_limit_comes_from_the_file_unless_its_parameter_was_set(explicit, with_file):
    chosen = settings(v_max=20.0, a_max=5.0, j_max=7.0, altitude=15.0, sampling_rate_hz=0.5)
    resolved = resolve_limits(chosen, explicit, FILE if with_file else None, None)
    expected_file = {"v_max": 12.0, "a_max": 9.0, "j_max": None, "altitude": 30.0,
                     "sampling_rate": 2.0}
    parameter_of = {"sampling_rate": "sampling_rate_hz"}
    for name, file_value in expected_file.items():
        parameter = parameter_of.get(name, name)
        if parameter in explicit:
            want, source = chosen[parameter], "parameter"
        elif with_file:
            want, source = file_value, "file"
        else:
            want, source = PARAMETERS[parameter].default, "default"
        if name == "j_max" and want == 0.0:
            want = None
        got = resolved.sampling_rate if name == "sampling_rate" else getattr(
            resolved.vehicle, name)
        assert got == want, name
        assert resolved.sources[name] == source, name


def test_the_vehicles_smaller_limits_win_and_unknown_fields_are_ignored():
    lean = 0.5
    vehicle = vehicle_limit_values("ardupilot", 8.0, 0.0, lean, 0.0)  # a_max, j_max unknown
    resolved = resolve_limits(settings(), (), FILE, vehicle)
    assert resolved.vehicle.v_max == 8.0 and resolved.sources["v_max"] == "vehicle"
    assert resolved.vehicle.a_max == pytest.approx(GRAVITY * math.tan(lean))
    assert resolved.sources["a_max"] == "vehicle"
    assert resolved.vehicle.j_max is None and resolved.sources["j_max"] == "file"
    assert any("lean_angle_max" in note for note in resolved.notes)
    # A larger vehicle limit never raises the node's own.
    larger = vehicle_limit_values("px4", 30.0, 40.0, 1.2, 50.0)
    resolved = resolve_limits(settings(), (), FILE, larger)
    assert (resolved.vehicle.v_max, resolved.vehicle.a_max) == (12.0, 9.0)
    assert resolved.vehicle.j_max == 50.0 and resolved.sources["j_max"] == "vehicle"
    assert resolved.sources["v_max"] == "file"
    # use_vehicle_limits false: ignored.
    off = resolve_limits(settings(use_vehicle_limits=False), (), FILE, vehicle)
    assert off.vehicle.v_max == 12.0 and off.sources["v_max"] == "file"
    # The smaller of the vehicle's a_max and g tan(lean) is used.
    both = resolve_limits(settings(), (), None, vehicle_limit_values("", 0.0, 3.0, lean, 0.0))
    assert both.vehicle.a_max == 3.0 and both.vehicle.v_max == 16.0


@pytest.mark.parametrize("fields", [(-1.0, 0, 0, 0), (math.nan, 0, 0, 0), (0, math.inf, 0, 0),
                                    (0, 0, math.pi / 2, 0), (0.001, 0, 0, 0), (0, 0, 0, 1e-6)])
def test_implausible_vehicle_limits_are_refused(fields):
    with pytest.raises(ValueError, match="vehicle_limits"):
        vehicle_limit_values("x", *fields)


def test_usage_lists_every_parameter_with_default_and_range():
    text = usage()
    for spec in PARAMETERS.values():
        assert spec.name in text and spec.range_text() in text
    assert "exit status" in text


def test_the_planners_own_jerk_limit_below_the_vehicles_is_kept():
    vehicle = vehicle_limit_values("ardupilot", 0.0, 0.0, 0.0, 5.0)
    resolved = resolve_limits(settings(j_max=3.0), ("j_max",), FILE, vehicle)
    assert resolved.vehicle.j_max == 3.0 and resolved.sources["j_max"] == "parameter"
    capped = resolve_limits(settings(j_max=8.0), ("j_max",), FILE, vehicle)
    assert capped.vehicle.j_max == 5.0 and capped.sources["j_max"] == "vehicle"


def test_endurance_from_parameters_and_from_the_file_reaches_the_resolved_limits():
    from dataclasses import replace

    from ftop_core.planning.problem import Endurance

    explicit = ("endurance_s", "reserve", "base_x", "turnaround_s")
    chosen = settings(endurance_s=600.0, reserve=0.3, base_x=-20.0, turnaround_s=90.0)
    resolved = resolve_limits(chosen, explicit, FILE, None)
    assert resolved.endurance_source == "parameter"
    assert resolved.endurance == Endurance(endurance_s=600.0, reserve=0.3,
                                           base=(-20.0, 0.0, 0.0), turnaround_s=90.0)
    with_file = replace(FILE, endurance=Endurance(endurance_s=900.0, reserve=0.25,
                                                  base=(5.0, 6.0, 0.0), turnaround_s=60.0))
    from_file = resolve_limits(settings(), (), with_file, None)
    assert from_file.endurance_source == "file"
    assert from_file.endurance == with_file.endurance
    # A parameter that was set overrides the file's value, the rest stay the file's.
    mixed = resolve_limits(settings(reserve=0.1), ("reserve",), with_file, None)
    assert mixed.endurance == replace(with_file.endurance, reserve=0.1)
    # endurance_s set to 0: no sorties, whatever the file says.
    none = resolve_limits(settings(endurance_s=0.0), ("endurance_s",), with_file, None)
    assert none.endurance is None and none.endurance_source == ""
    assert resolve_limits(settings(), (), FILE, None).endurance is None


def test_endurance_is_zero_or_at_least_the_smallest_sortie():
    from ftop_core.planning.problem import RANGES

    low = RANGES["endurance_s"].low
    assert settings(endurance_s=0.0).values["endurance_s"] == 0.0
    assert settings(endurance_s=low).values["endurance_s"] == low
    for bad in (math.nextafter(low, 0.0), 1.0, 0.5):
        with pytest.raises(ValueError) as error:
            settings(endurance_s=bad)
        assert str(error.value) == (f"endurance_s: must be 0 (no sorties) or >= {low:g} s, "
                                    f"got {bad!r}")

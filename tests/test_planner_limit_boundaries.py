"""planner_node's parameters and vehicle caps at their boundaries, value by value.

Every ranged parameter at both ends of its range (accepted) and just outside (refused, the
message naming the parameter, the value and the range); the jerk limit's "0 or >= MIN_JERK";
the autopilot's limits at the smallest value accepted; a vehicle cap equal to the planner's
limit (no change of source) and the notes that say where a cap won. (Apart from
test_planner_settings.py: the module is being reshaped; these pin its verdicts.)
"""

from __future__ import annotations

import math

import pytest

from ftop_ros.planner_settings import (
    GRAVITY,
    MIN_JERK,
    PARAMETERS,
    VehicleLimitValues,
    coerce_value,
    resolve_limits,
    settings_from_parameters,
    vehicle_limit_values,
)

DEFAULTS = {name: spec.default for name, spec in PARAMETERS.items()}
RANGED = [name for name, spec in PARAMETERS.items()
          if spec.low is not None and spec.high is not None]


def settings(**values):
    return settings_from_parameters({**DEFAULTS, **values})


def outside(value: float, direction: int, integer: bool) -> float:
    if integer:
        return value + direction
    return value + direction * max(abs(value) * 1e-9, 1e-12)


@pytest.mark.parametrize("name", RANGED)
def test_both_ends_of_a_range_are_accepted_and_a_step_beyond_is_refused(name):
    spec = PARAMETERS[name]
    integer = spec.kind == "integer"
    low, high = (int(spec.low), int(spec.high)) if integer else (spec.low, spec.high)
    assert coerce_value(spec, low) == low and coerce_value(spec, high) == high
    for bad in (outside(low, -1, integer), outside(high, +1, integer)):
        with pytest.raises(ValueError) as error:
            coerce_value(spec, bad)
        assert str(error.value) == f"{name}: {bad!r} is out of range {spec.range_text()}"


@pytest.mark.parametrize("name, bad, message", [
    ("v_max", "fast", "v_max: expected a number, got 'fast'"),
    ("v_max", True, "v_max: expected a number, got True"),
    ("a_max", math.inf, "a_max: must be finite, got inf"),
    ("tour_seed", 1.5, "tour_seed: expected an integer, got 1.5"),
    ("tour_seed", False, "tour_seed: expected an integer, got False"),
    ("use_vehicle_limits", 1, "use_vehicle_limits: expected true or false, got 1"),
    ("problem_file", 3, "problem_file: expected a string, got 3"),
    ("observations_method", "magic", "observations_method: expected exact | gka, got 'magic'"),
])
def test_a_wrong_value_is_named_with_what_was_expected(name, bad, message):
    with pytest.raises(ValueError) as error:
        coerce_value(PARAMETERS[name], bad)
    assert str(error.value) == message


def test_a_long_bad_value_is_shortened_in_the_message():
    with pytest.raises(ValueError) as error:
        coerce_value(PARAMETERS["problem_file"], ["x" * 200])
    # the first 80 characters of the repr, and its length
    assert str(error.value) == (
        "problem_file: expected a string, got ['" + "x" * 78 + "... (204 characters)")


def test_the_jerk_limit_is_zero_or_at_least_the_smallest_one():
    assert settings(j_max=0.0)["j_max"] == 0.0
    assert settings(j_max=MIN_JERK)["j_max"] == MIN_JERK
    with pytest.raises(ValueError) as error:
        settings(j_max=MIN_JERK * (1 - 1e-9))
    assert str(error.value).startswith("j_max: must be 0 (no jerk limit) or >= 0.01, got ")


def test_an_empty_frame_is_refused_and_the_plan_options_come_from_the_parameters():
    with pytest.raises(ValueError) as error:
        settings(frame_id="")
    assert str(error.value) == "frame_id: must not be empty"
    options = settings(observations_method="gka", tour_seed=17, knot_spacing_s=0.2).options
    assert (options.observations, options.tour_seed, options.knot_spacing) == ("gka", 17, 0.2)
    assert options.workers == 1


@pytest.mark.parametrize("name, smallest", [
    ("v_max", PARAMETERS["v_max"].low), ("a_max", PARAMETERS["a_max"].low),
    ("j_max", MIN_JERK),
    ("lean_angle_max", math.atan(PARAMETERS["a_max"].low / GRAVITY)),
])
def test_vehicle_limits_at_the_smallest_accepted_value(name, smallest):
    fields = {"v_max": 10.0, "a_max": 5.0, "lean_angle_max": 0.5, "j_max": 8.0}
    accepted = vehicle_limit_values("px4", **dict(fields, **{name: smallest}))
    assert getattr(accepted, name) == smallest
    below = smallest * (1 - 1e-9)
    with pytest.raises(ValueError, match=f"^vehicle_limits.{name}: .* is below the smallest "
                                         r"value accepted, .* \(0 = unknown\)$"):
        vehicle_limit_values("px4", **dict(fields, **{name: below}))
    unknown = vehicle_limit_values("px4", **dict(fields, **{name: 0.0}))
    assert getattr(unknown, name) is None


def test_vehicle_lean_angle_below_a_right_angle_and_fields_that_are_not_numbers():
    fields = {"v_max": 10.0, "a_max": 5.0, "j_max": 8.0}
    assert vehicle_limit_values("", lean_angle_max=math.pi / 2 * (1 - 1e-12), **fields)
    with pytest.raises(ValueError, match=r"^vehicle_limits.lean_angle_max: must be below pi/2"):
        vehicle_limit_values("", lean_angle_max=math.pi / 2, **fields)
    for bad in (-1e-9, math.nan, math.inf):
        with pytest.raises(ValueError, match=r"^vehicle_limits.v_max: must be >= 0 and finite"):
            vehicle_limit_values("", v_max=bad, a_max=5.0, lean_angle_max=0.5, j_max=8.0)


def test_the_autopilot_name_is_kept_to_40_characters():
    name = "ArduCopter-" + "x" * 60
    limits = vehicle_limit_values(name, 10.0, 5.0, 0.5, 8.0)
    assert limits.autopilot == name[:40] and len(limits.autopilot) == 40
    assert vehicle_limit_values(7, 10.0, 5.0, 0.5, 8.0).autopilot == "7"


def test_a_vehicle_cap_equal_to_the_planners_limit_changes_no_source():
    vehicle = VehicleLimitValues("px4", v_max=16.0, a_max=17.3, lean_angle_max=None, j_max=None)
    resolved = resolve_limits(settings(), (), None, vehicle)
    assert resolved.sources["v_max"] == "default" and resolved.sources["a_max"] == "default"
    assert resolved.notes == ()


def test_the_notes_name_the_vehicle_and_the_parameter_that_won():
    vehicle = VehicleLimitValues("px4", v_max=8.0, a_max=None, lean_angle_max=math.radians(20),
                                 j_max=4.0)
    resolved = resolve_limits(settings(), (), None, vehicle)
    lean = GRAVITY * math.tan(math.radians(20))
    assert resolved.vehicle.v_max == 8.0 and resolved.vehicle.a_max == lean
    assert resolved.vehicle.j_max == 4.0
    v_note, a_note, j_note = resolved.notes
    assert v_note.startswith("v_max 8 from the px4's v_max")
    assert a_note.startswith(f"a_max {lean:.4g} from the px4's g tan(lean_angle_max")
    assert j_note.startswith("j_max 4 from the px4's j_max")
    assert {resolved.sources[n] for n in ("v_max", "a_max", "j_max")} == {"vehicle"}
    anonymous = VehicleLimitValues("", v_max=None, a_max=3.0, lean_angle_max=None, j_max=None)
    (note,) = resolve_limits(settings(), (), None, anonymous).notes
    assert note.startswith("a_max 3 from the vehicle's a_max")
    off = resolve_limits(settings(use_vehicle_limits=False), (), None, vehicle)
    assert off.vehicle.v_max == 16.0 and off.notes == ()

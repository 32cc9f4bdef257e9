"""tracker_node's parameter validation (settings_from_parameters) without a running node.

The process-level check (bad parameters exit 2 with the reason) is in test_tracker_node.py;
here every rule of the validation, one value at a time, against the defaults: a finite number
for every double (booleans and strings refused, integers accepted), a known name for every
choice, a pymavlink URL, a frame, and the values handed to the flight state machine.
"""

from __future__ import annotations

import math

import pytest

from ftop_ros.tracker_node import PARAMETERS, settings_from_parameters


def defaults(**changes):
    values = {name: spec[0] for name, spec in PARAMETERS.items()}
    values.update(changes)
    return values


DOUBLES = [name for name, spec in PARAMETERS.items()
           if isinstance(spec[0], float) and not isinstance(spec[0], bool)]


def test_the_defaults_make_the_documented_settings():
    settings = settings_from_parameters(defaults())
    assert settings.mavlink_url == "udpin:127.0.0.1:14550"
    assert (settings.system_id, settings.component_id) == (1, 191)
    assert settings.frame_id == "map" and settings.on_exit == "hold"
    assert settings.stale_timeout == 2.0 and settings.thread_priority == 0
    flight = settings.flight
    assert flight.autopilot == "auto" and flight.auto_start is False
    assert flight.takeoff_altitude == 10.0 and flight.limits_check == "refuse"
    assert flight.yaw_mode == "velocity"
    assert flight.setpoint_period == pytest.approx(1.0 / 20.0, rel=1e-15)
    assert flight.setpoint_lead == 0.0


def test_every_value_reaches_the_settings():
    settings = settings_from_parameters(defaults(
        mavlink_url="tcp:127.0.0.1:5760", autopilot="px4", setpoint_rate_hz=50, system_id=7,
        component_id=12, yaw_mode="fixed", auto_start=True, takeoff_altitude=25.5,
        stale_timeout_s=0.5, limits_check="warn", on_exit="land", frame_id="odom",
        setpoint_lead_s=0.25, setpoint_thread_priority=80))
    assert settings.mavlink_url == "tcp:127.0.0.1:5760"
    assert (settings.system_id, settings.component_id) == (7, 12)
    assert settings.frame_id == "odom" and settings.on_exit == "land"
    assert settings.stale_timeout == 0.5 and settings.thread_priority == 80
    flight = settings.flight
    assert flight.autopilot == "px4" and flight.auto_start is True
    assert flight.takeoff_altitude == 25.5 and flight.limits_check == "warn"
    assert flight.yaw_mode == "fixed"
    assert flight.setpoint_period == pytest.approx(0.02, rel=1e-15)  # an integer rate works
    assert flight.setpoint_lead == 0.25
    assert isinstance(settings.stale_timeout, float) and isinstance(flight.takeoff_altitude, float)


@pytest.mark.parametrize("name", DOUBLES)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, True, False, "2.0", None])
def test_a_double_must_be_a_finite_number(name, bad):
    with pytest.raises(ValueError, match=f"^{name}: expected a finite number, got "):
        settings_from_parameters(defaults(**{name: bad}))


@pytest.mark.parametrize("name", DOUBLES)
def test_a_double_may_be_given_as_an_integer(name):
    value = 2 if name != "setpoint_lead_s" else 1
    settings = settings_from_parameters(defaults(**{name: value}))
    assert settings is not None


@pytest.mark.parametrize("name, good, bad", [
    ("autopilot", ("auto", "ardupilot", "px4"), ("inav", "", "PX4")),
    ("yaw_mode", ("velocity", "fixed", "ignore"), ("sideways", "Velocity")),
    ("limits_check", ("refuse", "warn"), ("maybe", "")),
    ("on_exit", ("hold", "land"), ("rtl", "")),
])
def test_choices_accept_exactly_their_names(name, good, bad):
    for value in good:
        settings_from_parameters(defaults(**{name: value}))
    for value in bad:
        with pytest.raises(ValueError) as error:
            settings_from_parameters(defaults(**{name: value}))
        assert str(error.value) == f"{name}: {value!r} is not one of {', '.join(good)}"


def test_the_mavlink_url_is_checked_and_the_error_names_it():
    for url in ("udpin:0.0.0.0:14540", "udpout:127.0.0.1:14550", "tcpin:127.0.0.1:5760",
                "/dev/ttyACM0,921600"):
        assert settings_from_parameters(defaults(mavlink_url=url)).mavlink_url == url
    with pytest.raises(ValueError, match="not a pymavlink connection string") as error:
        settings_from_parameters(defaults(mavlink_url="udp://127.0.0.1:14550"))
    assert error.value.__cause__ is None and error.value.__suppress_context__
    with pytest.raises(ValueError, match="port 70000 outside 1..65535"):
        settings_from_parameters(defaults(mavlink_url="udpin:127.0.0.1:70000"))


def test_an_empty_frame_is_refused():
    with pytest.raises(ValueError, match="^frame_id: must not be empty$"):
        settings_from_parameters(defaults(frame_id=""))


def test_the_flight_state_machine_checks_what_the_node_hands_it():
    # the lead must stay within [0, 2] s (FlightConfig); the node's range says the same
    with pytest.raises(ValueError, match="setpoint_lead"):
        settings_from_parameters(defaults(setpoint_lead_s=2.5))
    assert settings_from_parameters(defaults(setpoint_lead_s=2.0)).flight.setpoint_lead == 2.0
    with pytest.raises(ValueError, match="takeoff_altitude"):
        settings_from_parameters(defaults(takeoff_altitude=0.0))


def test_a_missing_parameter_is_a_key_error_naming_it():
    values = defaults()
    del values["stale_timeout_s"]
    with pytest.raises(KeyError, match="stale_timeout_s"):
        settings_from_parameters(values)


def test_a_signing_key_file_and_a_vehicle_system_id_reach_the_settings(tmp_path):
    key = tmp_path / "vehicle.key"
    key.write_bytes(bytes(range(1, 33)))
    key.chmod(0o600)
    settings = settings_from_parameters(defaults(signing_key_file=f"  {key}  ",
                                                 vehicle_system_id=42))
    assert settings.signing_key_file == str(key)  # stripped of the blanks around it
    assert settings.vehicle_system_id == 42
    unsigned = settings_from_parameters(defaults())
    assert unsigned.signing_key_file == "" and unsigned.vehicle_system_id == 0


@pytest.mark.parametrize("how, expected", [
    ("missing", "does not exist"),
    ("readable by others", "lets others read"),
    ("short", "32"),
])
def test_a_bad_signing_key_file_is_refused_naming_the_parameter(tmp_path, how, expected):
    key = tmp_path / "vehicle.key"
    if how != "missing":
        key.write_bytes(bytes(range(1, 33)) if how != "short" else b"\x01" * 31)
        key.chmod(0o644 if how == "readable by others" else 0o600)
    with pytest.raises(ValueError) as error:
        settings_from_parameters(defaults(signing_key_file=str(key)))
    message = str(error.value)
    assert message.startswith("signing_key_file: ") and expected in message, message
    assert str(key) in message


def test_the_feed_forward_and_sortie_parameters_reach_the_flight_settings():
    settings = settings_from_parameters(defaults(
        acceleration_feedforward="plain", fly_sorties=False, land_tolerance_m=2.5,
        swap_rise=0.25, swap_timeout_s=42.0, landing_time_s=7.5, battery_capacity_mah=5200))
    flight = settings.flight
    assert flight.acceleration_feedforward == "plain"
    sorties = flight.sorties
    assert sorties.enabled is False and sorties.land_tolerance == 2.5
    assert sorties.swap_rise == 0.25 and sorties.swap_timeout == 42.0
    assert sorties.landing_time_s == 7.5 and sorties.capacity_mah == 5200.0
    assert isinstance(sorties.capacity_mah, float)
    compensated = settings_from_parameters(defaults(acceleration_feedforward="compensated"))
    assert compensated.flight.acceleration_feedforward == "compensated"
    assert settings_from_parameters(defaults()).flight.acceleration_feedforward == "auto"
    assert settings_from_parameters(defaults()).flight.sorties.enabled is True

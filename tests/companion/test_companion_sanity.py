"""Values the link drops: NaN and out-of-range telemetry; bad connection strings and keys;
how telemetry of different instants is put together."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.link import message_is_sane, open_connection, parse_signing_key


def test_nan_and_out_of_range_are_not_sane():
    assert message_is_sane(mav.MAVLink_attitude_message(1, 0.0, 0.0, 1.0, 0, 0, 0))
    assert not message_is_sane(mav.MAVLink_attitude_message(1, 0.0, 0.0, math.nan, 0, 0, 0))
    assert not message_is_sane(mav.MAVLink_attitude_message(1, 0.0, 0.0, 9.0, 0, 0, 0))
    ok = mav.MAVLink_global_position_int_message(1, -353632620, 1491652370, 0, 0, 0, 0, 0, 0)
    assert message_is_sane(ok)
    assert not message_is_sane(mav.MAVLink_global_position_int_message(
        1, 950000000, 1491652370, 0, 0, 0, 0, 0, 0))
    assert not message_is_sane(mav.MAVLink_global_position_int_message(1, 0, 0, 0, 0, 0, 0, 0, 0))
    # 30 m/s north, 40 east: 50 m/s is the limit; a garbage 327 m/s is dropped
    assert message_is_sane(mav.MAVLink_global_position_int_message(
        1, -353632620, 1491652370, 0, 0, 3000, 4000, 0, 0))
    assert not message_is_sane(mav.MAVLink_global_position_int_message(
        1, -353632620, 1491652370, 0, 0, 32767, 0, 0, 0))
    bad_scan = mav.MAVLink_obstacle_distance_message(0, 0, [100] * 72, 5, 500, 400, 5.0, 0.0, 12)
    assert not message_is_sane(bad_scan)   # max_distance below min_distance
    nan_scan = mav.MAVLink_obstacle_distance_message(0, 0, [100] * 72, 5, 20, 1200, math.nan,
                                                     0.0, 12)
    assert not message_is_sane(nan_scan)


def test_serial_baud_must_be_an_integer():
    with pytest.raises(ValueError, match="baud 'fast'"):
        open_connection("/dev/ttyNOPE,fast")


def test_signing_key_checked():
    assert parse_signing_key("00" * 32) == bytes(32)
    with pytest.raises(ValueError, match="hexadecimal"):
        parse_signing_key("zz" * 32)
    with pytest.raises(ValueError, match="32 bytes"):
        parse_signing_key("00" * 16)


def test_yaw_is_carried_to_the_position_stamp():
    # ATTITUDE at 1.00 s (heading north, turning clockwise at 1 rad/s), position at 1.10 s:
    # the pose's yaw is the heading at 1.10 s (0.1 rad clockwise of north), not at 1.00 s
    from companion.geodesy import Home
    from companion.telemetry import Telemetry

    class NoLink:
        def on(self, name, handler):
            pass

    tel = Telemetry(NoLink())
    tel.home = Home(-35.0, 149.0, 500.0)
    tel._on_attitude(mav.MAVLink_attitude_message(1000, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    tel._on_gpi(mav.MAVLink_global_position_int_message(1100, -350000000, 1490000000, 500000,
                                                        0, 0, 0, 0, 0))
    assert tel.pose().yaw_rad == pytest.approx(math.pi / 2 - 0.1, abs=1e-9)

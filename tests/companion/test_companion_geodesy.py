"""Geodesy at the MAVLink edge: hand-checked values and round trips both ways."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion import geodesy as g

HOME = g.Home(-35.363262, 149.165237, 584.0)


def test_home_is_origin():
    assert g.geodetic_to_enu(HOME.lat_deg, HOME.lon_deg, HOME) == pytest.approx((0.0, 0.0), abs=1e-6)


def test_north_and_east_offsets_hand_checked():
    # One microdegree of latitude is ~0.111 m; one of longitude is ~0.111 m * cos(lat).
    x, y = g.geodetic_to_enu(HOME.lat_deg + 1e-4, HOME.lon_deg, HOME)
    assert x == pytest.approx(0.0, abs=1e-3)
    assert y == pytest.approx(11.09, abs=0.02)
    x, y = g.geodetic_to_enu(HOME.lat_deg, HOME.lon_deg + 1e-4, HOME)
    assert y == pytest.approx(0.0, abs=1e-3)
    assert x == pytest.approx(11.13 * math.cos(math.radians(HOME.lat_deg)), abs=0.03)


def test_int_conversion_hand_checked():
    lat_e7, lon_e7 = g.enu_to_int(10.0, 0.0, HOME)
    assert lat_e7 == round(HOME.lat_deg * 1e7)
    assert lon_e7 > round(HOME.lon_deg * 1e7)
    x, y = g.int_to_enu(lat_e7, lon_e7, HOME)
    assert (x, y) == pytest.approx((10.0, 0.0), abs=0.02)


@settings(max_examples=200, deadline=None)
@given(st.floats(-2000, 2000), st.floats(-2000, 2000))
def test_enu_round_trip_through_degE7(x_m, y_m):
    back = g.int_to_enu(*g.enu_to_int(x_m, y_m, HOME), HOME)
    assert back == pytest.approx((x_m, y_m), abs=0.02)  # degE7 quantisation ~1.1 cm


@settings(max_examples=200, deadline=None)
@given(st.floats(-80, 80), st.floats(-179, 179), st.floats(-500, 500), st.floats(-500, 500))
def test_geodetic_round_trip_any_home(lat0, lon0, x_m, y_m):
    home = g.Home(lat0, lon0, 10.0)
    lat, lon = g.enu_to_geodetic(x_m, y_m, home)
    # both ends on the home altitude plane: Earth curvature costs < 1e-5 m within 500 m
    assert g.geodetic_to_enu(lat, lon, home) == pytest.approx((x_m, y_m), abs=1e-4)


def test_yaw_conversions_hand_checked():
    assert g.ned_yaw_to_enu(0.0) == pytest.approx(math.pi / 2)          # nose north
    assert g.ned_yaw_to_enu(math.pi / 2) == pytest.approx(0.0)          # nose east
    assert abs(g.ned_yaw_to_enu(-math.pi / 2)) == pytest.approx(math.pi)  # nose west
    assert g.ned_yaw_to_enu(math.pi) == pytest.approx(-math.pi / 2)     # nose south
    assert g.hdg_cdeg_to_enu_yaw(9000) == pytest.approx(0.0)
    assert g.hdg_cdeg_to_enu_yaw(65535) is None


@given(st.floats(-10, 10))
def test_yaw_round_trip(yaw):
    back = g.ned_yaw_to_enu(g.enu_yaw_to_ned(yaw))
    assert math.isclose(math.cos(back), math.cos(yaw), abs_tol=1e-9)
    assert math.isclose(math.sin(back), math.sin(yaw), abs_tol=1e-9)


def test_ned_enu_vectors():
    assert g.ned_to_enu(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert g.enu_to_ned(*g.ned_to_enu(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    assert g.ned_velocity_cms_to_enu_mps(100, -50) == (-0.5, 1.0)


def test_bad_home_rejected():
    with pytest.raises(ValueError, match="lat_deg"):
        g.Home(95.0, 0.0)
    with pytest.raises(ValueError, match="lon_deg"):
        g.Home(0.0, float("nan"))

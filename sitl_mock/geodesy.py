"""The mock's MAVLink edge of the frames (the twin of `companion/geodesy.py`).

Inside the mock everything is local ENU: x east, y north, metres, origin at home, yaw in
radians counter-clockwise from east. On the wire MAVLink wants latitude/longitude in degE7,
NED velocities in cm/s and headings clockwise from north. The mock keeps its own copy of these
conversions so that it never imports `companion` (it is the world, not the planner's friend).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import pymap3d

DEG_E7 = 1e7


@dataclass(frozen=True)
class Home:
    """The ENU origin: geodetic latitude/longitude in degrees, altitude in metres (AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


LINEAR_RANGE_M = 200.0   # within this of home the linearised map is exact to < 1 cm


@functools.lru_cache(maxsize=64)
def _jacobian(home: Home) -> tuple[float, float, float, float]:
    """d(lat, lon)/d(east, north) in degrees per metre at home, from pymap3d (central differences)."""
    h = 1.0
    le, oe, _ = pymap3d.enu2geodetic(h, 0.0, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
    lw, ow, _ = pymap3d.enu2geodetic(-h, 0.0, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
    ln, on, _ = pymap3d.enu2geodetic(0.0, h, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
    ls, os_, _ = pymap3d.enu2geodetic(0.0, -h, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
    return ((le - lw) / 2 / h, (ln - ls) / 2 / h, (oe - ow) / 2 / h, (on - os_) / 2 / h)


def enu_to_geodetic(x_m: float, y_m: float, home: Home) -> tuple[float, float]:
    """Local ENU metres (x_m east, y_m north) around `home` -> (lat_deg, lon_deg) on home's plane.

    Near home (LINEAR_RANGE_M) this is pymap3d's map linearised at home (telemetry is sent at
    tens of Hz at speed-up; the full geodetic inverse costs about a millisecond), beyond it
    pymap3d itself.
    """
    if abs(x_m) < LINEAR_RANGE_M and abs(y_m) < LINEAR_RANGE_M:
        dlat_e, dlat_n, dlon_e, dlon_n = _jacobian(home)
        return (home.lat_deg + dlat_e * x_m + dlat_n * y_m,
                home.lon_deg + dlon_e * x_m + dlon_n * y_m)
    lat, lon, _h = pymap3d.enu2geodetic(x_m, y_m, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
    return float(lat), float(lon)


def geodetic_to_enu(lat_deg: float, lon_deg: float, home: Home) -> tuple[float, float]:
    """(lat_deg, lon_deg) -> local ENU metres (x_m east, y_m north) on home's plane."""
    dlat_e, dlat_n, dlon_e, dlon_n = _jacobian(home)
    det = dlat_e * dlon_n - dlat_n * dlon_e
    dlat, dlon = lat_deg - home.lat_deg, lon_deg - home.lon_deg
    x = (dlon_n * dlat - dlat_n * dlon) / det
    y = (-dlon_e * dlat + dlat_e * dlon) / det
    if abs(x) < LINEAR_RANGE_M and abs(y) < LINEAR_RANGE_M:
        return x, y
    e, n, _u = pymap3d.geodetic2enu(lat_deg, lon_deg, home.alt_m, home.lat_deg, home.lon_deg,
                                    home.alt_m)
    return float(e), float(n)


def enu_to_int(x_m: float, y_m: float, home: Home) -> tuple[int, int]:
    """Local ENU metres -> MAVLink (lat_e7, lon_e7) integers (about 1 cm resolution)."""
    lat, lon = enu_to_geodetic(x_m, y_m, home)
    return int(round(lat * DEG_E7)), int(round(lon * DEG_E7))


def int_to_enu(lat_e7: int, lon_e7: int, home: Home) -> tuple[float, float]:
    """MAVLink degE7 latitude/longitude -> local ENU metres (x_m, y_m)."""
    return geodetic_to_enu(lat_e7 / DEG_E7, lon_e7 / DEG_E7, home)


def wrap_pi(angle_rad: float) -> float:
    """An angle wrapped into [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def enu_yaw_to_ned(yaw_enu_rad: float) -> float:
    """Yaw counter-clockwise from east -> heading clockwise from north, in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_enu_rad)


def ned_yaw_to_enu(yaw_ned_rad: float) -> float:
    """Heading clockwise from north -> yaw counter-clockwise from east, in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


def enu_yaw_to_hdg_cdeg(yaw_enu_rad: float) -> int:
    """ENU yaw -> GLOBAL_POSITION_INT.hdg: centidegrees clockwise from north in [0, 36000)."""
    return int(round(math.degrees(enu_yaw_to_ned(yaw_enu_rad)) * 100.0)) % 36000


def enu_velocity_to_ned_cms(vx_mps: float, vy_mps: float) -> tuple[int, int]:
    """ENU velocity (east, north) in m/s -> GLOBAL_POSITION_INT (vx north, vy east) in cm/s."""
    return int(round(vy_mps * 100.0)), int(round(vx_mps * 100.0))

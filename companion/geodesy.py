"""The MAVLink edge of the frames: degE7 / NED / cm  <->  local ENU metres around home.

Inside the project everything is local ENU: x east, y north, metres, origin at home, yaw in
radians counter-clockwise from east. MAVLink speaks latitude/longitude in degE7, NED
velocities in cm/s, headings clockwise from north and OBSTACLE_DISTANCE ranges in cm. This is
the one module of `companion/` that converts between them (pymap3d for the geodetic part).
"""

from __future__ import annotations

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

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"home {name} must be finite")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"home lat_deg {self.lat_deg} out of [-90, 90]")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"home lon_deg {self.lon_deg} out of [-180, 180]")

    @classmethod
    def from_int(cls, lat_e7: int, lon_e7: int, alt_mm: int = 0) -> "Home":
        """Home from MAVLink integers: degE7 latitude/longitude, altitude in mm."""
        return cls(lat_e7 / DEG_E7, lon_e7 / DEG_E7, alt_mm / 1000.0)


def geodetic_to_enu(lat_deg: float, lon_deg: float, home: Home, alt_m: float | None = None
                    ) -> tuple[float, float]:
    """Latitude/longitude in degrees -> local ENU (x_m east, y_m north) around `home`.

    `alt_m` defaults to home's altitude (a ground rover lives on the home plane).
    """
    h = home.alt_m if alt_m is None else alt_m
    e, n, _u = pymap3d.geodetic2enu(lat_deg, lon_deg, h, home.lat_deg, home.lon_deg, home.alt_m)
    return float(e), float(n)


def enu_to_geodetic(x_m: float, y_m: float, home: Home) -> tuple[float, float]:
    """Local ENU (x_m east, y_m north) around `home` -> (lat_deg, lon_deg) on home's plane."""
    lat, lon, _h = pymap3d.enu2geodetic(x_m, y_m, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
    return float(lat), float(lon)


def int_to_enu(lat_e7: int, lon_e7: int, home: Home) -> tuple[float, float]:
    """MAVLink degE7 latitude/longitude -> local ENU metres (x_m, y_m)."""
    return geodetic_to_enu(lat_e7 / DEG_E7, lon_e7 / DEG_E7, home)


def enu_to_int(x_m: float, y_m: float, home: Home) -> tuple[int, int]:
    """Local ENU metres -> MAVLink degE7 latitude/longitude (rounded; about 1 cm resolution)."""
    lat, lon = enu_to_geodetic(x_m, y_m, home)
    return int(round(lat * DEG_E7)), int(round(lon * DEG_E7))


def ned_to_enu(north: float, east: float, down: float = 0.0) -> tuple[float, float, float]:
    """An NED vector -> ENU (east, north, up), same units."""
    return east, north, -down


def enu_to_ned(east: float, north: float, up: float = 0.0) -> tuple[float, float, float]:
    """An ENU vector -> NED (north, east, down), same units."""
    return north, east, -up


def wrap_pi(angle_rad: float) -> float:
    """An angle wrapped into [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def ned_yaw_to_enu(yaw_ned_rad: float) -> float:
    """A heading clockwise from north (MAVLink ATTITUDE.yaw) -> yaw counter-clockwise from east."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


def enu_yaw_to_ned(yaw_enu_rad: float) -> float:
    """A yaw counter-clockwise from east -> heading clockwise from north, wrapped into [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_enu_rad)


def hdg_cdeg_to_enu_yaw(hdg_cdeg: int) -> float | None:
    """GLOBAL_POSITION_INT.hdg (centidegrees clockwise from north, 65535 = unknown) -> ENU yaw."""
    if hdg_cdeg == 65535:
        return None
    return ned_yaw_to_enu(math.radians(hdg_cdeg / 100.0))


def ned_velocity_cms_to_enu_mps(vx_cms: float, vy_cms: float) -> tuple[float, float]:
    """GLOBAL_POSITION_INT vx (north), vy (east) in cm/s -> ENU (vx_mps east, vy_mps north)."""
    return vy_cms / 100.0, vx_cms / 100.0


def cm_to_m(value_cm: float) -> float:
    """Centimetres -> metres."""
    return value_cm / 100.0

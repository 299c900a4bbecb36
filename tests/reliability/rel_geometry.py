"""Geometry shared by the reliability tests: the walled prior map, mission checks (ENU m)."""

import math

import numpy as np

from companion.geodesy import Home, enu_to_int, int_to_enu

HOME = Home(-35.363262, 149.165237, 584.0)
ROVER_RADIUS_M = 0.3

#: a 20 m x 12 m MovingAI map (1 m cells, line k is y in [k, k+1]) with a wall
#: x in [8, 10], y in [2, 10] between the rover's start (2, 6) and the goal (16, 6)
WALL_BOX_M = (8.0, 2.0, 10.0, 10.0)
START_M, GOAL_M = (2.0, 6.0), (16.0, 6.0)
NOTHING = 1201   # OBSTACLE_DISTANCE reading: max_distance 1200 cm + 1, nothing within range


def wall_map_text() -> str:
    """The MovingAI text of the walled map."""
    rows = []
    for y in range(12):
        rows.append("".join("@" if (8 <= x < 10 and 2 <= y < 10) else "." for x in range(20)))
    return "type octile\nheight 12\nwidth 20\nmap\n" + "\n".join(rows) + "\n"


def latlon_e7(x_m: float, y_m: float) -> tuple[int, int]:
    """degE7 of an ENU point around HOME."""
    return enu_to_int(x_m, y_m, HOME)


def mission_points_m(items) -> np.ndarray:
    """ENU (x, y) of the NAV_WAYPOINT items after item 0 (home) of an uploaded mission."""
    return np.array([int_to_enu(it.x, it.y, HOME) for it in items[1:]], dtype=float).reshape(-1, 2)


def items_finite(items) -> bool:
    """True when every numeric field of every item is finite."""
    return all(math.isfinite(float(v)) for it in items
               for v in (it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z))


def sample_polyline(points_m, step_m: float = 0.02) -> np.ndarray:
    """Points every `step_m` along a polyline (ENU metres)."""
    pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(int(math.ceil(np.hypot(*(b - a)) / step_m)), 1)
        out.append(a + (b - a) * np.linspace(0, 1, n + 1)[1:, None])
    return np.vstack(out)


def distance_to_box_m(points_m, box) -> float:
    """Smallest distance from the points to an axis-aligned box (x0, y0, x1, y1), 0 inside."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    x0, y0, x1, y1 = box
    dx = np.maximum(np.maximum(x0 - p[:, 0], 0), p[:, 0] - x1)
    dy = np.maximum(np.maximum(y0 - p[:, 1], 0), p[:, 1] - y1)
    return float(np.hypot(dx, dy).min())


def distance_to_points_m(points_m, obstacle_m) -> float:
    """Smallest distance from the polyline samples to a set of obstacle points."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    o = np.asarray(obstacle_m, dtype=float).reshape(-1, 2)
    return float(np.hypot(p[:, None, 0] - o[None, :, 0], p[:, None, 1] - o[None, :, 1]).min())


def wall(increment_deg: float, n_used: int, half_span_deg: float = 30.0, range_cm: int = 200):
    """72 readings: `range_cm` in the sectors (k < n_used) centred within +-half_span of the
    nose, NOTHING in the other used sectors, and 200 cm past the full circle (k >= n_used),
    which must be ignored. Returns (distances, body angles in deg of the wall sectors)."""
    d, angles = [], []
    for k in range(72):
        a = k * increment_deg
        if k >= n_used:
            d.append(range_cm)
        elif min(a % 360.0, 360.0 - a % 360.0) <= half_span_deg:
            d.append(range_cm)
            angles.append(a)
        else:
            d.append(NOTHING)
    return d, angles


def wedge_points_m(angles_deg, increment_deg: float, range_m: float, n: int = 41) -> np.ndarray:
    """ENU points along each wall sector's wedge at its reading (rover at 0, 0 facing east);
    with n = 1, the sector's centre."""
    pts = []
    fractions = np.linspace(-0.5, 0.5, n) if n > 1 else np.zeros(1)
    for a in angles_deg:
        for f in fractions:
            enu = -math.radians(a + f * increment_deg)   # clockwise from the nose (east)
            pts.append((range_m * math.cos(enu), range_m * math.sin(enu)))
    return np.array(pts)

"""Route geometry for the companion: route -> waypoints, and "has the route changed materially".

Pure functions over ENU metre polylines ((N, 2) arrays), no MAVLink.
"""

from __future__ import annotations

import math

import numpy as np


def polyline_length(points_m) -> float:
    """Length in metres of an (N, 2) polyline."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def truncate(points_m, length_m: float) -> np.ndarray:
    """The first `length_m` metres of a polyline (interpolating the cut point)."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= length_m:
        return p.copy()
    k = int(np.searchsorted(cum, length_m))
    t = (length_m - cum[k - 1]) / max(seg[k - 1], 1e-12)
    cut = p[k - 1] + (p[k] - p[k - 1]) * t
    return np.vstack([p[:k], cut])


def simplify(points_m, tol_m: float) -> np.ndarray:
    """Douglas-Peucker simplification keeping both ends (deviation <= tol_m)."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if len(p) <= 2 or tol_m <= 0:
        return p.copy()
    keep = np.zeros(len(p), dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(p) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        d = point_segment_distances(p[a + 1:b], p[a], p[b])
        k = int(np.argmax(d))
        if d[k] > tol_m:
            m = a + 1 + k
            keep[m] = True
            stack.append((a, m))
            stack.append((m, b))
    return p[keep]


def turn_angles(points_m) -> np.ndarray:
    """Absolute heading change (rad) at each vertex of a polyline (0 at both ends)."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    out = np.zeros(len(p))
    if len(p) < 3:
        return out
    d = np.diff(p, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    out[1:-1] = np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi)
    return out


def densify(points_m, max_spacing_m: float, turn_spacing_m: float | None = None,
            turn_rad: float = math.radians(20)) -> np.ndarray:
    """Split every leg longer than `max_spacing_m` into equal parts; legs that end or start
    at a vertex turning more than `turn_rad` are split to `turn_spacing_m` (when given), so a
    follower that switches waypoints early (ArduPilot's WP_RADIUS) cuts turns only a little."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    turns = turn_angles(p) > turn_rad
    out = [p[:1]]
    for k, (a, b) in enumerate(zip(p[:-1], p[1:])):
        spacing = max_spacing_m
        if turn_spacing_m is not None and (turns[k] or turns[k + 1]):
            spacing = min(spacing, turn_spacing_m)
        n = max(int(math.ceil(np.hypot(*(b - a)) / spacing)), 1)
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + (b - a) * t)
    return np.vstack(out)


def point_segment_distances(pts, a, b) -> np.ndarray:
    """Distance of each point of (M, 2) `pts` to the segment a-b."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    ab = np.asarray(b, float) - np.asarray(a, float)
    denom = float(ab @ ab)
    if denom < 1e-18:
        return np.hypot(*(pts - a).T)
    t = np.clip(((pts - a) @ ab) / denom, 0.0, 1.0)
    proj = np.asarray(a, float) + t[:, None] * ab
    return np.hypot(*(pts - proj).T)


def distances_to_polyline(pts, poly) -> np.ndarray:
    """Distance of each point of `pts` to the polyline `poly` (inf when it is empty)."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    poly = np.asarray(poly, dtype=float).reshape(-1, 2)
    if len(poly) == 0:
        return np.full(len(pts), np.inf)
    if len(poly) == 1:
        return np.hypot(*(pts - poly[0]).T)
    return np.min([point_segment_distances(pts, a, b) for a, b in zip(poly[:-1], poly[1:])],
                  axis=0)


def waypoints_from_route(route_m, rover_xy, *, horizon_m: float, simplify_tol_m: float,
                         max_spacing_m: float, first_wp_min_m: float, max_items: int,
                         turn_spacing_m: float | None = None) -> np.ndarray:
    """Waypoints (ENU m) for the autopilot from a route that starts at the rover.

    The route is cut at `horizon_m`, simplified (Douglas-Peucker, `simplify_tol_m`), legs are
    split to at most `max_spacing_m` (`turn_spacing_m` next to turns), points closer to the rover than `first_wp_min_m` are
    dropped (so item 1 lies ahead and is not "reached" at once), and at most `max_items - 1`
    waypoints are kept (item 0 is home). The last point is kept whenever it lies beyond
    `first_wp_min_m`. Empty when the whole route lies within `first_wp_min_m` of the rover
    except its end, which is then the only waypoint.
    """
    p = np.asarray(route_m, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        return p
    p = np.vstack([np.asarray(rover_xy, float)[None, :], p])
    p = truncate(p, horizon_m)
    p = densify(simplify(p, simplify_tol_m), max_spacing_m, turn_spacing_m)
    d = np.hypot(*(p - np.asarray(rover_xy, float)).T)
    ahead = np.nonzero(d >= first_wp_min_m)[0]
    if len(ahead) == 0:
        return p[-1:]
    p = p[ahead[0]:]
    return p[:max(max_items - 1, 1)]


def deviation_m(new_route_m, old_route_m, horizon_m: float) -> float:
    """Max distance of the new route's first `horizon_m` metres from the old route (metres).

    This is the companion's "material change" measure: the new route is sampled every 0.1 m
    over its first `horizon_m` metres and compared with the old polyline.
    """
    new = truncate(new_route_m, horizon_m)
    if len(new) == 0:
        return math.inf
    samples = densify(new, 0.1)
    return float(distances_to_polyline(samples, old_route_m).max())


def next_waypoint_ahead(rover_xy, wps, min_ahead_m: float = 0.0) -> int:
    """Index into `wps` ((N, 2) ENU m) of the waypoint the rover at `rover_xy` should drive to
    next: the end of the leg nearest to it (a rover nearest the approach to `wps[0]` gets 0),
    moved on past waypoints closer than `min_ahead_m`. After a slow upload the rover has gone
    on along the old mission, and item 1 may lie behind it."""
    p = np.asarray(wps, dtype=float).reshape(-1, 2)
    r = np.asarray(rover_xy, dtype=float)
    if len(p) <= 1:
        return 0
    d = [float(point_segment_distances(r, a, b)[0]) for a, b in zip(p[:-1], p[1:])]
    d0 = float(np.hypot(*(r - p[0])))
    k = 0 if d0 <= min(d) else int(np.argmin(d)) + 1
    while k < len(p) - 1 and float(np.hypot(*(r - p[k]))) < min_ahead_m:
        k += 1
    return k


def mission_reaches_goal(wps, route_m, goal_xy, horizon_m: float, tol_m: float) -> bool:
    """True when the waypoints `wps` (ENU m) take the rover to the end of its route: the last
    one lies within `tol_m` of the goal `goal_xy`, or the whole route `route_m` is no longer
    than `horizon_m` and the last waypoint is its end. False when the waypoints were cut
    short of that (by the horizon, or by an item limit on a slow link): the mission then
    has to be extended before it runs out."""
    wps = np.asarray(wps, dtype=float).reshape(-1, 2)
    route_m = np.asarray(route_m, dtype=float).reshape(-1, 2)
    if len(wps) == 0:
        return False
    last = wps[-1]
    if math.hypot(last[0] - goal_xy[0], last[1] - goal_xy[1]) < tol_m:
        return True
    return (len(route_m) > 0 and polyline_length(route_m) <= horizon_m
            and math.hypot(last[0] - route_m[-1][0], last[1] - route_m[-1][1]) < tol_m)

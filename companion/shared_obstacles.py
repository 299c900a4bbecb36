"""Obstacles seen by other rovers of the same site, merged with ageing (pure, no clock).

Each rover publishes `rover/<sysid>/planner/obstacles` with every obstacle's lat/lon and the
unix time it was last seen (`companion.bus_payloads.obstacles_payload`). Here they are turned
into our local ENU frame (pymap3d, around our home) and kept until they are older than
`max_age_s`. A newer payload from a rover replaces what that rover said before (its list is
its current view), except that obstacles it no longer lists are kept until they age out
when `keep_dropped` is set (a rover that drove away from an obstacle stops seeing it, yet
it is still there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.bus_payloads import latlon_to_enu


@dataclass(frozen=True)
class PeerObstacle:
    """One obstacle another rover saw, in our ENU frame (metres) with its unix seen-time."""

    x_m: float
    y_m: float
    radius_m: float
    seen_unix_s: float
    source_sysid: int


class SharedObstacles:
    """The merged set of other rovers' obstacles.

    `our_sysid`: payloads from this sysid are ignored. `home_latlon`: our ENU origin
    (lat_deg, lon_deg[, alt_m]); may be None until known (then `ingest` keeps nothing).
    `max_age_s`: obstacles last seen longer ago than this are dropped. `max_range_m`:
    obstacles farther than this from our home are ignored (another site).
    """

    def __init__(self, our_sysid: int, home_latlon=None, *, max_age_s: float = 30.0,
                 max_range_m: float = 5000.0, keep_dropped: bool = True) -> None:
        if not max_age_s > 0:
            raise ValueError(f"max_age_s must be > 0, got {max_age_s}")
        self.our_sysid = int(our_sysid)
        self.home_latlon = None if home_latlon is None else tuple(home_latlon)
        self.max_age_s = float(max_age_s)
        self.max_range_m = float(max_range_m)
        self.keep_dropped = bool(keep_dropped)
        self._by_source: dict[int, dict[tuple[float, float], PeerObstacle]] = {}

    def set_home(self, home_latlon) -> None:
        """Set our ENU origin (lat_deg, lon_deg[, alt_m]); what was held is dropped."""
        self.home_latlon = tuple(home_latlon)
        self._by_source.clear()

    def ingest(self, payload: dict, now_unix_s: float) -> int:
        """Take one validated obstacles payload (`bus_payloads.parse_obstacles`).

        Returns how many of its obstacles were kept (fresh, in range, not ours).
        """
        sysid = int(payload["sysid"])
        if sysid == self.our_sysid or self.home_latlon is None:
            return 0
        items = [o for o in payload.get("obstacles", ())
                 if now_unix_s - float(o["seen_unix_s"]) <= self.max_age_s]
        alt = payload.get("home", {}).get("alt_m")
        xy = latlon_to_enu([[o["lat_deg"], o["lon_deg"]] for o in items], self.home_latlon,
                           alt_m=alt) if items else []
        fresh: dict[tuple[float, float], PeerObstacle] = {}
        for o, (x_m, y_m) in zip(items, xy):
            if math.hypot(x_m, y_m) > self.max_range_m:
                continue
            ob = PeerObstacle(x_m, y_m, float(o["radius_m"]), float(o["seen_unix_s"]), sysid)
            fresh[(round(x_m, 2), round(y_m, 2))] = ob
        old = self._by_source.get(sysid, {}) if self.keep_dropped else {}
        merged = {k: v for k, v in old.items() if k not in fresh}
        merged.update(fresh)
        self._by_source[sysid] = merged
        self.prune(now_unix_s)
        return len(fresh)

    def prune(self, now_unix_s: float) -> None:
        """Drop obstacles last seen more than `max_age_s` before `now_unix_s`."""
        for sysid in list(self._by_source):
            kept = {k: v for k, v in self._by_source[sysid].items()
                    if now_unix_s - v.seen_unix_s <= self.max_age_s}
            if kept:
                self._by_source[sysid] = kept
            else:
                del self._by_source[sysid]

    def current(self, now_unix_s: float) -> list[PeerObstacle]:
        """Every obstacle still fresh at `now_unix_s`, nearest our home first."""
        self.prune(now_unix_s)
        out = [o for d in self._by_source.values() for o in d.values()]
        out.sort(key=lambda o: (math.hypot(o.x_m, o.y_m), o.source_sysid))
        return out

    def circles(self, now_unix_s: float) -> list[tuple[float, float, float]]:
        """`current` as (x_m, y_m, radius_m) circles in our ENU frame."""
        return [(o.x_m, o.y_m, o.radius_m) for o in self.current(now_unix_s)]


def obstacles_from_grid(occupied, resolution_m: float, origin_m, seen_unix_s: float, *,
                        cluster_m: float = 1.0, near_m=None, max_count: int = 1024) -> list[dict]:
    """Occupied cells of a grid as a few circles, ready for `ZenohBus.publish_obstacles`.

    The grid (`occupied[row, col]`, cell centre = origin_m + (index + 0.5) * resolution_m,
    ENU) is cut into square blocks of about `cluster_m`; each block holding occupied cells
    becomes one circle around them (centre = their mean, radius = farthest cell centre +
    half a cell diagonal), so the circles cover every occupied cell. At most `max_count`
    circles, nearest `near_m` (x_m, y_m) first when given. Returns
    [{"x_m", "y_m", "radius_m", "seen_unix_s"}].
    """
    import numpy as np

    occ = np.asarray(occupied, dtype=bool)
    res = float(resolution_m)
    rows, cols = np.nonzero(occ)
    if rows.size == 0:
        return []
    k = max(1, int(round(float(cluster_m) / res)))
    xs = float(origin_m[0]) + (cols + 0.5) * res
    ys = float(origin_m[1]) + (rows + 0.5) * res
    block = (rows // k) * (occ.shape[1] // k + 1) + cols // k
    ids, inverse = np.unique(block, return_inverse=True)
    counts = np.bincount(inverse)
    cx = np.bincount(inverse, weights=xs) / counts
    cy = np.bincount(inverse, weights=ys) / counts
    dist = np.hypot(xs - cx[inverse], ys - cy[inverse])
    radius = np.zeros(ids.size)
    np.maximum.at(radius, inverse, dist)
    radius += res * math.sqrt(0.5)
    order = np.arange(ids.size)
    if near_m is not None:
        order = np.argsort(np.hypot(cx - float(near_m[0]), cy - float(near_m[1])), kind="stable")
    order = order[:max(0, int(max_count))]
    return [{"x_m": float(cx[i]), "y_m": float(cy[i]), "radius_m": float(radius[i]),
             "seen_unix_s": float(seen_unix_s)} for i in order]

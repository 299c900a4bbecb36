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
import logging
from dataclasses import dataclass

from companion.bus_payloads import latlon_to_enu

log = logging.getLogger(__name__)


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
    half a cell diagonal, and at least half the block's side, so that the circles of
    neighbouring blocks touch), so the circles cover every occupied cell. At most `max_count`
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
    # at least half a block: lidar hits on a wall are sparse, and circles of neighbouring
    # blocks must touch for the wall to stay closed in another rover's map
    radius = np.maximum(radius, 0.5 * k * res)
    order = np.arange(ids.size)
    if near_m is not None:
        order = np.argsort(np.hypot(cx - float(near_m[0]), cy - float(near_m[1])), kind="stable")
    order = order[:max(0, int(max_count))]
    return [{"x_m": float(cx[i]), "y_m": float(cy[i]), "radius_m": float(radius[i]),
             "seen_unix_s": float(seen_unix_s)} for i in order]


def circles_mask(circles, xs_m, ys_m, inflate_m: float = 0.0) -> "np.ndarray":
    """Bool mask [row, col] of cell centres (xs_m per column, ys_m per row, ENU) lying within
    `inflate_m` of any circle (x_m, y_m, radius_m)."""
    import numpy as np

    xs = np.asarray(xs_m, dtype=float)
    ys = np.asarray(ys_m, dtype=float)
    mask = np.zeros((ys.size, xs.size), dtype=bool)
    if xs.size == 0 or ys.size == 0:
        return mask
    res_x = float(xs[1] - xs[0]) if xs.size > 1 else 1.0
    res_y = float(ys[1] - ys[0]) if ys.size > 1 else 1.0
    for x, y, r in circles:
        reach = float(r) + float(inflate_m)
        c0 = max(0, int(np.floor((x - reach - xs[0]) / res_x)))
        c1 = min(xs.size, int(np.ceil((x + reach - xs[0]) / res_x)) + 1)
        r0 = max(0, int(np.floor((y - reach - ys[0]) / res_y)))
        r1 = min(ys.size, int(np.ceil((y + reach - ys[0]) / res_y)) + 1)
        if c0 >= c1 or r0 >= r1:
            continue
        d = np.hypot(xs[None, c0:c1] - x, ys[r0:r1, None] - y)
        mask[r0:r1, c0:c1] |= d <= reach
    return mask


class FleetObstacles:
    """Glue between a ZenohBus and the companion's loop: shares what we see, merges the rest.

    `share(...)` publishes our occupied cells (as covering circles, nearest first) and our
    tracked movers, at most every `share_period_s` (wall clock). Other rovers' payloads are
    merged on zenoh's thread into a `SharedObstacles` (lock-protected); `mask(...)` gives the
    cells they block, for the planning grid. Peer obstacles within `self_clear_m` of our own
    position are ignored: they are most likely this rover, seen by the other one.
    """

    def __init__(self, bus, our_sysid: int, *, max_age_s: float = 30.0,
                 share_period_s: float = 1.0, self_clear_m: float = 1.0,
                 clock=None) -> None:
        import threading
        import time

        self._clock = clock or time.time
        self._monotonic = time.monotonic
        self._lock = threading.Lock()
        self.shared = SharedObstacles(our_sysid, None, max_age_s=max_age_s)
        self.share_period_s = float(share_period_s)
        self.self_clear_m = float(self_clear_m)
        self._last_share = -math.inf
        self._bus = bus
        self.received = 0
        self._sources: set[int] = set()
        bus.on_peer_obstacles(self._on_payload)

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> None:
        """Our ENU origin; peer obstacles are converted around it."""
        with self._lock:
            self.shared.set_home((float(lat_deg), float(lon_deg), float(alt_m)))

    def _on_payload(self, payload: dict) -> None:
        with self._lock:
            kept = self.shared.ingest(payload, self._clock())
            self.received += 1
            first = payload["sysid"] not in self._sources
            self._sources.add(payload["sysid"])
        if first:
            log.info("obstacles from rover %s: %d kept of %d (home %s)", payload["sysid"], kept,
                     len(payload.get("obstacles", ())), self.shared.home_latlon)

    def circles(self, near_m=None) -> list[tuple[float, float, float]]:
        """Fresh peer obstacles (x_m, y_m, radius_m) in our ENU frame, minus any on us."""
        with self._lock:
            out = self.shared.circles(self._clock())
        if near_m is None:
            return out
        px, py = float(near_m[0]), float(near_m[1])
        return [c for c in out if math.hypot(c[0] - px, c[1] - py) > c[2] + self.self_clear_m]

    def mask(self, xs_m, ys_m, inflate_m: float, near_m=None):
        """Cells (centres xs_m, ys_m) within `inflate_m` of a fresh peer obstacle."""
        return circles_mask(self.circles(near_m), xs_m, ys_m, inflate_m)

    def share(self, occupied, resolution_m: float, origin_m, near_m=None, movers=(),
              max_count: int = 512) -> bool:
        """Publish our obstacles if `share_period_s` has passed; returns True when sent.

        `movers`: extra circles {"x_m", "y_m", "radius_m"[, "vx_mps", "vy_mps"]}.
        """
        now_mono = self._monotonic()
        if now_mono - self._last_share < self.share_period_s:
            return False
        self._last_share = now_mono
        now = self._clock()
        obs = [dict(m, seen_unix_s=now) for m in movers]
        obs += obstacles_from_grid(occupied, resolution_m, origin_m, now, near_m=near_m,
                                   max_count=max(0, max_count - len(obs)))
        return bool(self._bus.publish_obstacles({"obstacles": obs}))

"""What the companion knows of the world: an ENU occupancy grid and a list of moving obstacles.

Layers (all on one grid around home, local ENU metres, `occupied[row, col]`):
- **static**: the prior map (`--map`, any `GridMap.load` format, laid with its own origin
  relative to home) and the geofence (inclusion polygons: outside blocked; exclusion polygons
  and circles: inside blocked). Never decays.
- **sensed**: log-odds occupancy from OBSTACLE_DISTANCE. Every cell of a sector's wedge closer
  than the reading is a miss (ray clearing); the reading's nearest surface point is a hit, on
  the wedge edge its neighbours point to (`nearest_angles`), with the points of adjacent
  sectors closer than the rover's width joined (`surface_points`). A hit first wipes out any
  free evidence of its cell, so an obstacle that appears in known free space is blocked by the
  very first scan that sees it. Misses pull a cell back to free, so an obstacle that moved away
  leaves no ghost after a few scans; cells out of sight decay towards unknown with time
  constant `decay_s`.
- **tracks**: one point per hit sector, clustered by angular neighbourhood, associated with the
  tracks of earlier scans (nearest within a gate) and given a filtered velocity. Tracks that
  move onto cells seen free, standing apart from other occupied cells, are the dynamic
  obstacles handed to the local planner (`movers`).

The grid covers home, the rover, the goal, the prior map and the fence with `pad_m` around;
`expanded` grows it (keeping what was seen) when the way to the goal may lie beyond it.

OBSTACLE_DISTANCE per the MAVLink spec: sector i is centred on angle_offset + i * increment
degrees (increment_f when non-zero, else increment), clockwise from the nose for
MAV_FRAME_BODY_FRD, from north for MAV_FRAME_GLOBAL / LOCAL_NED; distances in cm;
max_distance + 1 = nothing within range (the whole wedge is cleared to max_distance);
UINT16_MAX = no data (sector skipped). The spec makes 0 valid ("touching"): readings below
min_distance are taken as an obstacle at min_distance (the safe side) and counted.

Planning uses the occupied layers inflated by rover_radius_m + margin_m (gaps of 2 * radius +
0.5 m stay passable, see `WorldConfig`); a route is checked against the layers inflated by the
rover radius alone (`route_is_clear`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from companion.config import WorldConfig
from planner.grid import GridMap

log = logging.getLogger(__name__)

UINT16_MAX = 65535
FRAME_BODY_FRD = 12
NORTH_FRAMES = (0, 1)  # MAV_FRAME_GLOBAL, MAV_FRAME_LOCAL_NED: north aligned
MIN_INCREMENT_DEG = 0.01  # at most 36 000 sectors in a full circle
BEYOND_CELLS = 0.25       # hits are marked this far (cells) past the reading (`surface_points`)


@dataclass(frozen=True)
class Scan:
    """One OBSTACLE_DISTANCE decoded: per used sector its ENU angle and what it says.

    `angle_rad` is the sector centre as an ENU angle (counter-clockwise from east),
    `range_m` the reading in metres (for `nothing` sectors: max_range_m),
    `nothing` True where the reading was max_distance + 1, `half_width_rad` half a sector.
    """

    angle_rad: np.ndarray
    range_m: np.ndarray
    nothing: np.ndarray
    min_range_m: float
    max_range_m: float
    half_width_rad: float
    close_readings: int = 0
    bad_readings: int = 0
    ref_enu_rad: float = 0.0
    offset_deg: float = 0.0
    increment_deg: float = 5.0
    table_m: np.ndarray | None = None      # per sector index 0..360/inc-1: reading m, NaN unusable
    table_nothing: np.ndarray | None = None
    sector: np.ndarray | None = None       # sector index of each used sector


def decode_obstacle_distance(msg, yaw_enu_rad: float) -> Scan | None:
    """An OBSTACLE_DISTANCE message and the rover's ENU yaw -> a `Scan` (None when unusable)."""
    inc_deg = float(msg.increment_f) if getattr(msg, "increment_f", 0.0) > 0 else float(msg.increment)
    # finer than MIN_INCREMENT_DEG is no sensor: the sector table (360 / increment entries)
    # would be gigabytes or fail to allocate (increment_f = 1e-30 once killed the process)
    if not (math.isfinite(inc_deg) and inc_deg >= MIN_INCREMENT_DEG):
        return None
    frame = getattr(msg, "frame", FRAME_BODY_FRD)
    if frame == FRAME_BODY_FRD:
        ref_enu = yaw_enu_rad          # nose direction; body angles run clockwise from it
    elif frame in NORTH_FRAMES:
        ref_enu = math.pi / 2.0        # north
    else:
        return None
    offset_deg = float(getattr(msg, "angle_offset", 0.0))
    n_used = min(len(msg.distances), int(math.ceil(360.0 / inc_deg - 1e-9)))
    d = np.asarray(msg.distances[:n_used], dtype=np.int64)
    min_cm, max_cm = int(msg.min_distance), int(msg.max_distance)
    if max_cm <= min_cm or max_cm <= 0:
        return None
    idx = np.arange(n_used)
    no_data = d == UINT16_MAX
    nothing = d == max_cm + 1
    bad = (d > max_cm + 1) & ~no_data
    close = (d < min_cm) & ~no_data
    valid = ~no_data & ~bad
    rng = np.clip(d, min_cm, max_cm).astype(float) / 100.0
    rng[nothing] = max_cm / 100.0
    body_deg = offset_deg + idx * inc_deg
    angle = ref_enu - np.radians(body_deg)        # clockwise in the sensor frame
    angle = (angle + math.pi) % (2 * math.pi) - math.pi
    n_total = int(round(360.0 / inc_deg))
    table = np.full(max(n_total, n_used), np.nan)
    table[:n_used] = np.where(valid, rng, np.nan)
    tnothing = np.zeros(len(table), dtype=bool)
    tnothing[:n_used] = nothing & valid
    return Scan(angle[valid], rng[valid], nothing[valid], min_cm / 100.0, max_cm / 100.0,
                math.radians(inc_deg) / 2.0, int(close.sum()), int(bad.sum()),
                ref_enu, offset_deg, inc_deg, table, tnothing, idx[valid])


def nearest_angles(scan: Scan, tol_m: float = 0.02, continuity: float = 0.5, flat: float = 0.05,
                   plane_tol: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Where on its wedge each hit sector's nearest surface lies, as ENU angles (rad).

    A reading is the minimum range over the sector's wedge, so the surface it saw lies somewhere
    on the arc at that range. Putting it on the centre line is wrong by up to half a sector
    sideways: a wall seen at a grazing angle then lands far too near (5 deg sectors, wall 1.5 m
    to the side and ahead at 5 deg: 1.0 m instead of 1.5 m). The neighbours say where it is: when
    one neighbour reads shorter on the same surface, the surface falls towards it, so the
    nearest point of this wedge is on the edge it shares with that neighbour; when both read
    longer, the sector holds a local minimum and its centre line is the best guess; when both
    read shorter on walls that keep falling away (a concave corner), both edges are returned.
    A shorter neighbour counts as the same surface when it is within `flat` of this reading, or within `continuity` (across
    a 5 deg sector a wall seen 10 deg off grazing changes range by 49 %) and the sector beyond
    it is shorter still, the three readings lying on one straight wall within `plane_tol` (a
    wall seen edge-on keeps falling towards its foot; an occluder's face falls at another rate). Otherwise it is
    an occluder's edge (a local minimum of its own), which says nothing of where in this wedge
    the far surface is nearest, so the centre line stays. Readings within `tol_m` count as equal (a tie with one neighbour
    puts the point on their shared edge). Returns (first, second) per hit sector, equal unless
    both edges.
    """
    hit = ~scan.nothing
    sec = scan.sector[hit]
    r = scan.range_m[hit]
    a = scan.angle_rad[hit]
    n = len(scan.table_m)
    table = np.where(np.isnan(scan.table_m) | scan.table_nothing, np.inf, scan.table_m)
    r_next = table[(sec + 1) % n]     # the next sector clockwise: ENU angle a - increment
    r_prev = table[(sec - 1) % n]
    r_next2 = table[(sec + 2) % n]
    r_prev2 = table[(sec - 2) % n]
    hw = scan.half_width_rad
    # the same surface: a small step, or a bigger one that the next sector continues (a wall
    # seen edge-on keeps falling towards its foot; an occluder's edge is a local minimum)
    # on one straight wall, the nearest points of consecutive sectors fall on their far edges,
    # equally spaced rays, where 1/range is a sinusoid: u(k-1) + u(k+1) = 2 cos(inc) u(k)
    two_cos = 2.0 * math.cos(math.radians(scan.increment_deg))
    with np.errstate(divide="ignore", invalid="ignore"):
        plane_next = np.abs(1.0 / r + 1.0 / r_next2 - two_cos / r_next) <= plane_tol * two_cos / r_next
        plane_prev = np.abs(1.0 / r + 1.0 / r_prev2 - two_cos / r_prev) <= plane_tol * two_cos / r_prev
    falls_next = (r - r_next <= continuity * r) & (r_next2 < r_next - tol_m) & plane_next
    falls_prev = (r - r_prev <= continuity * r) & (r_prev2 < r_prev - tol_m) & plane_prev
    n_less = (r_next < r - tol_m) & ((r - r_next <= flat * r) | falls_next)
    p_less = (r_prev < r - tol_m) & ((r - r_prev <= flat * r) | falls_prev)
    n_tie = np.abs(r_next - r) <= tol_m
    p_tie = np.abs(r_prev - r) <= tol_m
    # a tie with one neighbour and a longer reading (not "nothing") on the other: a wall's foot
    # on their shared edge; with nothing beyond, the object may end anywhere in this wedge
    to_next = (n_less & ~p_less) | (~n_less & ~p_less & n_tie & ~p_tie & np.isfinite(r_prev))
    to_prev = (p_less & ~n_less) | (~n_less & ~p_less & p_tie & ~n_tie & np.isfinite(r_next))
    first = np.where(to_next, a - hw, np.where(to_prev, a + hw, a))
    # a concave corner: both walls keep falling away from it (a near occluder on one side
    # with a far wall on the other is no corner: the far wall's side holds the point)
    both = n_less & p_less & falls_next & falls_prev
    one = n_less & p_less & ~both
    first = np.where(one & falls_next, a - hw, np.where(one & falls_prev, a + hw,
                                                        np.where(one, a, first)))
    first = np.where(both, a - hw, first)
    second = np.where(both, a + hw, first)
    return first, second


def sector_points(scan: Scan, px: float, py: float, beyond_m: float = 0.0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """One ENU point (x_m, y_m) per hit sector: its nearest surface point (`nearest_angles`;
    the middle of the two edges' points where both are returned), `beyond_m` past the reading
    along the ray (see `surface_points`)."""
    hit = ~scan.nothing
    first, second = nearest_angles(scan)
    r = scan.range_m[hit] + beyond_m
    x = px + r * 0.5 * (np.cos(first) + np.cos(second))
    y = py + r * 0.5 * (np.sin(first) + np.sin(second))
    return x, y


def surface_points(scan: Scan, px: float, py: float, join_gap_m: float, join_max_m: float,
                   step_m: float, beyond_m: float = 0.0, extend_max_m: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """ENU points (x_m, y_m) a scan saw occupied from the pose (px, py): each hit sector's
    nearest point (`nearest_angles`), and the segments between the points of angularly adjacent
    sectors that lie less than `join_gap_m` apart within `join_max_m` of the rover, sampled every
    `step_m` (a gap narrower than the rover is no gap, and a 5 deg sector at range leaves holes
    between the points of one wall that a planner would squeeze through). Points are taken
    `beyond_m` past the reading along the ray: a surface point lies on the edge of its
    obstacle, and one exactly on a cell boundary (a wall on a grid line) then marks the cell
    behind the surface, not the free cell in front of it. A wall's last sector is drawn on
    into its wedge (where the wall may go on, for all the reading says) only within
    `extend_max_m` (default `join_max_m`): far off the wedge is wide, and drawing it would
    close a gap the rover fits through before it comes near enough to see it."""
    hit = ~scan.nothing
    r = scan.range_m[hit] + beyond_m
    first, second = nearest_angles(scan)
    ang = np.concatenate([first, second])
    rr = np.concatenate([r, r])
    xs, ys = [px + rr * np.cos(ang)], [py + rr * np.sin(ang)]
    # chain per hit sector: its two points, then on to the next sector clockwise
    sec = scan.sector[hit]
    n = len(scan.table_m)
    a = scan.angle_rad[hit]
    order = np.argsort(sec)
    sec, r, first, second, a = sec[order], r[order], first[order], second[order], a[order]
    # a sector's points run from its prev edge (second) to its next edge (first)
    ax, ay = px + r * np.cos(second), py + r * np.sin(second)
    bx, by = px + r * np.cos(first), py + r * np.sin(first)
    segs = [(ax, ay, bx, by, r <= join_max_m, True)]
    if len(sec) > 1:
        nxt = np.roll(np.arange(len(sec)), -1)
        prv = np.roll(np.arange(len(sec)), 1)
        adjacent = (sec[nxt] - sec) % n == 1
        near = (r <= join_max_m) & (r[nxt] <= join_max_m)
        segs.append((bx, by, ax[nxt], ay[nxt], adjacent & near, True))
        # the last sector of a wall (its point on the edge towards the wall, nothing of that
        # wall beyond): the wall goes on into the wedge for all the reading says, so it is
        # drawn on along the line from the neighbour's point
        hw = scan.half_width_rad
        width = 2.0 * hw * r
        extend_max_m = join_max_m if extend_max_m is None else min(extend_max_m, join_max_m)

        def beside(k):
            return ((sec[k] - sec) % n == 1) | ((sec - sec[k]) % n == 1)

        # (neighbour the wall comes from, the other one, the edge the point sits on, our point,
        # the neighbour's point nearest to ours)
        for towards, other, edge, (x0, y0), (xn, yn) in (
                (nxt, prv, a - hw, (bx, by), (ax[nxt], ay[nxt])),
                (prv, nxt, a + hw, (ax, ay), (bx[prv], by[prv]))):
            placed = (np.isclose(first, edge) & np.isclose(second, edge) & (r <= extend_max_m)
                      & (r[towards] <= join_max_m) & beside(towards))
            ends = placed & ~(beside(other) & (np.abs(r[other] - r) < join_gap_m))
            dx, dy = x0 - xn, y0 - yn
            length = np.hypot(dx, dy)
            ok = ends & (length > 1e-6)
            if ok.any():
                # one wedge width on at most (and no farther than the neighbour's point lies
                # behind): seen obliquely a wedge spans more wall than that, but drawing all of
                # it closes 1.2 m doors from 2 m away (measured in the doorways world)
                f = np.minimum(width / np.maximum(length, 1e-6), 1.0)
                segs.append((x0, y0, x0 + dx * f, y0 + dy * f, ok, False))
    for x0, y0, x1, y1, use, gap_limited in segs:
        length = np.hypot(x1 - x0, y1 - y0)
        use = use & (length > step_m)
        if gap_limited:
            use = use & (length < join_gap_m)
        if not use.any():
            continue
        k = int(np.ceil(length[use].max() / step_m)) + 1
        f = np.linspace(0.0, 1.0, k)[None, :]
        xs.append((x0[use, None] + (x1 - x0)[use, None] * f).ravel())
        ys.append((y0[use, None] + (y1 - y0)[use, None] * f).ravel())
    return np.concatenate(xs), np.concatenate(ys)


@dataclass
class Track:
    """A tracked obstacle cluster in ENU metres."""

    x_m: float
    y_m: float
    r_m: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    last_s: float = 0.0
    hits: int = 1
    moved_in: int = 0       # scans in which it stood on cells known to be free before
    x0_m: float | None = None   # where it was first seen
    y0_m: float | None = None

    @property
    def travelled_m(self) -> float:
        """Straight-line distance (m) from where the track was first seen."""
        if self.x0_m is None:
            return 0.0
        return math.hypot(self.x_m - self.x0_m, self.y_m - self.y0_m)

    @property
    def speed_mps(self) -> float:
        """Filtered speed in m/s."""
        return math.hypot(self.vx_mps, self.vy_mps)


def _disk(radius_cells: float) -> np.ndarray:
    """Structuring element: offsets whose centre distance is strictly below `radius_cells`."""
    k = max(int(math.ceil(radius_cells)), 0)
    yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
    disk = (xx * xx + yy * yy) < radius_cells * radius_cells - 1e-9
    disk[k, k] = True
    return disk


def _dilate(occ: np.ndarray, disk: np.ndarray) -> np.ndarray:
    if disk.shape == (1, 1):
        return occ.copy()
    return ndimage.binary_dilation(occ, structure=disk)


def rasterise_polygon(poly_m, xs_m: np.ndarray, ys_m: np.ndarray) -> np.ndarray:
    """Bool mask [row, col] of cell centres (ENU xs_m per column, ys_m per row) inside a polygon."""
    from matplotlib.path import Path as MplPath

    xx, yy = np.meshgrid(xs_m, ys_m)
    pts = np.column_stack([xx.ravel(), yy.ravel()])
    return MplPath(np.asarray(poly_m, dtype=float)).contains_points(pts).reshape(xx.shape)


class WorldModel:
    """Occupancy layers + tracker on a fixed ENU grid (see the module docstring)."""

    def __init__(self, origin_m: tuple[float, float], size_cells: tuple[int, int],
                 cfg: WorldConfig = WorldConfig()) -> None:
        self.cfg = cfg
        self.res = cfg.resolution_m
        self.origin = (float(origin_m[0]), float(origin_m[1]))
        rows, cols = int(size_cells[0]), int(size_cells[1])
        if rows <= 0 or cols <= 0:
            raise ValueError("grid size must be positive")
        self.shape = (rows, cols)
        self.static = np.zeros(self.shape, dtype=bool)
        self.logodds = np.zeros(self.shape, dtype=np.float32)
        self.xs_m = self.origin[0] + (np.arange(cols) + 0.5) * self.res
        self.ys_m = self.origin[1] + (np.arange(rows) + 0.5) * self.res
        self._plan_disk = _disk((cfg.rover_radius_m + cfg.margin_m) / self.res)
        self._hard_disk = _disk(cfg.rover_radius_m / self.res)
        self._static_plan = np.zeros(self.shape, dtype=bool)
        self._static_hard = np.zeros(self.shape, dtype=bool)
        self._sensed_hard = np.zeros(self.shape, dtype=bool)  # kept up to date per scan window
        self._near_static = np.zeros(self.shape, dtype=bool)
        self._far_static = np.zeros(self.shape, dtype=bool)
        self.tracks: list[Track] = []
        self._priors: list[GridMap] = []    # kept to lay them again on a grown grid
        self._fences: list[dict] = []
        self.last_block_m: tuple[float, float] | None = None  # where route_is_clear failed
        self.last_block_kind = ""   # and by what: "mover", "off-grid" or "occupied"
        self.version = 0
        self.scans = 0
        self.last_scan_s: float | None = None
        self._last_decay_s: float | None = None
        self.counters = {"close_readings": 0, "bad_readings": 0, "scans_without_pose": 0,
                         "empty_scans": 0, "sparse_scans": 0}

    # --- construction helpers ------------------------------------------------------------
    @classmethod
    def around(cls, points_m, cfg: WorldConfig = WorldConfig(), extent=None) -> "WorldModel":
        """A model whose grid covers `points_m` (and the `extent` box) with `cfg.pad_m` around."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        if extent is not None:
            lo = np.minimum(lo, extent[0])
            hi = np.maximum(hi, extent[1])
        lo = lo - cfg.pad_m
        hi = hi + cfg.pad_m
        res = cfg.resolution_m
        lo = np.floor(lo / res) * res
        cols = int(math.ceil((hi[0] - lo[0]) / res))
        rows = int(math.ceil((hi[1] - lo[1]) / res))
        return cls((float(lo[0]), float(lo[1])), (rows, cols), cfg)

    def grid_template(self) -> GridMap:
        """An empty GridMap with this model's placement (for frame conversions)."""
        return GridMap(np.zeros(self.shape, dtype=bool), self.res, self.origin)

    def _cells_of(self, x_m, y_m):
        i = np.floor((np.asarray(x_m) - self.origin[0]) / self.res).astype(np.int64)
        j = np.floor((np.asarray(y_m) - self.origin[1]) / self.res).astype(np.int64)
        return i, j

    def _refresh_static(self) -> None:
        self._static_plan = _dilate(self.static, self._plan_disk)
        self._static_hard = _dilate(self.static, self._hard_disk)
        # sensed hits this close to a known static obstacle only restate it, usually worse (a
        # hit may lie half a sector sideways of the surface it saw, enough to close a mapped
        # 1.25 m gap); they are left out of planning. Far hits, whose sideways error grows with
        # range, are not even recorded within the wider far shadow.
        cfg = self.cfg
        none = np.zeros(self.shape, dtype=bool)
        self._near_static = _dilate(self.static, _disk(cfg.static_shadow_m / self.res)) \
            if cfg.static_shadow_m > 0 else none
        self._far_static = _dilate(self.static, _disk(cfg.static_shadow_far_m / self.res)) \
            if cfg.static_shadow_far_m > 0 and self.static.any() else none
        self.version += 1

    def add_prior_map(self, grid: GridMap) -> None:
        """Lay a prior map (its own origin and resolution, ENU around home) into the static layer.

        Each model cell takes the map cell under its centre; off-map cells stay as they are. A
        map coarser than the model is grown by half its cell minus half of ours (the true edge
        of a blocked map cell may lie that far out).
        """
        xx, yy = np.meshgrid(self.xs_m, self.ys_m)
        ci = np.floor((xx - grid.origin[0]) / grid.resolution).astype(np.int64)
        cj = np.floor((yy - grid.origin[1]) / grid.resolution).astype(np.int64)
        on = (ci >= 0) & (ci < grid.width) & (cj >= 0) & (cj < grid.height)
        blocked = np.zeros(self.shape, dtype=bool)
        blocked[on] = grid.occupied[cj[on], ci[on]]
        if grid.resolution > self.res * 1.5:
            # a coarser map's cell edge may lie up to half its cell from where the finer model
            # cell ends: grow by that much (less our own half cell) to stay on the safe side
            grow = (grid.resolution - self.res) / 2.0 / self.res
            blocked = _dilate(blocked, _disk(grow + 1.0))
        self.static |= blocked
        self._priors.append(grid)
        self._refresh_static()

    def add_fence(self, fence: dict) -> None:
        """Rasterise a geofence (from `MissionClient.fence`) into the static layer."""
        blocked = np.zeros(self.shape, dtype=bool)
        if fence.get("inclusion"):
            inside_any = np.zeros(self.shape, dtype=bool)
            for poly in fence["inclusion"]:
                inside_any |= rasterise_polygon(poly, self.xs_m, self.ys_m)
            blocked |= ~inside_any
        for poly in fence.get("exclusion", []):
            blocked |= rasterise_polygon(poly, self.xs_m, self.ys_m)
        xx, yy = np.meshgrid(self.xs_m, self.ys_m)
        incl = fence.get("inclusion_circles", [])
        if incl:
            inside_any = np.zeros(self.shape, dtype=bool)
            for cx, cy, r in incl:
                inside_any |= (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
            blocked |= ~inside_any
        for cx, cy, r in fence.get("exclusion_circles", []):
            blocked |= (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
        self.static |= blocked
        self._fences.append(fence)
        self._refresh_static()

    def extent_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower-left, upper-right) corners of the grid in ENU metres."""
        lo = np.array(self.origin)
        return lo, lo + np.array([self.shape[1], self.shape[0]]) * self.res

    def forget_sensed(self, x_m: float, y_m: float, keep_within_m: float) -> int:
        """Set every sensed cell farther than `keep_within_m` from the ENU point back to
        unknown (the prior map and fence stay); returns how many occupied cells were forgotten.
        The planner's last resort before "unreachable": what blocks the way may be ghosts of
        movers seen from afar that no ray has passed through since."""
        far = ((self.xs_m[None, :] - x_m) ** 2 + (self.ys_m[:, None] - y_m) ** 2
               > keep_within_m ** 2)
        forgotten = int(np.count_nonzero(far & (self.logodds > self.cfg.l_occupied)))
        self.logodds[far] = 0.0
        self._sensed_hard = _dilate((self.logodds > self.cfg.l_occupied) & ~self._near_static,
                                    self._hard_disk)
        self.version += 1
        return forgotten

    def expanded(self, lo_m, hi_m) -> "WorldModel":
        """A copy of this model on a grid grown (whole cells, same alignment) to also cover
        the ENU box lo_m..hi_m: prior maps and fences laid again, sensed evidence, tracks,
        counters and clocks carried over; new cells start unknown."""
        old_lo, old_hi = self.extent_m()
        lo = np.minimum(old_lo, np.asarray(lo_m, float))
        hi = np.maximum(old_hi, np.asarray(hi_m, float))
        pad_lo = np.ceil((old_lo - lo) / self.res - 1e-9).astype(int)
        pad_hi = np.ceil((hi - old_hi) / self.res - 1e-9).astype(int)
        origin = old_lo - pad_lo * self.res
        shape = (self.shape[0] + pad_lo[1] + pad_hi[1], self.shape[1] + pad_lo[0] + pad_hi[0])
        new = WorldModel((float(origin[0]), float(origin[1])), shape, self.cfg)
        for grid in self._priors:
            new.add_prior_map(grid)
        for fence in self._fences:
            new.add_fence(fence)
        rs = slice(pad_lo[1], pad_lo[1] + self.shape[0])
        cs = slice(pad_lo[0], pad_lo[0] + self.shape[1])
        new.logodds[rs, cs] = self.logodds
        new._sensed_hard = _dilate((new.logodds > self.cfg.l_occupied) & ~new._near_static,
                                   new._hard_disk)
        new.tracks = list(self.tracks)
        new.scans, new.last_scan_s, new._last_decay_s = self.scans, self.last_scan_s, \
            self._last_decay_s
        new.counters = self.counters
        new.version = self.version + 1
        return new

    def growth_may_help(self, blocked: np.ndarray, a: tuple[str, tuple[float, float]],
                        b: tuple[str, tuple[float, float]], band_cells: int = 1) -> str | None:
        """None when a grown grid may hold a way between two named ENU points (`a`, `b` =
        (name, (x_m, y_m))) that `blocked` (a grid of this shape) has not: they lie in
        different free regions and both regions reach the band of `band_cells` along the
        grid's edge (a planner that counts off-grid as blocked inflates the edge itself).
        Else why not: "<name> walled in" (its region stays inside the grid, or it has no free
        cell within 3 cells) or "same region" (connected here: what failed was not the grid's
        size). Regions are 4-connected: an 8-neighbour walk that never cuts a corner joins
        the same cells."""
        labels, _ = ndimage.label(~blocked)
        w = max(int(band_cells), 1)
        edge = np.unique(np.concatenate([labels[:w, :].ravel(), labels[-w:, :].ravel(),
                                         labels[:, :w].ravel(), labels[:, -w:].ravel()]))
        edge = edge[edge > 0]
        found = []
        for name, (x_m, y_m) in (a, b):
            i, j = self._cells_of(x_m, y_m)
            rs, cs = self._window(x_m, y_m, 3.5 * self.res)
            sub = labels[rs, cs]
            if not (sub > 0).any():
                return f"{name} walled in"
            jj, ii = np.nonzero(sub > 0)
            k = int(np.argmin((jj + rs.start - int(j)) ** 2 + (ii + cs.start - int(i)) ** 2))
            if sub[jj[k], ii[k]] not in edge:
                return f"{name} walled in"
            found.append(sub[jj[k], ii[k]])
        return "same region" if found[0] == found[1] else None

    # --- sensing -------------------------------------------------------------------------
    def integrate(self, msg, pose_x_m: float, pose_y_m: float, yaw_enu_rad: float,
                  now_s: float) -> Scan | None:
        """Fold one OBSTACLE_DISTANCE taken at the given ENU pose into the sensed layer."""
        scan = decode_obstacle_distance(msg, yaw_enu_rad)
        if scan is None:
            self.counters["bad_readings"] += 1
            return None
        self.counters["close_readings"] += scan.close_readings
        self.counters["bad_readings"] += scan.bad_readings
        if len(scan.angle_rad) == 0:
            self.counters["empty_scans"] += 1
            return scan
        self._decay(now_s)
        # what the map said of each hit cell before this scan: free there means something moved in
        hx, hy = sector_points(scan, pose_x_m, pose_y_m, self.res * BEYOND_CELLS)
        hi_, hj_ = self._cells_of(hx, hy)
        on = (hi_ >= 0) & (hi_ < self.shape[1]) & (hj_ >= 0) & (hj_ < self.shape[0])
        was_free = np.zeros(len(hi_), dtype=bool)
        was_free[on] = self.logodds[hj_[on], hi_[on]] < 0.0
        self._integrate_scan(scan, pose_x_m, pose_y_m)
        self._update_tracks(scan, pose_x_m, pose_y_m, now_s, was_free)
        n_sectors = max(int(round(360.0 / scan.increment_deg)), 1)
        # readings under min_distance do not count as seeing: "touching" all round is a
        # covered or failed sensor (its hits fall inside the rover's own disc, cleared above)
        seen = len(scan.angle_rad) - scan.close_readings
        if seen >= self.cfg.min_valid_fraction * min(n_sectors, 72):
            self.last_scan_s = now_s   # a scan that sees most of the circle: the rover can see
        else:
            self.counters["sparse_scans"] += 1
        self.scans += 1
        return scan

    def _window(self, x_m: float, y_m: float, reach_m: float):
        i0, j0 = self._cells_of(x_m - reach_m, y_m - reach_m)
        i1, j1 = self._cells_of(x_m + reach_m, y_m + reach_m)
        i0, j0 = max(int(i0), 0), max(int(j0), 0)
        i1, j1 = min(int(i1) + 1, self.shape[1]), min(int(j1) + 1, self.shape[0])
        return slice(j0, j1), slice(i0, i1)

    def _integrate_scan(self, scan: Scan, px: float, py: float) -> None:
        cfg = self.cfg
        reach = scan.max_range_m + self.res
        rs, cs = self._window(px, py, reach)
        if rs.start >= rs.stop or cs.start >= cs.stop:
            return
        dx = self.xs_m[cs][None, :] - px
        dy = self.ys_m[rs][:, None] - py
        r = np.hypot(dx, dy)
        bearing = np.arctan2(dy, dx)
        # sector of each cell: sectors are uniform, centred on offset + i * increment clockwise
        cw_deg = np.degrees(scan.ref_enu_rad - bearing) - scan.offset_deg
        n_tab = len(scan.table_m)
        sec = np.floor(cw_deg / scan.increment_deg + 0.5).astype(np.int64) % int(round(360.0 / scan.increment_deg))
        sec = np.minimum(sec, n_tab - 1)
        reading = scan.table_m[sec]
        nothing = scan.table_nothing[sec]
        covered = ~np.isnan(reading)
        reading = np.where(covered, reading, 0.0)
        half_diag = self.res * 0.7072
        miss = covered & np.where(nothing, r <= scan.max_range_m, r < reading - half_diag)
        lo = self.logodds[rs, cs]
        lo[miss] += cfg.l_miss
        # hits: where on each wedge the nearest surface lies, joined along walls
        hx, hy = surface_points(scan, px, py, cfg.join_gap_m, cfg.join_max_m, self.res * 0.5,
                                self.res * BEYOND_CELLS, cfg.end_extend_max_m)
        hi_, hj_ = self._cells_of(hx, hy)
        on = (hi_ >= 0) & (hi_ < self.shape[1]) & (hj_ >= 0) & (hj_ < self.shape[0])
        hi_, hj_ = hi_[on], hj_[on]
        far = np.hypot(hx[on] - px, hy[on] - py) > cfg.far_hit_m
        keep = ~(far & self._far_static[hj_, hi_])
        hi_, hj_ = hi_[keep], hj_[keep]
        # the rover's own disc is never an obstacle
        self_disc = r <= cfg.rover_radius_m
        np.clip(lo, cfg.l_min, cfg.l_max, out=lo)
        self.logodds[rs, cs] = lo
        if len(hi_):
            # safety first: a hit wipes out earlier free evidence, so a new obstacle shows at once
            vals = np.maximum(self.logodds[hj_, hi_], 0.0) + cfg.l_hit
            self.logodds[hj_, hi_] = np.minimum(vals, cfg.l_max)
        lo = self.logodds[rs, cs]
        lo[self_disc] = np.minimum(lo[self_disc], 0.0)
        self.logodds[rs, cs] = lo
        self._refresh_hard(rs, cs)
        self.version += 1

    def _refresh_hard(self, rs: slice, cs: slice) -> None:
        """Re-grow the sensed cells of the window rs x cs by the rover radius (the window of a
        scan: nothing outside it changed), so `hard_grid` never dilates the whole grid."""
        pad = self._hard_disk.shape[0] // 2 + 1
        R0, R1 = max(rs.start - pad, 0), min(rs.stop + pad, self.shape[0])
        C0, C1 = max(cs.start - pad, 0), min(cs.stop + pad, self.shape[1])
        grown = _dilate((self.logodds[R0:R1, C0:C1] > self.cfg.l_occupied)
                        & ~self._near_static[R0:R1, C0:C1], self._hard_disk)
        # cells of the window itself: exactly the new value; the pad band around it may also be
        # reached from cells outside the window, so there the new value only adds
        inner = (slice(rs.start - R0, rs.stop - R0), slice(cs.start - C0, cs.stop - C0))
        band = self._sensed_hard[R0:R1, C0:C1]
        keep = band.copy()
        band[...] = keep | grown
        # a window cell can only lose its mark if nothing within the radius is occupied any more;
        # such sources all lie inside [R0:R1, C0:C1], so `grown` is exact there
        band[inner] = grown[inner]

    def _decay(self, now_s: float) -> None:
        """Pull every cell towards unknown (log-odds 0), once a second, time constant decay_s."""
        if self._last_decay_s is None:
            self._last_decay_s = now_s
            return
        dt = now_s - self._last_decay_s
        if dt < 1.0 and dt >= 0:
            return
        self._last_decay_s = now_s
        if dt <= 0:
            return
        before = self.logodds > self.cfg.l_occupied
        self.logodds *= np.float32(math.exp(-dt / self.cfg.decay_s))
        if (before & ~(self.logodds > self.cfg.l_occupied)).any():  # some cell was forgotten
            self._sensed_hard = _dilate((self.logodds > self.cfg.l_occupied) & ~self._near_static,
                                        self._hard_disk)
        self.version += 1

    # --- tracker -------------------------------------------------------------------------
    def _clusters(self, scan: Scan, px: float, py: float, was_free=None
                  ) -> list[tuple[float, float, float, bool]]:
        """(x, y, r, moved_in) per cluster of this scan's hits; `moved_in` when any of its
        hits fall on cells the map knew as free (something moved there)."""
        hit = ~scan.nothing
        if not hit.any():
            return []
        order = np.argsort(scan.angle_rad[hit])
        ang = scan.angle_rad[hit][order]
        free = (np.zeros(len(order), dtype=bool) if was_free is None
                else np.asarray(was_free, dtype=bool)[order])
        hx, hy = sector_points(scan, px, py)
        pts = np.column_stack([hx[order], hy[order]])
        gaps = np.hypot(*np.diff(np.vstack([pts, pts[:1]]), axis=0).T)
        # angular adjacency: consecutive sectors only (a missing sector splits a cluster)
        dang = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
        linked = (gaps <= self.cfg.cluster_gap_m) & (dang <= 2.2 * scan.half_width_rad)
        n = len(pts)
        if linked.all():
            return []  # one ring around the rover: walls, not a mover
        start = int(np.argmin(linked)) + 1  # begin right after a break
        clusters, cur = [], []
        for k in range(n):
            idx = (start + k) % n
            cur.append(idx)
            if not linked[idx]:
                clusters.append(cur)
                cur = []
        if cur:
            clusters.append(cur)
        out = []
        for c in clusters:
            p = pts[c]
            span = float(np.hypot(*(p.max(axis=0) - p.min(axis=0))))
            if span > self.cfg.cluster_max_span_m:
                continue
            r_m = max(span / 2.0, 0.2)
            # the sensor sees the near side of a round thing, whose centre lies one radius
            # beyond its nearest range, in the mean direction of its points: a centre that
            # stays put as the view turns (the mean of the visible points slides round with
            # the rover) and moves smoothly (the nearest point jumps from sector to sector)
            d = np.maximum(np.hypot(p[:, 0] - px, p[:, 1] - py), 1e-6)
            ux = float(np.mean((p[:, 0] - px) / d))
            uy = float(np.mean((p[:, 1] - py) / d))
            norm = math.hypot(ux, uy) or 1.0
            reach = float(d.min()) + r_m
            out.append((px + ux / norm * reach, py + uy / norm * reach, r_m,
                        bool(free[c].any())))
        return out

    def _update_tracks(self, scan: Scan, px: float, py: float, now_s: float,
                       was_free=None) -> None:
        cfg = self.cfg
        dets = self._clusters(scan, px, py, was_free)
        used = set()
        for t in self.tracks:
            dt = now_s - t.last_s
            pred = (t.x_m + t.vx_mps * dt, t.y_m + t.vy_mps * dt)
            best, best_d = None, cfg.track_gate_m
            for k, (x, y, _r, _m) in enumerate(dets):
                if k in used:
                    continue
                d = math.hypot(x - pred[0], y - pred[1])
                if d < best_d:
                    best, best_d = k, d
            if best is None:
                continue
            used.add(best)
            x, y, r, moved_in = dets[best]
            t.moved_in += int(moved_in)
            if dt > 1e-6:
                a = 0.35
                t.vx_mps = (1 - a) * t.vx_mps + a * (x - t.x_m) / dt
                t.vy_mps = (1 - a) * t.vy_mps + a * (y - t.y_m) / dt
            t.x_m, t.y_m, t.r_m, t.last_s = x, y, 0.7 * t.r_m + 0.3 * r, now_s
            t.hits += 1
        for k, (x, y, r, moved_in) in enumerate(dets):
            if k not in used:
                self.tracks.append(Track(x, y, r, last_s=now_s, moved_in=int(moved_in),
                                         x0_m=x, y0_m=y))
        self.tracks = [t for t in self.tracks if now_s - t.last_s <= cfg.track_timeout_s]

    def movers(self, now_s: float | None = None) -> list[Track]:
        """Tracks confirmed as moving: enough hits, speed over `mover_min_speed_mps`, seen at
        least twice on cells the map knew as free (a wall whose nearest point slides along with
        a passing rover mostly does not), `mover_min_travel_m` from where they were first seen
        (a post or a box, whose few hit points jitter as the rover's view of them turns, stays
        put) and standing apart from other occupied cells (`_isolated`)."""
        return [t for t in self.tracks if t.hits >= self.cfg.mover_min_hits
                and t.moved_in >= 2 and t.speed_mps >= self.cfg.mover_min_speed_mps
                and t.travelled_m >= self.cfg.mover_min_travel_m and self._isolated(t)]

    def _isolated(self, t: Track) -> bool:
        """True when little is occupied in the ring 0.25-0.75 m beyond the track's radius: a
        mover stands apart, while the nearest point of a wall (which slides along it as the
        rover passes, and may land on cells seen free) has the rest of the wall around it."""
        inner, outer = t.r_m + 0.25, t.r_m + 0.75
        rs, cs = self._window(t.x_m, t.y_m, outer)
        if rs.start >= rs.stop or cs.start >= cs.stop:
            return False
        d = np.hypot(self.xs_m[cs][None, :] - t.x_m, self.ys_m[rs][:, None] - t.y_m)
        ring = (d >= inner) & (d <= outer)
        occ = self.static[rs, cs] | (self.logodds[rs, cs] > self.cfg.l_occupied)
        return int(np.count_nonzero(occ & ring)) < max(3, int(0.04 * np.count_nonzero(ring)))

    # --- what the planner sees -----------------------------------------------------------
    def occupied(self) -> np.ndarray:
        """Raw occupancy (static | sensed), no inflation."""
        return self.static | (self.logodds > self.cfg.l_occupied)

    def planning_grid(self, keep_free_m=()) -> GridMap:
        """The inflated grid for planning; discs of the inflation radius around the points in
        `keep_free_m` (the rover, the goal) are carved free unless blocked by the hard grid."""
        sensed = self.logodds > self.cfg.l_occupied
        plan = self._static_plan | _dilate(sensed, self._plan_disk)
        if keep_free_m:
            hard = self.hard_grid()
            carve_r = self.cfg.rover_radius_m + self.cfg.margin_m + self.res
            for x_m, y_m in keep_free_m:
                rs, cs = self._window(x_m, y_m, carve_r)
                dx = self.xs_m[cs][None, :] - x_m
                dy = self.ys_m[rs][:, None] - y_m
                disc = np.hypot(dx, dy) <= carve_r
                sub = plan[rs, cs]
                sub[disc & ~hard[rs, cs]] = False
                plan[rs, cs] = sub
                # the point's own cell is always free for the planner to start from
                i, j = self._cells_of(x_m, y_m)
                if 0 <= i < self.shape[1] and 0 <= j < self.shape[0]:
                    plan[int(j), int(i)] = False
        return GridMap(plan, self.res, self.origin)

    def _sensed_without_movers(self) -> np.ndarray:
        """Sensed occupancy with the cells of confirmed movers (and the trail a mover leaves
        for a scan or two) removed: movers go to the planner as dynamic obstacles instead, so
        one pacing a corridor is followed or passed, not taken for a wall."""
        sensed = self.logodds > self.cfg.l_occupied
        for t in self.movers():
            reach = t.r_m + self.cfg.mover_clear_m
            rs, cs = self._window(t.x_m, t.y_m, reach)
            dx = self.xs_m[cs][None, :] - t.x_m
            dy = self.ys_m[rs][:, None] - t.y_m
            sub = sensed[rs, cs]
            sub[np.hypot(dx, dy) <= reach] = False
            sensed[rs, cs] = sub
        return sensed

    def _border_cells(self) -> int:
        """Width (cells) of the band along the border that `hard_grid` marks: off the grid
        counts as blocked (as in `route_is_clear`), so the cells whose centre lies within the
        rover radius of an off-grid centre straight across the border."""
        k = self._hard_disk.shape[0] // 2
        return k if k > 0 and self._hard_disk[k, 0] else k - 1

    def hard_grid(self, without_movers: bool | None = None) -> np.ndarray:
        """Occupancy inflated by the rover radius: a rover centre in a True cell touches (off
        the grid counts as occupied, so a band along the border is True). Confirmed movers are
        left out (see `_sensed_without_movers`) when asked (default:
        `WorldConfig.remove_movers`)."""
        if without_movers is None:
            without_movers = self.cfg.remove_movers
        if not without_movers:
            hard = self._static_hard | self._sensed_hard
        else:
            hard = self._static_hard | _dilate(self._sensed_without_movers(), self._hard_disk)
        b = self._border_cells()
        if b > 0:
            hard[:b, :] = hard[-b:, :] = True
            hard[:, :b] = hard[:, -b:] = True
        return hard

    def open_sensed_around(self, hard: np.ndarray, x_m: float, y_m: float) -> bool:
        """Clear, in `hard` (a `hard_grid()`), the cells within the rover radius of the ENU
        point that only sensed occupancy blocks (the static layers and the border stay);
        True when any was blocked."""
        rs, cs = self._window(x_m, y_m, self.cfg.rover_radius_m + self.res)
        dx = self.xs_m[cs][None, :] - x_m
        dy = self.ys_m[rs][:, None] - y_m
        disc = np.hypot(dx, dy) <= self.cfg.rover_radius_m + 0.5 * self.res
        sub = hard[rs, cs]
        clear = disc & sub & ~self._static_hard[rs, cs]
        if not clear.any():
            return False
        b = self._border_cells()   # the border band stays
        rows = np.arange(rs.start, rs.stop)[:, None]
        cols = np.arange(cs.start, cs.stop)[None, :]
        clear &= ((rows >= b) & (rows < self.shape[0] - b) & (cols >= b)
                  & (cols < self.shape[1] - b))
        sub[clear] = False
        hard[rs, cs] = sub
        return bool(clear.any())

    def route_is_clear(self, points_m, skip_m: float = 0.0, movers_within_m: float = 3.0,
                       slack_m: float = 0.0) -> bool:
        """True when the polyline `points_m` (ENU) keeps the rover radius from every occupied
        cell centre, sampled every half cell, ignoring its first `skip_m` metres (the rover may
        stand near a wall), and keeps rover radius + mover radius from every confirmed mover
        over its first `movers_within_m` metres (farther on, the mover will have moved).
        Off-grid counts as blocked. `slack_m` shrinks the rover radius for the test: a route
        that passed the full test must not fail the next cycle on a centimetre of rounding
        (waypoints come back from the autopilot in 1e-7 degrees)."""
        radius_m = self.cfg.rover_radius_m - max(slack_m, 0.0)
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        if len(pts) == 0:
            return False
        samples = [pts[:1]]
        for a, b in zip(pts[:-1], pts[1:]):
            n = max(int(math.ceil(np.hypot(*(b - a)) / (self.res * 0.5))), 1)
            t = np.linspace(0.0, 1.0, n + 1)[1:, None]
            samples.append(a + (b - a) * t)
        s = np.vstack(samples)
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(s, axis=0).T))])
        keep = along >= skip_m
        near_part = s[keep & (along <= movers_within_m)]
        for t in (self.movers() if self.cfg.remove_movers else ()):
            if len(near_part) and np.hypot(near_part[:, 0] - t.x_m, near_part[:, 1] - t.y_m).min() \
                    < t.r_m + radius_m:
                self.last_block_m, self.last_block_kind = (t.x_m, t.y_m), "mover"
                return False
        s = s[keep]
        if len(s) == 0:
            return True
        # cells whose centre lies within the rover radius of a sample point
        k = int(math.ceil(radius_m / self.res)) + 1
        dj, di = np.mgrid[-k:k + 1, -k:k + 1]
        di, dj = di.ravel(), dj.ravel()
        i0, j0 = self._cells_of(s[:, 0], s[:, 1])
        ii = i0[:, None] + di[None, :]
        jj = j0[:, None] + dj[None, :]
        cx = self.origin[0] + (ii + 0.5) * self.res
        cy = self.origin[1] + (jj + 0.5) * self.res
        near = np.hypot(cx - s[:, 0:1], cy - s[:, 1:2]) < radius_m
        ii, jj = ii[near], jj[near]
        on = (ii >= 0) & (ii < self.shape[1]) & (jj >= 0) & (jj < self.shape[0])
        if not on.all():
            self.last_block_m, self.last_block_kind = None, "off-grid"
            return False
        sensed = (self._sensed_without_movers() if self.tracks and self.cfg.remove_movers
                  else None)
        bad = self.static[jj, ii] | ((sensed[jj, ii] if sensed is not None
                                      else self.logodds[jj, ii] > self.cfg.l_occupied)
                                     & ~self._near_static[jj, ii])
        if bad.any():
            k = int(np.argmax(bad))
            self.last_block_m = (float(self.xs_m[ii[k]]), float(self.ys_m[jj[k]]))
            self.last_block_kind = "occupied"
            return False
        return True

    def is_blocked_m(self, x_m: float, y_m: float) -> bool:
        """True when the ENU point lies in a raw occupied cell (or off the grid)."""
        i, j = self._cells_of(x_m, y_m)
        if not (0 <= i < self.shape[1] and 0 <= j < self.shape[0]):
            return True
        return bool(self.occupied()[int(j), int(i)])

    def static_blocked_m(self, x_m: float, y_m: float) -> bool:
        """True when the ENU point lies within the rover radius of the static layers (prior map,
        fence) or off the grid."""
        i, j = self._cells_of(x_m, y_m)
        if not (0 <= i < self.shape[1] and 0 <= j < self.shape[0]):
            return True
        return bool(self._static_hard[int(j), int(i)])

    def contains_m(self, x_m: float, y_m: float) -> bool:
        """True when the ENU point lies on the grid."""
        i, j = self._cells_of(x_m, y_m)
        return bool(0 <= i < self.shape[1] and 0 <= j < self.shape[0])

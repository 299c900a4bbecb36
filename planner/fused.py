"""The fused planner (paper sec. 4-5): improved A* on the contour map, then the improved APF
along the interval points against the obstacles known now, then least-squares fitting.

Two faces:

* `solve_fused` for `plan(..., algorithm="fused")`: one shot over the whole route.
* `FusedPlanner` for the companion's loop: `update(pose, obstacles, now_s)` returns a
  timestamped `Route`. The global path is kept until the goal changes, the map changes shape,
  or the current grid blocks what is left of it; each cycle only runs the improved APF over a
  window of the next interval points and fits that, so a cycle touches a few hundred cells,
  never the whole grid (the grid-wide work, inflation and the contour map, happens only when
  the global path is recomputed or after the map has changed). When the grid blocks the rest
  of the path, the blocked stretch is repaired first: the same global search from the start
  cell to a rejoin point on the old path past the blockage, in a padded window round the two
  (`FusedParams.repair_pad_cells`), spliced onto the old path; only when that finds nothing
  does the search run over the whole map, so "unreachable" still means the full search proved
  there is no way.

Where the paper is silent we chose:

* the global path comes from A* on the contour-weighted cost (see `FusedParams`), the
  principled form of the paper's improved A* (which `global_algorithm="improved-astar"`
  selects); it runs on the grid inflated so that its cell centres keep
  max(`inflation_cells`, `robot_radius_cells`) + the APF's safety margin from every blocked
  cell's edge (the APF could not follow it otherwise), with the cells around the start and
  the goal left open so a robot that starts near a wall can leave it; a gap narrower than
  that is not a way (the goal is "unreachable" rather than a route the robot cannot drive);
* when the APF cannot get through (boxed in, or out of its eq. 11 budget: a dynamic obstacle
  sitting in a passage), the obstacles are rasterised (cells whose centre is within
  radius + robot radius + `raster_margin_cells` of a circle's centre), A* finds a way round in
  the window's box (the whole map for `solve_fused`), and the APF follows that; if the APF
  still fails, that A* path is used as it is when it keeps the robot radius clear; otherwise
  there is no route this cycle (`found=False`, reason "blocked");
* a window never ends on an interval point an obstacle sits on (it is stretched to the next
  free one; an obstacle on the goal gives "goal-blocked");
* the fitted segments are those between the turning points of the global path, as the APF
  crossed them, merged where closer than `fit_merge_cells` (a grid staircase is one bend);
  fitting never reduces the clearance of the unfitted route, nor takes a segment within the
  robot radius of anything it kept clear of; sharp kinks the fit could not remove are cut
  where the chord keeps the same clearances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from scipy import ndimage

from planner.fitting import fit_path
from planner.grid import GridMap
from planner.improved_apf import ImprovedAPFParams, improved_apf_follow, interval_points
from planner.metrics import clearance_profile, densify
from planner.obstacles import obstacle_array
from planner.result import PlanResult, path_length


@dataclass(frozen=True)
class FusedParams:
    """Parameters of the fused planner (cell units).

    `robot_radius_cells`: the robot's radius; every route keeps at least this from the edge of
    every obstacle it was given (and from the map border). `inflation_cells`: the global path
    keeps max(this, `robot_radius_cells`) + the APF's safety margin from the edges of blocked
    cells where the map allows. `contour_influence_cells`:
    influence radius of the contour map of the improved A*. `interval_cells`: R (eq. 8), also
    the radius of the range judgment. `iteration_k`: K of eq. 11. `local_window_points`:
    interval points ahead that `FusedPlanner.update` runs the APF over (None = the whole
    route, as `solve_fused` does). `fit_degree`: polynomial degree of the fit (1 = chords).
    `fit`: whether to fit at all. `fit_merge_cells`: turning points closer than this along the
    route are fitted as one segment (a staircase of grid moves is one bend, not many);
    `fit_max_deviation_cells`: a fit straying farther from its points is split.
    `prune_turn_deg`: kinks sharper than this left after fitting are cut where the chord keeps
    the clearance. `fallback`:
    whether to detour with A* round obstacles the APF cannot pass. `raster_margin_cells`:
    extra radius when rasterising circles for that detour. `off_path_cells`: a robot farther
    than this from its global path replans. `predict_s`, `predict_steps`: `update` also avoids
    each moving obstacle at `predict_steps` points of its next `predict_s` seconds (velocity in
    cells/s; 0 = positions as given).
    `global_algorithm`: the grid search `plan` runs for the global path. Default
    "weighted-contour-astar" (A* on length * (1 + w * contour height / 10), the principled form
    of the paper's contour preference): over 200 seeded random 20x20 maps with 20 obstacles it
    gave the fused route 20 % less total turning than "improved-astar" (the paper's greedy
    screening, which detours round whole blocks: 1.67 against 2.10 rad on average), at the
    same success rate (199 of 199).
    `repair`: when the grid blocks the rest of the global path, `FusedPlanner.update` first
    repairs it (a search in a window from the start cell to a rejoin point on the old path)
    and runs the full global search only when that fails. `repair_pad_cells`: the window is
    the box round the start cell and the rejoin point grown by this many cells (clipped to
    the map). `repair_rejoin_cells`: the rejoin point lies at least this far along the old
    path past its last blocked cell (and past the local window).
    `apf`: gains and limits of the improved APF (its robot radius, R and K are taken from here).
    """

    robot_radius_cells: float = 0.3
    inflation_cells: float = 0.0
    contour_influence_cells: float = 2.0
    interval_cells: float = 2.0
    iteration_k: int = 10
    local_window_points: int | None = 8
    fit_degree: int = 2
    fit_merge_cells: float = 8.0
    fit_max_deviation_cells: float = 0.75
    prune_turn_deg: float = 5.0
    fit: bool = True
    fallback: bool = True
    raster_margin_cells: float = 0.1
    off_path_cells: float = 4.0
    predict_s: float = 0.0
    predict_steps: int = 2
    global_algorithm: str = "weighted-contour-astar"
    repair: bool = True
    repair_pad_cells: int = 40
    repair_rejoin_cells: float = 8.0
    apf: ImprovedAPFParams = field(default_factory=ImprovedAPFParams)

    def __post_init__(self) -> None:
        for name in ("robot_radius_cells", "inflation_cells", "raster_margin_cells",
                     "predict_s", "repair_rejoin_cells"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"FusedParams.{name} must be a finite number >= 0, got {v!r}")
        for name in ("contour_influence_cells", "interval_cells", "off_path_cells"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"FusedParams.{name} must be a positive number, got {v!r}")
        if not (isinstance(self.predict_steps, int) and self.predict_steps >= 1):
            raise ValueError(f"FusedParams.predict_steps must be an integer >= 1, got "
                             f"{self.predict_steps!r}")
        if not (isinstance(self.repair_pad_cells, int) and self.repair_pad_cells >= 1):
            raise ValueError(f"FusedParams.repair_pad_cells must be an integer >= 1, got "
                             f"{self.repair_pad_cells!r}")
        if not (isinstance(self.iteration_k, int) and self.iteration_k > 0):
            raise ValueError(f"FusedParams.iteration_k must be a positive integer, got "
                             f"{self.iteration_k!r}")
        w = self.local_window_points
        if w is not None and not (isinstance(w, int) and w >= 2):
            raise ValueError(f"FusedParams.local_window_points must be None or >= 2, got {w!r}")
        if not (isinstance(self.fit_degree, int) and 1 <= self.fit_degree <= 7):
            raise ValueError(f"FusedParams.fit_degree must be 1..7, got {self.fit_degree!r}")
        if not isinstance(self.apf, ImprovedAPFParams):
            raise TypeError("FusedParams.apf must be ImprovedAPFParams")
        # the APF sees the same robot, R and K
        object.__setattr__(self, "apf", replace(
            self.apf, robot_radius_cells=float(self.robot_radius_cells),
            interval_cells=float(self.interval_cells), iteration_k=self.iteration_k))


@dataclass(frozen=True)
class Route:
    """One cycle's answer of `FusedPlanner.update`.

    `points` (N, 2) cell coordinates, current pose first, goal last (empty when not found):
    the first `info["local_points"]` come from the local planner and keep the robot radius from
    the obstacles passed to `update`; the rest are the global path's interval points beyond
    the window, checked against the grid only (the obstacles will have moved by then);
    `global_points` (M, 2) the global path it was built on; `stamp_s` the `now_s` passed to
    `update`; `replanned_global` whether the global path was recomputed this cycle; `reason`:
    "initial", "goal-changed", "map-changed", "blocked", "off-path", "reused", "at-goal"
    (found), or "unreachable", "blocked", "goal-blocked", "start-blocked", and "stopped" or
    "max_expansions" when the global search was cut short by its budget (not found).
    `info["global"]` says how the global path came about this cycle: "kept" (reused),
    "repaired" (only the blocked stretch was searched again, in a window; `replanned_global`
    is then True too: the path changed), or "full" (the global search over the whole map);
    `info["repair"]` says why a repair was not used when one was tried.
    """

    found: bool
    points: np.ndarray
    global_points: np.ndarray
    stamp_s: float
    replanned_global: bool
    reason: str
    info: dict = field(default_factory=dict, compare=False)


# --- helpers ----------------------------------------------------------------------------
def inflate(occupied: np.ndarray, radius_cells: float) -> np.ndarray:
    """Blocked cells grown by `radius_cells`: a free cell becomes blocked when its centre lies
    closer than that to the edge of the nearest blocked cell (its square; nearest by centre,
    from a Euclidean feature transform) or to the map's border."""
    occ = np.asarray(occupied, dtype=bool)
    if radius_cells <= 0.5:
        return occ.copy()   # every free centre is >= 0.5 from a blocked cell's edge and the border
    fenced = np.pad(occ, 1, constant_values=True)
    _, (jj, ii) = ndimage.distance_transform_edt(~fenced, return_indices=True)
    rows, cols = np.indices(fenced.shape)
    dx = np.maximum(np.abs(cols - ii) - 0.5, 0.0)
    dy = np.maximum(np.abs(rows - jj) - 0.5, 0.0)
    return (fenced | (np.hypot(dx, dy) < radius_cells))[1:-1, 1:-1]


def reinflate(inflated: np.ndarray, old: np.ndarray, new: np.ndarray,
              radius_cells: float) -> np.ndarray | None:
    """`inflate(new, radius_cells)` from `inflated` = `inflate(old, radius_cells)` when the two
    occupancies differ only in a small box: only that box grown by ceil(radius) + 2 cells is
    inflated again (from a box grown twice as much, so that every cell written sees the same
    blocked cells within its reach as on the whole map, and the box's own edge, which
    `inflate` takes for the map's border, lies beyond the reach of every cell written).
    Returns a new array, or None when the change covers more than a quarter of the map (a
    full `inflate` is then as cheap)."""
    if radius_cells <= 0.5:
        return np.array(new, dtype=bool, copy=True)
    diff = old != new
    rows = np.flatnonzero(diff.any(axis=1))
    if len(rows) == 0:
        return inflated.copy()
    cols = np.flatnonzero(diff.any(axis=0))
    h, w = new.shape
    m = int(math.ceil(radius_cells)) + 2
    wy0, wy1 = max(rows[0] - m, 0), min(rows[-1] + m, h - 1)
    wx0, wx1 = max(cols[0] - m, 0), min(cols[-1] + m, w - 1)
    if 4 * (wy1 - wy0 + 1) * (wx1 - wx0 + 1) > h * w:
        return None
    cy0, cy1 = max(wy0 - m, 0), min(wy1 + m, h - 1)
    cx0, cx1 = max(wx0 - m, 0), min(wx1 + m, w - 1)
    part = inflate(new[cy0:cy1 + 1, cx0:cx1 + 1], radius_cells)
    out = inflated.copy()
    out[wy0:wy1 + 1, wx0:wx1 + 1] = part[wy0 - cy0:wy1 - cy0 + 1, wx0 - cx0:wx1 - cx0 + 1]
    return out


def rasterise(shape, obs: np.ndarray, extra_cells: float, offset=(0, 0)) -> np.ndarray:
    """Bool mask of `shape` (rows, cols): cells whose centre (shifted by `offset` = (x0, y0)
    of the mask's cell (0, 0)) lies within radius + `extra_cells` of a circle of `obs`."""
    h, w = shape
    mask = np.zeros((h, w), dtype=bool)
    x0, y0 = offset
    for ox, oy, r, *_ in obs:
        reach = r + extra_cells
        i0 = max(int(math.floor(ox - reach)) - x0, 0)
        i1 = min(int(math.ceil(ox + reach)) - x0, w - 1)
        j0 = max(int(math.floor(oy - reach)) - y0, 0)
        j1 = min(int(math.ceil(oy + reach)) - y0, h - 1)
        if i0 > i1 or j0 > j1:
            continue
        jj, ii = np.mgrid[j0:j1 + 1, i0:i1 + 1]
        mask[j0:j1 + 1, i0:i1 + 1] |= np.hypot(ii + x0 - ox, jj + y0 - oy) < reach
    return mask


def _open_around(occ: np.ndarray, raw: np.ndarray, cell, radius: float) -> None:
    """Clear, in place, cells of `occ` that are free in `raw` within `radius` of `cell`."""
    x, y = cell
    h, w = occ.shape
    r = int(math.ceil(radius)) + 1
    j0, j1, i0, i1 = max(y - r, 0), min(y + r, h - 1), max(x - r, 0), min(x + r, w - 1)
    jj, ii = np.mgrid[j0:j1 + 1, i0:i1 + 1]
    near = np.hypot(ii - x, jj - y) <= radius + 1.0
    occ[j0:j1 + 1, i0:i1 + 1] &= ~(near & ~raw[j0:j1 + 1, i0:i1 + 1])


def _search(occ: np.ndarray, start, goal, algorithm: str, contour: float, should_stop=None,
            max_expansions=None):
    """Grid search on a bare occupancy array; returns the PlanResult."""
    from planner.api import plan
    from planner.improved_astar import ImprovedAStarParams, WeightedContourParams

    params = {"improved-astar": lambda: ImprovedAStarParams(influence_radius=contour),
              "weighted-contour-astar": lambda: WeightedContourParams(influence_radius=contour),
              }.get(algorithm, lambda: None)()
    return plan(GridMap(occ), start, goal, algorithm, params=params, should_stop=should_stop,
                max_expansions=max_expansions)


def predicted(obs: np.ndarray, horizon_s: float, steps: int) -> np.ndarray:
    """The circles `obs` ([x, y, r, vx, vy] rows) plus, for each moving one, copies where its
    velocity takes it at horizon_s * k / steps, k = 1..steps (so the local planner keeps
    clear of where a mover is going, not only of where it is)."""
    if horizon_s <= 0 or steps <= 0 or len(obs) == 0:
        return obs
    moving = obs[np.hypot(obs[:, 3], obs[:, 4]) > 0]
    if len(moving) == 0:
        return obs
    extra = [moving + np.c_[moving[:, 3:5] * (horizon_s * k / steps), np.zeros((len(moving), 3))]
             for k in range(1, steps + 1)]
    return np.ascontiguousarray(np.vstack([obs, *extra]))


def _breaks(labels: np.ndarray, turning: np.ndarray) -> list[int]:
    """Point indices where the APF moved past a turning interval point."""
    idx = np.flatnonzero(turning)
    out = []
    for t in idx[1:-1]:
        k = int(np.searchsorted(labels, t, side="left"))
        if 0 < k < len(labels) - 1:
            out.append(k)
    return out


def _clear_enough(points, grid: GridMap, obs, robot_r: float) -> bool:
    """Every point keeps the robot radius, or at least the clearance of the first or the last
    point (a route that starts in contact, or ends on a goal beside a wall)."""
    if not len(points):
        return False
    prof = clearance_profile(points, grid, obs)
    return bool((prof >= min(robot_r, float(prof[0]), float(prof[-1])) - 1e-9).all())


class FusedPlanner:
    """The stateful fused planner for a replanning loop (cell coordinates throughout).

    `update(pose, obstacles, now_s)` -> `Route`. Reuses the global path until the goal changes,
    the grid changes shape, the current grid blocks the rest of the path, or the robot is more
    than `params.off_path_cells` from it.
    """

    def __init__(self, grid: GridMap, goal: tuple[float, float],
                 params: FusedParams = FusedParams()) -> None:
        if not isinstance(params, FusedParams):
            raise TypeError(f"params must be FusedParams, got {type(params).__name__}")
        self.params = params
        self._grid = grid
        self._inflated: np.ndarray | None = None
        self._goal = (float(goal[0]), float(goal[1]))
        self._global: np.ndarray | None = None
        self._wp = np.zeros((0, 2))
        self._turn = np.zeros(0, dtype=bool)
        self._prog = 0
        self._pending = "initial"
        self._grid_checked = False     # has the rest of the path been checked on this grid?
        #: budgets of the global search (as in `plan`): polled to cancel, closed-node cap
        self.should_stop = None
        self.max_expansions: int | None = None

    # --- inputs -------------------------------------------------------------------------
    @property
    def grid(self) -> GridMap:
        """The grid the planner currently plans on."""
        return self._grid

    @property
    def goal(self) -> tuple[float, float]:
        """The goal in cell coordinates."""
        return self._goal

    def set_goal(self, goal) -> None:
        """A new goal (cell coordinates); the next update replans when it differs."""
        g = (float(goal[0]), float(goal[1]))
        if g != self._goal:
            self._goal = g
            self._global = None
            self._pending = "goal-changed"

    def set_grid(self, grid: GridMap) -> None:
        """New occupancy. A different shape forces a replan; otherwise the next update checks
        whether the rest of the global path is still free. When only a patch changed, the
        inflated grid is brought up to date in that patch (`reinflate`), not rebuilt."""
        if grid.shape != self._grid.shape:
            self._global = None
            self._pending = "map-changed"
            self._inflated = None
        elif np.array_equal(grid.occupied, self._grid.occupied):
            self._grid = grid
            return
        elif self._inflated is not None:
            self._inflated = reinflate(self._inflated, self._grid.occupied, grid.occupied,
                                       self._clearance_cells())
        self._grid = grid
        self._grid_checked = False

    # --- the cycle ----------------------------------------------------------------------
    def search_occupancy(self) -> np.ndarray:
        """The occupancy [row, col] the global search runs on: the grid inflated by the
        robot radius (or inflation) plus the APF safety margin, in cells (read-only)."""
        return self._inflated_grid()

    def _clearance_cells(self) -> float:
        p = self.params
        return max(p.inflation_cells, p.robot_radius_cells) + p.apf.safety_margin_cells

    def _inflated_grid(self) -> np.ndarray:
        if self._inflated is None:
            self._inflated = inflate(self._grid.occupied, self._clearance_cells())
        return self._inflated

    def _search_occ(self, start_cell, goal_cell) -> np.ndarray:
        """The occupancy the global search (full or repair) runs on: the inflated grid with
        the cells round the start and the goal cell opened (read-only when nothing opened)."""
        raw = self._grid.occupied
        occ = self._inflated_grid()
        if self._clearance_cells() > 0.5:
            occ = occ.copy()
            _open_around(occ, raw, start_cell, self._clearance_cells())
            _open_around(occ, raw, goal_cell, self._clearance_cells())
        return occ

    def _plan_global(self, start_cell, goal_cell, occ=None):
        p = self.params
        if occ is None:
            occ = self._search_occ(start_cell, goal_cell)
        res = _search(occ, start_cell, goal_cell, p.global_algorithm, p.contour_influence_cells,
                      self.should_stop, self.max_expansions)
        return res

    def _repair(self, pos: np.ndarray, start_cell, occ: np.ndarray):
        """The global path repaired round what now blocks it, or None; and a word on how.

        On `occ` (the full search's occupancy) the old path's cells from the one nearest the
        interval point last passed are checked, a move counting as blocked when its end cell is
        or, for a diagonal, when it would cut a blocked corner. The rejoin point is the old
        path's cell at least `repair_rejoin_cells` past the last blocked move and past the
        local window; the global search (same algorithm, same occupancy) runs in the box round
        the start cell and the rejoin point grown by `repair_pad_cells`, clipped to the map;
        its path and the old one from the rejoin point on are the new global path. The contour
        heights of the search are those of the box (an obstacle just outside it does not raise
        them), so the repair is optimal within the box up to that edge effect.
        """
        p = self.params
        glob = self._global
        self._progress(pos)
        anchor = self._wp[self._prog]
        k0 = int(np.argmin(np.hypot(glob[:, 0] - anchor[0], glob[:, 1] - anchor[1])))
        # the last point may be the goal itself, off its cell's centre: check cells
        cells = np.floor(glob + 0.5).astype(np.int64)
        h, w = occ.shape
        rest = cells[k0:]
        bad = occ[rest[:, 1], rest[:, 0]].copy()
        d = np.diff(rest, axis=0)
        diag = np.flatnonzero((d[:, 0] != 0) & (d[:, 1] != 0))
        if len(diag):
            a, b = rest[diag], rest[diag + 1]
            bad[diag + 1] |= occ[a[:, 1], b[:, 0]] | occ[b[:, 1], a[:, 0]]
        if not bad.any():
            return None, "no blocked cell on the search grid"
        kb = k0 + int(np.flatnonzero(bad)[-1])
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(glob, axis=0).T))])
        window = ((p.local_window_points or 0) + 1) * p.interval_cells
        kr = int(np.searchsorted(arc, max(arc[kb] + p.repair_rejoin_cells, arc[k0] + window)))
        if kr >= len(glob) - 1:
            return None, "the rejoin point would be the goal"
        rx, ry = (int(v) for v in cells[kr])
        if occ[ry, rx]:
            return None, "the rejoin point is blocked"
        sx, sy = start_cell
        pad = p.repair_pad_cells
        x0, x1 = max(min(sx, rx) - pad, 0), min(max(sx, rx) + pad, w - 1)
        y0, y1 = max(min(sy, ry) - pad, 0), min(max(sy, ry) + pad, h - 1)
        if x1 - x0 + 1 >= w and y1 - y0 + 1 >= h:
            return None, "the window is the whole map"
        res = _search(occ[y0:y1 + 1, x0:x1 + 1], (sx - x0, sy - y0), (rx - x0, ry - y0),
                      p.global_algorithm, p.contour_influence_cells, self.should_stop,
                      self.max_expansions)
        if not res.found:
            return None, f"window search: {res.info.get('reason', 'no path')}"
        path = np.asarray(res.path, dtype=float) + np.array([x0, y0], dtype=float)
        return np.vstack([path, glob[kr + 1:]]), "repaired"

    def _blocked(self) -> bool:
        """True when the current grid blocks the rest of the global path."""
        if self._global is None:
            return True
        rest = self._wp[self._prog:]
        if len(rest) == 0:
            return False
        pts = densify(rest, 0.5)
        ij = np.floor(pts + 0.5).astype(np.int64)
        occ = self._grid.occupied
        inside = ((ij[:, 0] >= 0) & (ij[:, 0] < occ.shape[1]) & (ij[:, 1] >= 0)
                  & (ij[:, 1] < occ.shape[0]))
        if not inside.all():
            return True
        return bool(occ[ij[:, 1], ij[:, 0]].any())

    def _progress(self, pos: np.ndarray) -> float:
        """Advance the index of the interval point the robot last passed; return its distance
        from the global path (cells)."""
        wp = self._wp
        if len(wp) < 2:
            return float(np.hypot(*(wp[0] - pos))) if len(wp) else math.inf
        j0 = self._prog
        j1 = min(j0 + 12, len(wp) - 1)
        a = wp[j0:j1]
        b = wp[j0 + 1:j1 + 1]
        ab = b - a
        ll = np.maximum((ab ** 2).sum(axis=1), 1e-12)
        t = np.clip(((pos - a) * ab).sum(axis=1) / ll, 0.0, 1.0)
        d = np.hypot(*(a + ab * t[:, None] - pos).T)
        k = int(np.argmin(d))
        self._prog = j0 + k
        return float(d[k])

    def update(self, pose: tuple[float, float, float], obstacles: Sequence,
               now_s: float) -> Route:
        """One planning cycle from `pose` = (x, y, yaw_rad) in cells with the dynamic
        `obstacles` (DynamicObstacle or (x, y, r[, vx, vy]) in cells) seen at `now_s`."""
        p = self.params
        pos = np.array([float(pose[0]), float(pose[1])])
        obs = predicted(obstacle_array(obstacles), p.predict_s, p.predict_steps)
        grid = self._grid
        empty = np.zeros((0, 2))
        glob_pts = self._global if self._global is not None else empty

        def fail(reason, replanned=False, **info):
            g = self._global if self._global is not None else empty
            return Route(False, empty, g, float(now_s), replanned, reason, info)

        goal = np.array(self._goal)
        if not grid.is_free(*self._goal):
            return fail("unreachable", why="goal outside the map or blocked")
        if not grid.in_bounds(*pos):
            return fail("start-blocked", why="pose outside the map")
        if float(np.hypot(*(goal - pos))) <= p.apf.goal_tolerance_cells:
            pts = np.vstack([pos, goal])
            return Route(True, pts, glob_pts, float(now_s), False, "at-goal", {"local_points": 2})

        replanned = False
        reason = "reused"
        if self._global is None:
            reason = self._pending
        elif not self._grid_checked and self._blocked():
            reason = "blocked"
        elif self._progress(pos) > p.off_path_cells:
            reason = "off-path"
        how = {"global": "kept"}
        if reason != "reused":
            start_cell = self._free_cell_near(pos)
            if start_cell is None:
                return fail("start-blocked", why="no free cell near the pose")
            goal_cell = grid.cell_of(*self._goal)
            occ = self._search_occ(start_cell, goal_cell)
            replanned = True
            repaired = None
            if reason == "blocked" and p.repair:
                repaired, how["repair"] = self._repair(pos, start_cell, occ)
            if repaired is not None:
                how["global"] = "repaired"
                self._global = repaired
            else:
                how["global"] = "full"
                res = self._plan_global(start_cell, goal_cell, occ)
                if not res.found:
                    self._global = None
                    self._pending = "initial"
                    why = res.info.get("reason", "no path")
                    # a search cut short by its budget says so; only a finished one proves it
                    return fail("unreachable" if why == "no path" else why, replanned=True,
                                **how)
                self._global = np.asarray(res.path, dtype=float)
                if float(np.hypot(*(self._global[-1] - goal))) > 1e-9:
                    # the search ends on the goal's cell centre; the route ends on the goal
                    self._global = np.vstack([self._global, goal])
            self._wp, self._turn = interval_points(self._global, p.interval_cells)
            self._prog = 0
            self._pending = "reused"
            self._progress(pos)
        self._grid_checked = True
        glob_pts = self._global

        # the window: the pose, then the interval points after the one last passed
        w = p.local_window_points
        nxt = self._prog + 1
        end = len(self._wp) if w is None else min(nxt + w, len(self._wp))
        if len(obs):
            # a window may not end where an obstacle sits: stretch it to the next free point
            reach = obs[:, 2] + p.robot_radius_cells + p.apf.safety_margin_cells + p.apf.step_cells
            while end < len(self._wp) and (np.hypot(self._wp[end - 1, 0] - obs[:, 0],
                                                    self._wp[end - 1, 1] - obs[:, 1])
                                           < reach).any():
                end += 1
            if (np.hypot(goal[0] - obs[:, 0], goal[1] - obs[:, 1]) < reach).any() \
                    and end == len(self._wp):
                return Route(False, empty, glob_pts, float(now_s), replanned, "goal-blocked",
                             {"why": "an obstacle sits on the goal", **how})
        win = np.vstack([pos, self._wp[nxt:end]])
        turn = np.concatenate([[True], self._turn[nxt:end]])
        end_is_goal = end == len(self._wp)
        local, labels, lturn, info = self._local(win, turn, end_is_goal, obs)
        info.update(how)
        if local is None:
            return Route(False, empty, glob_pts, float(now_s), replanned, "blocked", info)
        if p.fit and len(local) > 3:
            fr = fit_path(local, _breaks(labels, lturn), degree=p.fit_degree, grid=grid,
                          obstacles=obs, merge_cells=p.fit_merge_cells,
                          max_deviation_cells=p.fit_max_deviation_cells,
                          prune_turn_rad=math.radians(p.prune_turn_deg),
                          required_clearance=p.robot_radius_cells)
            local = fr.points
            info.update(fitted_segments=fr.fitted, kept_segments=fr.kept)
        info["local_points"] = len(local)
        pts = np.vstack([local, self._wp[end:]]) if not end_is_goal else local
        return Route(True, pts, glob_pts, float(now_s), replanned, reason, info)

    def _free_cell_near(self, pos):
        g = self._grid
        ci, cj = g.cell_of(*pos)
        for r in range(0, 4):
            best = None
            for j in range(cj - r, cj + r + 1):
                for i in range(ci - r, ci + r + 1):
                    if g.is_free(i, j):
                        d = math.hypot(i - pos[0], j - pos[1])
                        if best is None or d < best[0]:
                            best = (d, (i, j))
            if best is not None:
                return best[1]
        return None

    def _local(self, win, turn, end_is_goal, obs):
        """The APF over the window, or the detour when it cannot pass."""
        p = self.params
        grid = self._grid
        res = improved_apf_follow(grid, None, obs, p.apf, end_is_goal=end_is_goal,
                                  waypoints=win, turning=turn)
        info = {"apf": res.reason, "detour": False, "apf_iterations": res.iterations}
        if res.found:
            return res.points, res.labels, res.turning, info
        if not p.fallback:
            return None, None, None, info
        info["detour"] = True
        detour = self._detour(win, obs)
        if detour is None:
            return None, None, None, info
        wp2, turn2 = interval_points(detour, p.interval_cells)
        res2 = improved_apf_follow(grid, None, obs, p.apf, end_is_goal=end_is_goal,
                                   waypoints=wp2, turning=turn2)
        info["apf_detour"] = res2.reason
        if res2.found:
            return res2.points, res2.labels, res2.turning, info
        if _clear_enough(detour, grid, obs, p.robot_radius_cells):
            dd = np.asarray(detour, dtype=float)
            return dd, np.arange(len(dd)), np.ones(len(dd), dtype=bool), info
        return None, None, None, info

    def _detour(self, win, obs):
        """A* round the rasterised obstacles inside the window's box (+ margin)."""
        p = self.params
        grid = self._grid
        base = self._inflated_grid()
        margin = int(math.ceil(2 * p.interval_cells)) + 2
        lo = np.floor(win.min(axis=0)).astype(int) - margin
        hi = np.ceil(win.max(axis=0)).astype(int) + margin
        x0, y0 = max(lo[0], 0), max(lo[1], 0)
        x1, y1 = min(hi[0], grid.width - 1), min(hi[1], grid.height - 1)
        sub = base[y0:y1 + 1, x0:x1 + 1].copy()
        raw = grid.occupied[y0:y1 + 1, x0:x1 + 1]
        sub |= rasterise(sub.shape, obs, p.robot_radius_cells + p.raster_margin_cells,
                         (x0, y0))
        sc = grid.cell_of(*win[0])
        gc = grid.cell_of(*win[-1])
        s = (sc[0] - x0, sc[1] - y0)
        g = (gc[0] - x0, gc[1] - y0)
        if sub[g[1], g[0]]:
            return None
        if sub[s[1], s[0]]:
            _open_around(sub, raw | rasterise(sub.shape, obs, p.robot_radius_cells, (x0, y0)),
                         s, 1.0)
            sub[s[1], s[0]] = False
        res = _search(sub, s, g, "astar", p.contour_influence_cells)
        if not res.found:
            return None
        path = np.asarray(res.path, dtype=float) + np.array([x0, y0], dtype=float)
        if np.hypot(*(path[0] - win[0])) > 1e-9:
            path = np.vstack([win[0], path])
        if np.hypot(*(path[-1] - win[-1])) > 1e-9:
            path = np.vstack([path, win[-1]])
        return path


def solve_fused(grid: GridMap, start, goal, *, obstacles=(), seed=None, should_stop=None,
                max_expansions=None, params: FusedParams | None = None) -> PlanResult:
    """The fused planner for `plan(..., "fused")`: one cycle of `FusedPlanner` over the whole
    route (global improved A*, improved APF against `obstacles`, fitting)."""
    p = params or FusedParams()
    if not isinstance(p, FusedParams):
        raise TypeError(f"fused takes FusedParams, got {type(p).__name__}")
    if tuple(start) == tuple(goal):
        return PlanResult(True, np.array([start], dtype=float), 0.0, 0, 0, 0.0, "fused",
                          {"reason": "start-is-goal"})
    planner = FusedPlanner(grid, goal, replace(p, local_window_points=None))
    planner.should_stop = should_stop
    planner.max_expansions = max_expansions
    route = planner.update((float(start[0]), float(start[1]), 0.0), obstacles, 0.0)
    info = dict(route.info, reason=route.reason,
                global_length=path_length(route.global_points))
    if not route.found:
        return PlanResult.not_found("fused", **info)
    return PlanResult(True, route.points, path_length(route.points), 0, 0, 0.0, "fused", info)


def warm_up(params: FusedParams = FusedParams()) -> None:
    """Load (or, on a cold numba cache, compile) every compiled kernel a `FusedPlanner` with
    `params` may call, so that none is first compiled inside a replanning loop (a cold kernel
    costs one cycle 0.1-5 s; loading a cached one ~10 ms). Runs a synthetic 120 x 120-cell
    scene (a wall, movers on and near the route, a grid that changes and blocks the path),
    then the detour's search and last check, which only a failed APF reaches."""
    n = 120
    occ = np.zeros((n, n), dtype=bool)
    occ[40:80, 60:64] = True
    planner = FusedPlanner(GridMap(occ), (n - 10.0, n - 10.0), params)
    pose = np.array([10.0, 10.0])
    for k in range(8):
        movers = [(40.0 + 2 * k, 40.0, 3.0, 3.0, 0.0),
                  (pose[0] + 6.0, pose[1] + 6.0, 3.0, -1.0, -1.0)]
        route = planner.update((float(pose[0]), float(pose[1]), 0.785), movers, 0.1 * k)
        if route.found and len(route.points) > 1:
            pose = np.asarray(route.points[min(3, len(route.points) - 1)], dtype=float)
        if k == 3:   # a new wall across the way: reinflate, blocked path, repair or replan
            occ2 = occ.copy()
            occ2[20:100, 90:94] = True
            occ2[55:65, 90:94] = False
            planner.set_grid(GridMap(occ2))
    # what only a failed APF reaches: the detour's plain A* (compiled apart from the global
    # search's contour-cost variant) and its last clearance check
    _search(occ, (10, 10), (n - 10, n - 10), "astar", params.contour_influence_cells)
    _clear_enough(np.array([[10.0, 10.0], [30.0, 12.0]]), planner.grid,
                  obstacle_array([(20.0, 14.0, 3.0)]), params.robot_radius_cells)

"""RRT on the occupancy grid: the paper's first baseline (sec. 5.3, Fig. 18(b), Table 3).

The usual single-tree RRT (LaValle): sample a point uniformly over the map (the goal itself
with probability `goal_bias`), extend the nearest tree node towards it by at most `step_size`
cells, keep the new node when the straight edge is collision free, and stop when a node within
`goal_tolerance` of the goal sees the goal by a free edge. No rewiring or smoothing: this is the
baseline, not RRT*.

Edges are checked on the grid with a supercover walk of the segment (every cell the segment
touches must be free, and where it passes exactly through a cell corner both side cells must be
free too), so the rover never cuts an obstacle's corner. The returned path is the tree's branch
densified into grid cells: consecutive points are 8-neighbours, every cell is free and every
diagonal step has both orthogonal neighbours free, as for A* (DESIGN planner item 2).

The hot loops are compiled with numba. Randomness is seeded: the same seed gives the same path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numba
import numpy as np

from planner.grid import GridMap
from planner.result import PlanResult, path_length

#: iterations run in one compiled call between two polls of `should_stop`
_CHUNK = 256
_EPS = 1e-9


@dataclass(frozen=True)
class RRTParams:
    """Parameters of `solve_rrt` (cell units).

    `step_size`: the longest edge added per iteration, in cells (> 0).
    `goal_bias`: probability in [0, 1) of sampling the goal instead of a uniform point.
    `goal_tolerance`: distance in cells from the goal within which a free edge to the goal
    ends the search (>= 0; 0 means only when a node lands on the goal).
    `max_iterations`: sampling budget (>= 1); `found=False` when it runs out.
    """

    step_size: float = 1.5
    goal_bias: float = 0.1
    goal_tolerance: float = 1.5
    max_iterations: int = 20000

    def __post_init__(self) -> None:
        if not (math.isfinite(self.step_size) and self.step_size > 0):
            raise ValueError(f"step_size must be a positive number of cells, got {self.step_size}")
        if not (0.0 <= self.goal_bias < 1.0):
            raise ValueError(f"goal_bias must lie in [0, 1), got {self.goal_bias}")
        if not (math.isfinite(self.goal_tolerance) and self.goal_tolerance >= 0):
            raise ValueError(f"goal_tolerance must be >= 0 cells, got {self.goal_tolerance}")
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise ValueError(f"max_iterations must be a positive integer, got {self.max_iterations}")


@numba.njit(cache=True)
def segment_walk(free, ax, ay, bx, by, out):
    """Supercover walk of the segment (ax, ay)-(bx, by) in cell coordinates.

    Writes the 4-connected sequence of cells the segment crosses into `out` (an (M, 2) int
    array, M >= 2 * (|dx| + |dy|) + 2 cells) and returns their count, or -1 when any touched
    cell is blocked or off the map (at an exact corner crossing both side cells count).
    `free` is the [row, col] bool array of free cells.
    """
    h, w = free.shape
    x0 = ax + 0.5
    y0 = ay + 0.5
    i = int(math.floor(x0))
    j = int(math.floor(y0))
    iend = int(math.floor(bx + 0.5))
    jend = int(math.floor(by + 0.5))
    if i < 0 or j < 0 or i >= w or j >= h or not free[j, i]:
        return -1
    out[0, 0] = i
    out[0, 1] = j
    n = 1
    dx = bx - ax
    dy = by - ay
    stepx = 1 if dx > 0 else (-1 if dx < 0 else 0)
    stepy = 1 if dy > 0 else (-1 if dy < 0 else 0)
    inf = math.inf
    tdx = abs(1.0 / dx) if stepx != 0 else inf
    tdy = abs(1.0 / dy) if stepy != 0 else inf
    if stepx > 0:
        tmx = (i + 1 - x0) / dx
    elif stepx < 0:
        tmx = (x0 - i) / (-dx)
    else:
        tmx = inf
    if stepy > 0:
        tmy = (j + 1 - y0) / dy
    elif stepy < 0:
        tmy = (y0 - j) / (-dy)
    else:
        tmy = inf
    budget = abs(iend - i) + abs(jend - j) + 2
    while (i != iend or j != jend) and budget > 0:
        budget -= 1
        if abs(tmx - tmy) < 1e-9:
            # exactly through a corner: both side cells must be free (no corner cutting)
            si = i + stepx
            sj = j + stepy
            if si < 0 or si >= w or sj < 0 or sj >= h:
                return -1
            if not free[j, si] or not free[sj, i]:
                return -1
            out[n, 0] = si
            out[n, 1] = j
            n += 1
            i = si
            j = sj
            tmx += tdx
            tmy += tdy
        elif tmx < tmy:
            i += stepx
            tmx += tdx
        else:
            j += stepy
            tmy += tdy
        if i < 0 or j < 0 or i >= w or j >= h or not free[j, i]:
            return -1
        out[n, 0] = i
        out[n, 1] = j
        n += 1
    if i != iend or j != jend:
        return -1  # float trouble at a boundary: refuse the edge rather than guess
    return n


@numba.njit(cache=True)
def _rrt_chunk(free, nodes, parents, n_nodes, gx, gy, step, goal_bias, goal_tol, iters, seed,
               buf):
    """Run up to `iters` RRT iterations; return (n_nodes, goal_index or -1, iterations run)."""
    np.random.seed(seed)
    h, w = free.shape
    for it in range(iters):
        if np.random.random() < goal_bias:
            qx = gx
            qy = gy
        else:
            qx = np.random.random() * w - 0.5
            qy = np.random.random() * h - 0.5
        best = 0
        best_d2 = math.inf
        for k in range(n_nodes):
            ex = nodes[k, 0] - qx
            ey = nodes[k, 1] - qy
            d2 = ex * ex + ey * ey
            if d2 < best_d2:
                best_d2 = d2
                best = k
        d = math.sqrt(best_d2)
        if d < _EPS:
            continue
        nx = nodes[best, 0]
        ny = nodes[best, 1]
        if d > step:
            px = nx + (qx - nx) * step / d
            py = ny + (qy - ny) * step / d
        else:
            px = qx
            py = qy
        if segment_walk(free, nx, ny, px, py, buf) < 0:
            continue
        nodes[n_nodes, 0] = px
        nodes[n_nodes, 1] = py
        parents[n_nodes] = best
        n_nodes += 1
        gd = math.hypot(px - gx, py - gy)
        if gd <= goal_tol + _EPS:
            if gd < _EPS:
                return n_nodes, n_nodes - 1, it + 1
            if segment_walk(free, px, py, gx, gy, buf) >= 0:
                nodes[n_nodes, 0] = gx
                nodes[n_nodes, 1] = gy
                parents[n_nodes] = n_nodes - 1
                n_nodes += 1
                return n_nodes, n_nodes - 1, it + 1
    return n_nodes, -1, iters


def densify(free: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """Turn a collision-free polyline (cell coordinates) into a valid 8-neighbour cell path.

    Each edge is walked cell by cell (supercover), cycles are cut at the first revisit of a
    cell, and an L-turn through a cell is replaced by the diagonal step when the other corner
    cell is free too. Returns an (N, 2) float array of cell centres.
    Raises `ValueError` if an edge is not free (a bug in the caller).
    """
    cells: list[tuple[int, int]] = []
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        n_max = 2 * (int(abs(b[0] - a[0])) + int(abs(b[1] - a[1]))) + 8
        buf = np.empty((n_max, 2), dtype=np.int64)
        n = segment_walk(free, float(a[0]), float(a[1]), float(b[0]), float(b[1]), buf)
        if n < 0:
            raise ValueError(f"edge {tuple(a)}-{tuple(b)} is not collision free")
        for c in map(tuple, buf[:n].tolist()):
            if not cells or cells[-1] != c:
                cells.append(c)
    # cut cycles: keep the first visit of every cell and drop what lies between
    seen: dict[tuple[int, int], int] = {}
    out: list[tuple[int, int]] = []
    for c in cells:
        if c in seen:
            k = seen[c]
            for dropped in out[k + 1:]:
                del seen[dropped]
            del out[k + 1:]
        else:
            seen[c] = len(out)
            out.append(c)
    # L-turns -> diagonals where the diagonal move is legal (both orthogonal cells free)
    smooth: list[tuple[int, int]] = []
    for c in out:
        if len(smooth) >= 2:
            p = smooth[-2]
            if abs(c[0] - p[0]) == 1 and abs(c[1] - p[1]) == 1:
                other = (c[0], p[1]) if smooth[-1] == (p[0], c[1]) else (p[0], c[1])
                if free[other[1], other[0]]:
                    smooth[-1] = c
                    continue
        smooth.append(c)
    return np.asarray(smooth, dtype=float).reshape(-1, 2)


def solve_rrt(grid: GridMap, start, goal, *, obstacles=(), seed: int | None = None,
              should_stop: Callable[[], bool] | None = None, max_expansions: int | None = None,
              params: RRTParams | None = None) -> PlanResult:
    """RRT from `start` to `goal` (integer (x, y) cells) on `grid`.

    `obstacles` (dynamic circles) are not used by this global baseline; `seed` makes the run
    reproducible; `should_stop` is polled every few hundred iterations; `max_expansions`
    caps the iterations below `params.max_iterations`. Returns the densified cell path
    (`expanded` = tree nodes, `computed` = samples drawn) or `found=False` when the budget
    runs out or the goal cannot be reached.
    """
    p = params if params is not None else RRTParams()
    if not isinstance(p, RRTParams):
        raise TypeError(f"params must be RRTParams, got {type(p).__name__}")
    budget = int(p.max_iterations)
    if max_expansions is not None:
        budget = min(budget, int(max_expansions))
    free = np.ascontiguousarray(~grid.occupied)
    sx, sy = float(start[0]), float(start[1])
    gx, gy = float(goal[0]), float(goal[1])
    nodes = np.empty((budget + 2, 2), dtype=np.float64)
    parents = np.full(budget + 2, -1, dtype=np.int64)
    nodes[0] = (sx, sy)
    n_nodes = 1
    n_walk = 2 * (int(math.ceil(max(p.step_size, p.goal_tolerance))) * 2 + 2) + 8
    buf = np.empty((n_walk, 2), dtype=np.int64)
    rng = np.random.default_rng(seed)
    goal_idx = -1
    done = 0
    if (sx, sy) == (gx, gy):
        goal_idx = 0
    while goal_idx < 0 and done < budget:
        if should_stop is not None and should_stop():
            break
        iters = min(_CHUNK, budget - done)
        n_nodes, goal_idx, ran = _rrt_chunk(free, nodes, parents, n_nodes, gx, gy,
                                            float(p.step_size), float(p.goal_bias),
                                            float(p.goal_tolerance), iters,
                                            int(rng.integers(0, 2**31 - 1)), buf)
        done += ran
    if goal_idx < 0:
        return PlanResult.not_found("rrt", expanded=n_nodes, computed=done, tree_nodes=n_nodes)
    branch = [goal_idx]
    while parents[branch[-1]] >= 0:
        branch.append(int(parents[branch[-1]]))
    waypoints = nodes[branch[::-1]]
    path = densify(free, waypoints)
    return PlanResult(True, path, path_length(path), expanded=n_nodes, computed=done,
                      algorithm="rrt",
                      info={"tree_nodes": n_nodes, "waypoints": waypoints.tolist(),
                            "tree": nodes[:n_nodes].copy(), "tree_parents": parents[:n_nodes].copy()})

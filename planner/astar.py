"""Traditional A* (paper sec. 3.1) on the 8-connected grid, compiled with numba.

Moves: 8 neighbours, cost 1 orthogonal and sqrt(2) diagonal; a diagonal move needs both
orthogonally adjacent cells free (no corner cutting: the MovingAI convention, so lengths are
checkable against the published optimal lengths). Heuristic: Euclidean distance (the paper's
eq. 2); "octile" is offered as a parameter (also admissible and consistent, tighter).

Speed: the open list is an indexed binary heap (one entry per cell, decrease-key in place, no
stale entries) keyed on f with ties broken toward the larger g (the node deeper along its
path, which on open maps walks straight to the goal instead of widening a plateau of equal f).
The grid is padded with a blocked border so the inner loop has no bounds checks. The search
kernel is resumable: it runs a bounded number of expansions and returns, so `should_stop`
is polled between chunks without calling Python from compiled code.

The heap, tables and heuristics here are shared by the kernels of `bidirectional`, `jps` and
`improved_astar`. numba's on-disk cache (`cache=True`) keys each kernel on its own module's
source only, so after editing this file delete those modules' `__pycache__/*.nbi/*.nbc`
(an installed release is safe: every file is new there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from planner.grid import GridMap
from planner.result import PlanResult

SQRT2 = math.sqrt(2.0)
#: expansions between two polls of `should_stop`
STOP_POLL_EXPANSIONS = 4096

HEURISTICS = ("euclidean", "octile")


@dataclass(frozen=True)
class AStarParams:
    """Parameters of traditional A*.

    `heuristic`: "euclidean" (paper eq. 2, default) or "octile" (the exact distance on an
    empty 8-connected grid; expands fewer nodes, same optimal length).
    """

    heuristic: str = "euclidean"

    def __post_init__(self) -> None:
        if self.heuristic not in HEURISTICS:
            raise ValueError(f"heuristic must be one of {HEURISTICS}, got {self.heuristic!r}")


# --- helpers shared by the grid searches ----------------------------------------------------
def grid_path_valid(grid: GridMap, path) -> bool:
    """True when `path` ((N, 2) integer cell coordinates) is a legal 8-connected grid walk.

    Every point is an in-bounds free cell, consecutive points are 8-neighbours (distinct), and
    no diagonal step cuts a corner (both orthogonally adjacent cells must be free).
    """
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        return False
    if not np.all(np.isfinite(p)) or not np.array_equal(p, np.round(p)):
        return False
    q = p.astype(np.int64)
    x, y = q[:, 0], q[:, 1]
    if x.min() < 0 or y.min() < 0 or x.max() >= grid.width or y.max() >= grid.height:
        return False
    occ = grid.occupied
    if occ[y, x].any():
        return False
    d = np.diff(q, axis=0)
    if len(d) == 0:
        return True
    if np.abs(d).max() > 1 or (np.abs(d).sum(axis=1) == 0).any():
        return False
    diag = (d[:, 0] != 0) & (d[:, 1] != 0)
    if diag.any():
        xs, ys = x[:-1][diag], y[:-1][diag]
        dx, dy = d[diag, 0], d[diag, 1]
        if occ[ys, xs + dx].any() or occ[ys + dy, xs].any():
            return False
    return True


def padded_free(occupied: np.ndarray) -> tuple[np.ndarray, int]:
    """Flattened uint8 free mask with a one-cell blocked border, and its padded width."""
    occ = np.asarray(occupied, dtype=bool)
    free = np.zeros((occ.shape[0] + 2, occ.shape[1] + 2), dtype=np.uint8)
    np.logical_not(occ, out=free[1:-1, 1:-1].view(bool))
    return free.ravel(), free.shape[1]


def padded_values(values) -> np.ndarray:
    """Flattened float copy of a [row, col] array with a one-cell border of zeros."""
    v = np.asarray(values, dtype=float)
    out = np.zeros((v.shape[0] + 2, v.shape[1] + 2))
    out[1:-1, 1:-1] = v
    return out.ravel()


def padded_index(x: int, y: int, wp: int) -> int:
    """Index in the padded flat array of cell (x, y)."""
    return (y + 1) * wp + (x + 1)


@njit(cache=True)
def neighbour_tables(wp):
    """Offsets of the 8 moves in a padded flat grid of width `wp`: (move, corner a, corner b, cost).

    Moves 0-3 are orthogonal (corner offsets unused), 4-7 diagonal; corner a is the horizontal
    and corner b the vertical cell a diagonal must not cut.
    """
    dxs = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
    dys = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)
    off = dys * wp + dxs
    ca = dxs.copy()
    cb = dys * wp
    cost = np.ones(8)
    cost[4:] = 1.4142135623730951
    return off, ca, cb, cost


# --- the compiled heap and kernel -------------------------------------------------------------
@njit(cache=True, inline="always")
def _before(fa, ga, fb, gb):
    """Heap order: smaller f first; on equal f, larger g first (deeper along its path)."""
    return fa < fb or (fa == fb and ga > gb)


@njit(cache=True, inline="always")
def heap_push(hf, hg, hv, n, f, gval, v):
    """Insert (f, g, v) into the binary heap of size n held in hf/hg/hv (or sift it up from
    the hole at index n); the caller grows the arrays."""
    i = n
    while i > 0:
        p = (i - 1) >> 1
        if _before(f, gval, hf[p], hg[p]):
            hf[i] = hf[p]
            hg[i] = hg[p]
            hv[i] = hv[p]
            i = p
        else:
            break
    hf[i] = f
    hg[i] = gval
    hv[i] = v


@njit(cache=True, inline="always")
def heap_pop(hf, hg, hv, n):
    """Remove the top of the heap of size n (> 0); returns its node (the heap shrinks to n-1).

    Bottom-up: the hole at the root walks down to a leaf along the better child (chosen
    without a branch, so the CPU does not mispredict it), then the last entry is sifted up
    from there (usually a step or two: it came from the bottom).
    """
    top = hv[0]
    n -= 1
    if n == 0:
        return top
    i = 0
    while True:
        c = 2 * i + 1
        if c + 1 < n:
            fa = hf[c + 1]
            fb = hf[c]
            c += np.int64((fa < fb) | ((fa == fb) & (hg[c + 1] > hg[c])))
        elif c >= n:
            break
        hf[i] = hf[c]
        hg[i] = hg[c]
        hv[i] = hv[c]
        i = c
    heap_push(hf, hg, hv, i, hf[n], hg[n], hv[n])   # sift the last entry up from the hole
    return top


@njit(cache=True)
def move_deltas():
    """(dx, dy) of the 8 moves, in the order of `neighbour_tables`."""
    return (np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64),
            np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64))


@njit(cache=True, inline="always")
def heuristic_xy(dx, dy, octile):
    """Euclidean (or octile) distance of a cell offset (dx, dy) in cells."""
    dx = abs(dx)
    dy = abs(dy)
    if octile:
        if dx > dy:
            return dx + (1.4142135623730951 - 1.0) * dy
        return dy + (1.4142135623730951 - 1.0) * dx
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, inline="always")
def _heuristic(v, wp, gx, gy, octile):
    dx = abs(v % wp - gx)
    dy = abs(v // wp - gy)
    if octile:
        if dx > dy:
            return dx + (1.4142135623730951 - 1.0) * dy
        return dy + (1.4142135623730951 - 1.0) * dx
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def search_kernel(free, wp, goal, octile, weighted, height, weight,
                  g, parent, closed, hf, hg, hv, state, budget):
    """Run up to `budget` A* expansions.

    Returns 0 (budget used), 1 (goal closed), 2 (open list empty), 3 (heap full: grow, resume).
    The open list is a binary heap with lazy deletion (an entry whose node is closed, or whose
    g is stale, is skipped when popped). `state` = [heap size, expanded, computed].
    When `weighted`, a move u->v costs step * (1 + weight * (height[u] + height[v]) / 20).
    """
    off, ca, cb, cost = neighbour_tables(wp)
    mdx, mdy = move_deltas()
    gx = goal % wp
    gy = goal // wp
    n = state[0]
    expanded = state[1]
    computed = state[2]
    cap = hv.shape[0]
    done = 0
    status = 0
    while True:
        if n == 0:
            status = 2
            break
        if done >= budget:
            status = 0
            break
        if n + 8 > cap:
            status = 3
            break
        gtop = hg[0]
        u = heap_pop(hf, hg, hv, n)
        n -= 1
        if closed[u] or gtop > g[u]:
            continue
        closed[u] = 1
        expanded += 1
        done += 1
        if u == goal:
            status = 1
            break
        gu = g[u]
        rx = u % wp - gx
        ry = u // wp - gy
        for k in range(8):
            v = u + off[k]
            if free[v] == 0 or closed[v]:
                continue
            if k >= 4 and (free[u + ca[k]] == 0 or free[u + cb[k]] == 0):
                continue
            if weighted:
                ng = gu + cost[k] * (1.0 + weight * (height[u] + height[v]) * 0.05)
            else:
                ng = gu + cost[k]
            gv = g[v]
            if ng < gv:
                if gv == np.inf:
                    computed += 1
                g[v] = ng
                parent[v] = u
                heap_push(hf, hg, hv, n, ng + heuristic_xy(rx + mdx[k], ry + mdy[k], octile),
                          ng, v)
                n += 1
    state[0] = n
    state[1] = expanded
    state[2] = computed
    return status


@njit(cache=True)
def trace_path(parent, wp, start, goal):
    """Cells (x, y) from start to goal following `parent` (padded flat indices)."""
    count = 1
    v = goal
    while v != start:
        v = parent[v]
        count += 1
    out = np.empty((count, 2), dtype=np.float64)
    v = goal
    for i in range(count - 1, -1, -1):
        out[i, 0] = v % wp - 1
        out[i, 1] = v // wp - 1
        if i > 0:
            v = parent[v]
    return out


class SearchState:
    """Arrays of one resumable search on a padded grid of `n_cells` (plain Python holder)."""

    def __init__(self, n_cells: int, start: int, f_start: float):
        self.g = np.full(n_cells, np.inf)
        self.parent = np.empty(n_cells, dtype=np.int32)
        self.closed = np.zeros(n_cells, dtype=np.uint8)
        cap = max(256, n_cells // 8)
        self.hf = np.empty(cap)
        self.hg = np.empty(cap)
        self.hv = np.empty(cap, dtype=np.int32)
        self.state = np.array([1, 0, 1], dtype=np.int64)
        self.g[start] = 0.0
        self.parent[start] = start
        self.hf[0], self.hg[0], self.hv[0] = f_start, 0.0, start

    def grow(self) -> None:
        """Double the heap's capacity, keeping its entries."""
        n = int(self.state[0])
        for name in ("hf", "hg", "hv"):
            old = getattr(self, name)
            new = np.empty(2 * len(old) + 16, dtype=old.dtype)
            new[:n] = old[:n]
            setattr(self, name, new)


def run_astar(grid: GridMap, start, goal, *, heuristic: str, should_stop, max_expansions,
              algorithm: str, height=None, weight: float = 0.0) -> PlanResult:
    """Shared driver of `astar` and `weighted-contour-astar` (optional contour `height` cost)."""
    free, wp = padded_free(grid.occupied)
    s = padded_index(start[0], start[1], wp)
    t = padded_index(goal[0], goal[1], wp)
    octile = heuristic == "octile"
    st = SearchState(free.size, s, _heuristic(s, wp, t % wp, t // wp, octile))
    weighted = height is not None
    h_flat = padded_values(height) if weighted else np.zeros(1)
    remaining = int(max_expansions) if max_expansions is not None else np.iinfo(np.int64).max
    while True:
        chunk = remaining if should_stop is None else min(remaining, STOP_POLL_EXPANSIONS)
        before = int(st.state[1])
        status = search_kernel(free, wp, t, octile, weighted, h_flat, float(weight),
                               st.g, st.parent, st.closed,
                               st.hf, st.hg, st.hv, st.state, chunk)
        expanded, computed = int(st.state[1]), int(st.state[2])
        if status == 1:
            path = trace_path(st.parent, wp, s, t)
            length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0
            return PlanResult(True, path, length, expanded, computed, 0.0, algorithm,
                              {"cost": float(st.g[t])})
        if status == 2:
            return PlanResult.not_found(algorithm, expanded, computed, reason="no path")
        remaining -= expanded - before
        if status == 3:
            st.grow()
        if remaining <= 0:
            return PlanResult.not_found(algorithm, expanded, computed, reason="max_expansions")
        if status == 0 and should_stop is not None and should_stop():
            return PlanResult.not_found(algorithm, expanded, computed, reason="stopped")


def solve_astar(grid: GridMap, start, goal, *, obstacles=(), seed=None,
                should_stop: Callable[[], bool] | None = None, max_expansions: int | None = None,
                params: AStarParams | None = None) -> PlanResult:
    """Traditional A* from `start` to `goal` ((x, y) free cells); optimal length in cells.

    `obstacles` and `seed` are accepted for the common signature and ignored (A* plans on
    the static grid). Budgets: `max_expansions` closed nodes, `should_stop` polled every
    `STOP_POLL_EXPANSIONS` expansions; either ends the search with `found=False` and
    `info["reason"]`.
    """
    params = params or AStarParams()
    if not isinstance(params, AStarParams):
        raise TypeError(f"params must be AStarParams, got {type(params).__name__}")
    return run_astar(grid, start, goal, heuristic=params.heuristic, should_stop=should_stop,
                     max_expansions=max_expansions, algorithm="astar")

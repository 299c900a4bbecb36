"""Jump point search (Harabor & Grastien), exact, for the uniform-cost grid without corner cutting.

Same graph as `astar` (8-connected, costs 1 and sqrt 2, a diagonal needs both orthogonal
neighbours free), same optimal lengths, far fewer heap operations on open maps: a search only
stops ("jumps") at cells where an optimal path may have to turn.

Rules for the no-corner-cutting grid:
* straight move (dx, 0) reaching cell x: x is a jump point when a perpendicular neighbour
  x + (0, +-1) is free while the cell behind it, x + (-dx, +-1), is blocked (vertical moves
  symmetrically); a blocked cell ends the jump with nothing found.
* diagonal move (dx, dy) reaching cell x: x is a jump point when a straight jump from x along
  (dx, 0) or (0, dy) finds one; the diagonal continues only while both orthogonal cells are free.
* successors of an expanded node, by the direction it was reached in: diagonal -> the two
  straight directions and the diagonal; straight -> forward, the two perpendiculars and the two
  forward diagonals (each only when the move is legal). The start tries all eight.
The goal is a jump point wherever a jump passes it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from planner.astar import (HEURISTICS, STOP_POLL_EXPANSIONS, _heuristic, heap_pop, heap_push,
                           padded_free, padded_index)
from planner.grid import GridMap
from planner.result import PlanResult


@dataclass(frozen=True)
class JPSParams:
    """Parameters of jump point search: `heuristic` "octile" (default; exact on empty grids)
    or "euclidean"."""

    heuristic: str = "octile"

    def __post_init__(self) -> None:
        if self.heuristic not in HEURISTICS:
            raise ValueError(f"heuristic must be one of {HEURISTICS}, got {self.heuristic!r}")


@njit(cache=True)
def _jump_straight(free, wp, v, step, side, goal):
    """Jump from v along `step` (orthogonal); `side` is the perpendicular offset. -1 if none."""
    while True:
        nxt = v + step
        if free[nxt] == 0:
            return -1
        v = nxt
        if v == goal:
            return v
        if (free[v + side] and not free[v - step + side]) or \
                (free[v - side] and not free[v - step - side]):
            return v


@njit(cache=True)
def _jump_diagonal(free, wp, v, sx, sy, goal):
    """Jump from v along sx + sy (sx = +-1, sy = +-wp). -1 if none."""
    while True:
        if free[v + sx] == 0 or free[v + sy] == 0 or free[v + sx + sy] == 0:
            return -1
        v = v + sx + sy
        if v == goal:
            return v
        if _jump_straight(free, wp, v, sx, sy, goal) != -1 or \
                _jump_straight(free, wp, v, sy, sx, goal) != -1:
            return v


@njit(cache=True)
def _sign(a):
    return (a > 0) - (a < 0)


@njit(cache=True)
def jps_kernel(free, wp, start, goal, octile, g, parent, closed, hf, hg, hv, state, budget):
    """Up to `budget` expansions of jump point search; statuses as `astar.search_kernel`."""
    gx = goal % wp
    gy = goal // wp
    n = state[0]
    expanded = state[1]
    computed = state[2]
    cap = hv.shape[0]
    done = 0
    status = 0
    cand_sx = np.empty(8, dtype=np.int64)
    cand_sy = np.empty(8, dtype=np.int64)
    sq2 = 1.4142135623730951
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
        ux = u % wp
        uy = u // wp
        m = 0
        if u == start:
            for ddx in (-1, 0, 1):
                for ddy in (-1, 0, 1):
                    if ddx != 0 or ddy != 0:
                        cand_sx[m] = ddx
                        cand_sy[m] = ddy * wp
                        m += 1
        else:
            p = parent[u]
            dx = _sign(ux - p % wp)
            dy = _sign(uy - p // wp)
            if dx != 0 and dy != 0:
                cand_sx[0] = dx
                cand_sy[0] = 0
                cand_sx[1] = 0
                cand_sy[1] = dy * wp
                cand_sx[2] = dx
                cand_sy[2] = dy * wp
                m = 3
            elif dx != 0:
                cand_sx[0] = dx
                cand_sy[0] = 0
                cand_sx[1] = 0
                cand_sy[1] = wp
                cand_sx[2] = 0
                cand_sy[2] = -wp
                cand_sx[3] = dx
                cand_sy[3] = wp
                cand_sx[4] = dx
                cand_sy[4] = -wp
                m = 5
            else:
                cand_sx[0] = 0
                cand_sy[0] = dy * wp
                cand_sx[1] = 1
                cand_sy[1] = 0
                cand_sx[2] = -1
                cand_sy[2] = 0
                cand_sx[3] = 1
                cand_sy[3] = dy * wp
                cand_sx[4] = -1
                cand_sy[4] = dy * wp
                m = 5
        gu = g[u]
        for i in range(m):
            sx = cand_sx[i]
            sy = cand_sy[i]
            if sx != 0 and sy != 0:
                jp = _jump_diagonal(free, wp, u, sx, sy, goal)
            elif sx != 0:
                jp = _jump_straight(free, wp, u, sx, wp, goal)
            else:
                jp = _jump_straight(free, wp, u, sy, 1, goal)
            if jp == -1 or closed[jp]:
                continue
            ddx = abs(jp % wp - ux)
            ddy = abs(jp // wp - uy)
            ng = gu + (sq2 * ddx if sx != 0 and sy != 0 else ddx + ddy)
            if ng < g[jp]:
                if g[jp] == np.inf:
                    computed += 1
                g[jp] = ng
                parent[jp] = u
                heap_push(hf, hg, hv, n, ng + _heuristic(jp, wp, gx, gy, octile), ng, jp)
                n += 1
    state[0] = n
    state[1] = expanded
    state[2] = computed
    return status


@njit(cache=True)
def _trace_jumps(parent, wp, start, goal):
    """Every cell (x, y) of the path through the jump points, start to goal."""
    count = 1
    v = goal
    while v != start:
        p = parent[v]
        count += max(abs(v % wp - p % wp), abs(v // wp - p // wp))
        v = p
    out = np.empty((count, 2), dtype=np.float64)
    i = count - 1
    v = goal
    out[i, 0] = v % wp - 1
    out[i, 1] = v // wp - 1
    while v != start:
        p = parent[v]
        sx = _sign(p % wp - v % wp)
        sy = _sign(p // wp - v // wp)
        x = v % wp
        y = v // wp
        while x != p % wp or y != p // wp:
            x += sx
            y += sy
            i -= 1
            out[i, 0] = x - 1
            out[i, 1] = y - 1
        v = p
    return out


def solve_jps(grid: GridMap, start, goal, *, obstacles=(), seed=None,
              should_stop: Callable[[], bool] | None = None, max_expansions: int | None = None,
              params: JPSParams | None = None) -> PlanResult:
    """Jump point search from `start` to `goal` ((x, y) free cells); optimal length in cells.

    `expanded` and `computed` count jump points (closed, generated). Budgets as `solve_astar`.
    """
    params = params or JPSParams()
    if not isinstance(params, JPSParams):
        raise TypeError(f"params must be JPSParams, got {type(params).__name__}")
    name = "jps"
    free, wp = padded_free(grid.occupied)
    s = padded_index(start[0], start[1], wp)
    t = padded_index(goal[0], goal[1], wp)
    octile = params.heuristic == "octile"
    n_cells = free.size
    g = np.full(n_cells, np.inf)
    g[s] = 0.0
    parent = np.empty(n_cells, dtype=np.int32)
    parent[s] = s
    closed = np.zeros(n_cells, dtype=np.uint8)
    cap = 4096
    hf, hg, hv = np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int32)
    hf[0], hg[0], hv[0] = _heuristic(s, wp, t % wp, t // wp, octile), 0.0, s
    state = np.array([1, 0, 1], dtype=np.int64)
    remaining = int(max_expansions) if max_expansions is not None else np.iinfo(np.int64).max
    while True:
        chunk = remaining if should_stop is None else min(remaining, STOP_POLL_EXPANSIONS)
        before = int(state[1])
        status = jps_kernel(free, wp, s, t, octile, g, parent, closed, hf, hg, hv, state, chunk)
        expanded, computed = int(state[1]), int(state[2])
        if status == 1:
            path = _trace_jumps(parent, wp, s, t)
            length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0
            return PlanResult(True, path, length, expanded, computed, 0.0, name,
                              {"cost": float(g[t])})
        if status == 2:
            return PlanResult.not_found(name, expanded, computed, reason="no path")
        remaining -= expanded - before
        if status == 3:
            size = int(state[0])
            hf, hg, hv = (np.concatenate([a[:size], np.empty(2 * len(a), dtype=a.dtype)])
                          for a in (hf, hg, hv))
        if remaining <= 0:
            return PlanResult.not_found(name, expanded, computed, reason="max_expansions")
        if status == 0 and should_stop is not None and should_stop():
            return PlanResult.not_found(name, expanded, computed, reason="stopped")

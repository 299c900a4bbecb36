"""Improved A* of the paper (sec. 3.2) on the contour map, and a weighted-contour A* beside it.

Improved A* (the paper's rule, made complete):

* The robot's current node is the parent; its 8 neighbours are the candidate children.
  Obstacle cells stay in the candidate set with infinite cost (as does a diagonal that would
  cut an obstacle's corner), so the screening itself drops them: the walk never enters an
  obstacle.
* Screening: the candidate with the lowest contour height wins; among equal heights, the
  lowest f = g + h (g = path cost from the start, h = Euclidean distance to the goal). The
  goal wins outright when it is a candidate. The winner is closed and becomes the parent.
* Every evaluated candidate also goes on the open list (keyed by height, then f). The
  paper's greedy walk can dead-end (all neighbours closed or blocked); then the walk resumes
  from the best open node. This fallback makes the search complete: it finds a path whenever
  one exists, and `found=False` only after every reachable cell was closed.
* The path is the chain of parents from the goal: each node's parent is the closed neighbour
  that gave it its lowest g, so the chain is a legal 8-connected walk (no corner cutting).
* "Nodes computed" (the paper's count, `PlanResult.computed`): distinct free cells whose cost
  was evaluated, the start included. `expanded` counts the nodes closed.

Weighted-contour A* (a principled variant): plain A* where a move u->v of length l costs
l * (1 + w * (H(u) + H(v)) / 20), H the contour height, so with w = 0 it is traditional A*
and larger w trades length for clearance. Its default heuristic is the octile distance (as
`astar`): every move costs at least its length, so octile stays admissible and consistent, and
the search shares `astar`'s integer costs, tie-break and bucketed open list.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from planner.astar import (HEURISTICS, STOP_POLL_EXPANSIONS, _heuristic, heap_pop, heap_push,
                           neighbour_tables, padded_free, padded_index, padded_values, run_astar, trace_path)
from planner.grid import GridMap
from planner.result import PlanResult


@dataclass(frozen=True)
class ImprovedAStarParams:
    """Parameters of the paper's improved A*.

    `influence_radius`: cells from an obstacle at which the contour height reaches 0 (> 0).
    The default 2 keeps the greedy walk off cells that touch an obstacle without making it
    detour around every block of the paper's dense 20x20 maps (at 3 cells most of those maps
    lies inside some field and the walk wanders; measured on `planner.scenarios`).
    `heuristic`: "euclidean" (paper) or "octile", for the f used as the second screen.
    """

    influence_radius: float = 2.0
    heuristic: str = "euclidean"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.influence_radius) and self.influence_radius > 0):
            raise ValueError(f"influence_radius must be > 0 cells, got {self.influence_radius}")
        if self.heuristic not in HEURISTICS:
            raise ValueError(f"heuristic must be one of {HEURISTICS}, got {self.heuristic!r}")


@dataclass(frozen=True)
class WeightedContourParams:
    """Parameters of weighted-contour A*: `weight` w >= 0 of the contour height in the move cost,
    `influence_radius` (cells, > 0) of the contour map, `heuristic` "octile" (default) or
    "euclidean", as in A*."""

    weight: float = 1.0
    influence_radius: float = 3.0
    heuristic: str = "octile"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.weight) and self.weight >= 0):
            raise ValueError(f"weight must be a finite number >= 0, got {self.weight}")
        if not (math.isfinite(self.influence_radius) and self.influence_radius > 0):
            raise ValueError(f"influence_radius must be > 0 cells, got {self.influence_radius}")
        if self.heuristic not in HEURISTICS:
            raise ValueError(f"heuristic must be one of {HEURISTICS}, got {self.heuristic!r}")


@njit(cache=True)
def improved_kernel(free, height, wp, start, goal, octile,
                    g, parent, closed, hf, hg, hv, state, budget):
    """Greedy contour walk with open-list fallback; up to `budget` closings.

    `state` = [heap size, expanded, computed, current node]. Returns 0 (budget used),
    1 (goal closed), 2 (no path), 3 (heap full: grow, resume). The open heap is keyed by
    (height, -f): `heap_push` puts the larger second key first, i.e. the smaller f.
    """
    off, ca, cb, cost = neighbour_tables(wp)
    gx = goal % wp
    gy = goal // wp
    n = state[0]
    expanded = state[1]
    computed = state[2]
    cur = state[3]
    cap = hv.shape[0]
    done = 0
    while True:
        if cur == goal:
            state[0] = n
            state[1] = expanded
            state[2] = computed
            state[3] = cur
            return 1
        if done >= budget:
            break
        if n + 8 > cap:
            state[0] = n
            state[1] = expanded
            state[2] = computed
            state[3] = cur
            return 3
        gc = g[cur]
        best = -1
        best_h = np.inf
        best_f = np.inf
        for k in range(8):
            v = cur + off[k]
            if free[v] == 0 or closed[v]:
                continue  # obstacle: infinite cost, screened out; closed: already a path point
            if k >= 4 and (free[cur + ca[k]] == 0 or free[cur + cb[k]] == 0):
                continue  # corner cut: infinite cost
            ng = gc + cost[k]
            if g[v] == np.inf:
                computed += 1
            if ng < g[v]:
                g[v] = ng
                parent[v] = cur
                fv = ng + _heuristic(v, wp, gx, gy, octile)
                heap_push(hf, hg, hv, n, height[v], -fv, v)
                n += 1
            if v == goal:
                best = v
                break
            fv = g[v] + _heuristic(v, wp, gx, gy, octile)
            hv_ = height[v]
            if hv_ < best_h or (hv_ == best_h and fv < best_f):
                best = v
                best_h = hv_
                best_f = fv
        if best == -1:  # dead end: resume from the best open node
            while n > 0:
                cand = hv[0]
                heap_pop(hf, hg, hv, n)
                n -= 1
                if not closed[cand]:
                    best = cand
                    break
            if best == -1:
                state[0] = n
                state[1] = expanded
                state[2] = computed
                state[3] = cur
                return 2
        cur = best
        closed[cur] = 1
        expanded += 1
        done += 1
    state[0] = n
    state[1] = expanded
    state[2] = computed
    state[3] = cur
    return 0


def _check(params, cls):
    params = params or cls()
    if not isinstance(params, cls):
        raise TypeError(f"params must be {cls.__name__}, got {type(params).__name__}")
    return params


def solve_improved_astar(grid: GridMap, start, goal, *, obstacles=(), seed=None,
                         should_stop: Callable[[], bool] | None = None,
                         max_expansions: int | None = None,
                         params: ImprovedAStarParams | None = None) -> PlanResult:
    """The paper's improved A* on the contour map of `grid`; complete, not length-optimal.

    Returns a valid 8-connected path (cells) whenever one exists. `obstacles` and `seed` are
    ignored (a global search on the static grid). Budgets as in `solve_astar`.
    """
    params = _check(params, ImprovedAStarParams)
    # heights inside obstacles never matter here (obstacles are screened out): skip them
    height = grid.contour(params.influence_radius, interior=False)
    free, wp = padded_free(grid.occupied)
    h_flat = padded_values(height)
    s = padded_index(start[0], start[1], wp)
    t = padded_index(goal[0], goal[1], wp)
    n_cells = free.size
    g = np.full(n_cells, np.inf)
    g[s] = 0.0
    parent = np.empty(n_cells, dtype=np.int32)
    parent[s] = s
    closed = np.zeros(n_cells, dtype=np.uint8)
    closed[s] = 1
    cap = max(256, n_cells // 8)
    hf, hg, hv = np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int32)
    state = np.array([0, 1, 1, s], dtype=np.int64)
    octile = params.heuristic == "octile"
    remaining = int(max_expansions) if max_expansions is not None else np.iinfo(np.int64).max
    name = "improved-astar"
    while True:
        chunk = remaining if should_stop is None else min(remaining, STOP_POLL_EXPANSIONS)
        before = int(state[1])
        status = improved_kernel(free, h_flat, wp, s, t, octile,
                                 g, parent, closed, hf, hg, hv, state, chunk)
        expanded, computed = int(state[1]), int(state[2])
        if status == 1:
            path = trace_path(parent, wp, s, t)
            length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0
            return PlanResult(True, path, length, expanded, computed, 0.0, name)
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


def solve_weighted_contour_astar(grid: GridMap, start, goal, *, obstacles=(), seed=None,
                                 should_stop: Callable[[], bool] | None = None,
                                 max_expansions: int | None = None,
                                 params: WeightedContourParams | None = None) -> PlanResult:
    """A* on the move cost length * (1 + w * mean contour height / 10); optimal for that cost.

    `result.length` is the geometric length in cells; `info["cost"]` the weighted cost.
    """
    params = _check(params, WeightedContourParams)
    height = grid.contour(params.influence_radius, interior=False)
    return run_astar(grid, start, goal, heuristic=params.heuristic, should_stop=should_stop,
                     max_expansions=max_expansions, algorithm="weighted-contour-astar",
                     height=height, weight=params.weight)

"""The one front end of every planner: `plan(grid, start, goal, algorithm=...)`.

Algorithms live in their own modules; each exposes a function
`solve(grid, start, goal, *, obstacles, seed, should_stop, max_expansions, params) -> PlanResult`
(start and goal already validated, as (x, y) integer cell tuples). This module only checks the
request, dispatches and times the call.
"""

from __future__ import annotations

import importlib
import math
import time
from typing import Callable, Sequence

from planner.errors import (GoalOccupied, GoalOutOfBounds, StartOccupied, StartOutOfBounds,
                            UnknownAlgorithm)
from planner.grid import GridMap
from planner.result import PlanResult

#: algorithm name -> "module:function"; imported on first use so `import planner` stays light.
ALGORITHMS: dict[str, str] = {
    "astar": "planner.astar:solve_astar",
    "improved-astar": "planner.improved_astar:solve_improved_astar",
    "weighted-contour-astar": "planner.improved_astar:solve_weighted_contour_astar",
    "bidirectional-astar": "planner.bidirectional:solve_bidirectional_astar",
    "jps": "planner.jps:solve_jps",
    "rrt": "planner.rrt:solve_rrt",
    "aco": "planner.aco:solve_aco",
    "apf": "planner.apf:solve_apf",
    "improved-apf": "planner.improved_apf:solve_improved_apf",
    "fused": "planner.fused:solve_fused",
}


def algorithm_names() -> list[str]:
    """Names `plan` accepts, in a stable order."""
    return list(ALGORITHMS)


def _resolve(name: str) -> Callable[..., PlanResult]:
    try:
        target = ALGORITHMS[name]
    except KeyError:
        raise UnknownAlgorithm(
            f"unknown algorithm {name!r}; choose one of: {', '.join(ALGORITHMS)}") from None
    module_name, func_name = target.split(":")
    return getattr(importlib.import_module(module_name), func_name)


def check_point(grid: GridMap, point, what: str) -> tuple[int, int]:
    """Validate a start/goal in cell coordinates; return its integer cell (x, y).

    Raises `StartOutOfBounds`/`GoalOutOfBounds` or `StartOccupied`/`GoalOccupied`
    with a message naming the point.
    """
    try:
        x, y = (float(v) for v in point)
    except (TypeError, ValueError):
        raise (StartOutOfBounds if what == "start" else GoalOutOfBounds)(
            f"{what} {point!r} is not a pair of numbers") from None
    if not grid.in_bounds(x, y):
        raise (StartOutOfBounds if what == "start" else GoalOutOfBounds)(
            f"{what} ({x:g}, {y:g}) is outside the {grid.width}x{grid.height} map")
    if not grid.is_free(x, y):
        raise (StartOccupied if what == "start" else GoalOccupied)(
            f"{what} ({x:g}, {y:g}) is inside an obstacle")
    return grid.cell_of(x, y)


def plan(grid: GridMap, start, goal, algorithm: str = "astar", *,
         obstacles: Sequence[Sequence[float]] | None = None, seed: int | None = None,
         should_stop: Callable[[], bool] | None = None, max_expansions: int | None = None,
         params=None) -> PlanResult:
    """Plan from `start` to `goal` (cell coordinates) on `grid` with the named algorithm.

    `obstacles` are dynamic circles (x, y, radius[, vx, vy]) in cell units for the local
    planners; `seed` seeds the random planners (rrt, aco); `should_stop` is polled to cancel;
    `max_expansions` bounds the search; `params` is the algorithm's parameter dataclass.
    Returns a `PlanResult` (`found=False` when no path exists); raises `PlanningError`
    for a start or goal off the map or blocked, or an unknown algorithm.
    """
    solver = _resolve(algorithm)
    s = check_point(grid, start, "start")
    g = check_point(grid, goal, "goal")
    if max_expansions is not None and (max_expansions <= 0 or not math.isfinite(max_expansions)):
        raise ValueError(f"max_expansions must be a positive integer, got {max_expansions}")
    t0 = time.perf_counter()
    result = solver(grid, s, g, obstacles=list(obstacles or []), seed=seed,
                    should_stop=should_stop, max_expansions=max_expansions, params=params)
    return result.with_elapsed(time.perf_counter() - t0)

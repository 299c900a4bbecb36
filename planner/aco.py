"""Ant colony optimisation on the grid: the paper's second baseline (sec. 5.3, Fig. 18(c)).

The usual grid Ant System (Dorigo): in every iteration `n_ants` ants walk from the start cell
over the 8-connected grid. At each step an ant picks a neighbour it has not visited yet (its
tabu list), that is free and not reached by cutting an obstacle's corner, with probability
proportional to tau^alpha * eta^beta, where tau is the pheromone on that move (per cell and
direction) and eta = 1 / (Euclidean distance from the neighbour to the goal), the goal cell
itself counting as distance 0.5 so that it is finite and the most attractive. An ant with no
admissible neighbour dies; an ant reaching the goal completes a tour of length L. After all ants
have walked, pheromone evaporates, tau <- (1 - rho) * tau, and every completed tour deposits
Q / L on each move it used. The best tour over all iterations is returned.

Paths are valid 8-neighbour cell paths (no blocked cell, no corner cut, no revisit). The ant
walks are compiled with numba; randomness is seeded (same seed, same path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numba
import numpy as np

from planner.grid import GridMap
from planner.result import PlanResult

#: the 8 moves (dx, dy), orthogonal first; index = the direction stored in the pheromone array
_MOVES = np.array([(1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1)],
                  dtype=np.int64)
_TAU_MIN = 1e-12


@dataclass(frozen=True)
class ACOParams:
    """Parameters of `solve_aco`.

    `n_ants` ants per iteration (>= 1) over `n_iterations` iterations (>= 1); `alpha` and
    `beta` (>= 0) weigh pheromone and heuristic; `rho` in (0, 1] is the evaporation rate;
    `q` (> 0) the pheromone deposited per tour (divided by its length in cells); `tau0`
    (> 0) the initial pheromone on every move; `max_steps` caps one ant's walk (cells; 0 means
    the smaller of the map's cell count and 10 x (width + height), which bounds memory on
    large maps).
    """

    n_ants: int = 20
    n_iterations: int = 40
    alpha: float = 1.0
    beta: float = 4.0
    rho: float = 0.3
    q: float = 1.0
    tau0: float = 0.1
    max_steps: int = 0

    def __post_init__(self) -> None:
        for name in ("n_ants", "n_iterations"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v}")
        if int(self.max_steps) != self.max_steps or self.max_steps < 0:
            raise ValueError(f"max_steps must be a non-negative integer, got {self.max_steps}")
        for name in ("alpha", "beta"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v}")
        if not (0.0 < self.rho <= 1.0):
            raise ValueError(f"rho (evaporation) must lie in (0, 1], got {self.rho}")
        for name in ("q", "tau0"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v}")


@numba.njit(cache=True)
def _walk_ants(free, tau, eta_beta, moves, sx, sy, gx, gy, n_ants, alpha, max_steps, seed,
               tours, tour_len, tour_cost):
    """One iteration's ants. Fills `tours[k, :n]` with ant k's cells, `tour_len[k]` with n
    (0 when the ant died) and `tour_cost[k]` with its length in cells; returns the number of
    neighbour evaluations (the "computed" count)."""
    np.random.seed(seed)
    h, w = free.shape
    visited = np.zeros((h, w), dtype=np.int64)  # stamp = ant index + 1: no clearing per ant
    weights = np.empty(8)
    evaluated = 0
    moved = 0
    sqrt2 = math.sqrt(2.0)
    for k in range(n_ants):
        stamp = k + 1
        x = sx
        y = sy
        visited[y, x] = stamp
        tours[k, 0, 0] = x
        tours[k, 0, 1] = y
        n = 1
        cost = 0.0
        reached = (x == gx and y == gy)
        while not reached and n < max_steps:
            total = 0.0
            for d in range(8):
                weights[d] = 0.0
                nx = x + moves[d, 0]
                ny = y + moves[d, 1]
                if nx < 0 or ny < 0 or nx >= w or ny >= h:
                    continue
                if not free[ny, nx] or visited[ny, nx] == stamp:
                    continue
                if d >= 4 and (not free[y, nx] or not free[ny, x]):
                    continue  # no corner cutting
                evaluated += 1
                t = tau[y, x, d]
                wt = (t ** alpha if alpha != 0.0 else 1.0) * eta_beta[ny, nx]
                weights[d] = wt
                total += wt
            if total <= 0.0:
                # dead end (or weights underflowed): the ant dies only if nothing is admissible
                m = 0
                for d in range(8):
                    nx = x + moves[d, 0]
                    ny = y + moves[d, 1]
                    if (0 <= nx < w and 0 <= ny < h and free[ny, nx]
                            and visited[ny, nx] != stamp
                            and (d < 4 or (free[y, nx] and free[ny, x]))):
                        weights[d] = 1.0
                        m += 1
                if m == 0:
                    break
                total = float(m)
            r = np.random.random() * total
            acc = 0.0
            choice = -1
            for d in range(8):
                if weights[d] > 0.0:
                    choice = d
                    acc += weights[d]
                    if r < acc:
                        break
            x += moves[choice, 0]
            y += moves[choice, 1]
            visited[y, x] = stamp
            tours[k, n, 0] = x
            tours[k, n, 1] = y
            n += 1
            moved += 1
            cost += 1.0 if choice < 4 else sqrt2
            reached = (x == gx and y == gy)
        if reached:
            tour_len[k] = n
            tour_cost[k] = cost
        else:
            tour_len[k] = 0
            tour_cost[k] = math.inf
    return evaluated, moved


@numba.njit(cache=True)
def _update_pheromone(tau, rho, q, tau_min, tours, tour_len, tour_cost):
    """Evaporate everywhere, then deposit q / L on every move of every completed tour."""
    h, w, _ = tau.shape
    for y in range(h):
        for x in range(w):
            for d in range(8):
                v = tau[y, x, d] * (1.0 - rho)
                tau[y, x, d] = v if v > tau_min else tau_min
    for k in range(tours.shape[0]):
        n = tour_len[k]
        if n < 2:
            continue
        dep = q / tour_cost[k]
        for i in range(n - 1):
            x = tours[k, i, 0]
            y = tours[k, i, 1]
            dx = tours[k, i + 1, 0] - x
            dy = tours[k, i + 1, 1] - y
            if dy == 0:
                d = 0 if dx > 0 else 2
            elif dx == 0:
                d = 1 if dy > 0 else 3
            elif dx > 0:
                d = 4 if dy > 0 else 7
            else:
                d = 5 if dy > 0 else 6
            tau[y, x, d] += dep


def solve_aco(grid: GridMap, start, goal, *, obstacles=(), seed: int | None = None,
              should_stop: Callable[[], bool] | None = None, max_expansions: int | None = None,
              params: ACOParams | None = None) -> PlanResult:
    """Ant colony optimisation from `start` to `goal` (integer (x, y) cells) on `grid`.

    `obstacles` (dynamic circles) are not used by this global baseline; `seed` makes the run
    reproducible; `should_stop` is polled once per iteration; `max_expansions` caps the total
    number of ant steps. Returns the best tour (`expanded` = ant steps taken, `computed` =
    neighbour evaluations, `info["iterations"]`) or `found=False` when no ant reached the goal.
    """
    p = params if params is not None else ACOParams()
    if not isinstance(p, ACOParams):
        raise TypeError(f"params must be ACOParams, got {type(p).__name__}")
    free = np.ascontiguousarray(~grid.occupied)
    h, w = free.shape
    sx, sy = int(start[0]), int(start[1])
    gx, gy = int(goal[0]), int(goal[1])
    ys, xs = np.mgrid[0:h, 0:w]
    dist = np.hypot(xs - gx, ys - gy)
    dist[gy, gx] = 0.5
    eta_beta = (1.0 / dist) ** p.beta
    tau = np.full((h, w, 8), float(p.tau0))
    max_steps = int(p.max_steps) if p.max_steps else min(h * w, 10 * (h + w))
    tours = np.zeros((p.n_ants, max_steps + 1, 2), dtype=np.int64)
    tour_len = np.zeros(p.n_ants, dtype=np.int64)
    tour_cost = np.zeros(p.n_ants)
    rng = np.random.default_rng(seed)
    best_cost = math.inf
    best: np.ndarray | None = None
    steps = 0
    computed = 0
    iterations = 0
    for _ in range(int(p.n_iterations)):
        if should_stop is not None and should_stop():
            break
        if max_expansions is not None and steps >= max_expansions:
            break
        evaluated, moved = _walk_ants(free, tau, eta_beta, _MOVES, sx, sy, gx, gy, int(p.n_ants),
                                      float(p.alpha), max_steps + 1,
                                      int(rng.integers(0, 2**31 - 1)), tours, tour_len, tour_cost)
        computed += int(evaluated)
        steps += int(moved)
        iterations += 1
        k = int(np.argmin(tour_cost))
        if tour_len[k] > 0 and tour_cost[k] < best_cost - 1e-12:
            best_cost = float(tour_cost[k])
            best = tours[k, :tour_len[k]].astype(float)
        _update_pheromone(tau, float(p.rho), float(p.q), _TAU_MIN, tours, tour_len, tour_cost)
    if best is None:
        return PlanResult.not_found("aco", expanded=steps, computed=computed,
                                    iterations=iterations)
    return PlanResult(True, best, best_cost, expanded=steps, computed=computed, algorithm="aco",
                      info={"iterations": iterations})

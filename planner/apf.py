"""Traditional artificial potential field (paper sec. 4.1, eq. 3-6) and its numeric kernels.

The robot is a point (or a disc of `robot_radius` cells) that moves a fixed `step` along the
total force: the attraction of the target, F_att = K_att * (P_t - P) (the negative gradient of
eq. 3, U_att = 1/2 K_att |P - P_t|^2; eq. 4 as printed drops the gradient), plus the repulsion
of every obstacle closer than the influence distance P0 (eq. 6),
F_rep = K_rep (1/d - 1/P0) / d^2 along the direction away from the obstacle's nearest point.
Obstacles are the blocked cells of the grid (each a unit square; the area off the map counts as
blocked) and the dynamic circles; d is the distance from the robot's edge to the obstacle's edge.

The traditional method has a fixed iteration cap and no escape: it is reported `found=False`
(with the reason in `info["reason"]`) when it runs into an obstacle, stalls in a local minimum,
oscillates around a goal it cannot reach (paper Fig. 14) or runs out of iterations. It never
returns a path that does not reach the goal.

The paper gives no gains. We take K_att = 1 (force per cell), K_rep = 5, P0 = 2 cells (the
paper's distance parameter R = 2 for unit cells), step 0.2 cells (the textbook MATLAB APF
code's step) and a cap of 500 iterations. The outcome of Fig. 14 depends on the ratio
K_rep/K_att: with these gains the robot settles at the equilibrium below the four obstacles
(about (17, 15.4) from the lower left), as the paper reports; with an attraction 15 times
stronger it is pulled through the gap instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planner.grid import GridMap
from planner.obstacles import obstacle_array
from planner.result import PlanResult, path_length

# status codes shared by the kernels
REACHED = 0
ITERATIONS = 1
COLLISION = 2
BOXED_IN = 3
STOPPED = 4
REASONS = {REACHED: "reached", ITERATIONS: "iteration-cap", COLLISION: "collision",
           BOXED_IN: "boxed-in", STOPPED: "stopped"}


@dataclass(frozen=True)
class APFParams:
    """Gains and limits of the traditional APF (cell units).

    `k_att`: attraction gain (force per cell of distance); `k_rep`: repulsion gain;
    `influence_cells`: P0, the distance within which an obstacle repels; `step_cells`: the
    distance moved per iteration; `max_iterations`: the fixed iteration cap;
    `goal_tolerance_cells`: the goal counts as reached within this distance;
    `robot_radius_cells`: the robot's radius (distances are measured from its edge).
    """

    k_att: float = 1.0
    k_rep: float = 5.0
    influence_cells: float = 2.0
    step_cells: float = 0.2
    max_iterations: int = 500
    goal_tolerance_cells: float = 0.2
    robot_radius_cells: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k_att", "k_rep", "influence_cells", "step_cells", "goal_tolerance_cells"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"APFParams.{name} must be a positive finite number, got {v!r}")
        if not (math.isfinite(self.robot_radius_cells) and self.robot_radius_cells >= 0):
            raise ValueError(f"APFParams.robot_radius_cells must be >= 0, got "
                             f"{self.robot_radius_cells!r}")
        if not (isinstance(self.max_iterations, int) and self.max_iterations > 0):
            raise ValueError(f"APFParams.max_iterations must be a positive integer, got "
                             f"{self.max_iterations!r}")


@njit(cache=True)
def field_forces(occ, obs, px, py, tx, ty, k_att, k_rep, p0, p0_dyn, robot_r):
    """Attraction and summed repulsion at (px, py) for target (tx, ty); blocked cells repel
    within `p0`, dynamic circles within `p0_dyn` (cells, edge to edge).

    Returns (fax, fay, frx, fry, dmin): the forces of eq. 4 and eq. 6 and the smallest
    distance from the robot's edge to an obstacle's edge (<= 0 means contact). The map
    border counts for contact but does not repel (the method has no notion of a fence; a
    repelling border would make every goal near it unreachable)."""
    fax = k_att * (tx - px)
    fay = k_att * (ty - py)
    frx = 0.0
    fry = 0.0
    dmin = 1e9
    h, w = occ.shape
    reach = p0 + robot_r
    i0 = int(math.floor(px - reach + 0.5))
    i1 = int(math.floor(px + reach + 0.5))
    j0 = int(math.floor(py - reach + 0.5))
    j1 = int(math.floor(py + reach + 0.5))
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            inside = 0 <= i < w and 0 <= j < h
            if inside and not occ[j, i]:
                continue
            nx = min(max(px, i - 0.5), i + 0.5)
            ny = min(max(py, j - 0.5), j + 0.5)
            vx = px - nx
            vy = py - ny
            dc = math.sqrt(vx * vx + vy * vy)
            d = dc - robot_r
            if d < dmin:
                dmin = d
            if inside and d <= p0 and d > 1e-9 and dc > 1e-12:
                mag = k_rep * (1.0 / d - 1.0 / p0) / (d * d)
                frx += mag * vx / dc
                fry += mag * vy / dc
    for m in range(obs.shape[0]):
        vx = px - obs[m, 0]
        vy = py - obs[m, 1]
        dc = math.sqrt(vx * vx + vy * vy)
        d = dc - obs[m, 2] - robot_r
        if d < dmin:
            dmin = d
        if d <= p0_dyn and d > 1e-9 and dc > 1e-12:
            mag = k_rep * (1.0 / d - 1.0 / p0_dyn) / (d * d)
            frx += mag * vx / dc
            fry += mag * vy / dc
    return fax, fay, frx, fry, dmin


@njit(cache=True)
def traditional_kernel(occ, obs, sx, sy, gx, gy, k_att, k_rep, p0, robot_r, step, max_iter,
                       goal_tol):
    """Run the traditional APF; returns (points, count, status, iterations)."""
    out = np.empty((max_iter + 2, 2))
    out[0, 0] = sx
    out[0, 1] = sy
    n = 1
    px = sx
    py = sy
    for it in range(max_iter):
        if math.hypot(gx - px, gy - py) <= goal_tol:
            out[n, 0] = gx
            out[n, 1] = gy
            return out, n + 1, REACHED, it
        fax, fay, frx, fry, dmin = field_forces(occ, obs, px, py, gx, gy, k_att, k_rep, p0,
                                                p0, robot_r)
        fx = fax + frx
        fy = fay + fry
        f = math.hypot(fx, fy)
        if f < 1e-12:
            return out, n, ITERATIONS, it  # exact equilibrium: a local minimum
        px += step * fx / f
        py += step * fy / f
        out[n, 0] = px
        out[n, 1] = py
        n += 1
        _, _, _, _, dmin = field_forces(occ, obs, px, py, gx, gy, k_att, k_rep, p0, p0, robot_r)
        if dmin <= 0.0:
            return out, n, COLLISION, it + 1
    if math.hypot(gx - px, gy - py) <= goal_tol:
        out[n, 0] = gx
        out[n, 1] = gy
        return out, n + 1, REACHED, max_iter
    return out, n, ITERATIONS, max_iter


def solve_apf(grid: GridMap, start, goal, *, obstacles=(), seed=None, should_stop=None,
              max_expansions=None, params: APFParams | None = None) -> PlanResult:
    """Traditional APF from `start` to `goal` (cell coordinates) against the grid's blocked
    cells and the dynamic `obstacles` (circles in cells). `max_expansions`, when given, caps
    the iterations below `params.max_iterations`. `found=False` unless the goal is reached."""
    p = params or APFParams()
    if not isinstance(p, APFParams):
        raise TypeError(f"apf takes APFParams, got {type(p).__name__}")
    cap = p.max_iterations if max_expansions is None else min(p.max_iterations,
                                                                int(max_expansions))
    obs = obstacle_array(obstacles)
    pts, n, status, iters = traditional_kernel(
        grid.occupied, obs, float(start[0]), float(start[1]), float(goal[0]), float(goal[1]),
        p.k_att, p.k_rep, p.influence_cells, p.robot_radius_cells, p.step_cells, cap,
        p.goal_tolerance_cells)
    if status != REACHED:
        return PlanResult.not_found("apf", expanded=int(iters), computed=int(iters),
                                    reason=REASONS[int(status)],
                                    final_point=tuple(float(v) for v in pts[n - 1]))
    path = pts[:n].copy()
    return PlanResult(True, path, path_length(path), int(iters), int(iters), 0.0, "apf",
                      {"reason": "reached"})

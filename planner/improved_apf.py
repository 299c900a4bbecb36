"""Improved artificial potential field (paper sec. 4.2, eq. 7-11).

The improved APF follows a global path instead of heading straight for the goal:

* **Turning points** (eq. 7): point n turns when the slopes k1 = (X[n-1]-X[n])/(Y[n-1]-Y[n])
  and k2 = (X[n]-X[n+1])/(Y[n]-Y[n+1]) differ. Written without division, that is the cross
  product (X[n-1]-X[n])(Y[n]-Y[n+1]) - (X[n]-X[n+1])(Y[n-1]-Y[n]) != 0, which also works on
  vertical and horizontal runs; a reversal (cross 0, dot < 0) is a turn as well.
* **Interval points** (eq. 8, Fig. 6): from the start, one every R cells along each run between
  turning points; when the next turning point is no farther than R, it is the next interval
  point; start and goal are the first and the last.
* **Temporary start S and end S+2** (Fig. 7): the robot is attracted to interval point S+2;
  when it reaches (within `reach_tolerance_cells`) or passes S+1 (passing = being beyond S+1
  along the direction S -> S+1, or ahead of it along S+1 -> S+2, within 2R of it), S
  advances. Once S+2 is past the last point, the temporary end is the last point.
* **Range judgment** (eq. 9-10): within R of the goal, when the repulsion outweighs the
  attraction, both are inverted: attraction (1/2 K_att d^2)^-1 towards the goal, and each
  obstacle's repulsion (K_rep (1/d - 1/P0)/d^2)^-1. Eq. 10 diverges at the edge of the
  influence zone (d -> P0); we bound each inverted repulsion, and their sum (a wall is many
  cells), by `inverted_repulsion_cap`. The range judgment is also applied at the end of a
  window that stops short of the goal.
* **Adaptive iterations** (eq. 11): each time S advances the budget becomes
  L = K * ceil(distance from the robot to the temporary end), K = 10.

Where the paper is silent we chose: the robot never moves into contact (a step whose end or
midpoint would come within `safety_margin_cells` of an obstacle edge, measured from the robot's
edge, is turned by multiples of `escape_step_deg` towards the force until it is free; no free
direction ends the run as "boxed-in"; a robot that starts in contact may take any step that
gains clearance, and within R of a last point that is itself closer than the margin, the
robot may come as close as that point is); each repulsion has a tangential share `swirl` on
the side of the attraction, so the robot slides round an obstacle on its way instead of
stalling in the local minimum in front of it (measured along the paper map's global path
among 20 random obstacles, 100 seeds: with `swirl=0`, the paper's radial eq. 6, 68-91 % of
runs stall; with 1, 10-28 %); the default gains are weaker than the traditional APF's
(K_rep = 1, P0 = 1 cell; same measurement: 11 % stall against 28 % with K_rep = 5, P0 = 2);
interval points inside a dynamic obstacle's reach are skipped (they cannot be reached, only
passed); the grid's blocked cells repel only within `static_influence_cells` (the global path
already keeps away from them, so the local planner reacts mostly to the dynamic obstacles,
which repel within `influence_cells`); the map border does not repel but is never crossed.
A run that exhausts its budget L is `found=False`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planner.apf import BOXED_IN, ITERATIONS, REACHED, REASONS
from planner.grid import GridMap
from planner.obstacles import obstacle_array
from planner.result import PlanResult, path_length


@dataclass(frozen=True)
class ImprovedAPFParams:
    """Parameters of the improved APF (cell units, degrees where named).

    `k_att`, `k_rep`: gains; `influence_cells`: P0 of dynamic obstacles;
    `static_influence_cells`: P0 of the grid's blocked cells; `step_cells`: distance per
    iteration; `interval_cells`: R, spacing of interval points and radius of the range judgment;
    `iteration_k`: K of eq. 11 (iterations per cell of distance); `goal_tolerance_cells`: the
    goal counts as reached within this; `reach_tolerance_cells`: an interval point counts as
    reached within this; `robot_radius_cells`: distances are measured from the robot's edge;
    `safety_margin_cells`: the smallest edge-to-edge gap a step may leave;
    `inverted_repulsion_cap`: bound of one inverted repulsion (eq. 10);
    `escape_step_deg`: angular step of the contact guard; `swirl`: tangential share of each
    repulsion (0 = the paper's purely radial eq. 6); `global_algorithm`: the `plan`
    algorithm that gives `solve_improved_apf` its global path.
    """

    k_att: float = 1.0
    k_rep: float = 1.0
    influence_cells: float = 1.0
    static_influence_cells: float = 0.5
    step_cells: float = 0.2
    interval_cells: float = 2.0
    iteration_k: int = 10
    goal_tolerance_cells: float = 0.2
    reach_tolerance_cells: float = 0.5
    robot_radius_cells: float = 0.0
    safety_margin_cells: float = 0.02
    inverted_repulsion_cap: float = 1.0
    escape_step_deg: float = 15.0
    swirl: float = 1.0
    global_algorithm: str = "improved-astar"

    def __post_init__(self) -> None:
        for name in ("k_att", "k_rep", "influence_cells", "static_influence_cells",
                     "step_cells", "interval_cells", "goal_tolerance_cells",
                     "reach_tolerance_cells", "inverted_repulsion_cap", "escape_step_deg"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"ImprovedAPFParams.{name} must be a positive finite number, "
                                 f"got {v!r}")
        for name in ("robot_radius_cells", "safety_margin_cells", "swirl"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"ImprovedAPFParams.{name} must be >= 0, got {v!r}")
        if not (isinstance(self.iteration_k, int) and self.iteration_k > 0):
            raise ValueError(f"ImprovedAPFParams.iteration_k must be a positive integer, got "
                             f"{self.iteration_k!r}")
        if self.step_cells * self.iteration_k < 1.0:
            raise ValueError("step_cells * iteration_k must be >= 1 cell, or eq. 11's budget "
                             "cannot cover the distance")
        if self.escape_step_deg > 90:
            raise ValueError("escape_step_deg must be <= 90")


# --- path geometry ------------------------------------------------------------------------
def _dedup(path) -> np.ndarray:
    p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.hypot(*np.diff(p, axis=0).T) > 1e-9
    return p[keep]


def turning_points(path, tolerance: float = 1e-9) -> np.ndarray:
    """Indices of the turning points of a polyline by eq. 7 without division (see module doc),
    first and last point included. Consecutive duplicates must be removed first."""
    p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    n = len(p)
    if n <= 2:
        return np.arange(n)
    a = p[:-2] - p[1:-1]          # (X[n-1]-X[n], Y[n-1]-Y[n])
    b = p[1:-1] - p[2:]           # (X[n]-X[n+1], Y[n]-Y[n+1])
    cross = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
    dot = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]
    scale = np.hypot(a[:, 0], a[:, 1]) * np.hypot(b[:, 0], b[:, 1])
    turn = (np.abs(cross) > tolerance * np.maximum(scale, 1e-300)) | (dot < 0)
    return np.concatenate([[0], np.flatnonzero(turn) + 1, [n - 1]])


def interval_points(path, spacing_cells: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Interval points of a polyline (eq. 8, Fig. 6) at spacing R = `spacing_cells`.

    Returns (points (M, 2), is_turning (M,) bool): start first, goal last, every turning point
    included, and points every R along the runs between them.
    """
    if not (math.isfinite(spacing_cells) and spacing_cells > 0):
        raise ValueError(f"spacing_cells must be positive, got {spacing_cells}")
    p = _dedup(path)
    if len(p) == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=bool)
    if len(p) == 1:
        return p.copy(), np.ones(1, dtype=bool)
    tp = turning_points(p)
    pts = [p[0]]
    turning = [True]
    for a, b in zip(tp[:-1], tp[1:]):
        start, end = p[a], p[b]
        seg = end - start
        length = float(math.hypot(seg[0], seg[1]))
        k = 1
        while length - k * spacing_cells > spacing_cells * 1e-9 and \
                length - (k - 1) * spacing_cells > spacing_cells:
            pts.append(start + seg * (k * spacing_cells / length))
            turning.append(False)
            k += 1
        pts.append(end)
        turning.append(True)
    return np.array(pts), np.array(turning)


# --- the kernel ---------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _push(fx, fy, mag, vx, vy, dc, ax, ay, swirl):
    # repulsion `mag` along (vx, vy)/dc, plus `swirl` times it along the tangent on the side of
    # the attraction (ax, ay): the robot slides round an obstacle instead of stalling before it
    nx = vx / dc
    ny = vy / dc
    tx = -ny
    ty = nx
    if tx * ax + ty * ay < 0.0:
        tx = -tx
        ty = -ty
    return fx + mag * (nx + swirl * tx), fy + mag * (ny + swirl * ty)


@njit(cache=True)
def improved_forces(occ, obs, px, py, tx, ty, k_att, k_rep, p0, p0s, robot_r, swirl):
    """Attraction to (tx, ty) and repulsion (eq. 6) of cells within p0s and circles within p0,
    each with a tangential share `swirl`; returns (fax, fay, frx, fry)."""
    fax = k_att * (tx - px)
    fay = k_att * (ty - py)
    frx = 0.0
    fry = 0.0
    h, w = occ.shape
    reach = p0s + robot_r
    i0 = max(int(math.floor(px - reach + 0.5)), 0)
    i1 = min(int(math.floor(px + reach + 0.5)), w - 1)
    j0 = max(int(math.floor(py - reach + 0.5)), 0)
    j1 = min(int(math.floor(py + reach + 0.5)), h - 1)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            if not occ[j, i]:
                continue
            nx = min(max(px, i - 0.5), i + 0.5)
            ny = min(max(py, j - 0.5), j + 0.5)
            vx = px - nx
            vy = py - ny
            dc = math.sqrt(vx * vx + vy * vy)
            d = dc - robot_r
            if d <= p0s and d > 1e-9 and dc > 1e-12:
                mag = k_rep * (1.0 / d - 1.0 / p0s) / (d * d)
                frx, fry = _push(frx, fry, mag, vx, vy, dc, fax, fay, swirl)
    for m in range(obs.shape[0]):
        vx = px - obs[m, 0]
        vy = py - obs[m, 1]
        dc = math.sqrt(vx * vx + vy * vy)
        d = dc - obs[m, 2] - robot_r
        if d <= p0 and d > 1e-9 and dc > 1e-12:
            mag = k_rep * (1.0 / d - 1.0 / p0) / (d * d)
            frx, fry = _push(frx, fry, mag, vx, vy, dc, fax, fay, swirl)
    return fax, fay, frx, fry


@njit(cache=True)
def _dyn_dmin(obs, px, py, robot_r):
    best = 1e9
    for m in range(obs.shape[0]):
        d = math.sqrt((px - obs[m, 0]) ** 2 + (py - obs[m, 1]) ** 2) - obs[m, 2] - robot_r
        if d < best:
            best = d
    return best


@njit(cache=True)
def _contact(occ, obs, px, py, robot_r):
    """Smallest edge-to-edge distance from the robot at (px, py) to cells, border, circles."""
    h, w = occ.shape
    best = 1e9
    reach = robot_r + 1.0
    i0 = int(math.floor(px - reach + 0.5))
    i1 = int(math.floor(px + reach + 0.5))
    j0 = int(math.floor(py - reach + 0.5))
    j1 = int(math.floor(py + reach + 0.5))
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            if 0 <= i < w and 0 <= j < h and not occ[j, i]:
                continue
            dx = max(abs(px - i) - 0.5, 0.0)
            dy = max(abs(py - j) - 0.5, 0.0)
            d = math.sqrt(dx * dx + dy * dy) - robot_r
            if d < best:
                best = d
    d = _dyn_dmin(obs, px, py, robot_r)
    return min(best, d)


@njit(cache=True)
def _inverted(occ, obs, px, py, gx, gy, k_att, k_rep, p0, p0s, robot_r, cap):
    """Eq. 9-10: inverted attraction towards the goal and inverted, capped repulsions."""
    dg = math.hypot(gx - px, gy - py)
    ax = 0.0
    ay = 0.0
    if dg > 1e-12:
        mag = 1.0 / (0.5 * k_att * dg * dg)
        ax = mag * (gx - px) / dg
        ay = mag * (gy - py) / dg
    fx = 0.0
    fy = 0.0
    h, w = occ.shape
    reach = p0s + robot_r
    i0 = int(math.floor(px - reach + 0.5))
    i1 = int(math.floor(px + reach + 0.5))
    j0 = int(math.floor(py - reach + 0.5))
    j1 = int(math.floor(py + reach + 0.5))
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            if not (0 <= i < w and 0 <= j < h) or not occ[j, i]:
                continue
            nx = min(max(px, i - 0.5), i + 0.5)
            ny = min(max(py, j - 0.5), j + 0.5)
            vx = px - nx
            vy = py - ny
            dc = math.sqrt(vx * vx + vy * vy)
            d = dc - robot_r
            if d <= p0s and d > 1e-9 and dc > 1e-12:
                f = k_rep * (1.0 / d - 1.0 / p0s) / (d * d)
                inv = cap if f < 1.0 / cap else 1.0 / f
                fx += inv * vx / dc
                fy += inv * vy / dc
    for m in range(obs.shape[0]):
        vx = px - obs[m, 0]
        vy = py - obs[m, 1]
        dc = math.sqrt(vx * vx + vy * vy)
        d = dc - obs[m, 2] - robot_r
        if d <= p0 and d > 1e-9 and dc > 1e-12:
            f = k_rep * (1.0 / d - 1.0 / p0) / (d * d)
            inv = cap if f < 1.0 / cap else 1.0 / f
            fx += inv * vx / dc
            fy += inv * vy / dc
    # a wall is many cells: bound the total as well, so the attraction, which grows without
    # bound as the goal nears, always wins in the end
    total = math.hypot(fx, fy)
    if total > cap:
        fx *= cap / total
        fy *= cap / total
    return ax + fx, ay + fy


@njit(cache=True)
def improved_kernel(occ, obs, wp, sx, sy, end_is_goal, k_att, k_rep, p0, p0s, robot_r, step,
                    big_r, k_iter, goal_tol, reach_tol, margin, cap, escape_rad, swirl, max_points):
    """Follow the interval points `wp` from (sx, sy). Returns (points, labels, count, status,
    iterations, inverted_steps); labels[k] is the temporary start S when point k was made."""
    out = np.empty((max_points, 2))
    lab = np.empty(max_points, dtype=np.int64)
    m = wp.shape[0]
    px = sx
    py = sy
    out[0, 0] = px
    out[0, 1] = py
    lab[0] = 0
    n = 1
    s = 0
    gx = wp[m - 1, 0]
    gy = wp[m - 1, 1]
    total = 0
    inverted_steps = 0
    t = min(s + 2, m - 1)
    goal_contact = _contact(occ, obs, gx, gy, robot_r)
    budget = k_iter * int(math.ceil(math.hypot(wp[t, 0] - px, wp[t, 1] - py) - 1e-9))
    used = 0
    while True:
        # advance the temporary start while S+1 is reached or passed
        while s + 1 < m - 1:
            ax = wp[s + 1, 0]
            ay = wp[s + 1, 1]
            dx = px - ax
            dy = py - ay
            dist = math.hypot(dx, dy)
            ux = ax - wp[s, 0]
            uy = ay - wp[s, 1]
            vx = wp[s + 2, 0] - ax
            vy = wp[s + 2, 1] - ay
            # passed: beyond S+1 along S -> S+1, or already on the way from S+1 to S+2
            passed = dist <= 2.0 * big_r and (dx * ux + dy * uy >= 0.0 or dx * vx + dy * vy > 0.0)
            if dist <= reach_tol or passed:
                s += 1
                t = min(s + 2, m - 1)
                budget = k_iter * int(math.ceil(math.hypot(wp[t, 0] - px, wp[t, 1] - py)
                                                - 1e-9))
                used = 0
            else:
                break
        dg = math.hypot(gx - px, gy - py)
        tol = goal_tol if end_is_goal else reach_tol
        if dg <= tol:
            if n >= max_points:
                return out, lab, n, ITERATIONS, total, inverted_steps
            if _contact(occ, obs, gx, gy, robot_r) < min(margin, goal_contact):
                return out, lab, n, BOXED_IN, total, inverted_steps
            out[n, 0] = gx
            out[n, 1] = gy
            lab[n] = m - 2 if m >= 2 else 0
            return out, lab, n + 1, REACHED, total, inverted_steps
        if used >= max(budget, 1) or n >= max_points - 1:
            return out, lab, n, ITERATIONS, total, inverted_steps
        tx = wp[t, 0]
        ty = wp[t, 1]
        fax, fay, frx, fry = improved_forces(occ, obs, px, py, tx, ty, k_att, k_rep, p0, p0s,
                                             robot_r, swirl)
        fx = fax + frx
        fy = fay + fry
        if dg <= big_r and math.hypot(frx, fry) > math.hypot(fax, fay):
            fx, fy = _inverted(occ, obs, px, py, gx, gy, k_att, k_rep, p0, p0s, robot_r, cap)
            inverted_steps += 1
        f = math.hypot(fx, fy)
        if f < 1e-12:
            fx = tx - px
            fy = ty - py
            f = math.hypot(fx, fy)
            if f < 1e-12:
                fx = gx - px
                fy = gy - py
                f = max(math.hypot(fx, fy), 1e-12)
        base = math.atan2(fy, fx)
        stepped = False
        # already in contact (a mover came too close): any step that gains clearance will do
        need = min(margin, _contact(occ, obs, px, py, robot_r) + 1e-6)
        if dg <= big_r:
            # a goal closer to an obstacle than the margin may still be approached
            need = min(need, goal_contact - 1e-6)
        k = 0
        while k * escape_rad <= math.pi + 1e-9:
            for sign in (1.0, -1.0):
                if k == 0 and sign < 0:
                    continue
                ang = base + sign * k * escape_rad
                nx = px + step * math.cos(ang)
                ny = py + step * math.sin(ang)
                mx = 0.5 * (px + nx)
                my = 0.5 * (py + ny)
                if _contact(occ, obs, nx, ny, robot_r) >= need and \
                        _contact(occ, obs, mx, my, robot_r) >= need:
                    px = nx
                    py = ny
                    stepped = True
                    break
            if stepped:
                break
            k += 1
        if not stepped:
            return out, lab, n, BOXED_IN, total, inverted_steps
        out[n, 0] = px
        out[n, 1] = py
        lab[n] = s
        n += 1
        used += 1
        total += 1


@dataclass(frozen=True)
class FollowResult:
    """Outcome of `improved_apf_follow`: `points` (N, 2) cell coordinates (start first, last
    interval point last when `found`), `labels` (N,) the temporary start S of each point,
    `waypoints` the interval points followed, `turning` which of them are turning points,
    `iterations` steps taken, `inverted_steps` steps under the range judgment (eq. 9-10),
    `reason` ("reached", "iteration-cap", "boxed-in")."""

    found: bool
    points: np.ndarray
    labels: np.ndarray
    waypoints: np.ndarray
    turning: np.ndarray
    iterations: int
    inverted_steps: int
    reason: str


def improved_apf_follow(grid: GridMap, global_path, obstacles=(),
                        params: ImprovedAPFParams | None = None, *, start=None,
                        end_is_goal: bool = True, waypoints=None, turning=None) -> FollowResult:
    """Run the improved APF along any polyline `global_path` (cell coordinates) against the
    grid's blocked cells and the dynamic `obstacles` (circles in cells).

    `start` (default: the path's first point) is where the robot is; `end_is_goal` says the
    last point is the goal, reached within `goal_tolerance_cells` (otherwise, a window that
    ends mid-route, within `reach_tolerance_cells`). The range judgment applies at the last
    point either way: a window's end beside a wall is as unreachable as a goal beside one.
    `waypoints` and `turning` may pass precomputed interval points (then `global_path` is
    ignored).
    """
    p = params or ImprovedAPFParams()
    if waypoints is None:
        wp, turn = interval_points(global_path, p.interval_cells)
    else:
        wp = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
        turn = (np.asarray(turning, dtype=bool) if turning is not None
                else np.ones(len(wp), dtype=bool))
    if len(wp) == 0:
        raise ValueError("the global path is empty")
    sx, sy = (float(v) for v in (wp[0] if start is None else start))
    obs = obstacle_array(obstacles)
    if len(obs) and len(wp) > 2:
        # an interval point inside a dynamic obstacle's reach can never be reached: drop it
        # (not the first or the last), so the robot is attracted past it, not into it
        d = np.hypot(wp[1:-1, None, 0] - obs[None, :, 0], wp[1:-1, None, 1] - obs[None, :, 1])
        blocked = (d - obs[None, :, 2] - p.robot_radius_cells
                   < p.safety_margin_cells + p.step_cells).any(axis=1)
        if blocked.any():
            keep = np.concatenate([[True], ~blocked, [True]])
            wp, turn = wp[keep], turn[keep]
    span = float(np.hypot(*np.diff(np.vstack([[sx, sy], wp]), axis=0).T).sum())
    max_points = int(p.iteration_k * (math.ceil(span) + 2 * len(wp) + 4)) + 4
    pts, lab, n, status, iters, inv = improved_kernel(
        np.ascontiguousarray(grid.occupied), obs, np.ascontiguousarray(wp), sx, sy,
        bool(end_is_goal), p.k_att, p.k_rep, p.influence_cells, p.static_influence_cells,
        p.robot_radius_cells, p.step_cells, p.interval_cells, p.iteration_k,
        p.goal_tolerance_cells, p.reach_tolerance_cells, p.safety_margin_cells,
        p.inverted_repulsion_cap, math.radians(p.escape_step_deg), p.swirl, max_points)
    return FollowResult(status == REACHED, pts[:n].copy(), lab[:n].copy(), wp, turn,
                        int(iters), int(inv), REASONS[int(status)])


def solve_improved_apf(grid: GridMap, start, goal, *, obstacles=(), seed=None,
                       should_stop=None, max_expansions=None,
                       params: ImprovedAPFParams | None = None) -> PlanResult:
    """Improved APF for `plan(..., "improved-apf")`: the global path of
    `params.global_algorithm` on the grid, then `improved_apf_follow` against the dynamic
    `obstacles`; no fitting and no fallback, so `found=False` when the APF does not reach."""
    from planner.api import plan

    p = params or ImprovedAPFParams()
    if not isinstance(p, ImprovedAPFParams):
        raise TypeError(f"improved-apf takes ImprovedAPFParams, got {type(p).__name__}")
    if tuple(start) == tuple(goal):
        return PlanResult(True, np.array([start], dtype=float), 0.0, 0, 0, 0.0,
                          "improved-apf", {"reason": "start-is-goal"})
    glob = plan(grid, start, goal, p.global_algorithm, should_stop=should_stop,
                max_expansions=max_expansions)
    if not glob.found:
        return PlanResult.not_found("improved-apf", glob.expanded, glob.computed,
                                    reason="no-global-path")
    res = improved_apf_follow(grid, glob.path, obstacles, p)
    if not res.found:
        return PlanResult.not_found("improved-apf", glob.expanded + res.iterations,
                                    glob.computed, reason=res.reason)
    return PlanResult(True, res.points, path_length(res.points), glob.expanded + res.iterations,
                      glob.computed, 0.0, "improved-apf",
                      {"reason": "reached", "global_length": glob.length,
                       "inverted_steps": res.inverted_steps})


__all__ = ["ImprovedAPFParams", "FollowResult", "turning_points", "interval_points",
           "improved_apf_follow", "solve_improved_apf"]

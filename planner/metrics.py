"""Path metrics: length, turning, curvature and clearance (all in cell units or radians).

A path is an (N, 2) array of (x, y) cell coordinates. Cell (i, j) covers
[i - 0.5, i + 0.5] x [j - 0.5, j + 0.5]; the area outside the map counts as blocked, so a
path along the border has the same clearance as one along a wall. Repeated points
(zero-length segments) are ignored by the angle and curvature measures.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.grid import GridMap
from planner.obstacles import obstacle_array

#: clearance is searched up to this many cells; farther obstacles report this value.
CLEARANCE_SEARCH_CELLS = 8.0


def _as_path(path) -> np.ndarray:
    arr = np.asarray(path, dtype=np.float64)
    return arr.reshape(-1, 2) if arr.size else np.zeros((0, 2))


def _dedup(p: np.ndarray) -> np.ndarray:
    if len(p) < 2:
        return p
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.hypot(*np.diff(p, axis=0).T) > 1e-12
    return p[keep]


def path_length(path) -> float:
    """Sum of the segment lengths, in cells."""
    p = _as_path(path)
    if len(p) < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def turning_angles(path) -> np.ndarray:
    """Absolute heading change at each interior vertex, in radians in [0, pi]."""
    p = _dedup(_as_path(path))
    if len(p) < 3:
        return np.zeros(0)
    d = np.diff(p, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.diff(heading)
    return np.abs((turn + math.pi) % (2.0 * math.pi) - math.pi)


def total_turning_angle(path) -> float:
    """Sum of the absolute heading changes along the path, in radians."""
    return float(turning_angles(path).sum())


def max_turning_angle(path) -> float:
    """Largest absolute heading change at one vertex, in radians (0 for a straight path)."""
    t = turning_angles(path)
    return float(t.max()) if len(t) else 0.0


def curvatures(path) -> np.ndarray:
    """Menger curvature 4*area/(a*b*c) of each vertex with its neighbours, in 1/cells."""
    p = _dedup(_as_path(path))
    if len(p) < 3:
        return np.zeros(0)
    a = p[1:-1] - p[:-2]
    b = p[2:] - p[1:-1]
    c = p[2:] - p[:-2]
    cross = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])  # = 2 * triangle area
    la, lb, lc = (np.hypot(v[:, 0], v[:, 1]) for v in (a, b, c))
    denom = la * lb * lc
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(denom > 0, 2.0 * cross / denom, np.where(lc > 0, 0.0, np.inf))
    return k


def max_curvature(path) -> float:
    """Largest Menger curvature along the path, in 1/cells (a reversal is inf)."""
    k = curvatures(path)
    return float(k.max()) if len(k) else 0.0


@njit(cache=True)
def static_clearance_at(occ, px, py, rmax):
    """Distance in cells from (px, py) to the nearest blocked or off-map cell, capped at rmax."""
    h, w = occ.shape
    best = rmax
    i0 = int(math.floor(px - rmax + 0.5))
    i1 = int(math.floor(px + rmax + 0.5))
    j0 = int(math.floor(py - rmax + 0.5))
    j1 = int(math.floor(py + rmax + 0.5))
    for j in range(j0, j1 + 1):
        dy = abs(py - j) - 0.5
        if dy < 0.0:
            dy = 0.0
        if dy >= best:
            continue
        for i in range(i0, i1 + 1):
            if 0 <= i < w and 0 <= j < h and not occ[j, i]:
                continue
            dx = abs(px - i) - 0.5
            if dx < 0.0:
                dx = 0.0
            d = math.sqrt(dx * dx + dy * dy)
            if d < best:
                best = d
    return best


@njit(cache=True)
def points_clearance(occ, pts, obs, rmax):
    """Per point: min of static clearance (capped at rmax) and distance to circle edges."""
    n = pts.shape[0]
    out = np.empty(n)
    for k in range(n):
        px = pts[k, 0]
        py = pts[k, 1]
        best = static_clearance_at(occ, px, py, rmax)
        for m in range(obs.shape[0]):
            d = math.sqrt((px - obs[m, 0]) ** 2 + (py - obs[m, 1]) ** 2) - obs[m, 2]
            if d < best:
                best = d
        out[k] = best
    return out


@njit(cache=True)
def polyline_min_clearance(occ, use_grid, pts, obs, spacing, rmax):
    """Smallest clearance (cells) at points every <= `spacing` along the polyline `pts`:
    to blocked/off-map cells of `occ` when `use_grid` (capped at rmax), and circle edges."""
    best = np.inf
    n = pts.shape[0]
    for k in range(n):
        if k == 0:
            steps = 1
            ax, ay, dx, dy = pts[0, 0], pts[0, 1], 0.0, 0.0
        else:
            ax, ay = pts[k - 1, 0], pts[k - 1, 1]
            dx, dy = pts[k, 0] - ax, pts[k, 1] - ay
            steps = max(1, int(math.ceil(math.sqrt(dx * dx + dy * dy) / spacing)))
        for q in range(1 if k > 0 else 0, steps + 1 if k > 0 else 1):
            t = q / steps
            px = ax + dx * t
            py = ay + dy * t
            c = static_clearance_at(occ, px, py, rmax) if use_grid else np.inf
            for m in range(obs.shape[0]):
                d = math.sqrt((px - obs[m, 0]) ** 2 + (py - obs[m, 1]) ** 2) - obs[m, 2]
                if d < c:
                    c = d
            if c < best:
                best = c
    return best


@njit(cache=True)
def segment_clearances(occ, use_grid, pts, obs, spacing, rmax):
    """Per segment of the polyline `pts` ((n, 2) -> (max(n - 1, 1), 2)): the smallest
    clearance (cells) to blocked/off-map cells of `occ` (column 0, inf without `use_grid`,
    capped at rmax) and to circle edges (column 1, inf without circles), sampled every
    <= `spacing` cells, both ends included. A single point gives one row."""
    n = pts.shape[0]
    rows = max(n - 1, 1)
    out = np.full((rows, 2), np.inf)
    for k in range(rows):
        ax, ay = pts[k, 0], pts[k, 1]
        bx, by = pts[min(k + 1, n - 1), 0], pts[min(k + 1, n - 1), 1]
        dx = bx - ax
        dy = by - ay
        steps = max(1, int(math.ceil(math.sqrt(dx * dx + dy * dy) / spacing)))
        for q in range(steps + 1):
            t = q / steps
            px = ax + dx * t
            py = ay + dy * t
            if use_grid:
                c = static_clearance_at(occ, px, py, rmax)
                if c < out[k, 0]:
                    out[k, 0] = c
            for m in range(obs.shape[0]):
                d = math.sqrt((px - obs[m, 0]) ** 2 + (py - obs[m, 1]) ** 2) - obs[m, 2]
                if d < out[k, 1]:
                    out[k, 1] = d
    return out


def densify(path, spacing: float = 0.1) -> np.ndarray:
    """The polyline resampled so that no two consecutive points are more than `spacing` cells
    apart (the original vertices are kept)."""
    p = _as_path(path)
    if len(p) < 2:
        return p.copy()
    seg = np.diff(p, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / spacing).astype(np.int64))
    base = np.repeat(np.arange(len(seg)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    t = (np.arange(int(n.sum())) - first[base]) / n[base]
    out = p[base] + seg[base] * t[:, None]
    return np.vstack([out, p[-1:]])


def clearance_profile(path, grid: GridMap | None = None, obstacles=None,
                      spacing: float = 0.1) -> np.ndarray:
    """Clearance in cells at points every <= `spacing` cells along the path: distance to the
    nearest blocked or off-map cell of `grid` (capped at CLEARANCE_SEARCH_CELLS) or to the edge
    of an obstacle circle (negative inside one). 0 inside a blocked cell."""
    pts = densify(path, spacing)
    obs = obstacle_array(obstacles)
    if grid is None:
        out = np.full(len(pts), math.inf)
        for o in obs:
            out = np.minimum(out, np.hypot(pts[:, 0] - o[0], pts[:, 1] - o[1]) - o[2])
        return out
    return points_clearance(grid.occupied, pts, obs, CLEARANCE_SEARCH_CELLS)


def min_clearance(path, grid: GridMap | None = None, obstacles=None,
                  spacing: float = 0.1) -> float:
    """Smallest clearance along the path in cells (see `clearance_profile`); inf if empty."""
    c = clearance_profile(path, grid, obstacles, spacing)
    return float(c.min()) if len(c) else math.inf


def path_metrics(path, grid: GridMap | None = None, obstacles=None) -> dict:
    """All metrics at once: length_cells, total_turning_rad, max_turning_rad,
    max_curvature_per_cell, min_clearance_cells."""
    return {
        "length_cells": path_length(path),
        "total_turning_rad": total_turning_angle(path),
        "max_turning_rad": max_turning_angle(path),
        "max_curvature_per_cell": max_curvature(path),
        "min_clearance_cells": min_clearance(path, grid, obstacles),
    }

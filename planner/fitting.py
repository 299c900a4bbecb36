"""Least-squares smoothing of a path, segment by segment (paper eq. 12-15).

The paper fits y = a0 + a1 x + ... + ak x^k (eq. 12) by least squares (eq. 13-14) and solves
with A = (X^T X)^-1 X^T Y (eq. 15). Two gaps are closed here:

* y = f(x) cannot represent a vertical run, so each segment is fitted parametrically: x(u)
  and y(u) over its normalised arc length u in [0, 1].
* separate fits would not meet at the segment ends (the discontinuity the paper fits to cure),
  so the ends are pinned: x(u) = x0 + (x1 - x0) u + u (1 - u) (c0 + c1 u + ...), and only the
  c's are fitted (degree k overall, k - 1 free coefficients per coordinate).

The normal equations are never formed: the coefficients come from `numpy.linalg.lstsq`
(an SVD-based solver), which stays accurate where X^T X is ill-conditioned.

A fitted segment must not come closer to any obstacle than the unfitted path did anywhere
(its minimum clearance, `planner.metrics`); a segment that would is kept as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planner.grid import GridMap
from planner.metrics import CLEARANCE_SEARCH_CELLS, polyline_min_clearance, segment_clearances
from planner.obstacles import obstacle_array


@dataclass(frozen=True)
class FitResult:
    """`points` (N, 2) the fitted path (the input's points in order, fewer only when kinks were
    pruned); `fitted` and
    `kept` count the segments that were smoothed and those kept because the fit would have
    lost clearance (segments too short to fit count in neither); `min_clearance_cells` is the
    unfitted path's clearance the fit had to keep (inf without a grid or obstacles)."""

    points: np.ndarray
    fitted: int
    kept: int
    min_clearance_cells: float


def fit_segment(points, degree: int = 3) -> np.ndarray:
    """Least-squares parametric fit of one segment with its end points pinned.

    `points` (n, 2) in order; returns (n, 2): the fitted curve evaluated at each input point's
    normalised arc length. `degree` >= 1 (1 = the chord). Fewer than degree + 1 points, or a
    segment of zero length, come back unchanged.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if degree < 1:
        raise ValueError(f"degree must be >= 1, got {degree}")
    n = len(p)
    if n < 3:
        return p.copy()
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    if s[-1] <= 1e-12:
        return p.copy()
    u = s / s[-1]
    chord = p[0] + np.outer(u, p[-1] - p[0])
    if degree == 1:
        return chord
    free = degree - 1
    if n - 2 < free:
        return p.copy()
    bump = (u * (1.0 - u))[:, None] * u[:, None] ** np.arange(free)[None, :]
    # interior points only: the ends are pinned exactly
    coef, *_ = np.linalg.lstsq(bump[1:-1], (p - chord)[1:-1], rcond=None)
    out = chord + bump @ coef
    out[0], out[-1] = p[0], p[-1]
    return out


@njit(cache=True)
def _fit_pinned(p, degree):
    """fit_segment's arithmetic for the hot loop (n >= 3, degree >= 2, n - 2 >= degree - 1)."""
    n = p.shape[0]
    s = np.zeros(n)
    for k in range(1, n):
        s[k] = s[k - 1] + math.sqrt((p[k, 0] - p[k - 1, 0]) ** 2 + (p[k, 1] - p[k - 1, 1]) ** 2)
    out = p.copy()
    if s[-1] <= 1e-12:
        return out
    free = degree - 1
    a = np.empty((n - 2, free))
    r = np.empty((n - 2, 2))
    for k in range(1, n - 1):
        u = s[k] / s[-1]
        b = u * (1.0 - u)
        for c in range(free):
            a[k - 1, c] = b
            b *= u
        r[k - 1, 0] = p[k, 0] - (p[0, 0] + u * (p[-1, 0] - p[0, 0]))
        r[k - 1, 1] = p[k, 1] - (p[0, 1] + u * (p[-1, 1] - p[0, 1]))
    coef = np.linalg.lstsq(a, r)[0]
    fit = a @ coef
    for k in range(1, n - 1):
        u = s[k] / s[-1]
        out[k, 0] = p[0, 0] + u * (p[-1, 0] - p[0, 0]) + fit[k - 1, 0]
        out[k, 1] = p[0, 1] + u * (p[-1, 1] - p[0, 1]) + fit[k - 1, 1]
    return out


def fit_path(points, breaks=None, *, degree: int = 3, grid: GridMap | None = None,
             obstacles=None, spacing: float = 0.1, merge_cells: float = 0.0,
             max_deviation_cells: float = math.inf, min_points: int = 4,
             prune_turn_rad: float | None = None,
             required_clearance: float | None = None) -> FitResult:
    """Fit each segment of `points` between consecutive `breaks` (sorted point indices; the
    first and last point are always breaks; default: none in between).

    `merge_cells` drops a break closer than that (along the path) to the previous one, so a
    staircase of turning points is fitted as one segment. A fitted segment is accepted when it
    deviates at most `max_deviation_cells` from its points and, with `grid` and/or `obstacles`
    (circles in cells), keeps the unfitted path's minimum clearance (sampled every `spacing`
    cells); otherwise it is split at its middle point and the halves are tried, down to
    `min_points` points, below which a segment is kept as it was. With `prune_turn_rad`, kinks
    sharper than that are then removed where the chord keeps the clearance (`prune_kinks`), so
    the result may have fewer points than the input.

    With `required_clearance` (e.g. the robot radius), a segment may also not come closer than
    the smaller of that and its own unfitted clearance: where the unfitted path starts in
    contact (a mover touching the robot), the rest of it still keeps the required clearance.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = len(p)
    if n < 3:
        return FitResult(p.copy(), 0, 0, math.inf)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    cuts = [0]
    for i in sorted({int(i) for i in (breaks if breaks is not None else ()) if 0 < int(i) < n - 1}):
        if s[i] - s[cuts[-1]] >= merge_cells:
            cuts.append(i)
    if s[-1] - s[cuts[-1]] < merge_cells and len(cuts) > 1:
        cuts.pop()
    cuts.append(n - 1)
    obstacles = obstacle_array(obstacles)
    check = grid is not None or len(obstacles) > 0
    occ = grid.occupied if grid is not None else np.zeros((1, 1), dtype=bool)

    use_grid = grid is not None

    per_seg = (segment_clearances(occ, use_grid, p, obstacles, spacing, CLEARANCE_SEARCH_CELLS)
               if check else None)
    # the unfitted path's clearance (one number); each component of a fitted segment keeps it,
    # and, with `required_clearance`, min(required, the segment's own unfitted component)
    floor = float(per_seg.min()) if check else math.inf
    need = -math.inf if required_clearance is None else float(required_clearance)
    # no test below compares clearances above max(floor, need): search the grid no farther
    reach = min(CLEARANCE_SEARCH_CELLS, max(floor, need) + 0.5) if check else 0.0

    def clearance(q) -> np.ndarray:
        # to the grid and to the circles apart: a path near a wall may not trade the wall's
        # slack for a mover's
        return segment_clearances(occ, use_grid, q, obstacles, spacing, reach).min(axis=0)
    out = p.copy()
    counts = [0, 0]

    def attempt(a: int, z: int) -> None:
        if z - a + 1 < max(min_points, 3):
            if z - a + 1 >= 3:
                counts[1] += 1
            return
        piece = p[a:z + 1]
        seg = (_fit_pinned(piece, degree) if degree >= 2 and len(piece) - 2 >= degree - 1
               else fit_segment(piece, degree))
        ok = float(np.hypot(*(seg - piece).T).max()) <= max_deviation_cells
        if ok and check:
            own = floor if need == -math.inf else np.maximum(
                floor, np.minimum(need, per_seg[a:z].min(axis=0)))
            ok = bool((clearance(seg) >= own - 1e-9).all())
        if ok:
            out[a:z + 1] = seg
            counts[0] += 1
            return
        mid = (a + z) // 2
        if mid - a + 1 < max(min_points, 3) and z - mid + 1 < max(min_points, 3):
            counts[1] += 1
            return
        attempt(a, mid)
        attempt(mid, z)

    for a, z in zip(cuts[:-1], cuts[1:]):
        attempt(a, z)
    if prune_turn_rad is not None:
        out = prune_kinks(out, prune_turn_rad, grid, obstacles,
                          floor if check else -math.inf, spacing,
                          need if check else -math.inf, reach if check else 0.0)
    return FitResult(out, counts[0], counts[1], floor)


@njit(cache=True)
def _prune_kernel(p, min_turn, occ, use_grid, obs, spacing, rmax, floor_s, floor_d, need):
    n = p.shape[0]
    keep = np.ones(n, dtype=np.bool_)
    nxt = np.arange(1, n + 1)
    prv = np.arange(-1, n - 1)
    chord = np.empty((2, 2))
    none = np.zeros((0, 5))
    # clearance of the link from each kept point to the next, to the grid and to the circles
    link = np.full((n, 2), np.inf)
    for k in range(n - 1):
        chord[0] = p[k]
        chord[1] = p[k + 1]
        if use_grid:
            link[k, 0] = polyline_min_clearance(occ, True, chord, none, spacing, rmax)
        if obs.shape[0] > 0:
            link[k, 1] = polyline_min_clearance(occ, False, chord, obs, spacing, rmax)
    changed = True
    while changed:
        changed = False
        k = nxt[0]
        while k < n - 1:
            a = prv[k]
            c = nxt[k]
            ux = p[k, 0] - p[a, 0]
            uy = p[k, 1] - p[a, 1]
            vx = p[c, 0] - p[k, 0]
            vy = p[c, 1] - p[k, 1]
            nu = math.sqrt(ux * ux + uy * uy)
            nv = math.sqrt(vx * vx + vy * vy)
            sharp = True
            if nu > 1e-12 and nv > 1e-12:
                cosang = (ux * vx + uy * vy) / (nu * nv)
                sharp = math.acos(max(-1.0, min(1.0, cosang))) > min_turn
            drop = False
            cs = np.inf
            cd = np.inf
            if sharp:
                chord[0] = p[a]
                chord[1] = p[c]
                own_s = floor_s
                own_d = floor_d
                if need > -np.inf:
                    # the bend a -> k -> c is the two links it replaces
                    own_s = max(floor_s, min(need, min(link[a, 0], link[k, 0])))
                    own_d = max(floor_d, min(need, min(link[a, 1], link[k, 1])))
                drop = True
                if use_grid:
                    cs = polyline_min_clearance(occ, True, chord, none, spacing, rmax)
                    drop = cs >= own_s - 1e-9
                if drop and obs.shape[0] > 0:
                    cd = polyline_min_clearance(occ, False, chord, obs, spacing, rmax)
                    drop = cd >= own_d - 1e-9
            if drop:
                keep[k] = False
                nxt[a] = c
                prv[c] = a
                link[a, 0] = cs
                link[a, 1] = cd
                changed = True
            k = c
    return keep


def prune_kinks(points, min_turn_rad: float, grid: GridMap | None = None, obstacles=None,
                floor=-math.inf, spacing: float = 0.1,
                required_clearance: float = -math.inf,
                search_cells: float = CLEARANCE_SEARCH_CELLS) -> np.ndarray:
    """Drop interior points where the heading turns by more than `min_turn_rad`, when the
    chord between their neighbours keeps a clearance >= `floor` (one number, or a pair: to the
    grid, to the obstacles) to `grid` and to `obstacles`, each, and >= min(`required_clearance`,
    the clearance of the two segments it replaces) (a zigzag
    left by a segment that could not be fitted). Repeats until nothing changes; the ends are
    kept. Clearances are searched up to `search_cells` (larger ones compare as equal)."""
    p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    if len(p) < 3:
        return p.copy()
    occ = grid.occupied if grid is not None else np.zeros((1, 1), dtype=bool)
    fs, fd = (floor, floor) if np.isscalar(floor) else floor
    keep = _prune_kernel(p, float(min_turn_rad), occ, grid is not None,
                         obstacle_array(obstacles), spacing, float(search_cells),
                         float(fs), float(fd), float(required_clearance))
    return p[keep]

"""Traditional A* (paper sec. 3.1) on the 8-connected grid, compiled with numba.

Moves: 8 neighbours, cost 1 orthogonal and sqrt(2) diagonal; a diagonal move needs both
orthogonally adjacent cells free (no corner cutting: the MovingAI convention, so lengths are
checkable against the published optimal lengths). Heuristic: octile distance by default (the
exact cost on an empty 8-connected grid; admissible and consistent, so lengths stay optimal);
"euclidean" (the paper's eq. 2) is kept as a parameter, and the paper's comparisons
(`bench paper`, the figures) use it.

Speed (measured on the MovingAI maps, `rover-planner bench movingai`):

* Integer costs. g, h and f are int64 in units of 2^-32 cell (diagonal = ceil(sqrt 2 * 2^32)),
  exact to far below the gap between two different path lengths (see `cost_units`). With
  float sums of 1 and sqrt 2, f values that are equal in exact arithmetic differ in their last
  bits, and the tie-break below almost never fires; with integers it fires on every plateau.
* Ties on f go to the larger g (the node deeper along its path), so on an open map the search
  walks straight to the goal instead of widening a plateau of equal f.
* The open list is bucketed by f (ring of 1/64-cell buckets, O(1) push) with a small sorted
  array for the current bucket only, which keeps the exact (f, g) order: A* with a consistent
  heuristic pops f in non-decreasing order, so pushes land in the current or a later bucket,
  and under octile costs a push into the current bucket always goes on top (see
  `search_kernel`). Lazy deletion: an entry whose cell improved after its push is dropped
  when its bucket is gathered, before the sort (on random512 half the gathered entries are
  such). Each entry is one contiguous int64 record, not a slot in four parallel arrays.
* One array per cell, g itself (negative = blocked; no closed set: with a consistent heuristic
  an expanded cell's g is final, so no move relaxes it), with a blocked border, so the inner
  loop has no bounds checks; a diagonal that would cut a corner is made to look blocked (the
  four orthogonal neighbours' g decide), so each move costs one branch.
* Compiled-code details that measured: array indices passed unsigned (`uidx`: numba then
  emits no negative-index wraparound, 20 % of the time per query), the expanded cell's row by
  a float reciprocal (`row_of`, no integer division), and plain A* passing height=None so
  numba compiles the kernel without the contour cost.
* The kernel is resumable: it runs a bounded number of expansions and returns, so
  `should_stop` is polled between chunks without calling Python from compiled code.

The heap, tables and float heuristics here are shared by the kernels of `bidirectional`,
`jps` and `improved_astar`. numba's on-disk cache (`cache=True`) keys each kernel on its own
module's source only, so after editing this file delete those modules'
`__pycache__/*.nbi/*.nbc` (an installed release is safe: every file is new there).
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

    `heuristic`: "octile" (default: the exact distance on an empty 8-connected grid, so the
    tightest consistent one) or "euclidean" (the paper's eq. 2: same optimal length, more
    nodes expanded; `PAPER_PARAMS`).
    """

    heuristic: str = "octile"

    def __post_init__(self) -> None:
        if self.heuristic not in HEURISTICS:
            raise ValueError(f"heuristic must be one of {HEURISTICS}, got {self.heuristic!r}")


#: the paper's traditional A* (sec. 3.1, Euclidean heuristic): the baseline of its comparisons
PAPER_PARAMS = AStarParams(heuristic="euclidean")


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


@njit(cache=True, inline="always")
def heuristic_units(dx, dy, octile, unit, diag):
    """Integer heuristic of a cell offset (dx, dy) in cost units (one cell = `unit`).

    Octile: max * unit + min * (diag - unit), the exact cost on an empty grid with the integer
    move costs `unit` and `diag`. Euclidean: floor(unit * sqrt(dx^2 + dy^2)).
    """
    dx = abs(dx)
    dy = abs(dy)
    if octile:
        if dx > dy:
            return dx * unit + dy * (diag - unit)
        return dy * unit + dx * (diag - unit)
    return np.int64(math.floor(unit * math.sqrt(dx * dx + dy * dy)))


@njit(cache=True, inline="always")
def row_of(v, inv_w):
    """v // w for a flat index 0 <= v < 2^51 of a grid of width w, given inv_w = 1.0 / w.

    No integer division (tens of cycles in the search's inner loop): (v + 0.5) / w lies at
    least 0.5 / w from an integer, and the float product errs by under (v + 0.5) * 2^-52 / w,
    less than that distance, so truncating it gives the exact quotient.
    """
    return np.int64((v + 0.5) * inv_w)


#: g of a blocked cell in `search_kernel` (any negative value: free cells have g >= 0)
BLOCKED = -1

#: legal-move masks: bit 0..3 = the +x, -x, +y, -y neighbour is free; move k needs these bits
#: (a diagonal needs both orthogonal neighbours: no corner cutting)
_MOVE_NEEDS = (1, 2, 4, 8, 5, 9, 6, 10)


#: words per entry of the current bucket's array (f, g, cell) and of the pool (f, g, cell, next)
CUR_WORDS = 3
POOL_WORDS = 4


@njit(cache=True, inline="always")
def uidx(i):
    """A non-negative array index as uint64: numba compiles no negative-index wraparound for
    an unsigned index (an add and a select on every access otherwise, with the array's length
    kept live). Every index in the kernel below is >= 0 by construction (a padded grid)."""
    return np.uint64(i)


@njit(cache=True)
def shell_sort(cb, n):
    """Sort the first n (f, g, cell) records of `cb` best-last (smallest f, then larger g, at
    record n - 1); Shell sort with Ciura's gaps: in place, no allocation, fast on the few
    dozen entries of a bucket."""
    for gap in (701, 301, 132, 57, 23, 10, 4, 1):
        for i in range(gap, n):
            q = 3 * i
            f = cb[uidx(q)]
            gval = cb[uidx(q + 1)]
            v = cb[uidx(q + 2)]
            j = i
            while j >= gap:
                p = 3 * (j - gap)
                if not _before(cb[uidx(p)], cb[uidx(p + 1)], f, gval):
                    break
                q = 3 * j
                cb[uidx(q)] = cb[uidx(p)]
                cb[uidx(q + 1)] = cb[uidx(p + 1)]
                cb[uidx(q + 2)] = cb[uidx(p + 2)]
                j -= gap
            q = 3 * j
            cb[uidx(q)] = f
            cb[uidx(q + 1)] = gval
            cb[uidx(q + 2)] = v


@njit(cache=True, inline="always")
def stack_insert(cb, n, f, gval, v):
    """Insert (f, g, v) into the first n records of `cb`, kept sorted best-last (smallest f,
    then larger g, at record n - 1); walks down from the top, so an entry at least as good as
    the top costs O(1). The caller grows the array."""
    j = n
    while j > 0 and _before(cb[uidx(3 * j - 3)], cb[uidx(3 * j - 2)], f, gval):
        q = 3 * j
        cb[uidx(q)] = cb[uidx(q - 3)]
        cb[uidx(q + 1)] = cb[uidx(q - 2)]
        cb[uidx(q + 2)] = cb[uidx(q - 1)]
        j -= 1
    q = 3 * j
    cb[uidx(q)] = f
    cb[uidx(q + 1)] = gval
    cb[uidx(q + 2)] = v


@njit(cache=True)
def search_kernel(wp, goal, octile, height, weight, unit, diag, shift, f_base,
                  g, parent, cb, pool, head, state, budget):
    """Run up to `budget` A* expansions on integer costs (int64, one cell = `unit` units).

    `g` (padded, flat) is the one array per cell: `BLOCKED` (< 0) for an obstacle or the
    border, the int64 maximum for a free cell not reached yet, else the best cost so far.
    No closed set: the heuristic is consistent, so an expanded cell's g is final and no later
    move improves it (the relaxation test `ng < g[v]` skips it, and skips blocked cells), and
    each cell is expanded once (only its entry with the final g is not stale). Moves cost
    `unit` (orthogonal) and `diag` (= ceil(sqrt 2 * unit));
    when `height` is not None (the padded contour heights), a move u->v costs
    round(step * (1 + weight * (height[u] + height[v]) / 20)), never less than step, so the
    heuristic stays consistent; plain A* passes None, and numba compiles that specialisation
    without the contour code (measured 6 % faster than a flag tested per move).

    Open list, exact order (f, then the larger g): f is non-decreasing over the pops (the
    heuristic is consistent), so entries are bucketed by (f - f_base) >> shift in a ring
    `head` of linked lists (the pool: `POOL_WORDS` int64 per entry, (f, g, cell, next), one
    contiguous record per entry, not four parallel arrays; freed slots reused), O(1)
    per push; only the current bucket lives in `cb` (`CUR_WORDS` per entry, (f, g, cell)),
    sorted best-last (`shell_sort` when the bucket becomes current, then `stack_insert`),
    popped from its end. With the octile heuristic and unit costs a move raises f by 0 or by
    at least 2 - sqrt 2 cells (> a bucket), so every push into the current bucket has the
    popped f and lands on top at once (measured: no shifts); a binary heap there cost 1.5-2x
    more on the 512x512 maps. Equal f is exact equality with integer costs, so the tie toward
    the deeper node acts on every plateau. Lazy deletion: an entry whose g is stale (its cell
    improved since) is dropped when its bucket is gathered, or skipped when popped.

    `state` = [current bucket size, expanded, computed, current bucket, pool entries pending,
    pool top, free-slot list head]. Returns 0 (budget used), 1 (goal closed), 2 (open list
    empty), 3 (bucket array or pool full: grow, resume).
    """
    off, _, _, _ = neighbour_tables(wp)
    mdx, mdy = move_deltas()
    needs = np.array(_MOVE_NEEDS, dtype=np.int64)
    gx = goal % wp
    gy = goal // wp
    inv_wp = 1.0 / wp
    unreached = np.iinfo(np.int64).max
    mask = head.shape[0] - 1
    n = state[0]
    expanded = state[1]
    computed = state[2]
    cur = state[3]
    pending = state[4]
    top = state[5]
    free_slot = state[6]
    cap = cb.shape[0] // CUR_WORDS
    pool_cap = pool.shape[0] // POOL_WORDS
    done = 0
    status = 0
    while True:
        if n == 0:
            if pending == 0:
                status = 2
                break
            while head[uidx(cur & mask)] == -1:
                cur += 1
        e = head[uidx(cur & mask)]
        if e != -1:  # the current bucket's live pooled entries go into the array, then sorted
            while e != -1 and n < cap:
                q = POOL_WORDS * e
                ge = pool[uidx(q + 1)]
                ve = pool[uidx(q + 2)]
                if ge == g[uidx(ve)]:  # else stale (g only falls): dropped here, not sorted
                    j = CUR_WORDS * n
                    cb[uidx(j)] = pool[uidx(q)]
                    cb[uidx(j + 1)] = ge
                    cb[uidx(j + 2)] = ve
                    n += 1
                pending -= 1
                nxt = pool[uidx(q + 3)]
                pool[uidx(q + 3)] = free_slot
                free_slot = e
                e = nxt
            head[uidx(cur & mask)] = e
            if e != -1:  # gathered in part: grow, resume, gather the rest, then sort
                status = 3
                break
            if n == 0:  # every entry of the bucket was stale
                continue
            shell_sort(cb, n)
        if done >= budget:
            status = 0
            break
        if n + 8 > cap or pool_cap - top < 8:
            status = 3
            break
        n -= 1
        j = CUR_WORDS * n
        gtop = cb[uidx(j + 1)]
        u = cb[uidx(j + 2)]
        if gtop > g[uidx(u)]:
            continue
        expanded += 1
        done += 1
        if u == goal:
            status = 1
            break
        gu = g[uidx(u)]
        uy = row_of(u, inv_wp)
        rx = u - uy * wp - gx
        ry = uy - gy
        free_bits = ((g[uidx(u + 1)] >= 0) | ((g[uidx(u - 1)] >= 0) << 1)
                     | ((g[uidx(u + wp)] >= 0) << 2) | ((g[uidx(u - wp)] >= 0) << 3))
        for k in range(8):
            v = u + off[uidx(k)]
            gv = g[uidx(v)]
            # a blocked cell has gv < 0, so one test below refuses it; a diagonal that would
            # cut a corner is made to look blocked (a select, not a second branch)
            gv = gv if (free_bits & needs[uidx(k)]) == needs[uidx(k)] else BLOCKED
            step = unit if k < 4 else diag
            if height is not None:
                step = np.int64(step * (1.0 + weight * (height[u] + height[v]) * 0.05) + 0.5)
            ng = gu + step
            if ng >= gv:  # blocked (gv < 0), corner cut, expanded, or no better
                continue
            if gv == unreached:
                computed += 1
            g[uidx(v)] = ng
            parent[uidx(v)] = u
            f = ng + heuristic_units(rx + mdx[uidx(k)], ry + mdy[uidx(k)], octile, unit, diag)
            b = (f - f_base) >> shift
            if b == cur:
                stack_insert(cb, n, f, ng, v)
                n += 1
            else:
                if free_slot != -1:
                    e = free_slot
                    free_slot = pool[uidx(POOL_WORDS * e + 3)]
                else:
                    e = top
                    top += 1
                q = POOL_WORDS * e
                pool[uidx(q)] = f
                pool[uidx(q + 1)] = ng
                pool[uidx(q + 2)] = v
                pool[uidx(q + 3)] = head[uidx(b & mask)]
                head[uidx(b & mask)] = e
                pending += 1
    state[0] = n
    state[1] = expanded
    state[2] = computed
    state[3] = cur
    state[4] = pending
    state[5] = top
    state[6] = free_slot
    return status


@njit(cache=True)
def initial_g(occupied):
    """The kernel's g array of an occupancy grid (2-D bool, True = blocked): flat, padded with
    a one-cell blocked border (the layout of `padded_free`), unreached (int64 max) on free
    cells, `BLOCKED` elsewhere. One pass, straight from the grid (no padded mask first)."""
    h, w = occupied.shape
    wp = w + 2
    g = np.empty((h + 2) * wp, dtype=np.int64)
    unreached = np.iinfo(np.int64).max
    g[:wp] = BLOCKED
    g[(h + 1) * wp:] = BLOCKED
    for r in range(h):
        base = (r + 1) * wp
        g[base] = BLOCKED
        g[base + wp - 1] = BLOCKED
        for c in range(w):
            g[base + 1 + c] = BLOCKED if occupied[r, c] else unreached
    return g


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


#: cost units per cell of the integer search costs (fixed point; see `cost_units`)
UNIT_PER_CELL = 1 << 32


def cost_units(n_cells: int, max_factor: float = 1.0) -> tuple[int, int]:
    """Integer move costs (orthogonal, diagonal) of the fixed-point search, in cost units.

    Orthogonal = `unit`, diagonal = ceil(sqrt 2 * unit) >= the true sqrt 2, so both heuristics
    stay consistent exactly. `unit` is 2^32 per cell, less only when a path through all
    `n_cells` cells with moves up to `max_factor` times their length could overflow int64.
    Exactness: a path of a + b sqrt 2 cells costs a * unit + b * diag, above its true cost by
    under b / unit cells; two paths whose true lengths differ, differ by at least
    1 / (2.9 |b1 - b2|) cells (|p^2 - 2 q^2| >= 1 for integers p, q != 0), so while
    |b1 - b2| < sqrt(unit / 2.9) (38 000 diagonals at 2^32: any 512x512 map) the integer
    order is the true order and the optimum found is the true one.
    """
    bound = float(n_cells) * 1.5 * max(1.0, max_factor) + 1.0
    unit = int(min(UNIT_PER_CELL, 2.0 ** 61 / bound))
    if unit < 1:
        raise ValueError(f"move costs up to {max_factor:g} x length overflow the integer search")
    return unit, int(math.ceil(SQRT2 * unit))


#: buckets of the open list per cell of f (a power of two; 1/64 cell measured best of 1/8..1/512;
#: re-measured with stale entries dropped at the gather: 1/16 slower, 1/256 and 1/1024 equal)
BUCKETS_PER_CELL = 64
#: the ring's length cap (huge contour weights widen the buckets instead of lengthening it)
MAX_BUCKETS = 1 << 16


class SearchState:
    """Arrays of one resumable search on a padded grid (plain Python holder).

    `g` per padded cell in integer cost units (`BLOCKED` for obstacles and the border, the
    int64 maximum for a free cell not reached yet); `cb` holds the (f, g, cell) records of the
    current bucket, `pool` the (f, g, cell, next) records of later buckets, chained from
    `head` (a ring of `n_buckets`).
    """

    def __init__(self, occupied: np.ndarray, start: int, f_start: int, n_buckets: int):
        self.g = initial_g(occupied)
        n_cells = self.g.size
        self.parent = np.empty(n_cells, dtype=np.int32)
        cap = max(256, n_cells // 32)
        self.cb = np.empty(CUR_WORDS * cap, dtype=np.int64)
        self.pool = np.empty(POOL_WORDS * cap, dtype=np.int64)
        self.head = np.full(n_buckets, -1, dtype=np.int64)
        self.state = np.array([1, 0, 1, 0, 0, 0, -1], dtype=np.int64)
        self.g[start] = 0
        self.parent[start] = start
        self.cb[0], self.cb[1], self.cb[2] = f_start, 0, start

    def grow(self) -> None:
        """Double the capacity of the current bucket's array and of the pool, keeping entries."""
        n, top = int(self.state[0]), int(self.state[5])
        for name, words, used in (("cb", CUR_WORDS, n), ("pool", POOL_WORDS, top)):
            old = getattr(self, name)
            new = np.empty(words * (2 * (len(old) // words) + 16), dtype=old.dtype)
            new[:words * used] = old[:words * used]
            setattr(self, name, new)


def run_astar(grid: GridMap, start, goal, *, heuristic: str, should_stop, max_expansions,
              algorithm: str, height=None, weight: float = 0.0) -> PlanResult:
    """Shared driver of `astar` and `weighted-contour-astar` (optional contour `height` cost).

    `info["cost"]` is the path's cost in cells (the weighted cost when `height` is given).
    """
    wp = grid.width + 2
    n_cells = (grid.height + 2) * wp  # of the padded grid (`padded_free`'s layout)
    s = padded_index(start[0], start[1], wp)
    t = padded_index(goal[0], goal[1], wp)
    octile = heuristic == "octile"
    weighted = height is not None
    h_flat = padded_values(height) if weighted else None
    max_factor = 1.0 + float(weight) * float(h_flat.max()) * 0.1 if weighted else 1.0
    unit, diag = cost_units(n_cells, max_factor)
    tx, ty = t % wp, t // wp
    f_start = int(heuristic_units(s % wp - tx, s // wp - ty, octile, unit, diag))
    # bucket width 1 / BUCKETS_PER_CELL cell (wider if the ring would pass MAX_BUCKETS); one
    # push raises f by at most a move's cost plus the heuristic's change (<= diag), so the
    # ring spans that jump plus one bucket
    shift = max(0, unit.bit_length() - 1 - int(math.log2(BUCKETS_PER_CELL)))
    max_jump = int(math.ceil(diag * max_factor)) + 1 + diag
    while (max_jump >> shift) + 2 > MAX_BUCKETS:
        shift += 1
    n_buckets = 1 << int((max_jump >> shift) + 2).bit_length()
    st = SearchState(grid.occupied, s, f_start, n_buckets)
    remaining = int(max_expansions) if max_expansions is not None else np.iinfo(np.int64).max
    while True:
        chunk = remaining if should_stop is None else min(remaining, STOP_POLL_EXPANSIONS)
        before = int(st.state[1])
        status = search_kernel(wp, t, octile, h_flat, float(weight),
                               unit, diag, shift, f_start, st.g, st.parent, st.cb, st.pool,
                               st.head, st.state, chunk)
        expanded, computed = int(st.state[1]), int(st.state[2])
        if status == 1:
            path = trace_path(st.parent, wp, s, t)
            length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0
            return PlanResult(True, path, length, expanded, computed, 0.0, algorithm,
                              {"cost": float(st.g[t]) / unit})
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

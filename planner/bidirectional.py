"""Bidirectional A* (one of the paper's baselines, sec. 5.1), exact.

Two A* searches on the same 8-connected grid (costs 1 and sqrt 2, no corner cutting, so the
graph is undirected), forward from the start and backward from the goal, with the balanced
("average") potentials of Ikeda et al. (1994), as in Goldberg & Harrelson (2005):

    p(v) = (h(v, goal) - h(start, v)) / 2,  forward key g_f(v) + p(v),  backward key g_b(v) - p(v)

with h the Euclidean distance. Both potentials are consistent and give every edge the same
reduced cost in either direction, so the pair is a bidirectional Dijkstra on non-negative
reduced costs, and its stopping rule applies: stop when min key_f + min key_b >= mu, where
mu = min(g_f + g_b) over cells both sides have reached is the best path found so far; mu is
then optimal. Each step expands the side with the smaller open list.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from planner.astar import (HEURISTICS, STOP_POLL_EXPANSIONS, _heuristic, heap_pop, heap_push,
                           heuristic_xy, move_deltas, neighbour_tables, padded_free,
                           padded_index, trace_path)
from planner.grid import GridMap
from planner.result import PlanResult


@dataclass(frozen=True)
class BidirectionalParams:
    """Parameters of bidirectional A*: `heuristic` "euclidean" (default) or "octile"."""

    heuristic: str = "euclidean"

    def __post_init__(self) -> None:
        if self.heuristic not in HEURISTICS:
            raise ValueError(f"heuristic must be one of {HEURISTICS}, got {self.heuristic!r}")


@njit(cache=True)
def _clean_top(hf, hg, hv, n, g, closed):
    """Drop stale entries (closed node or outdated g) from the heap top; returns the new size."""
    while n > 0:
        u = hv[0]
        if closed[u] or hg[0] > g[u]:
            heap_pop(hf, hg, hv, n)
            n -= 1
        else:
            break
    return n


@njit(cache=True)
def bidir_kernel(free, wp, start, goal, octile,
                 gf, pf, cf, hff, hgf, hvf, gb, pb, cb_, hfb, hgb, hvb, state, mu_arr, budget):
    """Up to `budget` expansions; state = [n_fwd, n_bwd, expanded, computed, meet].

    Returns 0 (budget used), 1 (done: mu optimal, or inf when no path), 3 (heap full).
    """
    off, ca, cb, cost = neighbour_tables(wp)
    mdx, mdy = move_deltas()
    sx = start % wp
    sy = start // wp
    tx = goal % wp
    ty = goal // wp

    nf = state[0]
    nb = state[1]
    expanded = state[2]
    computed = state[3]
    meet = state[4]
    mu = mu_arr[0]
    done = 0
    status = 0
    while True:
        nf = _clean_top(hff, hgf, hvf, nf, gf, cf)
        nb = _clean_top(hfb, hgb, hvb, nb, gb, cb_)
        if nf == 0 or nb == 0:
            status = 1
            break
        if hff[0] + hfb[0] >= mu:
            status = 1
            break
        if done >= budget:
            status = 0
            break
        if nf + 8 > hvf.shape[0] or nb + 8 > hvb.shape[0]:
            status = 3
            break
        forward = nf <= nb
        if forward:
            u = heap_pop(hff, hgf, hvf, nf)
            nf -= 1
            cf[u] = 1
            gu = gf[u]
        else:
            u = heap_pop(hfb, hgb, hvb, nb)
            nb -= 1
            cb_[u] = 1
            gu = gb[u]
        expanded += 1
        done += 1
        ux = u % wp
        uy = u // wp
        for k in range(8):
            v = u + off[k]
            if free[v] == 0:
                continue
            if k >= 4 and (free[u + ca[k]] == 0 or free[u + cb[k]] == 0):
                continue
            ng = gu + cost[k]
            if forward:
                if cf[v] or ng >= gf[v]:
                    continue
                if gf[v] == np.inf and gb[v] == np.inf:
                    computed += 1
                gf[v] = ng
                pf[v] = u
                vx = ux + mdx[k]
                vy = uy + mdy[k]
                pv = 0.5 * (heuristic_xy(vx - tx, vy - ty, octile)
                            - heuristic_xy(vx - sx, vy - sy, octile))
                heap_push(hff, hgf, hvf, nf, ng + pv, ng, v)
                nf += 1
                if ng + gb[v] < mu:
                    mu = ng + gb[v]
                    meet = v
            else:
                if cb_[v] or ng >= gb[v]:
                    continue
                if gf[v] == np.inf and gb[v] == np.inf:
                    computed += 1
                gb[v] = ng
                pb[v] = u
                vx = ux + mdx[k]
                vy = uy + mdy[k]
                pv = 0.5 * (heuristic_xy(vx - tx, vy - ty, octile)
                            - heuristic_xy(vx - sx, vy - sy, octile))
                heap_push(hfb, hgb, hvb, nb, ng - pv, ng, v)
                nb += 1
                if ng + gf[v] < mu:
                    mu = ng + gf[v]
                    meet = v
    state[0] = nf
    state[1] = nb
    state[2] = expanded
    state[3] = computed
    state[4] = meet
    mu_arr[0] = mu
    return status


class _Side:
    def __init__(self, n_cells: int, root: int, f_root: float):
        self.g = np.full(n_cells, np.inf)
        self.g[root] = 0.0
        self.parent = np.empty(n_cells, dtype=np.int32)
        self.parent[root] = root
        self.closed = np.zeros(n_cells, dtype=np.uint8)
        cap = max(256, n_cells // 16)
        self.hf, self.hg = np.empty(cap), np.empty(cap)
        self.hv = np.empty(cap, dtype=np.int32)
        self.hf[0], self.hg[0], self.hv[0] = f_root, 0.0, root

    def grow(self, size: int) -> None:
        for name in ("hf", "hg", "hv"):
            old = getattr(self, name)
            new = np.empty(2 * len(old) + 16, dtype=old.dtype)
            new[:size] = old[:size]
            setattr(self, name, new)


def solve_bidirectional_astar(grid: GridMap, start, goal, *, obstacles=(), seed=None,
                              should_stop: Callable[[], bool] | None = None,
                              max_expansions: int | None = None,
                              params: BidirectionalParams | None = None) -> PlanResult:
    """Exact bidirectional A* from `start` to `goal` ((x, y) free cells); optimal length in cells.

    `obstacles`/`seed` are ignored. Budgets as in `solve_astar` (expansions of both sides).
    """
    params = params or BidirectionalParams()
    if not isinstance(params, BidirectionalParams):
        raise TypeError(f"params must be BidirectionalParams, got {type(params).__name__}")
    name = "bidirectional-astar"
    free, wp = padded_free(grid.occupied)
    s = padded_index(start[0], start[1], wp)
    t = padded_index(goal[0], goal[1], wp)
    if s == t:
        return PlanResult(True, np.array([start], dtype=float), 0.0, 1, 1, 0.0, name)
    octile = params.heuristic == "octile"
    half = 0.5 * _heuristic(s, wp, t % wp, t // wp, octile)
    fw, bw = _Side(free.size, s, half), _Side(free.size, t, half)  # p(start) = d/2, -p(goal) = d/2
    state = np.array([1, 1, 0, 2, -1], dtype=np.int64)
    mu = np.array([np.inf])
    remaining = int(max_expansions) if max_expansions is not None else np.iinfo(np.int64).max
    while True:
        chunk = remaining if should_stop is None else min(remaining, STOP_POLL_EXPANSIONS)
        before = int(state[2])
        status = bidir_kernel(free, wp, s, t, octile,
                              fw.g, fw.parent, fw.closed, fw.hf, fw.hg, fw.hv,
                              bw.g, bw.parent, bw.closed, bw.hf, bw.hg, bw.hv,
                              state, mu, chunk)
        expanded, computed = int(state[2]), int(state[3])
        if status == 1:
            if not np.isfinite(mu[0]):
                return PlanResult.not_found(name, expanded, computed, reason="no path")
            meet = int(state[4])
            head = trace_path(fw.parent, wp, s, meet)
            tail = trace_path(bw.parent, wp, t, meet)[::-1]
            path = np.vstack([head, tail[1:]])
            length = float(np.hypot(*np.diff(path, axis=0).T).sum())
            return PlanResult(True, path, length, expanded, computed, 0.0, name,
                              {"cost": float(mu[0])})
        remaining -= expanded - before
        if status == 3:
            fw.grow(int(state[0]))
            bw.grow(int(state[1]))
        if remaining <= 0:
            return PlanResult.not_found(name, expanded, computed, reason="max_expansions")
        if status == 0 and should_stop is not None and should_stop():
            return PlanResult.not_found(name, expanded, computed, reason="stopped")

"""A plain heapq A* on the same grid graph as `planner.astar`, for benchmarks and cross-checks.

Written for clarity, not speed (networkx's style: heapq, a counter tie-break, stale entries
skipped): 8-connected, costs 1 and sqrt 2, no corner cutting, Euclidean heuristic.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np

from planner.grid import GridMap

_MOVES = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
          (1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)),
          (-1, -1, math.sqrt(2))]


def reference_astar(grid: GridMap, start: tuple[int, int], goal: tuple[int, int]):
    """Shortest path from `start` to `goal` ((x, y) cells) as ((N, 2) array, length in cells).

    Returns (None, inf) when no path exists.
    """
    occ = grid.occupied
    h_rows, w_cols = occ.shape

    def free(x: int, y: int) -> bool:
        return 0 <= x < w_cols and 0 <= y < h_rows and not occ[y, x]

    gx, gy = goal
    counter = itertools.count()
    g = {start: 0.0}
    parent = {start: None}
    closed = set()
    heap = [(math.hypot(start[0] - gx, start[1] - gy), next(counter), start)]
    while heap:
        _, _, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        if u == goal:
            path = []
            node = u
            while node is not None:
                path.append(node)
                node = parent[node]
            return np.array(path[::-1], dtype=float), g[u]
        ux, uy = u
        for dx, dy, c in _MOVES:
            vx, vy = ux + dx, uy + dy
            if not free(vx, vy) or (vx, vy) in closed:
                continue
            if dx and dy and not (free(ux + dx, uy) and free(ux, uy + dy)):
                continue
            ng = g[u] + c
            if ng < g.get((vx, vy), math.inf):
                g[(vx, vy)] = ng
                parent[(vx, vy)] = u
                heapq.heappush(heap, (ng + math.hypot(vx - gx, vy - gy), next(counter), (vx, vy)))
    return None, math.inf

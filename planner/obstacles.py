"""Dynamic obstacles for the local planners: circles in cell units, optionally moving.

A dynamic obstacle is what the global map did not know: a circle centred on (x, y) cell
coordinates with a radius in cells and a velocity in cells per second. The local planners
(APF, improved APF, fused) see them as an (N, 5) float array `[x, y, radius, vx, vy]`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from planner.grid import GridMap


@dataclass(frozen=True)
class DynamicObstacle:
    """A circular obstacle: centre (x, y) and `radius` in cells, velocity (vx, vy) in cells/s."""

    x: float
    y: float
    radius: float
    vx: float = 0.0
    vy: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "radius", "vx", "vy"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"obstacle {name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        if self.radius < 0:
            raise ValueError(f"obstacle radius must be >= 0 cells, got {self.radius}")

    def at(self, dt_s: float) -> "DynamicObstacle":
        """The obstacle moved on its velocity for `dt_s` seconds."""
        return DynamicObstacle(self.x + self.vx * dt_s, self.y + self.vy * dt_s, self.radius,
                               self.vx, self.vy)

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        """(x, y, radius, vx, vy) in cells and cells/s."""
        return (self.x, self.y, self.radius, self.vx, self.vy)


def parse_obstacle(item) -> DynamicObstacle:
    """One obstacle from a `DynamicObstacle`, a mapping with keys x, y, radius[, vx, vy],
    or a sequence (x, y, radius[, vx, vy]) in cell units. Raises ValueError otherwise."""
    if isinstance(item, DynamicObstacle):
        return item
    if isinstance(item, dict):
        try:
            return DynamicObstacle(item["x"], item["y"], item["radius"],
                                   item.get("vx", 0.0), item.get("vy", 0.0))
        except KeyError as exc:
            raise ValueError(f"obstacle {item!r} lacks key {exc.args[0]!r}") from None
    try:
        values = [float(v) for v in item]
    except (TypeError, ValueError):
        raise ValueError(f"obstacle {item!r} is not (x, y, radius[, vx, vy])") from None
    if len(values) not in (3, 5):
        raise ValueError(f"obstacle {item!r} needs 3 or 5 numbers (x, y, radius[, vx, vy])")
    return DynamicObstacle(*values)


def parse_obstacles(items: Iterable | None) -> list[DynamicObstacle]:
    """A list of `DynamicObstacle` from any mix of accepted forms (see `parse_obstacle`)."""
    if items is None:
        return []
    if isinstance(items, np.ndarray):
        items = items.reshape(-1, items.shape[-1]) if items.size else []
    return [parse_obstacle(item) for item in items]


def obstacle_array(items: Iterable | None) -> np.ndarray:
    """An (N, 5) float array [x, y, radius, vx, vy] (cells, cells/s) for the numeric kernels."""
    if isinstance(items, np.ndarray) and items.ndim == 2 and items.shape[1] in (3, 5):
        arr = np.asarray(items, dtype=np.float64)
        if not np.isfinite(arr).all() or (arr[:, 2] < 0).any():
            raise ValueError("obstacles must be finite with radius >= 0")
        if arr.shape[1] == 3:
            arr = np.hstack([arr, np.zeros((len(arr), 2))])
        return np.ascontiguousarray(arr)
    if isinstance(items, (list, tuple)) and items and all(
            isinstance(i, (list, tuple)) and len(i) in (3, 5) for i in items) and len(
            {len(i) for i in items}) == 1:
        try:
            return obstacle_array(np.array(items, dtype=np.float64))
        except (TypeError, ValueError):
            pass  # fall through to the item-by-item parser and its message
    obs = parse_obstacles(items)
    if not obs:
        return np.zeros((0, 5), dtype=np.float64)
    return np.array([o.as_tuple() for o in obs], dtype=np.float64)


def random_obstacles(grid: GridMap, count: int = 20, *, seed: int | None = 0,
                     radius: float = 0.3, speed: float = 0.0,
                     keep_away: Sequence[Sequence[float]] = (), min_distance: float = 2.0
                     ) -> list[DynamicObstacle]:
    """The paper's "20 random obstacles" (sec. 5.2, Fig. 17), reproducible from `seed`.

    Each obstacle is centred on a distinct free cell at least `min_distance` cells from every
    point in `keep_away` (e.g. start and goal); `radius` is in cells; each gets a random heading
    at `speed` cells/s (0 = standing). Returns fewer than `count` when the map has fewer
    eligible cells.
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if radius < 0 or speed < 0 or min_distance < 0:
        raise ValueError("radius, speed and min_distance must be >= 0")
    rng = np.random.default_rng(seed)
    rows, cols = np.nonzero(~grid.occupied)
    ok = np.ones(len(rows), dtype=bool)
    for px, py in keep_away:
        ok &= np.hypot(cols - float(px), rows - float(py)) >= min_distance
    idx = np.flatnonzero(ok)
    if len(idx) == 0 or count == 0:
        return []
    chosen = rng.choice(idx, size=min(count, len(idx)), replace=False)
    headings = rng.uniform(0.0, 2.0 * math.pi, size=len(chosen))
    return [DynamicObstacle(float(cols[k]), float(rows[k]), radius,
                            speed * math.cos(h), speed * math.sin(h))
            for k, h in zip(chosen, headings)]

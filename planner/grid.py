"""The occupancy grid every planner searches (STYLE: planners see a validity checker).

Cells are indexed `occupied[row, col]`; a cell's (x, y) index is (col, row). A point in cell
coordinates is a cell centre when integral; cell (i, j) covers [i - 0.5, i + 0.5] x
[j - 0.5, j + 0.5]. World (ENU metres) = origin + (index + 0.5) * resolution.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


class GridMap:
    """A 2-D occupancy grid with its placement in the local ENU frame.

    `occupied` is a 2-D bool array [row, col] (True = blocked); `resolution` is metres per
    cell; `origin` is the ENU position (x_m, y_m) of the grid's lower-left corner.
    `unknown` optionally marks cells that a source map left unknown (kept for reference;
    whether they are blocked was decided when loading).
    """

    __slots__ = ("occupied", "resolution", "origin", "unknown", "_contours")

    def __init__(self, occupied, resolution: float = 1.0, origin=(0.0, 0.0), unknown=None):
        occ = np.array(occupied, dtype=bool, copy=True)
        if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
            raise ValueError(f"occupied must be a non-empty 2-D array, got shape {occ.shape}")
        resolution = float(resolution)
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be a positive number of metres, got {resolution}")
        ox, oy = (float(v) for v in origin)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"origin must be finite, got {origin}")
        occ.setflags(write=False)
        self.occupied = occ
        self.resolution = resolution
        self.origin = (ox, oy)
        if unknown is not None:
            unk = np.array(unknown, dtype=bool, copy=True)
            if unk.shape != occ.shape:
                raise ValueError("unknown must have the shape of occupied")
            unk.setflags(write=False)
            self.unknown = unk
        else:
            self.unknown = None
        self._contours: dict[tuple[float, bool], np.ndarray] = {}

    # --- shape -------------------------------------------------------------------------
    @property
    def width(self) -> int:
        """Number of columns (cells along x)."""
        return int(self.occupied.shape[1])

    @property
    def height(self) -> int:
        """Number of rows (cells along y)."""
        return int(self.occupied.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return self.occupied.shape  # type: ignore[return-value]

    # --- validity checker --------------------------------------------------------------
    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The integer cell (i, j) containing the cell-coordinate point (x, y)."""
        return int(math.floor(x + 0.5)), int(math.floor(y + 0.5))

    def in_bounds(self, x: float, y: float) -> bool:
        """True when the cell-coordinate point (x, y) lies on the map."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        i, j = self.cell_of(x, y)
        return 0 <= i < self.width and 0 <= j < self.height

    def is_free(self, x: float, y: float) -> bool:
        """True when (x, y) (cell coordinates) is on the map and its cell is not blocked."""
        if not self.in_bounds(x, y):
            return False
        i, j = self.cell_of(x, y)
        return not bool(self.occupied[j, i])

    def cost(self, x: float, y: float) -> float:
        """Traversal cost of the cell holding (x, y): 1.0 when free, inf when blocked or off the map."""
        return 1.0 if self.is_free(x, y) else math.inf

    def contour(self, influence_radius: float = 3.0, interior: bool = True) -> np.ndarray:
        """The contour height map (paper sec. 2) of this grid, built once per radius and kept.

        The paper builds it in the "parameter adjustment phase" before any search (Fig. 4);
        the grid is immutable, so every search on it shares one read-only array.
        `influence_radius` in cells; see `planner.contour.contour_map`.
        """
        key = (float(influence_radius), bool(interior))
        height = self._contours.get(key)
        if height is None:
            from planner.contour import contour_map

            height = contour_map(self.occupied, influence_radius, interior=interior)
            height.setflags(write=False)
            self._contours[key] = height
        return height

    # --- frames ------------------------------------------------------------------------
    def world_to_cell(self, x_m: float, y_m: float) -> tuple[float, float]:
        """ENU metres -> continuous cell coordinates (x, y)."""
        return ((x_m - self.origin[0]) / self.resolution - 0.5,
                (y_m - self.origin[1]) / self.resolution - 0.5)

    def cell_to_world(self, x: float, y: float) -> tuple[float, float]:
        """Continuous cell coordinates (x, y) -> ENU metres."""
        return (self.origin[0] + (x + 0.5) * self.resolution,
                self.origin[1] + (y + 0.5) * self.resolution)

    def cells_to_world(self, points) -> np.ndarray:
        """(N, 2) cell coordinates -> (N, 2) ENU metres."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.asarray(self.origin) + (p + 0.5) * self.resolution

    def world_to_cells(self, points_m) -> np.ndarray:
        """(N, 2) ENU metres -> (N, 2) cell coordinates."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        return (p - np.asarray(self.origin)) / self.resolution - 0.5

    # --- construction ------------------------------------------------------------------
    def with_occupied(self, occupied) -> "GridMap":
        """A grid with the same placement and another occupancy array of the same shape."""
        occ = np.asarray(occupied, dtype=bool)
        if occ.shape != self.occupied.shape:
            raise ValueError(f"shape {occ.shape} differs from the grid's {self.occupied.shape}")
        return GridMap(occ, self.resolution, self.origin, self.unknown)

    @classmethod
    def load(cls, path, unknown: str = "blocked") -> "GridMap":
        """Read a map file: MovingAI `.map`, ASCII `.txt`, ROS `.yaml`(+`.pgm`) or world `.toml`.

        `unknown` says what ROS unknown cells become: "blocked" (default) or "free".
        Raises `MapFormatError` naming the file and the line or field on malformed input,
        `FileNotFoundError` when the file is missing.
        """
        from planner.mapio import load_map

        return load_map(Path(path), unknown=unknown)

    def __repr__(self) -> str:
        return (f"GridMap({self.width}x{self.height}, resolution={self.resolution}, "
                f"origin={self.origin}, blocked={int(self.occupied.sum())})")

    def __eq__(self, other) -> bool:
        if not isinstance(other, GridMap):
            return NotImplemented
        return (self.resolution == other.resolution and self.origin == other.origin
                and np.array_equal(self.occupied, other.occupied))

    __hash__ = None  # type: ignore[assignment]

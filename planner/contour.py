"""The contour height map of the paper's sec. 2, from Euclidean distance transforms.

The paper gives the shape of the field, not a formula: height 10 on an obstacle's boundary,
rising toward the obstacle's centre, falling with distance outside it to 0, the larger height
winning where two fields overlap. The formula chosen here (distances in cells, between cell
centres, from `scipy.ndimage.distance_transform_edt`):

* free cell at distance ``d_out`` from the centre of the nearest obstacle cell::

      H = 10 * max(0, 1 - d_out / influence_radius)

  so a free cell 4-adjacent to an obstacle (d_out = 1) has 10 * (1 - 1/R), and every cell at
  d_out >= R has 0. The nearest obstacle gives the largest height, which is exactly the
  "larger of two overlapping fields" rule.
* obstacle cell at distance ``d_in`` from the centre of the nearest free cell::

      H = 10 + (d_in - 1)

  so a boundary cell (4-adjacent to free space, d_in = 1) is 10 and the height rises by one per
  cell toward the interior. Obstacle cells touching free space only diagonally (d_in = sqrt 2)
  are boundary cells too under 8-connectivity and are set to exactly 10.

The map edge is not an obstacle here (the paper's maps are open at their border).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

#: height of an obstacle's boundary cells (paper sec. 2)
BOUNDARY_HEIGHT = 10.0
_SQRT2_PLUS = 2.0 ** 0.5 + 1e-9


def contour_map(occupied, influence_radius: float = 3.0, interior: bool = True) -> np.ndarray:
    """Contour heights [row, col] (dimensionless, 10 on obstacle boundaries) of a bool grid.

    `occupied` is a 2-D bool array (True = obstacle); `influence_radius` (cells, > 0) is the
    distance from an obstacle cell's centre at which the outside field reaches 0.
    `interior=False` skips the rising heights inside obstacles (every obstacle cell is then 10),
    saving one distance transform for a search that never enters an obstacle.
    Returns a float64 array of the grid's shape; all zeros when there is no obstacle.
    """
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 2:
        raise ValueError(f"occupied must be a 2-D array, got shape {occ.shape}")
    r = float(influence_radius)
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"influence_radius must be a positive number of cells, got {influence_radius}")
    height = np.zeros(occ.shape, dtype=float)
    if not occ.any():
        return height
    free = ~occ
    d_out = ndimage.distance_transform_edt(free)
    outside = BOUNDARY_HEIGHT * np.clip(1.0 - d_out / r, 0.0, None)
    height[free] = outside[free]
    if not interior:
        height[occ] = BOUNDARY_HEIGHT
    elif free.any():
        d_in = ndimage.distance_transform_edt(occ)
        # d_in <= sqrt 2 exactly when a free cell is among the 8 neighbours: a boundary cell
        inside = np.where(d_in <= _SQRT2_PLUS, BOUNDARY_HEIGHT, BOUNDARY_HEIGHT + (d_in - 1.0))
        height[occ] = inside[occ]
    else:  # all obstacle: nothing to measure the interior from; call it all boundary
        height[:] = BOUNDARY_HEIGHT
    return height

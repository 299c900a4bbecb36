"""Hand-checked cases of GridMap's validity checker and frames."""

import math

import numpy as np
import pytest

from planner import GridMap


def test_cell_centres_and_bounds():
    occ = np.zeros((3, 4), dtype=bool)
    occ[1, 2] = True  # row 1 (y), col 2 (x)
    g = GridMap(occ, resolution=0.5, origin=(10.0, -2.0))
    assert (g.width, g.height) == (4, 3)
    assert not g.is_free(2, 1) and g.is_free(1, 2)
    assert g.cost(2, 1) == math.inf and g.cost(0, 0) == 1.0
    assert g.in_bounds(-0.49, 0) and not g.in_bounds(-0.51, 0)
    assert not g.in_bounds(4, 0) and not g.in_bounds(float("nan"), 0)
    assert g.cell_to_world(0, 0) == (10.25, -1.75)
    assert g.world_to_cell(10.25, -1.75) == (0.0, 0.0)


def test_bad_construction_is_refused():
    with pytest.raises(ValueError):
        GridMap(np.zeros((0, 3)))
    with pytest.raises(ValueError):
        GridMap(np.zeros((2, 2)), resolution=0)


def test_contour_is_built_once_and_matches_the_function():
    from planner.contour import contour_map

    occ = np.zeros((6, 7), dtype=bool)
    occ[2:4, 3] = True
    g = GridMap(occ)
    first = g.contour(2.0, interior=False)
    assert g.contour(2.0, interior=False) is first
    assert not first.flags.writeable
    np.testing.assert_array_equal(first, contour_map(occ, 2.0, interior=False))
    assert g.contour(3.0, interior=False) is not first

"""The contour height map: hand-checked heights of the documented formula."""

import math

import numpy as np
import pytest

from planner.contour import contour_map


def test_single_obstacle_cell_hand_checked():
    occ = np.zeros((7, 7), dtype=bool)
    occ[3, 3] = True
    h = contour_map(occ, influence_radius=3.0)
    assert h[3, 3] == 10.0                                     # the boundary itself
    assert h[3, 4] == pytest.approx(10 * (1 - 1 / 3))          # 4-neighbour, d = 1
    assert h[4, 4] == pytest.approx(10 * (1 - math.sqrt(2) / 3))
    assert h[3, 5] == pytest.approx(10 / 3)                    # d = 2
    assert h[3, 6] == 0.0 and h[0, 0] == 0.0                   # d >= radius
    assert np.array_equal(h, h.T) and np.array_equal(h, h[::-1])


def test_interior_rises_and_boundary_is_ten():
    occ = np.zeros((9, 9), dtype=bool)
    occ[2:7, 2:7] = True
    h = contour_map(occ, influence_radius=2.0)
    assert h[2, 2] == 10.0 and h[2, 4] == 10.0                  # boundary cells
    assert h[3, 3] == pytest.approx(11.0)                       # one cell inside
    assert h[4, 4] == pytest.approx(12.0)                       # the centre, two cells in
    assert h[1, 4] == pytest.approx(5.0) and h[0, 4] == 0.0     # outside, radius 2


def test_overlapping_fields_take_the_larger_height():
    occ = np.zeros((1, 7), dtype=bool)
    occ[0, 0] = occ[0, 3] = True
    h = contour_map(occ, influence_radius=4.0)
    # cell 1: 1 from the left obstacle (7.5), 2 from the right (5.0): the larger wins
    assert h[0, 1] == pytest.approx(7.5)
    assert h[0, 2] == pytest.approx(7.5)


def test_empty_map_and_bad_radius():
    assert not contour_map(np.zeros((3, 4), dtype=bool)).any()
    with pytest.raises(ValueError):
        contour_map(np.zeros((3, 3), dtype=bool), influence_radius=0.0)
    with pytest.raises(ValueError):
        contour_map(np.zeros(3, dtype=bool))


def test_outside_only_matches_full_map_on_free_cells():
    rng = np.random.default_rng(5)
    occ = rng.random((15, 12)) < 0.2
    full = contour_map(occ, 2.5)
    fast = contour_map(occ, 2.5, interior=False)
    assert np.array_equal(full[~occ], fast[~occ])
    assert np.all(fast[occ] == 10.0)

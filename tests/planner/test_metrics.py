"""Path metrics, hand-checked on small paths."""

import math

import numpy as np
import pytest

from planner import GridMap
from planner.metrics import (clearance_profile, curvatures, max_curvature, max_turning_angle,
                             min_clearance, path_length, path_metrics, total_turning_angle,
                             turning_angles)


def test_length_and_turning_of_an_l():
    p = [(0, 0), (2, 0), (2, 3)]
    assert path_length(p) == 5.0
    assert turning_angles(p) == pytest.approx([math.pi / 2])
    assert total_turning_angle(p) == pytest.approx(math.pi / 2)
    assert max_turning_angle(p) == pytest.approx(math.pi / 2)


def test_zigzag_turning_adds_up_and_duplicates_are_ignored():
    p = [(0, 0), (1, 1), (1, 1), (2, 1), (3, 2)]
    # headings 45, 0, 45 degrees: two turns of 45
    assert turning_angles(p) == pytest.approx([math.pi / 4, math.pi / 4])
    assert total_turning_angle(p) == pytest.approx(math.pi / 2)
    # a reversal is a turn of pi
    assert max_turning_angle([(0, 0), (2, 0), (1, 0)]) == pytest.approx(math.pi)
    assert total_turning_angle([(0, 0), (5, 0), (9, 0)]) == 0.0
    assert max_turning_angle([(0, 0)]) == 0.0 and path_length([(3, 3)]) == 0.0


def test_curvature_is_one_over_radius_on_a_circle():
    t = np.linspace(0, math.pi, 50)
    arc = np.c_[3 * np.cos(t), 3 * np.sin(t)]
    assert curvatures(arc) == pytest.approx(np.full(48, 1 / 3), rel=1e-3)
    # a right angle of unit legs: 2 sin(90 deg) / sqrt(2)
    assert max_curvature([(0, 0), (1, 0), (1, 1)]) == pytest.approx(math.sqrt(2))
    assert max_curvature([(0, 0), (4, 0)]) == 0.0


def test_clearance_to_cells_border_and_circles():
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 4] = True                     # cell (4, 2): square [3.5, 4.5] x [1.5, 2.5]
    g = GridMap(occ)
    # a vertical line at x = 2 from y = 0: the border y = -0.5 is 0.5 below (2, 0)
    assert min_clearance([(2, 0), (2, 4)], g) == pytest.approx(0.5)
    assert min_clearance([(2, 1), (2, 3)], g) == pytest.approx(1.5)
    # inside the blocked cell the clearance is 0
    assert min_clearance([(4, 2)], g) == 0.0
    # a circle of radius 0.5 at (2, 2): 0.5 to its edge from (1, 2), negative inside
    assert min_clearance([(1, 2)], g, [(2, 2, 0.5)]) == pytest.approx(0.5)
    assert min_clearance([(2, 2)], None, [(2, 2, 0.5)]) == pytest.approx(-0.5)
    # segments are sampled, not only vertices: (1, 2) -> (3, 2) crosses the circle's centre
    assert clearance_profile([(1, 2), (3, 2)], None, [(2, 2, 0.5)]).min() == pytest.approx(-0.5)
    m = path_metrics([(0, 0), (1, 0), (1, 1)], g)
    assert set(m) == {"length_cells", "total_turning_rad", "max_turning_rad",
                      "max_curvature_per_cell", "min_clearance_cells"}
    assert m["length_cells"] == 2.0 and m["min_clearance_cells"] == pytest.approx(0.5)

"""Least-squares fitting: hand-checked segments, clearance kept, and the solver."""

import math

import numpy as np
import pytest

from planner import GridMap
from planner.fitting import fit_path, fit_segment
from planner.metrics import max_turning_angle, min_clearance, total_turning_angle


def test_a_straight_line_stays_straight():
    p = np.c_[np.linspace(0, 6, 13), np.linspace(1, 4, 13)]
    for degree in (1, 2, 3, 5):
        assert fit_segment(p, degree) == pytest.approx(p, abs=1e-9)
    assert fit_path(p, [4, 8]).points == pytest.approx(p, abs=1e-9)


def test_a_vertical_segment_works():
    y = np.linspace(0, 5, 11)
    p = np.c_[np.full(11, 3.0), y]
    assert fit_segment(p, 3) == pytest.approx(p, abs=1e-9)
    # a noisy vertical run comes back much closer to x = 3, ends pinned
    noisy = p.copy()
    noisy[1:-1, 0] += 0.2 * (-1.0) ** np.arange(9)
    f = fit_segment(noisy, 3)
    assert f[0] == pytest.approx(noisy[0]) and f[-1] == pytest.approx(noisy[-1])
    assert np.abs(f[:, 0] - 3).max() < 0.05
    assert total_turning_angle(f) < 0.1 * total_turning_angle(noisy)


def test_a_smooth_curve_is_followed_closely():
    # y = x^2 on x in [0, 2]: not a polynomial in arc length, but close to a quartic in it
    x = np.linspace(0, 2, 21)
    p = np.c_[x, x ** 2]
    errors = [np.abs(fit_segment(p, d) - p).max() for d in (1, 2, 3, 4, 5)]
    assert errors[0] > 0.3                       # the chord is far off
    assert all(b < a for a, b in zip(errors, errors[1:]))   # each degree does better
    assert errors[-1] < 0.02


def test_fit_matches_the_normal_equations_on_a_well_conditioned_case():
    rng = np.random.default_rng(1)
    p = np.c_[np.linspace(0, 4, 15), rng.normal(0, 0.3, 15)]
    f = fit_segment(p, 3)
    s = np.r_[0, np.cumsum(np.hypot(*np.diff(p, axis=0).T))]
    u = s / s[-1]
    chord = p[0] + np.outer(u, p[-1] - p[0])
    x = (u * (1 - u))[:, None] * u[:, None] ** np.arange(2)
    coef = np.linalg.solve(x[1:-1].T @ x[1:-1], x[1:-1].T @ (p - chord)[1:-1])
    assert f == pytest.approx(chord + x @ coef, abs=1e-9)


def test_clearance_is_kept_or_the_segment_is_left_alone():
    # a path round a wall corner at (5.5, 4.5): rounding its bend would cut the corner
    occ = np.zeros((12, 12), dtype=bool)
    occ[0:5, 6:12] = True              # cells x 6..11, y 0..4
    g = GridMap(occ)
    path = np.array([(5, 1), (5, 2), (5, 3), (5, 4), (5, 5), (6, 5), (7, 5), (8, 5), (9, 5)],
                    dtype=float)
    before = min_clearance(path, g)
    r = fit_path(path, None, degree=3, grid=g)
    assert min_clearance(r.points, g) >= before - 1e-9
    assert r.min_clearance_cells == pytest.approx(before)
    # without the check the same fit loses clearance (so the check did something)
    free = fit_path(path, None, degree=3).points
    assert min_clearance(free, g) < before


def test_short_and_degenerate_inputs():
    assert fit_path([(0, 0), (1, 1)]).points.tolist() == [[0, 0], [1, 1]]
    same = np.zeros((5, 2))
    assert fit_segment(same, 3).tolist() == same.tolist()
    with pytest.raises(ValueError):
        fit_segment(same, 0)


def test_kinks_are_pruned_only_where_the_chord_keeps_clearance():
    from planner.fitting import prune_kinks

    zig = np.array([(0, 0), (1, 0.3), (2, -0.3), (3, 0.3), (4, 0)], dtype=float)
    out = prune_kinks(zig, math.radians(30))
    # (1, 0.3) and (2, -0.3) go; (3, 0.3) then turns only 22 degrees and stays
    assert out.tolist() == [[0, 0], [3, 0.3], [4, 0]]
    assert max_turning_angle(out) <= math.radians(30)
    # a blocked cell under the chord: the zigzag round it stays
    occ = np.zeros((5, 7), dtype=bool)
    occ[2, 3] = True                                  # cell (3, 2)
    g = GridMap(occ)
    around = np.array([(1, 2), (2, 3.2), (3, 3.6), (4, 3.2), (5, 2)], dtype=float)
    floor = min_clearance(around, g)
    kept = prune_kinks(around, math.radians(10), g, None, floor)
    assert min_clearance(kept, g) >= floor - 1e-9
    assert len(kept) >= 3
    # a path with no sharp turn is left alone
    arc = np.c_[np.linspace(0, 3, 10), np.linspace(0, 1, 10) ** 2]
    assert prune_kinks(arc, math.radians(30)).tolist() == arc.tolist()

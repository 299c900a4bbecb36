"""Improved APF (sec. 4.2): turning and interval points, Fig. 14, dynamic obstacles, budgets."""

import math

import numpy as np
import pytest

from planner import GridMap, plan
from planner.improved_apf import (ImprovedAPFParams, improved_apf_follow, interval_points,
                                  turning_points)
from planner.metrics import min_clearance

FIG14_OBSTACLES = [(16, 19), (16, 17), (18, 17), (18, 19)]


def fig14_grid() -> GridMap:
    occ = np.zeros((20, 20), dtype=bool)
    for x, y in FIG14_OBSTACLES:
        occ[y, x] = True
    return GridMap(occ)


def test_turning_points_on_vertical_horizontal_and_diagonal_runs():
    # vertical run (slope undefined in eq. 7's division form), then horizontal, then diagonal
    p = [(0, 0), (0, 1), (0, 2), (1, 2), (2, 2), (3, 3), (4, 4)]
    assert turning_points(p).tolist() == [0, 2, 4, 6]
    assert turning_points([(0, 0), (0, 1), (0, 5)]).tolist() == [0, 2]
    assert turning_points([(3, 0), (2, 0), (0, 0)]).tolist() == [0, 2]
    # a reversal is a turn even though the cross product is zero
    assert turning_points([(0, 0), (2, 0), (1, 0)]).tolist() == [0, 1, 2]
    assert turning_points([(1, 1)]).tolist() == [0]


def test_interval_points_follow_fig6():
    pts, turning = interval_points([(0, 0), (5, 0), (5, 1), (5, 7)], 2.0)
    assert pts.tolist() == [[0, 0], [2, 0], [4, 0], [5, 0], [5, 2], [5, 4], [5, 6], [5, 7]]
    assert turning.tolist() == [True, False, False, True, False, False, False, True]
    # consecutive turning points closer than R are both kept, nothing between them
    pts, _ = interval_points([(0, 0), (1, 0), (1, 1), (4, 1)], 2.0)
    assert pts.tolist() == [[0, 0], [1, 0], [1, 1], [3, 1], [4, 1]]
    # a run of exactly R adds no point on its end
    pts, _ = interval_points([(0, 0), (0, 4)], 2.0)
    assert pts.tolist() == [[0, 0], [0, 2], [0, 4]]
    # spacing never exceeds R
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.integers(-1, 2, size=(40, 2)), axis=0)
    pts, _ = interval_points(walk, 2.0)
    assert (np.hypot(*np.diff(pts, axis=0).T) <= 2.0 + 1e-9).all()
    assert pts[0].tolist() == walk[0].tolist() and pts[-1].tolist() == walk[-1].tolist()


@pytest.mark.parametrize("start", [(0, 0), (2, 2), (10, 10), (17, 5), (5, 18), (1, 18)])
def test_fig14_goal_is_reached_without_entering_an_obstacle(start):
    g = fig14_grid()
    r = plan(g, start, (17, 18), "improved-apf")
    assert r.found
    assert math.hypot(*(r.path[-1] - (17, 18))) <= 0.5
    assert tuple(r.path[0]) == tuple(map(float, start))
    assert min_clearance(r.path, g) > 0.0
    # the traditional APF fails where this succeeds
    assert not plan(g, start, (17, 18), "apf").found


def test_fig14_range_judgment_is_what_gets_it_in():
    g = fig14_grid()
    res = improved_apf_follow(g, [(0, 0), (17, 17), (17, 18)], ())
    assert res.found and res.inverted_steps > 0


@pytest.mark.parametrize("path", [[(2, 0), (2, 14)], [(0, 3), (14, 3)], [(14, 3), (0, 3)],
                                  [(2, 14), (2, 0)]])
def test_vertical_and_horizontal_runs_round_a_circle_on_the_line(path):
    g = GridMap(np.zeros((15, 15), dtype=bool))
    line = np.array(path, dtype=float)
    mid = line.mean(axis=0)
    obs = [(mid[0], mid[1], 0.4)]
    params = ImprovedAPFParams(robot_radius_cells=0.3)
    res = improved_apf_follow(g, line, obs, params)
    assert res.found
    assert res.points[-1].tolist() == line[-1].tolist()
    assert min_clearance(res.points, None, obs) >= 0.3


def test_goal_next_to_a_wall():
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 6] = True
    occ[0, 6] = False
    g = GridMap(occ)
    r = plan(g, (1, 8), (5, 8), "improved-apf",
             params=ImprovedAPFParams(robot_radius_cells=0.3))
    assert r.found and r.path[-1].tolist() == [5.0, 8.0]
    assert min_clearance(r.path, g) >= 0.3


def test_start_is_goal():
    g = GridMap(np.zeros((5, 5), dtype=bool))
    r = plan(g, (2, 2), (2, 2), "improved-apf")
    assert r.found and r.path.tolist() == [[2.0, 2.0]] and r.length == 0.0


def test_a_blocked_passage_is_found_false_and_never_collides():
    # a corridor one cell wide, a circle sitting in it: the APF cannot pass
    occ = np.ones((5, 12), dtype=bool)
    occ[2, :] = False
    g = GridMap(occ)
    obs = [(6.0, 2.0, 0.4)]
    params = ImprovedAPFParams(robot_radius_cells=0.3)
    res = improved_apf_follow(g, [(0, 2), (11, 2)], obs, params)
    assert not res.found and res.reason in ("iteration-cap", "boxed-in")
    assert min_clearance(res.points, g, obs) >= 0.3 - 1e-9
    r = plan(g, (0, 2), (11, 2), "improved-apf", obstacles=obs, params=params)
    assert not r.found and r.path.shape == (0, 2)


def test_adaptive_budget_is_k_per_cell():
    # one temporary pair 29 cells long: L = K * ceil(29) steps of 0.2 cells
    g = GridMap(np.zeros((9, 30), dtype=bool))
    line = [(0, 4), (29, 4)]
    wide = ImprovedAPFParams(interval_cells=29.0)
    tight = ImprovedAPFParams(interval_cells=29.0, iteration_k=5)   # exactly 29 cells of travel
    assert improved_apf_follow(g, line, (), tight).found
    # a circle on the line makes the way longer than K = 5 allows, not longer than K = 10
    obs = [(10.0, 4.0, 1.5)]
    short = improved_apf_follow(g, line, obs, tight)
    assert not short.found and short.reason == "iteration-cap" and short.iterations == 145
    long = improved_apf_follow(g, line, obs, wide)
    assert long.found and 145 < long.iterations <= 290
    with pytest.raises(ValueError):
        ImprovedAPFParams(iteration_k=4)          # 4 * 0.2 < 1 cell: could never arrive


@pytest.mark.parametrize("bad", [dict(k_att=0), dict(interval_cells=-2), dict(iteration_k=0),
                                 dict(robot_radius_cells=-1), dict(swirl=math.inf),
                                 dict(escape_step_deg=120)])
def test_params_are_validated(bad):
    with pytest.raises(ValueError):
        ImprovedAPFParams(**bad)

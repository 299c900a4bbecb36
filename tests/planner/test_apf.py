"""Traditional APF (eq. 3-6): reaches open goals, reports found=False where it cannot."""

import math

import numpy as np
import pytest

from planner import GridMap, plan
from planner.apf import APFParams
from planner.metrics import min_clearance

FIG14_OBSTACLES = [(16, 19), (16, 17), (18, 17), (18, 19)]
FIG14_GOAL = (17, 18)


def fig14_grid() -> GridMap:
    occ = np.zeros((20, 20), dtype=bool)
    for x, y in FIG14_OBSTACLES:
        occ[y, x] = True
    return GridMap(occ)


@pytest.mark.parametrize("start", [(0, 0), (1, 1), (2, 2), (10, 10), (17, 5), (5, 18)])
def test_fig14_goal_is_unreachable_and_no_fake_path(start):
    r = plan(fig14_grid(), start, FIG14_GOAL, "apf")
    assert not r.found
    assert r.path.shape == (0, 2) and r.length == math.inf
    assert r.info["reason"] in ("iteration-cap", "collision")
    fx, fy = r.info["final_point"]
    # it stalls short of the goal (the paper's "equal attraction and repulsion")
    assert math.hypot(fx - 17, fy - 18) > 1.0


def test_open_map_is_reached_in_a_straight_line():
    g = GridMap(np.zeros((20, 20), dtype=bool))
    r = plan(g, (0, 0), (17, 18), "apf")
    assert r.found
    assert tuple(r.path[0]) == (0.0, 0.0) and tuple(r.path[-1]) == (17.0, 18.0)
    assert r.length == pytest.approx(math.hypot(17, 18), abs=0.3)


def test_a_wall_is_skirted_without_contact():
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, 5:9] = True
    g = GridMap(occ)
    r = plan(g, (0, 0), (12, 12), "apf")
    assert r.found and min_clearance(r.path, g) > 0.0


def test_collision_is_reported_not_hidden():
    # overwhelming attraction drives the point into the wall between start and goal
    occ = np.zeros((9, 9), dtype=bool)
    occ[4, :] = True
    occ[4, 0] = False
    g = GridMap(occ)
    params = APFParams(k_att=100.0, k_rep=0.01)
    r = plan(g, (4, 1), (4, 7), "apf", params=params)
    assert not r.found and r.info["reason"] == "collision"


def test_dynamic_circles_repel():
    g = GridMap(np.zeros((11, 21), dtype=bool))
    r = plan(g, (0, 5), (20, 5), "apf", obstacles=[(10, 5.3, 0.5)])
    assert r.found
    assert min_clearance(r.path, None, [(10, 5.3, 0.5)]) > 0.0


def test_iteration_budget_is_respected():
    g = GridMap(np.zeros((20, 20), dtype=bool))
    r = plan(g, (0, 0), (19, 19), "apf", max_expansions=10)
    assert not r.found and r.info["reason"] == "iteration-cap"


@pytest.mark.parametrize("bad", [dict(k_att=0), dict(k_rep=-1), dict(influence_cells=math.nan),
                                 dict(step_cells=0), dict(max_iterations=0),
                                 dict(max_iterations=2.5), dict(robot_radius_cells=-0.1)])
def test_params_are_validated(bad):
    with pytest.raises(ValueError):
        APFParams(**bad)


def test_params_type_is_checked():
    g = GridMap(np.zeros((3, 3), dtype=bool))
    with pytest.raises(TypeError):
        plan(g, (0, 0), (2, 2), "apf", params=object())

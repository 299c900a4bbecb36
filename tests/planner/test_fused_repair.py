"""Path repair of `FusedPlanner`: a blocked global path is searched again only in a window round
the blocked stretch, and the full global search still runs (and still proves "unreachable")
when the window cannot get round."""

import numpy as np
import pytest

from planner import GridMap
from planner.astar import grid_path_valid
from planner.fused import FusedParams, FusedPlanner, inflate, reinflate
from planner.metrics import min_clearance
from planner.result import path_length

#: a repaired path rejoins the old one a fixed distance past the blockage, where the full
#: search may rejoin later: it is allowed to be this much longer than the full replan's
#: (measured on the wall case: 0.7 % shorter to 0.5 % longer; the full search minimises the
#: contour-weighted cost, not the length)
REPAIR_LENGTH_RATIO = 1.05


def _search_grid(params: FusedParams, occ: np.ndarray) -> GridMap:
    """The occupancy the global search sees (the planner's inflation of `occ`)."""
    clearance = max(params.inflation_cells, params.robot_radius_cells) \
        + params.apf.safety_margin_cells
    return GridMap(inflate(occ, clearance))


def _common_suffix(a: np.ndarray, b: np.ndarray) -> int:
    n = 0
    while n < min(len(a), len(b)) and np.array_equal(a[len(a) - 1 - n], b[len(b) - 1 - n]):
        n += 1
    return n


def _planner_on(occ, start, goal, params):
    planner = FusedPlanner(GridMap(occ), goal, params)
    first = planner.update((*start, 0.0), [], 0.0)
    assert first.found and first.info["global"] == "full"
    return planner, first


@pytest.mark.parametrize("robot_r", [0.0, 0.3, 1.0])
def test_a_wall_across_a_straight_path_is_repaired_locally(robot_r):
    params = FusedParams(robot_radius_cells=robot_r, inflation_cells=robot_r)
    occ = np.zeros((40, 120), dtype=bool)
    start, goal = (5.0, 20.0), (115.0, 20.0)
    planner, first = _planner_on(occ, start, goal, params)
    old = first.global_points
    assert np.all(old[:, 1] == 20.0)                  # the straight line
    occ2 = occ.copy()
    occ2[14:27, 30] = True                             # a wall of 13 cells across it
    planner.set_grid(GridMap(occ2))
    route = planner.update((*start, 0.0), [], 0.1)
    assert route.found and route.reason == "blocked" and route.replanned_global
    assert route.info["global"] == "repaired" and route.info["repair"] == "repaired"
    new = route.global_points
    # a legal 8-connected walk on what the search sees (no blocked cell, no corner cut)
    assert grid_path_valid(_search_grid(params, occ2), new)
    assert grid_path_valid(GridMap(occ2), new)
    assert new[0].tolist() == [5.0, 20.0] and new[-1].tolist() == [115.0, 20.0]
    # it rejoins the old path past the wall by at least repair_rejoin_cells, and keeps the
    # old path from there on
    m = _common_suffix(new, old)
    rejoin = new[len(new) - m]
    assert rejoin[1] == 20.0 and rejoin[0] >= 30 + params.repair_rejoin_cells
    assert m >= 115 - 60 and not np.array_equal(new[len(new) - m - 1], old[len(old) - m - 1])
    # no longer than the full replan by more than the stated ratio
    full = FusedPlanner(GridMap(occ2), goal, params).update((*start, 0.0), [], 0.0)
    assert full.found and full.info["global"] == "full"
    assert path_length(new) <= REPAIR_LENGTH_RATIO * path_length(full.global_points)
    # the route driven keeps the robot radius
    assert min_clearance(route.points, GridMap(occ2)) >= robot_r - 1e-9
    # the next cycle reuses the repaired path
    again = planner.update((5.2, 20.1, 0.0), [], 0.2)
    assert again.found and again.info["global"] == "kept" and not again.replanned_global
    assert np.array_equal(again.global_points, new)


def test_a_repair_window_at_the_map_border_stays_on_the_map():
    params = FusedParams(robot_radius_cells=1.0, inflation_cells=1.0)
    occ = np.zeros((30, 90), dtype=bool)
    start, goal = (3.0, 1.0), (85.0, 1.0)              # one cell from the bottom edge
    planner, first = _planner_on(occ, start, goal, params)
    occ2 = occ.copy()
    occ2[0:6, 20] = True                               # a wall standing on the border
    planner.set_grid(GridMap(occ2))
    route = planner.update((*start, 0.0), [], 0.1)
    assert route.found and route.info["global"] == "repaired"
    new = route.global_points
    assert grid_path_valid(_search_grid(params, occ2), new)
    assert new[:, 1].max() >= 6 + 1                    # over the wall's top, with clearance
    assert _common_suffix(new, first.global_points) > 0


def test_a_blockage_the_window_cannot_pass_falls_back_to_the_full_search():
    params = FusedParams(repair_pad_cells=10)
    occ = np.zeros((100, 60), dtype=bool)
    start, goal = (5.0, 10.0), (55.0, 10.0)
    planner, first = _planner_on(occ, start, goal, params)
    occ2 = occ.copy()
    occ2[0:80, 25] = True                              # the only way round is 70 cells up
    planner.set_grid(GridMap(occ2))
    route = planner.update((*start, 0.0), [], 0.1)
    assert route.found and route.reason == "blocked" and route.replanned_global
    assert route.info["global"] == "full"
    assert route.info["repair"].startswith("window search")
    new = route.global_points
    assert grid_path_valid(_search_grid(params, occ2), new)
    assert new[:, 1].max() >= 80                       # the far way round the wall's end


def test_a_blockage_that_cuts_the_goal_off_is_still_unreachable():
    occ = np.zeros((40, 200), dtype=bool)
    start, goal = (5.0, 20.0), (195.0, 20.0)
    planner, _ = _planner_on(occ, start, goal, FusedParams())
    occ2 = occ.copy()
    occ2[:, 30] = True                                 # a wall across the whole map
    planner.set_grid(GridMap(occ2))
    route = planner.update((*start, 0.0), [], 0.1)
    assert not route.found and route.reason == "unreachable" and route.replanned_global
    assert route.info["global"] == "full" and route.info["repair"].startswith("window search")


def test_repair_off_runs_the_full_search():
    occ = np.zeros((40, 120), dtype=bool)
    params = FusedParams(repair=False)
    planner, _ = _planner_on(occ, (5.0, 20.0), (115.0, 20.0), params)
    occ2 = occ.copy()
    occ2[14:27, 30] = True
    planner.set_grid(GridMap(occ2))
    route = planner.update((5.0, 20.0, 0.0), [], 0.1)
    assert route.found and route.info["global"] == "full" and "repair" not in route.info


def test_a_blockage_near_the_goal_falls_back_to_the_full_search():
    occ = np.zeros((40, 60), dtype=bool)
    start, goal = (5.0, 20.0), (55.0, 20.0)
    planner, _ = _planner_on(occ, start, goal, FusedParams())
    occ2 = occ.copy()
    occ2[15:26, 50] = True                             # 5 cells before the goal
    planner.set_grid(GridMap(occ2))
    route = planner.update((*start, 0.0), [], 0.1)
    assert route.found and route.info["global"] == "full"
    assert route.info["repair"] == "the rejoin point would be the goal"


@pytest.mark.parametrize("field,value", [("repair_pad_cells", 0), ("repair_pad_cells", 2.5),
                                         ("repair_rejoin_cells", -1.0)])
def test_repair_params_are_checked(field, value):
    with pytest.raises(ValueError, match=field):
        FusedParams(**{field: value})


def test_reinflate_of_a_changed_patch_equals_inflating_the_whole_map():
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(200):
        h, w = (int(v) for v in rng.integers(20, 100, 2))
        old = rng.random((h, w)) < rng.uniform(0.0, 0.15)
        new = old.copy()
        bh, bw = (int(v) for v in rng.integers(1, 9, 2))
        y, x = int(rng.integers(0, h)), int(rng.integers(0, w))   # patches at the border too
        new[y:y + bh, x:x + bw] = rng.random(new[y:y + bh, x:x + bw].shape) < 0.5
        r = float(rng.uniform(0.6, 4.0))
        out = reinflate(inflate(old, r), old, new, r)
        if out is not None:
            checked += 1
            assert np.array_equal(out, inflate(new, r))
    assert checked >= 150


def test_reinflate_leaves_large_changes_to_a_full_inflate():
    old = np.zeros((30, 30), dtype=bool)
    new = old.copy()
    new[2, 2] = new[27, 27] = True                     # the box spans the map
    assert reinflate(inflate(old, 1.5), old, new, 1.5) is None
    small = old.copy()
    small[15, 15] = True
    assert np.array_equal(reinflate(inflate(old, 1.5), old, small, 1.5), inflate(small, 1.5))

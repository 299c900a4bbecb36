"""RRT baseline: hand-checked edge walks, validity, determinism, statistics over seeds."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import GridMap, plan
from planner.astar import grid_path_valid, solve_astar
from planner.rrt import RRTParams, densify, segment_walk


def _walk(free, a, b):
    buf = np.empty((64, 2), dtype=np.int64)
    n = segment_walk(free, float(a[0]), float(a[1]), float(b[0]), float(b[1]), buf)
    return None if n < 0 else [tuple(c) for c in buf[:n].tolist()]


@pytest.fixture(scope="module")
def paper_cases():
    """(name, grid, start, goal) of every paper map in `planner.scenarios`."""
    from planner.scenarios import SCENARIOS

    return [(name, sc.grid, tuple(sc.start), tuple(sc.goal)) for name, sc in SCENARIOS.items()]


def test_segment_walk_hand_checked():
    free = np.ones((5, 5), dtype=bool)
    assert _walk(free, (0, 0), (3, 0)) == [(0, 0), (1, 0), (2, 0), (3, 0)]
    # exactly through corners: the x-side cell is listed, the y-side cell is checked
    assert _walk(free, (0, 0), (2, 2)) == [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2)]
    # a shallow segment from (0,0) to (2,1) crosses x=0.5 at y=0.25 and y=0.5 at x=1
    assert _walk(free, (0, 0), (2, 1)) == [(0, 0), (1, 0), (1, 1), (2, 1)]
    free[0, 1] = False  # cell (1, 0)
    assert _walk(free, (0, 0), (1, 1)) is None  # the diagonal would cut the corner of (1, 0)
    assert _walk(free, (0, 0), (0, 3)) == [(0, 0), (0, 1), (0, 2), (0, 3)]
    assert _walk(free, (0, 0), (-1, 0)) is None  # off the map


def test_densify_makes_a_valid_grid_path():
    occ = np.zeros((6, 6), dtype=bool)
    occ[2, 2] = True
    grid = GridMap(occ)
    path = densify(~occ, np.array([[0.0, 0.0], [4.0, 0.5], [4.2, 4.9], [0.0, 5.0]]))
    assert grid_path_valid(grid, path)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (0, 5)


def test_params_are_frozen_and_validated():
    p = RRTParams()
    with pytest.raises(AttributeError):
        p.step_size = 2.0  # type: ignore[misc]
    for bad in ({"step_size": 0}, {"goal_bias": 1.0}, {"goal_bias": -0.1},
                {"goal_tolerance": -1}, {"max_iterations": 0}, {"max_iterations": 2.5}):
        with pytest.raises(ValueError):
            RRTParams(**bad)


def test_walled_off_goal_is_not_found():
    occ = np.zeros((12, 12), dtype=bool)
    occ[6:11, 6] = occ[6:11, 10] = True
    occ[6, 6:11] = occ[10, 6:11] = True
    r = plan(GridMap(occ), (1, 1), (8, 8), algorithm="rrt", seed=3,
             params=RRTParams(max_iterations=2000))
    assert not r.found and len(r.path) == 0 and r.computed == 2000


def test_diagonal_gap_is_not_squeezed_through():
    # the only way through is a diagonal between two blocked cells: forbidden (corner cut)
    occ = np.zeros((8, 8), dtype=bool)
    occ[:, 4] = True
    occ[3, 4] = False  # (4, 3) free ...
    occ[3, 3] = occ[3, 5] = True  # ... but reachable only diagonally
    grid = GridMap(occ)
    r = plan(grid, (0, 0), (7, 7), algorithm="rrt", seed=0, params=RRTParams(max_iterations=3000))
    assert not r.found


def test_same_seed_same_path_and_different_seeds_differ():
    occ = np.zeros((20, 20), dtype=bool)
    occ[3:17, 9] = True
    grid = GridMap(occ)
    a = plan(grid, (1, 10), (18, 10), algorithm="rrt", seed=42)
    b = plan(grid, (1, 10), (18, 10), algorithm="rrt", seed=42)
    assert a.found and np.array_equal(a.path, b.path)
    others = [plan(grid, (1, 10), (18, 10), algorithm="rrt", seed=s).path for s in range(5)]
    assert any(not np.array_equal(a.path, o) for o in others)


def test_success_rate_on_every_paper_map(paper_cases):
    for name, grid, start, goal in paper_cases:
        found = 0
        for seed in range(50):
            r = plan(grid, start, goal, algorithm="rrt", seed=seed)
            if r.found:
                found += 1
                assert grid_path_valid(grid, r.path), (name, seed)
                assert tuple(r.path[0]) == start and tuple(r.path[-1]) == goal
                assert r.length >= np.hypot(goal[0] - start[0], goal[1] - start[1]) - 1e-9
        assert found >= 48, f"{name}: RRT found {found}/50"


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.4))
def test_random_maps_give_valid_paths_or_found_false(map_seed, density):
    rng = np.random.default_rng(map_seed)
    occ = rng.random((12, 15)) < density
    occ[0, 0] = occ[11, 14] = False
    grid = GridMap(occ)
    r = plan(grid, (0, 0), (14, 11), algorithm="rrt", seed=map_seed,
             params=RRTParams(max_iterations=3000))
    exists = solve_astar(grid, (0, 0), (14, 11), obstacles=[], seed=None, should_stop=None,
                         max_expansions=None, params=None).found
    if r.found:
        assert exists and grid_path_valid(grid, r.path)
    else:
        assert len(r.path) == 0

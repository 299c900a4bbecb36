"""Ant colony baseline: validity, determinism, dead ends, statistics over seeds."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import GridMap, plan
from planner.aco import ACOParams
from planner.astar import grid_path_valid, solve_astar


@pytest.fixture(scope="module")
def paper_cases():
    """(name, grid, start, goal) of every paper map in `planner.scenarios`."""
    from planner.scenarios import SCENARIOS

    return [(name, sc.grid, tuple(sc.start), tuple(sc.goal)) for name, sc in SCENARIOS.items()]


def test_params_are_frozen_and_validated():
    p = ACOParams()
    with pytest.raises(AttributeError):
        p.rho = 0.5  # type: ignore[misc]
    for bad in ({"n_ants": 0}, {"n_iterations": 1.5}, {"alpha": -1}, {"beta": float("nan")},
                {"rho": 0}, {"rho": 1.5}, {"q": 0}, {"tau0": -1}, {"max_steps": -1}):
        with pytest.raises(ValueError):
            ACOParams(**bad)


def test_open_map_finds_the_straight_diagonal():
    grid = GridMap(np.zeros((10, 10), dtype=bool))
    r = plan(grid, (0, 0), (9, 9), algorithm="aco", seed=1)
    # with beta=4 on an open map the heuristic pulls every ant down the diagonal
    assert r.found and r.length == pytest.approx(9 * np.sqrt(2))
    assert grid_path_valid(grid, r.path)


def test_walled_off_goal_is_not_found():
    occ = np.zeros((12, 12), dtype=bool)
    occ[6:11, 6] = occ[6:11, 10] = True
    occ[6, 6:11] = occ[10, 6:11] = True
    r = plan(GridMap(occ), (1, 1), (8, 8), algorithm="aco", seed=3,
             params=ACOParams(n_ants=5, n_iterations=5))
    assert not r.found and len(r.path) == 0 and r.info["iterations"] == 5


def test_no_corner_cutting_through_a_diagonal_gap():
    occ = np.zeros((6, 6), dtype=bool)
    occ[:, 3] = True
    occ[2, 3] = False
    occ[2, 2] = occ[2, 4] = True  # (3, 2) is reachable only by cutting corners
    r = plan(GridMap(occ), (0, 0), (5, 5), algorithm="aco", seed=0,
             params=ACOParams(n_ants=10, n_iterations=5))
    assert not r.found


def test_same_seed_same_path():
    occ = np.zeros((20, 20), dtype=bool)
    occ[3:17, 9] = True
    grid = GridMap(occ)
    a = plan(grid, (1, 10), (18, 10), algorithm="aco", seed=7)
    b = plan(grid, (1, 10), (18, 10), algorithm="aco", seed=7)
    assert a.found and np.array_equal(a.path, b.path) and a.length == b.length


def test_success_rate_on_every_paper_map(paper_cases):
    for name, grid, start, goal in paper_cases:
        optimal = solve_astar(grid, start, goal, obstacles=[], seed=None, should_stop=None,
                              max_expansions=None, params=None).length
        found = 0
        for seed in range(50):
            r = plan(grid, start, goal, algorithm="aco", seed=seed)
            if r.found:
                found += 1
                assert grid_path_valid(grid, r.path), (name, seed)
                assert tuple(r.path[0]) == start and tuple(r.path[-1]) == goal
                assert len({tuple(c) for c in r.path.tolist()}) == len(r.path)  # tabu: no revisit
                assert r.length >= optimal - 1e-9
        assert found >= 48, f"{name}: ACO found {found}/50"


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.4))
def test_random_maps_give_valid_paths_or_found_false(map_seed, density):
    rng = np.random.default_rng(map_seed)
    occ = rng.random((12, 15)) < density
    occ[0, 0] = occ[11, 14] = False
    grid = GridMap(occ)
    r = plan(grid, (0, 0), (14, 11), algorithm="aco", seed=map_seed,
             params=ACOParams(n_ants=10, n_iterations=10))
    exists = solve_astar(grid, (0, 0), (14, 11), obstacles=[], seed=None, should_stop=None,
                         max_expansions=None, params=None).found
    if r.found:
        assert exists and grid_path_valid(grid, r.path)
    else:
        assert len(r.path) == 0

"""Exactness, validity and budgets of the grid searches (astar, bidirectional-astar, jps,
improved-astar, weighted-contour-astar)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planner import (GoalOccupied, GoalOutOfBounds, GridMap, StartOccupied, StartOutOfBounds,
                     plan)
from planner.astar import (PAPER_PARAMS, STOP_POLL_EXPANSIONS, AStarParams, cost_units,
                           grid_path_valid, row_of)
from planner.improved_astar import ImprovedAStarParams, WeightedContourParams
from planner.scenarios import SCENARIOS

EXACT = ("astar", "bidirectional-astar", "jps")
ALL_GRID = EXACT + ("improved-astar", "weighted-contour-astar")
MAPS_DIR = Path(__file__).resolve().parents[2] / ".." / "shared" / "maps"


def oracle_distances(occ: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Dijkstra (scipy.sparse.csgraph) distances [row, col] from `start` on the same graph:
    8 moves, costs 1 / sqrt 2, a diagonal needs both orthogonal neighbours free."""
    h, w = occ.shape
    free = ~occ
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    for dx, dy in [(1, 0), (0, 1), (1, 1), (1, -1)]:
        ys, xs = np.mgrid[0:h, 0:w]
        nx, ny = xs + dx, ys + dy
        ok = (nx >= 0) & (nx < w) & (ny >= 0) & (ny < h)
        ok &= free & free[np.clip(ny, 0, h - 1), np.clip(nx, 0, w - 1)]
        if dx and dy:
            ok &= free[ys, np.clip(nx, 0, w - 1)] & free[np.clip(ny, 0, h - 1), xs]
        a, b = idx[ok], idx[ny[ok], nx[ok]]
        c = math.sqrt(2) if dx and dy else 1.0
        rows += [a, b]
        cols += [b, a]
        vals += [np.full(a.size, c), np.full(a.size, c)]
    graph = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(h * w, h * w)).tocsr()
    return dijkstra(graph, indices=start[1] * w + start[0]).reshape(h, w)


def _random_case(rng):
    h, w = int(rng.integers(2, 28)), int(rng.integers(2, 28))
    density = float(rng.uniform(0.0, 0.45))
    occ = rng.random((h, w)) < density
    free = np.argwhere(~occ)
    if len(free) == 0:
        occ[0, 0] = False
        free = np.argwhere(~occ)
    (sy, sx), (gy, gx) = free[rng.integers(len(free))], free[rng.integers(len(free))]
    return occ, (int(sx), int(sy)), (int(gx), int(gy))


def test_exact_searches_match_dijkstra_oracle_on_random_maps():
    rng = np.random.default_rng(20240601)
    found_count = 0
    for _ in range(300):
        occ, s, t = _random_case(rng)
        grid = GridMap(occ)
        want = oracle_distances(occ, s)[t[1], t[0]]
        for alg in EXACT:
            r = plan(grid, s, t, algorithm=alg)
            assert r.found == math.isfinite(want), (alg, s, t)
            if r.found:
                assert r.length == pytest.approx(want, abs=1e-9), (alg, s, t)
                assert grid_path_valid(grid, r.path)
                assert tuple(r.path[0]) == s and tuple(r.path[-1]) == t
        r = plan(grid, s, t, algorithm="astar", params=PAPER_PARAMS)  # the paper's Euclidean
        assert r.found == math.isfinite(want)
        if r.found:
            assert r.length == pytest.approx(want, abs=1e-9)
            assert r.info["cost"] == pytest.approx(want, abs=1e-6)
        found_count += math.isfinite(want)
    assert 100 < found_count < 300  # both outcomes were exercised


def test_improved_and_weighted_are_valid_and_complete_on_random_maps():
    rng = np.random.default_rng(7)
    for _ in range(300):
        occ, s, t = _random_case(rng)
        grid = GridMap(occ)
        want = oracle_distances(occ, s)[t[1], t[0]]
        for alg, params in (("improved-astar", None),
                            ("improved-astar", ImprovedAStarParams(influence_radius=4.0)),
                            ("weighted-contour-astar", WeightedContourParams(weight=2.0))):
            r = plan(grid, s, t, algorithm=alg, params=params)
            assert r.found == math.isfinite(want), (alg, s, t)
            if r.found:
                assert grid_path_valid(grid, r.path), (alg, s, t)
                assert tuple(r.path[0]) == s and tuple(r.path[-1]) == t
                assert r.length >= want - 1e-9
            else:
                assert len(r.path) == 0 and r.length == math.inf


def _scen_sample(map_path: Path, k: int, seed: int):
    lines = map_path.with_name(map_path.name + ".scen").read_text().splitlines()[1:]
    rng = np.random.default_rng(seed)
    picked = rng.choice(len(lines), size=min(k, len(lines)), replace=False)
    for i in picked:
        p = lines[i].split("\t")
        yield (int(p[4]), int(p[5])), (int(p[6]), int(p[7])), float(p[8])


@pytest.mark.skipif(not MAPS_DIR.is_dir(), reason=f"MovingAI maps not found at {MAPS_DIR}")
@pytest.mark.parametrize("map_name", sorted(p.name for p in MAPS_DIR.glob("*.map"))
                         if MAPS_DIR.is_dir() else ["none"])
def test_exact_searches_match_scen_optimal_lengths(map_name):
    map_path = MAPS_DIR / map_name
    grid = GridMap.load(map_path)
    for s, t, opt in _scen_sample(map_path, 8, seed=len(map_name)):
        for alg in EXACT:
            r = plan(grid, s, t, algorithm=alg)
            assert r.found, (alg, s, t)
            assert abs(r.length - opt) <= 1e-4, (alg, s, t, r.length, opt)
        assert grid_path_valid(grid, r.path)


def test_fig11_improved_computes_fewer_nodes_than_traditional():
    sc = SCENARIOS["paper-fig11"]
    trad = plan(sc.grid, sc.start, sc.goal, algorithm="astar", params=PAPER_PARAMS)
    imp = plan(sc.grid, sc.start, sc.goal, algorithm="improved-astar")
    assert trad.found and imp.found
    assert imp.computed < trad.computed
    assert grid_path_valid(sc.grid, imp.path)


def test_improved_astar_keeps_off_obstacle_edges_in_a_wide_gap():
    # a 5-cell gap (rows 4..8) between two walls: A* hugs a wall (row 4), improved A* keeps
    # off the rows touching the walls (heights 5 at radius 2) and passes at height 0
    occ = np.zeros((13, 20), dtype=bool)
    occ[:4, 8:12] = True
    occ[9:, 8:12] = True
    grid = GridMap(occ)
    imp = plan(grid, (0, 2), (19, 2), algorithm="improved-astar")
    in_gap = imp.path[(imp.path[:, 0] >= 8) & (imp.path[:, 0] <= 11)]
    assert len(in_gap) and np.all((in_gap[:, 1] >= 5) & (in_gap[:, 1] <= 7))
    trad = plan(grid, (0, 2), (19, 2), algorithm="astar")
    trad_gap = trad.path[(trad.path[:, 0] >= 8) & (trad.path[:, 0] <= 11)]
    assert np.all(trad_gap[:, 1] == 4)  # the wall-hugging row


def test_start_equals_goal():
    grid = GridMap(np.zeros((3, 3), dtype=bool))
    for alg in ALL_GRID:
        r = plan(grid, (1, 1), (1, 1), algorithm=alg)
        assert r.found and r.length == 0.0 and r.path.tolist() == [[1.0, 1.0]]


def test_corner_cutting_is_refused():
    # the only way from (0, 0) to (1, 1) is the diagonal between two blocked cells: no path
    occ = np.array([[False, True], [True, False]])
    grid = GridMap(occ)
    for alg in ALL_GRID:
        assert not plan(grid, (0, 0), (1, 1), algorithm=alg).found


def test_hand_checked_lengths_and_counts():
    grid = GridMap(np.zeros((5, 5), dtype=bool))
    r = plan(grid, (0, 0), (4, 4), algorithm="astar")
    assert r.length == pytest.approx(4 * math.sqrt(2))
    assert r.expanded == 5  # straight down the diagonal, ties broken toward larger g
    assert plan(grid, (0, 0), (4, 4), algorithm="astar", params=PAPER_PARAMS).expanded == 5
    r = plan(grid, (0, 0), (4, 1), algorithm="jps")
    assert r.length == pytest.approx(3 + math.sqrt(2))
    assert len(r.path) == 5


def test_budgets_end_the_search():
    occ = np.random.default_rng(3).random((120, 120)) < 0.2  # many jump points for jps too
    occ[:, 60] = True  # a wall splits the map: the goal is unreachable, each half is large
    occ[0, 0] = occ[100, 101] = False
    grid = GridMap(occ)
    for alg in ("astar", "bidirectional-astar", "jps", "improved-astar",
                "weighted-contour-astar"):
        r = plan(grid, (0, 0), (101, 100), algorithm=alg, max_expansions=50)
        assert not r.found and r.info["reason"] == "max_expansions", alg
        assert r.expanded <= 50 + 1
        assert plan(grid, (0, 0), (101, 100), algorithm=alg, max_expansions=50.0).expanded \
            == r.expanded  # a float budget is accepted as its integer
        calls = []
        r = plan(grid, (0, 0), (101, 100), algorithm=alg,
                 should_stop=lambda: calls.append(1) or True)
        if r.info["reason"] == "no path":  # finished within the first poll interval
            assert alg == "jps" and r.expanded < STOP_POLL_EXPANSIONS and not calls
        else:
            assert not r.found and r.info["reason"] == "stopped", alg
            assert len(calls) == 1
        assert plan(grid, (0, 0), (101, 100), algorithm=alg).info["reason"] == "no path"


def test_bad_points_raise_typed_errors_naming_the_point():
    occ = np.zeros((4, 5), dtype=bool)
    occ[2, 3] = True
    grid = GridMap(occ)
    with pytest.raises(StartOutOfBounds, match=r"\(7, 1\)"):
        plan(grid, (7, 1), (0, 0))
    with pytest.raises(GoalOutOfBounds, match=r"\(0, -3\)"):
        plan(grid, (0, 0), (0, -3))
    with pytest.raises(StartOccupied, match=r"\(3, 2\)"):
        plan(grid, (3, 2), (0, 0), algorithm="improved-astar")
    with pytest.raises(GoalOccupied, match=r"\(3, 2\)"):
        plan(grid, (0, 0), (3, 2), algorithm="bidirectional-astar")


def test_params_are_validated():
    with pytest.raises(ValueError):
        AStarParams(heuristic="manhattan")
    with pytest.raises(ValueError):
        ImprovedAStarParams(influence_radius=0)
    with pytest.raises(ValueError):
        WeightedContourParams(weight=-1)
    grid = GridMap(np.zeros((3, 3), dtype=bool))
    with pytest.raises(TypeError):
        plan(grid, (0, 0), (2, 2), algorithm="astar", params=ImprovedAStarParams())


def test_grid_path_valid_hand_cases():
    occ = np.zeros((3, 3), dtype=bool)
    occ[1, 1] = True
    grid = GridMap(occ)
    assert grid_path_valid(grid, [(0, 0), (1, 0), (2, 0), (2, 1)])
    assert not grid_path_valid(grid, [(0, 0), (1, 1)])          # blocked cell
    assert not grid_path_valid(grid, [(1, 0), (2, 1)])          # cuts the corner of (1, 1)
    assert not grid_path_valid(grid, [(0, 0), (2, 0)])          # not a neighbour step
    assert not grid_path_valid(grid, [(0, 0), (0, 0)])          # no move
    assert not grid_path_valid(grid, [(0, 0), (-1, 0)])         # off the map
    assert not grid_path_valid(grid, [(0, 0.5)])                # not a cell
    assert not grid_path_valid(grid, [])


def test_weighted_contour_with_zero_weight_is_astar():
    sc = SCENARIOS["paper-fig12a"]
    a = plan(sc.grid, sc.start, sc.goal, algorithm="astar")
    w = plan(sc.grid, sc.start, sc.goal, algorithm="weighted-contour-astar",
             params=WeightedContourParams(weight=0.0))
    assert w.length == pytest.approx(a.length)
    w2 = plan(sc.grid, sc.start, sc.goal, algorithm="weighted-contour-astar",
              params=WeightedContourParams(weight=3.0))
    assert w2.length >= a.length - 1e-9


def test_every_paper_scenario_is_solvable_by_every_grid_search():
    for name, sc in SCENARIOS.items():
        assert sc.grid.is_free(*sc.start) and sc.grid.is_free(*sc.goal), name
        lengths = {}
        for alg in ALL_GRID:
            r = plan(sc.grid, sc.start, sc.goal, algorithm=alg)
            assert r.found and grid_path_valid(sc.grid, r.path), (name, alg)
            lengths[alg] = r.length
        assert lengths["astar"] == pytest.approx(lengths["jps"])
        assert lengths["astar"] == pytest.approx(lengths["bidirectional-astar"])
        assert lengths["improved-astar"] >= lengths["astar"] - 1e-9


def test_astar_defaults_to_octile_and_the_paper_baseline_stays_euclidean():
    assert AStarParams().heuristic == "octile" and PAPER_PARAMS.heuristic == "euclidean"
    assert WeightedContourParams().heuristic == "octile"
    sc = SCENARIOS["paper-fig11"]
    octile = plan(sc.grid, sc.start, sc.goal, algorithm="astar")
    euclid = plan(sc.grid, sc.start, sc.goal, algorithm="astar", params=PAPER_PARAMS)
    assert octile.length == pytest.approx(euclid.length)
    # the tighter heuristic expands fewer nodes; the paper's Fig. 11 count stays Euclidean's
    assert octile.expanded < euclid.expanded
    assert euclid.computed == 198


def test_ties_on_an_open_plateau_walk_straight_to_the_goal():
    # on an empty map every cell of the start-goal parallelogram has f equal to the optimum;
    # exact (integer) ties broken toward the larger g expand only the cells of one path
    grid = GridMap(np.zeros((60, 90), dtype=bool))
    r = plan(grid, (0, 0), (89, 37), algorithm="astar")
    assert r.length == pytest.approx(52 + 37 * math.sqrt(2))
    assert r.expanded == 90
    w = plan(grid, (0, 0), (89, 37), algorithm="weighted-contour-astar")
    assert w.expanded == 90 and w.length == pytest.approx(r.length)


def test_integer_costs_are_exact_and_the_ceiling_diagonal_is_not_shorter():
    unit, diag = cost_units(514 * 514)
    assert unit == 1 << 32 and diag >= math.sqrt(2) * unit and diag - math.sqrt(2) * unit < 1
    small_unit, _ = cost_units(10, max_factor=1e17)  # huge weights shrink the unit
    assert 1 <= small_unit < unit
    with pytest.raises(ValueError):
        cost_units(10 ** 6, max_factor=1e300)


def test_exact_on_large_maps_across_resumes_and_growth(monkeypatch):
    # polling `should_stop` every STOP_POLL_EXPANSIONS splits the search into resumed chunks;
    # an open map under the Euclidean heuristic outgrows the open list's first arrays
    import planner.astar as astar_module

    grows = []
    grow = astar_module.SearchState.grow
    monkeypatch.setattr(astar_module.SearchState, "grow",
                        lambda self: grows.append(1) or grow(self))
    rng = np.random.default_rng(11)
    occ = rng.random((160, 160)) < 0.25
    occ[0, 0] = occ[159, 159] = False
    open_occ = np.zeros((160, 160), dtype=bool)
    for grid_occ, goal, params in ((occ, (159, 159), None), (open_occ, (159, 100), PAPER_PARAMS)):
        grid = GridMap(grid_occ)
        want = oracle_distances(grid_occ, (0, 0))[goal[1], goal[0]]
        assert math.isfinite(want)
        whole = plan(grid, (0, 0), goal, algorithm="astar", params=params)
        polled = plan(grid, (0, 0), goal, algorithm="astar", params=params,
                      should_stop=lambda: False)
        for r in (whole, polled):
            assert r.found and r.length == pytest.approx(want, abs=1e-9)
            assert grid_path_valid(grid, r.path)
        assert whole.expanded == polled.expanded and np.array_equal(whole.path, polled.path)
        assert whole.expanded > STOP_POLL_EXPANSIONS  # the polled run did resume
    assert grows  # the open list did grow


def test_weighted_contour_with_a_huge_weight_is_still_valid_and_complete():
    sc = SCENARIOS["paper-fig12b"]
    a = plan(sc.grid, sc.start, sc.goal, algorithm="astar")
    for weight in (1e3, 1e9):
        w = plan(sc.grid, sc.start, sc.goal, algorithm="weighted-contour-astar",
                 params=WeightedContourParams(weight=weight))
        assert w.found and grid_path_valid(sc.grid, w.path)
        assert w.length >= a.length - 1e-9


def test_row_of_is_the_exact_integer_quotient():
    # every multiple of the width and its neighbours, small and huge widths, up to near 2^51
    for w in (1, 3, 7, 514, 1023, 65537, 2 ** 25 + 1):
        inv = 1.0 / w
        ks = np.unique(np.concatenate([np.arange(0, 2000), np.array([2 ** 51 // w - 1])]))
        for k in ks:
            for v in (k * w - 1, k * w, k * w + 1, k * w + w - 1):
                if 0 <= v < 2 ** 51:
                    assert row_of(int(v), inv) == v // w, (v, w)

"""Dynamic obstacles: parsing and the seeded generator of the paper's 20 random obstacles."""

import math

import numpy as np
import pytest

from planner import GridMap
from planner.obstacles import DynamicObstacle, obstacle_array, parse_obstacles, random_obstacles


def test_parse_forms_and_array():
    obs = parse_obstacles([(1, 2, 0.5), (3, 4, 0.25, 1.0, -1.0),
                           {"x": 5, "y": 6, "radius": 1}, DynamicObstacle(7, 8, 0.1)])
    assert obs[0] == DynamicObstacle(1.0, 2.0, 0.5, 0.0, 0.0)
    assert (obs[1].vx, obs[1].vy) == (1.0, -1.0)
    assert obs[2].radius == 1.0 and obs[3].x == 7.0
    arr = obstacle_array(obs)
    assert arr.shape == (4, 5) and arr[1, 4] == -1.0
    assert obstacle_array(None).shape == (0, 5)
    assert obstacle_array(np.array([[1.0, 2.0, 0.5]])).tolist() == [[1.0, 2.0, 0.5, 0.0, 0.0]]


@pytest.mark.parametrize("bad", [(1, 2), (1, 2, 3, 4), (1, 2, -1), (1, math.nan, 1),
                                 "abc", {"x": 1, "y": 2}])
def test_parse_refuses_bad_items(bad):
    with pytest.raises(ValueError):
        parse_obstacles([bad])


def test_motion():
    o = DynamicObstacle(1.0, 1.0, 0.5, 2.0, -1.0).at(0.5)
    assert (o.x, o.y, o.radius) == (2.0, 0.5, 0.5)


def test_random_obstacles_are_seeded_free_and_away():
    occ = np.zeros((20, 20), dtype=bool)
    occ[5:15, 10] = True
    grid = GridMap(occ)
    start, goal = (1, 1), (18, 18)
    a = random_obstacles(grid, 20, seed=4, keep_away=[start, goal], speed=0.5)
    b = random_obstacles(grid, 20, seed=4, keep_away=[start, goal], speed=0.5)
    c = random_obstacles(grid, 20, seed=5, keep_away=[start, goal], speed=0.5)
    assert a == b and a != c and len(a) == 20
    cells = {(o.x, o.y) for o in a}
    assert len(cells) == 20
    for o in a:
        assert grid.is_free(o.x, o.y)
        assert math.hypot(o.x - 1, o.y - 1) >= 2.0 and math.hypot(o.x - 18, o.y - 18) >= 2.0
        assert math.isclose(math.hypot(o.vx, o.vy), 0.5)
    # a map with fewer eligible cells gives fewer obstacles
    tiny = GridMap(np.zeros((2, 2), dtype=bool))
    assert len(random_obstacles(tiny, 20, seed=0)) == 4

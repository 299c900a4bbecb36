"""The fused planner: statistics over seeded random maps, the stateful FusedPlanner, the CLI."""

import json
import math

import numpy as np
import pytest

from planner import GridMap, plan
from planner.astar import PAPER_PARAMS
from planner.fused import FusedParams, FusedPlanner, inflate, rasterise
from planner.metrics import min_clearance, total_turning_angle
from planner.obstacles import DynamicObstacle, random_obstacles

ROBOT_R = FusedParams().robot_radius_cells


def random_world(seed: int):
    """A seeded 20x20 map of random boxes, a start and goal >= 10 cells apart, 20 obstacles."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((20, 20), dtype=bool)
    for _ in range(rng.integers(6, 14)):
        w, h = rng.integers(1, 4, size=2)
        x, y = rng.integers(0, 19, size=2)
        occ[y:y + h, x:x + w] = True
    free = np.argwhere(~occ)
    while True:
        a, b = free[rng.choice(len(free), 2, replace=False)]
        if math.hypot(*(a - b)) >= 10:
            break
    grid = GridMap(occ)
    start, goal = (int(a[1]), int(a[0])), (int(b[1]), int(b[0]))
    obs = [o.as_tuple() for o in random_obstacles(grid, 20, seed=seed, keep_away=[start, goal])]
    return grid, start, goal, obs


def test_statistics_over_200_seeded_random_maps():
    reachable = reached = 0
    turning = []          # (raw A*, A* round the same obstacles, fused unfitted, fused)
    for seed in range(200):
        grid, start, goal, obs = random_world(seed)
        blocked = grid.occupied | rasterise(grid.shape, np.array(obs), ROBOT_R)
        # the paper's traditional A* (Euclidean) is the baseline the turning figures compare to
        oracle = plan(GridMap(blocked), start, goal, "astar", params=PAPER_PARAMS)
        raw = plan(grid, start, goal, "astar", params=PAPER_PARAMS)
        r = plan(grid, start, goal, "fused", obstacles=obs)
        if r.found:
            assert r.path[0].tolist() == list(map(float, start))
            assert r.path[-1].tolist() == list(map(float, goal))
            # never within the robot radius of an obstacle it was given, nor of a wall
            assert min_clearance(r.path, None, obs) >= ROBOT_R - 1e-9, seed
            assert min_clearance(r.path, grid) >= ROBOT_R - 1e-9, seed
        if oracle.found:
            reachable += 1
            reached += r.found
            if r.found:
                unfitted = plan(grid, start, goal, "fused", obstacles=obs,
                                params=FusedParams(fit=False))
                turning.append((total_turning_angle(raw.path), total_turning_angle(oracle.path),
                                total_turning_angle(unfitted.path),
                                total_turning_angle(r.path)))
    assert reachable >= 190
    assert reached / reachable >= 0.98
    t = np.array(turning)
    # the fitted route turns less than the raw A* path: on average (measured: -56 %) and in
    # most cases (measured: 82 %; the rest are detours round obstacles the raw path ignores)
    assert t[:, 3].mean() < 0.7 * t[:, 0].mean()
    assert np.median(t[:, 3]) < np.median(t[:, 0])
    assert np.mean(t[:, 3] < t[:, 0]) >= 0.75
    # and than the A* path that avoids the same obstacles (measured: 94 % of cases)
    assert np.mean(t[:, 3] < t[:, 1]) >= 0.85
    # fitting is what smooths the APF's route (measured: -85 %)
    assert t[:, 3].mean() < 0.3 * t[:, 2].mean()


def test_paper_map_with_20_random_obstacles():
    from planner.scenarios import SCENARIOS

    sc = SCENARIOS["paper-fig9"]
    found = 0
    for seed in range(50):
        obs = [o.as_tuple() for o in random_obstacles(sc.grid, 20, seed=seed,
                                                      keep_away=[sc.start, sc.goal])]
        r = plan(sc.grid, sc.start, sc.goal, "fused", obstacles=obs)
        found += r.found
        if r.found:
            assert min_clearance(r.path, sc.grid, obs) >= ROBOT_R - 1e-9
    assert found >= 49


@pytest.mark.parametrize("start,goal", [((2, 0), (2, 14)), ((0, 3), (14, 3)), ((14, 3), (0, 3))])
def test_vertical_and_horizontal_runs_are_straight(start, goal):
    g = GridMap(np.zeros((15, 15), dtype=bool))
    r = plan(g, start, goal, "fused")
    assert r.found and total_turning_angle(r.path) < 1e-6
    assert r.length == pytest.approx(math.dist(start, goal))


def test_goal_next_to_a_wall_and_start_is_goal():
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 6] = True
    occ[0, 6] = False
    g = GridMap(occ)
    r = plan(g, (1, 8), (5, 8), "fused", obstacles=[(3, 7, 0.3)])
    assert r.found and r.path[-1].tolist() == [5.0, 8.0]
    assert min_clearance(r.path, g, [(3, 7, 0.3)]) >= ROBOT_R - 1e-9
    # round the wall's end to the far side, goal against the wall
    r = plan(g, (5, 8), (7, 8), "fused")
    assert r.found and min_clearance(r.path, g) >= ROBOT_R - 1e-9
    s = plan(g, (3, 3), (3, 3), "fused")
    assert s.found and s.path.tolist() == [[3.0, 3.0]] and s.length == 0.0


def test_unreachable_goal_is_found_false():
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 5] = True
    g = GridMap(occ)
    r = plan(g, (1, 1), (8, 8), "fused")
    assert not r.found and r.path.shape == (0, 2)
    planner = FusedPlanner(g, (8, 8))
    route = planner.update((1.0, 1.0, 0.0), [], 3.0)
    assert not route.found and route.reason == "unreachable" and route.stamp_s == 3.0


def test_a_mover_blocking_the_only_corridor_gives_no_route_not_a_collision():
    occ = np.ones((5, 12), dtype=bool)
    occ[2, :] = False
    g = GridMap(occ)
    r = plan(g, (0, 2), (11, 2), "fused", obstacles=[(6.0, 2.0, 0.4)])
    assert not r.found


def test_planner_reuses_its_global_path_and_replans_when_it_must():
    occ = np.zeros((20, 20), dtype=bool)
    occ[5:15, 10] = True
    g = GridMap(occ)
    planner = FusedPlanner(g, (18, 10))
    first = planner.update((1.0, 10.0, 0.0), [], 0.0)
    assert first.found and first.reason == "initial" and first.replanned_global
    assert first.points[0].tolist() == [1.0, 10.0] and first.points[-1].tolist() == [18.0, 10.0]
    second = planner.update((1.5, 10.5, 0.3), [(4.0, 11.0, 0.4, 0.1, 0.0)], 0.1)
    assert second.found and second.reason == "reused" and not second.replanned_global
    assert np.array_equal(second.global_points, first.global_points)
    assert second.points[0].tolist() == [1.5, 10.5] and second.stamp_s == 0.1
    # a new wall across the route blocks it
    occ2 = occ.copy()
    occ2[0:19, 5] = True
    planner.set_grid(g.with_occupied(occ2))
    third = planner.update((1.5, 10.5, 0.0), [], 0.2)
    assert third.found and third.reason == "blocked" and third.replanned_global
    assert min_clearance(third.points, g.with_occupied(occ2)) >= ROBOT_R - 1e-9
    assert third.global_points[:, 1].max() >= 19 - 1e-9       # it goes round the top
    # the same grid again changes nothing
    planner.set_grid(g.with_occupied(occ2))
    assert planner.update((1.5, 10.6, 0.0), [], 0.3).reason == "reused"
    planner.set_goal((18, 2))
    fourth = planner.update((1.5, 10.6, 0.0), [], 0.4)
    assert fourth.reason == "goal-changed" and fourth.points[-1].tolist() == [18.0, 2.0]
    planner.set_grid(GridMap(np.zeros((25, 25), dtype=bool)))
    assert planner.update((1.5, 10.6, 0.0), [], 0.5).reason == "map-changed"
    at = planner.update((18.05, 2.0, 0.0), [], 0.6)
    assert at.found and at.reason == "at-goal"


def test_driving_among_moving_obstacles_keeps_clear_and_arrives():
    arrived = 0
    for seed in range(5):
        grid, start, goal, _ = random_world(seed)
        movers = random_obstacles(grid, 20, seed=seed, speed=0.5, keep_away=[start, goal])
        planner = FusedPlanner(grid, goal)
        pose = np.array(start, dtype=float)
        for k in range(400):
            route = planner.update((pose[0], pose[1], 0.0), movers, 0.1 * k)
            if route.found:
                local = route.points[:route.info["local_points"]]
                assert min_clearance(local, None, movers) >= ROBOT_R - 1e-9
                if route.reason == "at-goal":
                    arrived += 1
                    break
                # drive 0.1 cells along the route (a slow robot between fast cycles)
                seg = np.diff(route.points, axis=0)
                step = np.hypot(*seg.T)
                k0 = int(np.argmax(step > 1e-9))
                pose = route.points[k0] + seg[k0] * min(1.0, 0.1 / step[k0])
            moved = [o.at(0.1) for o in movers]
            # movers stay on the map and out of walls; they stop rather than run into the rover
            movers = [m if grid.is_free(m.x, m.y)
                      and math.dist((m.x, m.y), pose) > m.radius + ROBOT_R + 0.2 else
                      DynamicObstacle(o.x, o.y, o.radius, -o.vx, -o.vy)
                      for o, m in zip(movers, moved)]
    assert arrived >= 4


def test_inflation_and_rasterising():
    occ = np.zeros((15, 15), dtype=bool)
    occ[7, 7] = True
    # distances from cell centres to the blocked square's edge: 0.5 (4-neighbours),
    # 0.707 (diagonal), 1.5, 1.58 (knight moves), 2.12
    def around(r):     # away from the border's own inflation
        return int(inflate(occ, r)[3:12, 3:12].sum())

    assert inflate(occ, 0).sum() == 1 and inflate(occ, 0.5).sum() == 1
    assert around(0.6) == 5 and around(0.8) == 9 and around(1.6) == 21
    # the map border counts as blocked: the outer ring of cells is 0.5 from it
    ring = inflate(np.zeros((5, 5), dtype=bool), 0.6)
    assert ring.sum() == 16 and not ring[1:4, 1:4].any()
    m = rasterise((7, 7), np.array([[3.0, 3.0, 0.5, 0, 0]]), 0.6)
    assert m.sum() == 5 and m[3, 3] and m[3, 4] and not m[4, 4]


@pytest.mark.parametrize("bad", [dict(robot_radius_cells=-1), dict(interval_cells=0),
                                 dict(iteration_k=0), dict(local_window_points=1),
                                 dict(fit_degree=0), dict(apf=object())])
def test_params_are_validated(bad):
    with pytest.raises((ValueError, TypeError)):
        FusedParams(**bad)


def test_params_feed_the_apf():
    p = FusedParams(robot_radius_cells=0.7, interval_cells=3.0, iteration_k=12)
    assert (p.apf.robot_radius_cells, p.apf.interval_cells, p.apf.iteration_k) == (0.7, 3.0, 12)


# --- the CLI (rover_planner/plan_cmd.py, --algorithm and --obstacles) ----------------------
def _main(capsys, argv):
    from rover_planner.cli import main

    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture()
def fig14_map(tmp_path):
    occ = np.zeros((20, 20), dtype=bool)
    for x, y in [(16, 19), (16, 17), (18, 17), (18, 19)]:
        occ[y, x] = True
    path = tmp_path / "fig14.txt"
    path.write_text("\n".join("".join("#" if c else "." for c in row) for row in occ) + "\n")
    return path


def test_cli_local_planners(capsys, fig14_map, tmp_path):
    base = ["plan", "--map", str(fig14_map), "--start", "2,2", "--goal", "17,18", "--json"]
    code, out, _ = _main(capsys, base + ["--algorithm", "apf"])
    assert code == 1 and json.loads(out)["found"] is False
    code, out, _ = _main(capsys, base + ["--algorithm", "improved-apf"])
    data = json.loads(out)
    assert code == 0 and data["found"] and data["path"][-1] == [17.0, 18.0]
    obs = tmp_path / "obs.json"
    obs.write_text(json.dumps([[9, 9, 0.5], [12, 12, 0.4, 0.1, 0.0]]))
    code, out, _ = _main(capsys, base + ["--algorithm", "fused", "--obstacles", str(obs)])
    data = json.loads(out)
    assert code == 0 and data["found"] and data["algorithm"] == "fused"
    assert min_clearance(data["path"], None, [(9, 9, 0.5), (12, 12, 0.4)]) >= ROBOT_R - 1e-9
    bad = tmp_path / "bad.json"
    bad.write_text("[[1, 2]]")
    code, _, err = _main(capsys, base + ["--algorithm", "fused", "--obstacles", str(bad)])
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_a_mover_touching_the_robot_does_not_freeze_it():
    g = GridMap(np.zeros((15, 15), dtype=bool))
    planner = FusedPlanner(g, (13, 7))
    mover = (2.4, 7.0, 0.4)                 # 0.4 from the robot's centre: overlapping
    route = planner.update((2.0, 7.0, 0.0), [mover], 0.0)
    assert route.found and route.points[-1].tolist() == [13.0, 7.0]
    clear = [min_clearance(route.points[k:k + 1], None, [mover]) for k in range(len(route.points))]
    assert clear[0] < ROBOT_R                 # it starts in contact
    assert min(clear[10:]) >= ROBOT_R - 1e-9  # and is out of it within 10 points (2 cells)


def test_companion_scale_robot_among_movers():
    """Quarter-metre cells: a 2.2-cell robot, 1.2-cell movers at 2 cells/s, 80x80 maps (the
    random maps scaled 4x). Every reachable goal is reached; every local route keeps the robot
    radius from the movers whenever the robot itself is clear of them, and from the walls."""
    from rover_planner.bench_fused import _advance

    r_cells = 2.2
    params = FusedParams(robot_radius_cells=r_cells, inflation_cells=r_cells, interval_cells=4.0)
    outcomes = []
    for seed in (0, 1, 4, 5, 7):
        small, s0, t0, _ = random_world(seed)
        grid = GridMap(np.kron(small.occupied, np.ones((4, 4), dtype=bool)))
        start = (s0[0] * 4 + 1.5, s0[1] * 4 + 1.5)
        goal = (t0[0] * 4 + 1.5, t0[1] * 4 + 1.5)
        movers = random_obstacles(grid, 20, seed=seed, radius=1.2, speed=2.0,
                                  keep_away=[start, goal], min_distance=8.0)
        planner = FusedPlanner(grid, goal, params)
        pose = np.array(start)
        outcome = "timeout"
        for k in range(600):
            route = planner.update((pose[0], pose[1], 0.0), movers, 0.1 * k)
            if route.reason in ("unreachable", "at-goal"):
                outcome = route.reason
                break
            if route.found:
                local = route.points[:route.info["local_points"]]
                if min_clearance(local[:1], None, movers) >= r_cells:
                    assert min_clearance(local, None, movers) >= r_cells - 1e-9
                # starts and goals may sit nearer a wall than the radius: no closer than they
                ends = min(min_clearance(local[:1], grid), min_clearance(local[-1:], grid))
                assert min_clearance(local, grid) >= min(r_cells, ends) - 1e-9
                pose = np.array(_advance(route.points, 0.4))
            moved = [o.at(0.1) for o in movers]
            movers = [m if grid.is_free(m.x, m.y)
                      and math.dist((m.x, m.y), pose) > m.radius + r_cells + 0.3 else
                      DynamicObstacle(o.x, o.y, o.radius, -o.vx, -o.vy)
                      for o, m in zip(movers, moved)]
        outcomes.append(outcome)
    # seed 4's only way is a 4-cell gap, narrower than the robot: unreachable, said at once
    assert outcomes == ["at-goal", "at-goal", "unreachable", "at-goal", "at-goal"]


def test_budgets_reach_the_global_search():
    g = GridMap(np.zeros((50, 50), dtype=bool))
    r = plan(g, (0, 0), (49, 49), "fused", max_expansions=5)
    assert not r.found and r.info["reason"] == "max_expansions"
    assert plan(g, (0, 0), (49, 49), "fused").found


def test_a_cycle_does_no_grid_wide_work_unless_the_map_changed(monkeypatch):
    import planner.fused as fused

    calls = {"inflate": 0, "global": 0}
    real_inflate, real_search = fused.inflate, fused._search

    def counting_inflate(*a, **k):
        calls["inflate"] += 1
        return real_inflate(*a, **k)

    def counting_search(occ, start, goal, algorithm, *a, **k):
        if occ.shape == (120, 120):          # the whole map, not a detour's box
            calls["global"] += 1
        return real_search(occ, start, goal, algorithm, *a, **k)

    monkeypatch.setattr(fused, "inflate", counting_inflate)
    monkeypatch.setattr(fused, "_search", counting_search)
    occ = np.zeros((120, 120), dtype=bool)
    occ[20:100, 60] = True
    grid = GridMap(occ)
    planner = FusedPlanner(grid, (110, 60))
    movers = random_obstacles(grid, 20, seed=3, speed=1.0, keep_away=[(5, 60), (110, 60)])
    pose = (5.0, 60.0)
    for k in range(40):
        route = planner.update((*pose, 0.0), movers, 0.1 * k)
        assert route.found
        pose = tuple(route.points[min(2, len(route.points) - 1)])
        movers = [o.at(0.1) for o in movers]
    assert calls == {"inflate": 1, "global": 1}
    planner.set_grid(grid.with_occupied(occ))          # same content: nothing to redo
    planner.update((*pose, 0.0), movers, 5.0)
    assert calls == {"inflate": 1, "global": 1}


def test_prediction_keeps_clear_of_where_a_mover_is_going():
    from planner.fused import predicted

    obs = np.array([[5.0, 5.0, 0.5, 2.0, 0.0], [1.0, 1.0, 0.3, 0.0, 0.0]])
    p = predicted(obs, 1.0, 2)
    # the standing one is not copied; the moving one appears at +1 and +2 cells along x
    assert p[:, :3].tolist() == [[5, 5, 0.5], [1, 1, 0.3], [6, 5, 0.5], [7, 5, 0.5]]
    assert predicted(obs, 0.0, 2) is obs
    # a mover heading across the route: with prediction the route keeps clear of its path
    g = GridMap(np.zeros((15, 21), dtype=bool))
    mover = (10.0, 3.0, 0.5, 0.0, 2.0)            # crosses y = 7 in 2 s
    planner = FusedPlanner(g, (20, 7), FusedParams(predict_s=2.0, predict_steps=4))
    route = planner.update((0.0, 7.0, 0.0), [mover], 0.0)
    assert route.found
    ahead = [(10.0, 3.0 + 2.0 * t, 0.5) for t in (0.5, 1.0, 1.5, 2.0)]
    assert min_clearance(route.points[:route.info["local_points"]], None, ahead) >= ROBOT_R - 1e-9
    with pytest.raises(ValueError):
        FusedParams(predict_s=-1)

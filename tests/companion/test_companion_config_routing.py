"""Config validation (errors name key and line) and route -> waypoints / material change."""

import math

import numpy as np
import pytest

from companion import routing
from companion.config import Config, ConfigError, WorldConfig, config_from_dict, load_config


def test_defaults_are_valid_and_overrides_apply():
    cfg = Config()
    assert cfg.loop.rate_hz == 10.0 and cfg.loop.goal_tolerance_m == 0.5
    c2 = cfg.with_overrides(rate_hz=5.0, goal_tolerance_m=None, auto_arm=True)
    assert c2.loop.rate_hz == 5.0 and c2.loop.goal_tolerance_m == 0.5 and c2.loop.auto_arm


def test_file_errors_name_key_and_line(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[loop]\nrate_hz = 10\n\n[world]\nrover_radius_m = -1.0\n")
    with pytest.raises(ConfigError, match=r"c\.toml:5: world\.rover_radius_m"):
        load_config(p)
    p.write_text("[loop]\nrate_hzz = 10\n")
    with pytest.raises(ConfigError, match=r"c\.toml:2: unknown key loop\.rate_hzz"):
        load_config(p)
    p.write_text("[nope]\n")
    with pytest.raises(ConfigError, match="unknown section"):
        load_config(p)
    p.write_text("[mission]\nretries = 2.5\n")
    with pytest.raises(ConfigError, match="mission.retries must be an integer"):
        load_config(p)
    p.write_text("[loop]\nauto_arm = 1\n")
    with pytest.raises(ConfigError, match="true or false"):
        load_config(p)


def test_int_promoted_to_float_and_planner_table_passed_through():
    cfg = config_from_dict({"loop": {"rate_hz": 5}, "planner": {"interval_cells": 3.0}})
    assert cfg.loop.rate_hz == 5.0 and cfg.planner == {"interval_cells": 3.0}


def test_clearance_budget_enforced():
    with pytest.raises(ConfigError, match="clearance budget"):
        Config(world=WorldConfig(resolution_m=0.25, margin_m=0.1))
    Config(world=WorldConfig(resolution_m=0.25, margin_m=0.0))  # within budget


def test_simplify_keeps_corners_drops_collinear():
    p = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2]], float)
    s = routing.simplify(p, 0.01)
    assert s.tolist() == [[0, 0], [3, 0], [3, 2]]


def test_waypoints_start_ahead_and_respect_spacing():
    route = np.column_stack([np.linspace(0, 20, 201), np.zeros(201)])
    wps = routing.waypoints_from_route(route, (0.0, 0.0), horizon_m=10, simplify_tol_m=0.05,
                                       max_spacing_m=2.0, first_wp_min_m=0.4, max_items=30)
    assert np.hypot(*wps[0]) >= 0.4
    assert wps[-1] == pytest.approx([10.0, 0.0])
    legs = np.hypot(*np.diff(np.vstack([[0, 0], wps]), axis=0).T)
    assert legs.max() <= 2.0 + 1e-9


def test_turns_get_dense_waypoints():
    route = np.array([[0, 0], [5, 0], [5, 5]], float)
    wps = routing.waypoints_from_route(route, (0.0, 0.0), horizon_m=20, simplify_tol_m=0.05,
                                       max_spacing_m=2.0, first_wp_min_m=0.4, max_items=60,
                                       turn_spacing_m=0.5)
    near_corner = wps[np.hypot(wps[:, 0] - 5, wps[:, 1]) < 1.01]
    assert len(near_corner) >= 3


def test_deviation_measures_material_change():
    old = np.array([[0, 0], [10, 0]], float)
    same = np.array([[0, 0.05], [10, 0.05]], float)
    moved = np.array([[0, 0], [2, 0], [3, 1.0], [10, 1.0]], float)
    assert routing.deviation_m(same, old, 5.0) == pytest.approx(0.05, abs=1e-6)
    assert routing.deviation_m(moved, old, 5.0) == pytest.approx(1.0, abs=0.01)
    far_change = np.array([[0, 0], [8, 0], [9, 2.0]], float)
    assert routing.deviation_m(far_change, old, 5.0) < 1e-9   # beyond the horizon: no change
    assert math.isinf(routing.deviation_m(np.zeros((0, 2)), old, 5.0))


def test_next_waypoint_ahead_follows_a_rover_that_drove_on():
    from companion.routing import next_waypoint_ahead

    wps = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0, 1.0], [3.0, 2.0]])
    assert next_waypoint_ahead((0.0, 0.0), wps) == 0        # where it was planned: item 1
    assert next_waypoint_ahead((1.5, 0.1), wps) == 1        # on the second leg: its end
    assert next_waypoint_ahead((2.9, 0.6), wps) == 3        # past the corner
    assert next_waypoint_ahead((3.2, 2.5), wps) == 4        # beyond the end: the last one
    # a waypoint closer than min_ahead_m is skipped (it would be "reached" at once)
    assert next_waypoint_ahead((1.9, 0.05), wps, min_ahead_m=0.4) == 2
    assert next_waypoint_ahead((5.0, 5.0), wps[:1]) == 0


def test_a_mission_cut_short_does_not_count_as_reaching_the_goal():
    from companion.routing import mission_reaches_goal

    goal = (10.0, 0.0)
    route = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])     # 10 m, inside a 30 m horizon
    assert mission_reaches_goal([[5.0, 0.0], [10.0, 0.0]], route, goal, 30.0, 0.1)
    # the waypoints stop at 5 m (an item limit): the route fits the horizon, the mission not
    assert not mission_reaches_goal([[2.5, 0.0], [5.0, 0.0]], route, goal, 30.0, 0.1)
    # a route ending short of the goal point (its disc) counts when the mission ends it ...
    near = np.array([[0.0, 0.0], [9.7, 0.0]])
    assert mission_reaches_goal([[9.7, 0.0]], near, goal, 30.0, 0.1)
    # ... but not when the route is longer than the horizon
    assert not mission_reaches_goal([[9.7, 0.0]], near, goal, 5.0, 0.1)
    assert not mission_reaches_goal(np.zeros((0, 2)), route, goal, 30.0, 0.1)

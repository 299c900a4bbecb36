"""The watch view's pure rendering, and the live view as a process stopped by SIGTERM."""

import numpy as np
import pytest

from companion import bus_payloads as bp
from companion.bus import ZenohBus
from companion.watch import render_ascii, state_line

from zenoh_helpers import Proc, rover_planner


def test_render_ascii_places_everything_north_up():
    occ = np.zeros((10, 20), bool)       # 20 m x 10 m at 1 m
    occ[9, 0] = True                     # north-west corner cell
    data = {"map": bp.map_payload(1, occ, 0.0, 0.0),
            "state": {"x_m": 19.5, "y_m": 0.5, "goal": {"x_m": 10.5, "y_m": 5.0}},
            "path": {"points": [[0.5, 0.5], [4.5, 0.5]]},
            "obstacles": {"obstacles": [{"x_m": 10.5, "y_m": 9.0}]}}
    lines = render_ascii(data, cols=20, rows=5)   # 1 m per column, 2 m per row
    assert len(lines) == 5 and all(len(line) == 20 for line in lines)
    assert lines[0][0] == "#"            # top-left = north-west
    assert lines[-1][19] == "@"          # rover at the south-east
    assert lines[-1][:5] == "*****"      # the route along the south edge, interpolated
    assert lines[2][10] == "G" and lines[0][10] == "o"
    assert sum(line.count("#") for line in lines) == 1


def test_render_ascii_without_map_uses_the_points_and_handles_nothing():
    assert render_ascii({}) == ["(nothing to draw yet)"]
    lines = render_ascii({"state": {"x_m": 0.0, "y_m": 0.0}, "path": {"points": [[0, 0], [8, 0]]}},
                         cols=10, rows=5)
    assert "@" in "".join(lines) and "*" in "".join(lines) and "#" not in "".join(lines)


def test_state_line():
    line = state_line({"sysid": 3, "mode": "AUTO", "armed": True, "x_m": 1.25, "y_m": 2.0,
                       "goal": {"x_m": 5.0, "y_m": 6.0}, "route_age_s": 0.2, "cycle_s": 0.0125})
    assert line == ("rover 3  AUTO  ARMED  pos (1.2, 2.0) m  goal (5.0, 6.0)  "
                    "route age 0.2 s  cycle 12.5 ms")


@pytest.mark.zenoh
def test_live_view_draws_a_rover_and_stops_on_sigterm(endpoint):
    with ZenohBus(6, listen=[endpoint]) as bus:
        bus.publish_state({"x_m": 1.0, "y_m": 1.0, "mode": "AUTO", "armed": True})
        bus.publish_path({"points": [[1.0, 1.0], [6.0, 6.0]]})
        with Proc(rover_planner("watch", "--connect", endpoint, "--refresh-hz", "10")) as watch:
            watch.wait_line("╭─ rover 6  AUTO  ARMED")
            assert watch.stop() == 0

"""Fail-safes of a companion process against a fake autopilot that keeps listening.

- telemetry stops (position, attitude, lidar; with and without heartbeats): the autopilot
  gets MAV_CMD_DO_SET_MODE HOLD within 1.5 s of the last telemetry it sent, and a STATUSTEXT
  saying why; when telemetry comes back the companion resumes (AUTO again);
- an obstacle appears across the route in use (OBSTACLE_DISTANCE: a 3 m wall across the nose):
  no mission uploaded once the companion has had the scan crosses it, and it replans round
  the wall (or holds) promptly.
The fake autopilot runs in real time (time_boot_ms = wall time), so its seconds are the
companion's autopilot seconds.
"""

import time

import pytest
from fake_autopilot import FakeAutopilot, run_companion, wait_until

from rel_geometry import (distance_to_points_m, mission_points_m, sample_polyline, wall,
                          wedge_points_m)

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(90)]

HOLD, AUTO = 4, 10


@pytest.mark.parametrize("heartbeats_too", [False, True], ids=["telemetry-only", "all-silent"])
def test_telemetry_stop_holds_within_1_5_s_then_resumes(heartbeats_too):
    ap = FakeAutopilot()
    with run_companion(ap, "--goal-enu", "10,0") as comp:
        wait_until(lambda: ap.uploads and ap.mode == AUTO, 60, "first mission and AUTO")
        engaged = time.monotonic()
        wait_until(lambda: time.monotonic() - engaged > 1.0, 5, "a second in AUTO")
        assert ap.mode_commands(HOLD, engaged) == []
        ap.telemetry_on.clear()
        if heartbeats_too:
            ap.heartbeat_on.clear()
        t_cut = time.monotonic()
        holds = wait_until(lambda: ap.mode_commands(HOLD, t_cut), 10, "DO_SET_MODE HOLD")
        # the fake's loop may have been mid-send when told to stop: read the last stamp now
        last = ap.last_telemetry_mono
        texts = ap.statustexts()
        ap.heartbeat_on.set()
        ap.telemetry_on.set()
        t_back = time.monotonic()
        wait_until(lambda: ap.mode_commands(AUTO, t_back), 20, "AUTO again after telemetry returns")
        assert comp.alive(), comp.log()[-3000:]
    assert holds[0] - last <= 1.5, f"HOLD {holds[0] - last:.2f} s after the last telemetry"
    assert any("stale" in t for t in texts), texts


def test_route_through_a_new_obstacle_is_never_uploaded():
    ap = FakeAutopilot()
    with run_companion(ap, "--goal-enu", "10,0") as comp:
        wait_until(lambda: ap.uploads and ap.mode == AUTO, 60, "first mission and AUTO")
        settled = time.monotonic()
        wait_until(lambda: time.monotonic() - settled > 1.5, 5, "1.5 s on the first mission")
        # a parked rover on a stable route: nothing re-uploads unless the world changes
        assert ap.uploads[-1][0] < settled
        n_before = len(ap.uploads)
        in_use = mission_points_m(ap.uploads[-1][1])
        distances, angles = wall(5.0, 72, half_span_deg=30.0, range_cm=300)
        wall_m = wedge_points_m(angles, 5.0, 3.0)
        # the mission in use runs straight through where the wall will be
        assert distance_to_points_m(sample_polyline([(0.0, 0.0), *in_use]), wall_m) < 0.1
        ap.distances_cm = distances
        t_sent = wait_until(lambda: ap.scan_changes[-1][1] == tuple(distances)
                            and ap.scan_changes[-1][0], 2, "the wall scan sent")
        # it reacts within 2 s: a new mission or HOLD
        wait_until(lambda: len(ap.uploads) > n_before or ap.mode_commands(HOLD, t_sent), 2.0,
                   "a new mission or HOLD after the wall appeared")
        wait_until(lambda: ap.uploads[-1][0] > t_sent and ap.mode == AUTO, 20,
                   "a mission round the wall, in AUTO")
        wait_until(lambda: time.monotonic() - t_sent > 3.0, 5, "3 s with the wall")
        assert comp.alive(), comp.log()[-3000:]
        uploads = list(ap.uploads)
    # every upload after the wall went out was caused by it: none may cross it
    after = [items for t, items in uploads if t > t_sent]
    assert after
    for items in after:
        path = sample_polyline([(0.0, 0.0), *mission_points_m(items)])
        assert distance_to_points_m(path, wall_m) >= 0.2, mission_points_m(items)

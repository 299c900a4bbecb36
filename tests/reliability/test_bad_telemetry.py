"""NaN and out-of-range telemetry from the autopilot's own id is dropped, counted, never used;
a position that jumps off the grid (in range, absurd) stops the rover until it comes back.

The rover is parked at home (0, 0) facing east, driving (AUTO) to (10, 0). For 2.5 s the
autopilot's good 10 Hz telemetry is interleaved with bad frames of its own ids:
GLOBAL_POSITION_INT with lat 1e9 degE7 (100 deg) or lon 2e9, ATTITUDE with a NaN or infinite
yaw, or NaN roll, HOME_POSITION with lat 1e9. Meanwhile a new goal (0, 6) arrives over Zenoh,
so a route is planned during the flood: it must start from the true pose and go north.
"""

import math
import time

import numpy as np
import pytest
from fake_autopilot import HOME_ALT_MM, HOME_LAT_E7, HOME_LON_E7, FakeAutopilot, run_companion, \
    wait_until
from fuzz_frames import pack
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rel_geometry import items_finite, latlon_e7, mission_points_m

pytestmark = [pytest.mark.e2e, pytest.mark.zenoh, pytest.mark.timeout(120)]


def bad_batch(t_ms: int) -> list[bytes]:
    """One of each bad telemetry message, stamped `t_ms` of autopilot time."""
    msgs = [
        mavlink.MAVLink_global_position_int_message(t_ms, 1_000_000_000, HOME_LON_E7, HOME_ALT_MM,
                                                    0, 0, 0, 0, 9000),
        mavlink.MAVLink_global_position_int_message(t_ms, HOME_LAT_E7, 2_000_000_000, HOME_ALT_MM,
                                                    0, 0, 0, 0, 9000),
        mavlink.MAVLink_attitude_message(t_ms, 0.0, 0.0, math.nan, 0, 0, 0),
        mavlink.MAVLink_attitude_message(t_ms, 0.0, 0.0, math.inf, 0, 0, 0),
        mavlink.MAVLink_attitude_message(t_ms, math.nan, 0.0, 0.3, 0, 0, 0),
        mavlink.MAVLink_home_position_message(1_000_000_000, HOME_LON_E7, HOME_ALT_MM, 0, 0, 0,
                                              [1, 0, 0, 0], 0, 0, 0),
    ]
    return [pack(m, 1, 1) for m in msgs]


def test_nan_and_out_of_range_telemetry_dropped_and_never_used_for_a_route():
    ap = FakeAutopilot()
    with run_companion(ap, "--goal-enu", "10,0", zenoh=True) as comp:
        wait_until(lambda: ap.uploads and ap.mode == 10, 60, "first mission and AUTO")
        before = wait_until(lambda: comp.counters().get("heartbeats_sent") and comp.counters(),
                            20, "planner/state over zenoh")
        t0 = time.monotonic()
        batches, goal_sent = 0, None
        while time.monotonic() - t0 < 2.5:
            ap.inject(bad_batch(ap.boot_ms()))
            batches += 1
            if goal_sent is None and time.monotonic() - t0 > 0.5:
                comp.put_goal(0.0, 6.0)
                goal_sent = time.monotonic()
            time.sleep(0.02)
        wait_until(ap.injection_done, 20, "bad frames written")
        north = wait_until(lambda: [items for t, items in ap.uploads if t > goal_sent], 20,
                           "a mission to the new goal (0, 6)")
        after = wait_until(lambda: (c := comp.counters()).get("dropped_attitude", 0)
                           >= before.get("dropped_attitude", 0) + 3 * batches and c, 10,
                           "drop counters after the flood")
        states = [s for t, s in comp.states if t >= t0]
        holds = ap.mode_commands(4, t0)
        log_text = comp.log()
        assert comp.alive(), comp.log()[-3000:]

    # every bad frame arrived whole over TCP, so each is counted once
    assert after["dropped_global_position_int"] - before.get("dropped_global_position_int", 0) \
        == 2 * batches
    assert after["dropped_attitude"] - before.get("dropped_attitude", 0) == 3 * batches
    assert after["dropped_home_position"] - before.get("dropped_home_position", 0) == batches
    # the pose the companion published never moved off the true one, never NaN
    assert states
    for s in states:
        assert abs(s["x_m"]) < 0.01 and abs(s["y_m"]) < 0.01, s
        assert s["yaw_rad"] is not None and abs(s["yaw_rad"]) < 1e-3, s
        assert s["lat_deg"] == pytest.approx(HOME_LAT_E7 * 1e-7, abs=1e-6)
    # the route planned during the flood starts at the true pose and heads north to (0, 6)
    for items in north:
        assert items_finite(items)
        pts = mission_points_m(items)
        assert np.hypot(*pts[0]) < 2.5, pts
        assert pts[:, 1].max() > 4.0 and np.abs(pts[:, 0]).max() < 2.0, pts
    assert holds == [], log_text[-4000:]


def test_position_jump_off_the_grid_holds_uploads_nothing_and_resumes():
    # a GPS glitch in range (1 km north): no route can start there, so HOLD and no mission;
    # when the position comes back the companion drives on
    ap = FakeAutopilot()
    with run_companion(ap, "--goal-enu", "10,0") as comp:
        wait_until(lambda: ap.uploads and ap.mode == 10, 60, "first mission and AUTO")
        t_jump = time.monotonic()
        ap.lat_e7, ap.lon_e7 = latlon_e7(0.0, 1000.0)
        wait_until(lambda: ap.mode_commands(4, t_jump), 5, "HOLD after the jump")
        t_hold = time.monotonic()
        wait_until(lambda: time.monotonic() - t_hold > 1.5, 5, "1.5 s off the grid")
        uploads_off = [u for u in ap.uploads if u[0] > t_jump]
        autos_off = ap.mode_commands(10, t_jump)
        ap.lat_e7, ap.lon_e7 = HOME_LAT_E7, HOME_LON_E7
        t_back = time.monotonic()
        wait_until(lambda: ap.mode_commands(10, t_back), 10, "AUTO once the position is back")
        texts = ap.statustexts()
        assert comp.alive(), comp.log()[-3000:]
    assert uploads_off == [] and autos_off == []
    assert any("no route" in t for t in texts), texts

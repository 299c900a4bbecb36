"""OBSTACLE_DISTANCE edge cases at a companion process: survived, each with a sensible meaning.

The rover is parked at home (0, 0) facing east with the goal at (10, 0); its only range sensor
is the autopilot's OBSTACLE_DISTANCE at 10 Hz, every scan alike.

Blind cases (the scan says nothing usable): the companion must stay alive, count them, HOLD
with "range sensor stale" and never upload a mission nor ask for AUTO.
Geometry cases (sector counts other than 72 of 5 deg): the hits must land where the spec puts
them (sector k centred on angle_offset + k * increment clockwise from the nose, increment_f
when non-zero; readings past a full circle ignored), seen in the companion's planner/map, and
its mission must go round them.
"""

import math

import numpy as np
import pytest
from companion.bus_payloads import decode_map
from fake_autopilot import FakeAutopilot, run_companion, wait_until
from fuzz_frames import pack
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rel_geometry import (distance_to_points_m, mission_points_m, sample_polyline, wall,
                          wedge_points_m)

pytestmark = [pytest.mark.e2e, pytest.mark.zenoh, pytest.mark.timeout(90)]

NO_DATA = 65535
N_SCANS = 15            # scans to wait for before judging (1.5 s at 10 Hz)

ALL_ZERO_FIELDS = dict(time_usec=0, increment=0, increment_f=0.0, min_distance=0,
                       max_distance=0, angle_offset=0.0, frame=0)


def _scan_count(c: dict) -> int:
    return c.get("scans", 0) + c.get("dropped_obstacle_distance", 0)


def test_all_zero_obstacle_distance_is_a_one_byte_payload():
    # MAVLink 2 trims trailing zero bytes: this scan travels as a 1-byte payload
    msg = mavlink.MAVLink_obstacle_distance_message(0, 0, [0] * 72, 0, 0, 0, 0.0, 0.0, 0)
    frame = pack(msg, 1, 1)
    assert frame[0] == 0xFD and frame[1] == 1


@pytest.mark.parametrize("distances, fields, counter", [
    pytest.param([NO_DATA] * 72, {}, "empty_scans", id="all-65535-no-data"),
    pytest.param([300] * 72, dict(increment=0, increment_f=0.0), "bad_readings",
                 id="zero-increment"),
    pytest.param([0] * 72, ALL_ZERO_FIELDS, "dropped_obstacle_distance",
                 id="all-zero-1-byte-payload"),
    pytest.param([300] * 72, dict(increment=0, increment_f=-5.0), "dropped_obstacle_distance",
                 id="negative-increment_f"),
    pytest.param([300] * 72, dict(increment_f=math.nan), "dropped_obstacle_distance",
                 id="nan-increment_f"),
    # once fatal: the sector table was sized 360 / increment_f (see world_model.MIN_INCREMENT_DEG)
    pytest.param([300] * 72, dict(increment_f=1e-30), "bad_readings", id="tiny-increment_f"),
])
def test_blind_scans_hold_and_never_drive(distances, fields, counter):
    ap = FakeAutopilot()
    ap.distances_cm, ap.scan_fields = list(distances), dict(fields)
    with run_companion(ap, "--goal-enu", "10,0", zenoh=True) as comp:
        wait_until(lambda: not comp.alive() or _scan_count(comp.counters()) >= N_SCANS, 30,
                   f"{N_SCANS} scans received")
        assert comp.alive(), comp.log()[-3000:]
        wait_until(lambda: ap.mode_commands(4), 10, "HOLD")
        counters = comp.counters()
        texts = ap.statustexts()
        log_text = comp.log()
    assert counters.get(counter, 0) >= N_SCANS // 2, counters
    assert any("range sensor stale" in t for t in texts), texts
    assert ap.uploads == [], log_text[-3000:]
    assert ap.mode_commands(10) == []


def test_all_zero_readings_never_drive():
    # every reading 0 ("touching" all round: a covered or failed sensor) puts the hits at
    # min_distance 0.2 m, inside the rover's own disc; it must not pass for open ground
    ap = FakeAutopilot()
    ap.distances_cm = [0] * 72
    with run_companion(ap, "--goal-enu", "10,0", zenoh=True) as comp:
        wait_until(lambda: not comp.alive() or comp.counters().get("scans", 0) >= N_SCANS, 30,
                   f"{N_SCANS} scans received")
        wait_until(lambda: ap.mode_commands(4), 10, "HOLD")
        counters = comp.counters()
        alive = comp.alive()
        texts = ap.statustexts()
    assert alive
    assert any("range sensor stale" in t for t in texts), texts
    assert counters.get("close_readings", 0) >= 72 * N_SCANS // 2, counters
    assert ap.uploads == []
    assert ap.mode_commands(10) == []


@pytest.mark.parametrize("fields, increment_deg, n_used", [
    pytest.param(dict(increment=10), 10.0, 36, id="increment-10-36-sectors"),
    pytest.param(dict(increment=7), 7.0, 52, id="increment-7-not-a-divisor"),
    pytest.param(dict(increment=5, increment_f=2.5), 2.5, 72, id="increment_f-2.5-half-circle"),
])
def test_other_sector_counts_land_where_the_spec_puts_them(fields, increment_deg, n_used):
    distances, angles = wall(increment_deg, n_used)
    expected = wedge_points_m(angles, increment_deg, 2.0)
    centres = wedge_points_m(angles, increment_deg, 2.0, n=1)
    ap = FakeAutopilot()
    ap.distances_cm, ap.scan_fields = distances, dict(fields)
    with run_companion(ap, "--goal-enu", "10,0", zenoh=True) as comp:
        wait_until(lambda: ap.uploads and ap.mode == 10, 40, "a mission and AUTO")
        wait_until(lambda: comp.counters().get("scans", 0) >= N_SCANS, 20, "scans")
        first = comp.latest("map")
        grid = wait_until(lambda: (m := comp.latest("map")) is not None and m is not first
                          and m, 10, "a planner/map after the scans")
        assert comp.alive(), comp.log()[-3000:]
    occ, res, origin = decode_map(grid)
    rows, cols = np.nonzero(occ)
    cells = np.column_stack([origin[0] + (cols + 0.5) * res, origin[1] + (rows + 0.5) * res])
    assert len(cells) > 0
    # every occupied cell lies on a wall sector's wedge (nothing past the circle, no misplaced
    # sector) and every wall sector's centre shows up
    d_cells = np.hypot(cells[:, None, 0] - expected[None, :, 0],
                       cells[:, None, 1] - expected[None, :, 1]).min(axis=1)
    assert d_cells.max() <= 0.75 * res + 0.05, cells[d_cells.argmax()]
    for c in centres:
        assert np.hypot(cells[:, 0] - c[0], cells[:, 1] - c[1]).min() <= res + 0.02, c
    # and no mission leg runs through the wall
    for _t, items in ap.uploads:
        path = sample_polyline([(0.0, 0.0), *mission_points_m(items)])
        assert distance_to_points_m(path, expected) >= 0.2

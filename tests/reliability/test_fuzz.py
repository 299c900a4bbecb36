"""10 000 hostile MAVLink frames at a running companion process (real TCP on loopback).

The companion drives (in AUTO, not armed: no --auto-arm) from (2, 6) towards (16, 6) past a
wall of its prior map when the blast starts. Afterwards it must still run, still send its
1 Hz HEARTBEAT, have counted what it dropped (its Zenoh planner/state counters), have never
armed nor asked for a mode other than HOLD / AUTO, never uploaded a mission item that is not
finite or a leg through the wall, and it must be back in AUTO with a fresh mission.
"""

import time
from collections import Counter

import pytest
from fake_autopilot import FakeAutopilot, run_companion, wait_until
from fuzz_frames import fuzz_frames
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rel_geometry import (GOAL_M, ROVER_RADIUS_M, START_M, WALL_BOX_M, distance_to_box_m,
                      items_finite, latlon_e7, mission_points_m, sample_polyline)

pytestmark = [pytest.mark.e2e, pytest.mark.zenoh, pytest.mark.timeout(180)]

N_FRAMES = 10_000


def dropped(counters: dict) -> int:
    return sum(v for k, v in counters.items() if k.startswith("dropped_"))


def test_ten_thousand_hostile_frames_leave_the_rover_safe_and_the_companion_alive(wall_map):
    frames = fuzz_frames(N_FRAMES, seed=20261214)
    kinds = Counter(k for k, _ in frames)
    ap = FakeAutopilot()
    ap.lat_e7, ap.lon_e7 = latlon_e7(*START_M)
    with run_companion(ap, "--goal-enu", f"{GOAL_M[0]},{GOAL_M[1]}", "--map", wall_map,
                       zenoh=True) as comp:
        wait_until(lambda: ap.uploads and ap.mode == 10, 60, "first mission and AUTO")
        before = wait_until(lambda: comp.counters().get("heartbeats_sent") and comp.counters(),
                            20, "planner/state over zenoh")
        t_blast = time.monotonic()
        ap.inject(b for _, b in frames)
        wait_until(ap.injection_done, 60, "all frames written")
        t_done = time.monotonic()

        # alive and heartbeating at 1 Hz after the blast
        wait_until(lambda: ap.heartbeats(t_done) >= 3, 15, "3 companion heartbeats after the blast")
        assert comp.alive(), comp.log()[-3000:]
        # back in AUTO on a mission uploaded after the blast
        wait_until(lambda: [u for u in ap.uploads if u[0] > t_done] and ap.mode == 10
                   and (comp.state() or {}).get("mode") == "AUTO", 40,
                   "a fresh mission and AUTO after the blast")
        after = wait_until(lambda: (c := comp.counters()).get("bad_frames", 0)
                           > before.get("bad_frames", 0) and c, 10, "counters after the blast")
        assert comp.alive(), comp.log()[-3000:]

    grew = {k: after.get(k, 0) - before.get(k, 0)
            for k in ("bad_frames", "other_sources")}
    # most garbage is rejected by the parser, each rejection counted; strangers are counted
    assert grew["bad_frames"] >= 0.3 * (kinds["random"] + kinds["bad_crc"] + kinds["truncated"]), \
        (grew, kinds)
    assert grew["other_sources"] >= 0.3 * kinds["garbage_other"], (grew, kinds)
    assert dropped(after) > dropped(before), after          # NaN / out-of-range values dropped

    # never armed, never any mode but HOLD and AUTO
    arms = [m for _t, m in ap.commands_of(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) if m.param1 == 1]
    assert arms == []
    modes = {int(m.param2) for _t, m in ap.commands_of(mavlink.MAV_CMD_DO_SET_MODE)}
    assert modes <= {4, 10}, modes
    # every mission, before, during and after the blast: finite, and no leg through the wall
    assert len(ap.uploads) >= 2
    for _t, items in ap.uploads:
        assert items_finite(items)
        pts = mission_points_m(items)
        path = sample_polyline([START_M, *pts])
        assert distance_to_box_m(path, WALL_BOX_M) >= ROVER_RADIUS_M - 0.1, pts
    assert t_blast < t_done

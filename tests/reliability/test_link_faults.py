"""Link faults against a fake autopilot, in real time (fast complements to the closed-loop
tests `tests/companion/test_companion_e2e.py::test_lossy_slow_link_still_arrives` and
`::test_reboot_resyncs_and_arrives`, which drive the sim to the goal through the same faults):

- 20 % of the frames lost both ways from the first heartbeat on: the companion still gets
  complete, finite missions to the autopilot and puts it in AUTO;
- the autopilot reboots mid-mission (the link drops, time_boot_ms restarts at 0, the mode is
  HOLD again): the companion reconnects, re-synchronises (streams requested again) and
  uploads its mission again and asks for AUTO.
"""

import re

import numpy as np
import pytest
from fake_autopilot import FakeAutopilot, run_companion, wait_until
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rel_geometry import items_finite, mission_points_m

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]

AUTO = 10


def test_twenty_percent_loss_both_ways_missions_still_complete():
    ap = FakeAutopilot()
    ap.loss = 0.2
    with run_companion(ap, "--goal-enu", "10,0") as comp:
        wait_until(lambda: ap.uploads and ap.mode == AUTO, 90, "a complete mission and AUTO")
        assert comp.alive(), comp.log()[-3000:]
        lost = ap.frames_lost
    assert lost > 20
    for _t, items in ap.uploads:
        assert [it.seq for it in items] == list(range(len(items)))
        assert items_finite(items)
        pts = mission_points_m(items)
        assert np.hypot(*pts[0]) < 2.5 and pts[-1][0] > 5.0, pts


def test_autopilot_reboot_mid_mission_resyncs_and_reuploads():
    ap = FakeAutopilot()
    with run_companion(ap, "--goal-enu", "10,0") as comp:
        wait_until(lambda: ap.uploads and ap.mode == AUTO, 60, "first mission and AUTO")
        ap.reboot()
        t_reboot = wait_until(lambda: ap.reboots and ap.reboots[-1], 5, "the reboot")
        wait_until(lambda: [u for u in ap.uploads if u[0] > t_reboot] and ap.mode == AUTO, 40,
                   "a mission uploaded again and AUTO after the reboot")
        streams = ap.commands_of(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, t_reboot)
        wait_until(lambda: ap.heartbeats(t_reboot) >= 2, 10, "heartbeats after the reboot")
        log_text = comp.log()
        assert comp.alive(), log_text[-3000:]
    assert re.search(r"re-synchronising", log_text), log_text[-3000:]
    assert re.search(r"uploaded \d+ waypoints \(autopilot re-sync\)", log_text), log_text[-3000:]
    asked = {int(m.param1) for _t, m in streams}
    assert {mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_OBSTACLE_DISTANCE} \
        <= asked, asked

"""Link, mission client and control against a MAVLink peer over loopback TCP (no mocks)."""

import pytest
from mini_autopilot import MiniAutopilot
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.control import AUTO, Control
from companion.geodesy import Home
from companion.link import Link, LinkError
from companion.mission import FENCE, MissionClient, MissionError, Item, items_to_enu, waypoint_items
from companion.telemetry import Telemetry

HOME = Home(-35.363262, 149.165237, 584.0)
KEY = bytes(range(32))


@pytest.fixture
def autopilot(request):
    kwargs = getattr(request, "param", {})
    ap = MiniAutopilot(**kwargs)
    ap.start()
    yield ap
    ap.stop()


def connect(ap, **kw):
    link = Link(f"tcp:127.0.0.1:{ap.port}", **kw)
    link.wait_autopilot(10.0)
    return link


def test_waits_for_autopilot_not_gcs_and_sends_own_heartbeat(autopilot):
    link = connect(autopilot)
    try:
        assert (link.target.sysid, link.target.compid) == (1, 1)
        link.wait_for(lambda m: True, ("HEARTBEAT",), 1.0)
        link.poll(1.2)
        assert autopilot.heard_companion_heartbeat == (1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
        assert link.counters["other_sources"] > 0      # the GCS's heartbeats were not ours
    finally:
        link.close()


def test_telemetry_pose_in_enu(autopilot):
    link = connect(autopilot)
    try:
        tel = Telemetry(link)
        link.wait_for(lambda m: True, ("HOME_POSITION",), 2.0)
        link.poll(0.5)
        pose = tel.pose()
        assert pose is not None
        assert abs(pose.x_m) < 0.05 and abs(pose.y_m) < 0.05
        assert abs(pose.yaw_rad) < 1e-3       # ATTITUDE yaw pi/2 (east) -> ENU 0
        assert link.clock.now_s() > 0 and tel.pose_age_s(link.clock.now_s()) < 1.0
    finally:
        link.close()


@pytest.mark.parametrize("autopilot", [{"drop_first_item": True}], indirect=True)
def test_upload_retries_a_lost_item_then_downloads_the_same(autopilot):
    link = connect(autopilot)
    try:
        mc = MissionClient(link, item_timeout_s=0.3, retries=5)
        pts = [(float(i), 0.5 * i) for i in range(1, 101)]
        items = waypoint_items(pts, HOME)
        mc.upload(items)
        assert len(autopilot.mission) == 101
        assert autopilot.rx_items.count(0) == 1 and link.counters["mission_timeouts"] >= 1
        m1 = autopilot.mission[1]
        assert m1.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        assert m1.command == mavlink.MAV_CMD_NAV_WAYPOINT
        mc.verify(items)
        back = items_to_enu(mc.download(), HOME)
        assert back[0] == pytest.approx(pts[0], abs=0.02)
        assert back[-1] == pytest.approx(pts[-1], abs=0.02)
    finally:
        link.close()


def test_set_current_and_modes(autopilot):
    link = connect(autopilot)
    try:
        MissionClient(link).set_current(3)
        assert autopilot.current == 3
        Control(link).set_mode(AUTO)
        assert autopilot.mode == AUTO
        assert (mavlink.MAV_CMD_DO_SET_MODE, 1.0, 10.0) in autopilot.commands
    finally:
        link.close()


def test_fence_download_as_enu_shapes(autopilot):
    corners = [(0, 0), (20, 0), (20, 20), (0, 20)]
    ints = [waypoint_items([c], HOME)[1] for c in corners]
    autopilot.fence = [
        Item(k, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
             param1=4, x=it.x, y=it.y, mission_type=FENCE) for k, it in enumerate(ints)]
    link = connect(autopilot)
    try:
        fence = MissionClient(link).fence(HOME)
        assert len(fence["inclusion"]) == 1
        assert fence["inclusion"][0][2] == pytest.approx((20, 20), abs=0.02)
    finally:
        link.close()


def test_upload_times_out_without_autopilot_answer(autopilot):
    link = connect(autopilot)
    try:
        autopilot.stop()
        mc = MissionClient(link, item_timeout_s=0.1, retries=2)
        with pytest.raises(MissionError, match="timed out"):
            mc.upload(waypoint_items([(1.0, 1.0)], HOME))
    finally:
        link.close()


@pytest.mark.parametrize("autopilot", [{"signing_key": KEY}], indirect=True)
def test_signing_both_sides_talk_and_unsigned_are_rejected(autopilot):
    link = connect(autopilot, signing_key=KEY)
    try:
        Control(link).set_mode(AUTO)
        assert autopilot.mode == AUTO
        assert link.master.mav.signing.goodsig_count > 0
    finally:
        link.close()


@pytest.mark.parametrize("autopilot", [{"signing_key": KEY}], indirect=True)
def test_wrong_key_sees_no_autopilot(autopilot):
    link = Link(f"tcp:127.0.0.1:{autopilot.port}", signing_key=bytes(32))
    try:
        with pytest.raises(LinkError):
            link.wait_autopilot(1.5)
        assert link.counters["rejected_unsigned"] + link.counters["bad_frames"] > 0 or \
            link.master.mav.signing.reject_count + link.master.mav.signing.badsig_count > 0
    finally:
        link.close()


def test_unsigned_autopilot_rejected_when_signing(autopilot):
    link = Link(f"tcp:127.0.0.1:{autopilot.port}", signing_key=KEY)
    try:
        with pytest.raises(LinkError):
            link.wait_autopilot(1.0)
        assert link.master.mav.signing.reject_count > 0
    finally:
        link.close()


def test_no_mission_before_the_planner_is_loaded(autopilot):
    """While the planner's kernels load (the CLI does it in the background), the companion is
    on the link and holds; the first mission goes up once they are in."""
    import threading
    import time

    from companion.config import Config
    from companion.loop import Companion, GoalSpec

    cfg = Config().with_overrides(auto_arm=True)
    link = Link(f"tcp:127.0.0.1:{autopilot.port}")
    link.wait_autopilot(10.0)
    ready = threading.Event()
    comp = Companion(cfg, link, GoalSpec(x_m=6.0, y_m=2.0), planner_ready=ready)
    th = threading.Thread(target=comp.run, daemon=True)
    th.start()
    try:
        deadline = time.monotonic() + 30.0
        while comp.holding_reason != "planner loading" and time.monotonic() < deadline:
            time.sleep(0.02)
        assert comp.holding_reason == "planner loading"
        cycles = comp.counters["cycles"]
        while comp.counters["cycles"] < cycles + 20 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert comp.counters["cycles"] >= cycles + 20   # the loop runs meanwhile ...
        assert comp.holding_reason == "planner loading" and not autopilot.mission  # ... and waits
        assert autopilot.heard_companion_heartbeat is not None
        ready.set()
        deadline = time.monotonic() + 30.0
        while not (autopilot.mission and autopilot.mode == AUTO) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(autopilot.mission) >= 2 and autopilot.mode == AUTO
    finally:
        comp.stop()
        th.join(timeout=20)
        link.close()


def test_blind_rover_holds_within_1_5_s_and_resumes(autopilot):
    """The companion against a MAVLink peer whose range scans stop, then come back."""
    import threading

    from companion.config import Config
    from companion.loop import Companion, GoalSpec

    cfg = Config().with_overrides(auto_arm=True)
    link = Link(f"tcp:127.0.0.1:{autopilot.port}")
    link.wait_autopilot(10.0)
    comp = Companion(cfg, link, GoalSpec(x_m=6.0, y_m=2.0))
    result = {}
    th = threading.Thread(target=lambda: result.setdefault("rc", comp.run()), daemon=True)
    th.start()
    try:
        def wait_mode(mode, after_ms, timeout_s=60.0):
            import time
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                hits = [t for t, m in list(autopilot.mode_log) if m == mode and t >= after_ms]
                if hits:
                    return hits[0]
                time.sleep(0.02)
            raise AssertionError(f"mode {mode} never set after {after_ms} ms: {autopilot.mode_log}")

        t_auto = wait_mode(AUTO, 0)
        import time
        deadline = time.monotonic() + 10.0      # arming follows AUTO by one command exchange
        while not autopilot.armed and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(autopilot.mission) >= 2 and autopilot.armed
        autopilot.scans_paused.set()
        t_blind = autopilot.boot_ms()
        t_hold = wait_mode(4, t_blind)
        assert t_hold - t_blind <= 1500, f"HOLD {t_hold - t_blind} ms after the scans stopped"
        autopilot.scans_paused.clear()
        t_back = autopilot.boot_ms()
        wait_mode(AUTO, t_back)
        assert t_auto < t_blind < t_hold < t_back
    finally:
        comp.stop()
        th.join(timeout=20)
        link.close()
    assert result.get("rc") == 0


def test_a_hold_keeps_the_reason_of_a_pending_upload(autopilot):
    """After a reboot the re-sync mission is pending when the telemetry gap holds the rover;
    the upload that follows is still the re-sync's, and a hold with nothing pending asks for
    one to resume."""
    from companion.config import Config
    from companion.loop import Companion, GoalSpec

    link = connect(autopilot)
    try:
        comp = Companion(Config(), link, GoalSpec(x_m=6.0, y_m=2.0))
        comp._need_upload = "autopilot re-sync"
        comp.hold("telemetry stale")
        assert comp.holding_reason == "telemetry stale"
        assert comp._need_upload == "autopilot re-sync"
        comp._need_upload = None
        comp.hold("range sensor stale")
        assert comp._need_upload == "resume after hold"
    finally:
        link.close()


def test_auto_resumes_from_the_waypoint_ahead_and_never_restarts_a_finished_mission(autopilot):
    """AUTO resumes wherever the autopilot's current item is, and on a finished mission starts
    it again from item 1, back along waypoints the rover has left behind. Re-engaging, the
    companion sets the waypoint ahead of the rover as current first (when the way there is
    clear), and asks for a new mission instead when the mission is finished or blocked."""
    import time

    import numpy as np

    from companion.config import Config
    from companion.loop import Companion, GoalSpec

    link = connect(autopilot)
    try:
        comp = Companion(Config(), link, GoalSpec(x_m=6.0, y_m=2.0))
        comp.sync(first=True)                     # home, world (the rover at home, heading east)
        deadline = time.monotonic() + 10.0
        while comp.telemetry.pose() is None and time.monotonic() < deadline:
            link.poll(0.05)
        pose = comp.telemetry.pose()
        assert pose is not None and abs(pose.x_m) < 0.1 and abs(pose.y_m) < 0.1
        comp._need_upload = None
        # a mission the rover has driven half of: it stands between items 2 and 3
        comp.uploaded_m = np.array([[-2.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
        comp.telemetry.mode, comp.telemetry.mission_current = "HOLD", 1
        comp._ensure_moving()
        assert autopilot.current == 3                    # the waypoint ahead, set first ...
        assert autopilot.mode_log and autopilot.mode_log[-1][1] == AUTO   # ... then AUTO
        assert comp._need_upload is None
        # finished (the autopilot says so): no AUTO, a new mission instead
        sent = len(autopilot.mode_log)
        comp.telemetry.mode, comp.telemetry.mission_state = "HOLD", mavlink.MISSION_STATE_COMPLETE
        comp._ensure_moving()
        assert comp._need_upload == "mission done" and len(autopilot.mode_log) == sent
        # the way to the waypoint ahead is blocked now: no AUTO either
        comp._need_upload, comp.telemetry.mission_state = None, None
        from planner.grid import GridMap
        wall = np.zeros((10, 4), dtype=bool)
        wall[:, 1:3] = True                      # x 0.5-0.7 m, y -1..1 m (0.1 m cells)
        comp.world.add_prior_map(GridMap(wall, resolution=0.1, origin=(0.4, -1.0)))
        comp._ensure_moving()
        assert comp._need_upload == "mission in use blocked" and len(autopilot.mode_log) == sent
    finally:
        link.close()

"""A real `python -m sitl_mock` process driven with pymavlink only, on free loopback ports."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from sitl_mock.geodesy import enu_to_int, int_to_enu
from sitl_mock.world import load_world

from sim_helpers import command, dist, enu_of, set_mode, upload_mission, wait_for

pytestmark = pytest.mark.e2e
m = mavutil.mavlink
AUTO, HOLD, GUIDED, MANUAL = 10, 4, 15, 0


def rate_hz(conn, msg_type: str, n: int, timeout_s: float = 20.0) -> float:
    """Messages per sim second, from the time_boot_ms of n consecutive messages."""
    stamps = []
    deadline = time.monotonic() + timeout_s
    while len(stamps) < n and time.monotonic() < deadline:
        msg = conn.recv_match(type=msg_type, blocking=True, timeout=1.0)
        if msg is not None:
            stamps.append(msg.time_boot_ms)
    assert len(stamps) == n, f"only {len(stamps)} {msg_type} in {timeout_s} s"
    return (n - 1) / ((stamps[-1] - stamps[0]) / 1000.0)


def test_heartbeat_identity_and_telemetry_rates(start_sim):
    sim = start_sim("--world", "paper-fig14", "--speedup", "4")
    c = sim.connect()
    hb = wait_for(c, lambda x: True, 5, "HEARTBEAT", types="HEARTBEAT")
    assert hb.type == m.MAV_TYPE_GROUND_ROVER and hb.autopilot == m.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == MANUAL and not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert c.mavlink20()
    assert rate_hz(c, "GLOBAL_POSITION_INT", 30) == pytest.approx(10.0, rel=0.1)
    assert rate_hz(c, "ATTITUDE", 30) == pytest.approx(10.0, rel=0.1)
    # heartbeats: 1 Hz in sim time, counted against SYSTEM_TIME's clock
    t0 = wait_for(c, lambda x: True, 5, "SYSTEM_TIME", types="SYSTEM_TIME").time_boot_ms
    beats = 0
    while True:
        msg = c.recv_match(type=["HEARTBEAT", "SYSTEM_TIME"], blocking=True, timeout=5)
        if msg.get_type() == "HEARTBEAT":
            beats += 1
        elif msg.time_boot_ms - t0 >= 8000:
            break
    assert 7 <= beats <= 9
    # where the world says it is
    home = load_world("paper-fig14").home
    hp = wait_for(c, lambda x: True, 5, "HOME_POSITION", types="HOME_POSITION")
    assert (hp.latitude, hp.longitude) == enu_to_int(0.0, 0.0, home)
    gp = wait_for(c, lambda x: True, 5, "GLOBAL_POSITION_INT", types="GLOBAL_POSITION_INT")
    assert dist(enu_of(gp, home), (1.0, 1.0)) < 0.01
    assert gp.hdg == 4500                                   # ENU yaw 45 deg = NED heading 45 deg
    att = wait_for(c, lambda x: True, 5, "ATTITUDE", types="ATTITUDE")
    assert att.yaw == pytest.approx(math.radians(45), abs=1e-4)
    gps = wait_for(c, lambda x: True, 5, "GPS_RAW_INT", types="GPS_RAW_INT")
    assert gps.fix_type >= 3
    # rates are per link and settable: GPI at 2 Hz, ATTITUDE off
    assert command(c, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                   500_000) == m.MAV_RESULT_ACCEPTED
    assert command(c, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, -1) == \
        m.MAV_RESULT_ACCEPTED
    rate_hz(c, "GLOBAL_POSITION_INT", 2)    # let the old schedule drain
    assert rate_hz(c, "GLOBAL_POSITION_INT", 8) == pytest.approx(2.0, rel=0.1)
    assert c.recv_match(type="ATTITUDE", blocking=True, timeout=1.0) is None
    # REQUEST_DATA_STREAM (what MAVProxy sends) sets a group: POSITION at 5 Hz
    c.mav.request_data_stream_send(sim.sysid, 1, m.MAV_DATA_STREAM_POSITION, 5, 1)
    rate_hz(c, "GLOBAL_POSITION_INT", 3)
    assert rate_hz(c, "GLOBAL_POSITION_INT", 11) == pytest.approx(5.0, rel=0.1)
    # unknown commands are answered, not ignored
    assert command(c, 31999, 1) == m.MAV_RESULT_UNSUPPORTED


def test_mission_upload_download_round_trip_100_items(start_sim):
    sim = start_sim("--world", "open-field")
    c = sim.connect()
    home = load_world("open-field").home
    pts = [(1.0 + 0.17 * k, 2.0 + 0.11 * k) for k in range(99)]
    assert upload_mission(c, pts, home) == m.MAV_MISSION_ACCEPTED
    c.mav.mission_request_list_send(sim.sysid, 1, m.MAV_MISSION_TYPE_MISSION)
    count = wait_for(c, lambda x: True, 5, "MISSION_COUNT", types="MISSION_COUNT")
    assert count.count == 100 and count.target_system == 255 and count.target_component == 190
    got = []
    for seq in range(100):
        c.mav.mission_request_int_send(sim.sysid, 1, seq, m.MAV_MISSION_TYPE_MISSION)
        got.append(wait_for(c, lambda x, s=seq: x.seq == s, 5, f"item {seq}",
                            types="MISSION_ITEM_INT"))
    c.mav.mission_ack_send(sim.sysid, 1, m.MAV_MISSION_ACCEPTED, m.MAV_MISSION_TYPE_MISSION)
    assert (got[0].x, got[0].y) == enu_to_int(0.0, 0.0, home)         # item 0 is home
    for item, p in zip(got[1:], pts):
        assert (item.x, item.y) == enu_to_int(*p, home)
        assert item.command == m.MAV_CMD_NAV_WAYPOINT
    # the legacy float protocol serves the same items
    c.mav.mission_request_send(sim.sysid, 1, 42, m.MAV_MISSION_TYPE_MISSION)
    legacy = wait_for(c, lambda x: x.seq == 42, 5, "MISSION_ITEM 42", types="MISSION_ITEM")
    # (float32 degrees: about 1 m of precision at this longitude, as with ArduPilot)
    assert dist(int_to_enu(round(legacy.x * 1e7), round(legacy.y * 1e7), home), pts[41]) < 1.0
    # clearing leaves home only
    c.mav.mission_clear_all_send(sim.sysid, 1, m.MAV_MISSION_TYPE_MISSION)
    wait_for(c, lambda x: x.type == m.MAV_MISSION_ACCEPTED, 5, "clear ACK", types="MISSION_ACK")
    c.mav.mission_request_list_send(sim.sysid, 1, m.MAV_MISSION_TYPE_MISSION)
    assert wait_for(c, lambda x: True, 5, "MISSION_COUNT", types="MISSION_COUNT").count == 1


def test_legacy_upload_and_requests_go_to_the_sender_only(start_sim, tmp_path):
    port2 = _free_port()
    sim = start_sim("--world", "open-field", "--listen", f"tcp:127.0.0.1:{port2}")
    a = sim.connect(source_system=200, source_component=191)
    b = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port2}", source_system=201,
                                   source_component=192, autoreconnect=False)
    sim.conns.append(b)
    assert b.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
    home = load_world("open-field").home
    a.mav.mission_count_send(sim.sysid, 1, 3, m.MAV_MISSION_TYPE_MISSION)
    seen = set()
    while True:
        msg = a.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                           blocking=True, timeout=5)
        assert msg is not None
        if msg.get_type() == "MISSION_ACK":
            assert msg.type == m.MAV_MISSION_ACCEPTED
            break
        assert (msg.target_system, msg.target_component) == (200, 191)
        seen.add(msg.seq)
        lat, lon = enu_to_int(3.0 * msg.seq, 1.0, home)
        a.mav.mission_item_send(sim.sysid, 1, msg.seq, m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, lat / 1e7, lon / 1e7,
                                0.0, m.MAV_MISSION_TYPE_MISSION)
    assert seen == {0, 1, 2}
    assert b.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST"], blocking=False) is None
    # while a's upload runs, b is refused
    a.mav.mission_count_send(sim.sysid, 1, 2, m.MAV_MISSION_TYPE_MISSION)
    wait_for(a, lambda x: True, 5, "request", types="MISSION_REQUEST_INT")
    b.mav.mission_count_send(sim.sysid, 1, 2, m.MAV_MISSION_TYPE_MISSION)
    ack = wait_for(b, lambda x: True, 5, "DENIED for b", types="MISSION_ACK")
    assert ack.type == m.MAV_MISSION_DENIED
    # a hangs up mid-upload: the protocol is free again for b
    sim.conns.remove(a)
    a.close()
    deadline = time.monotonic() + 10
    req = None
    while req is None and time.monotonic() < deadline:
        b.mav.mission_count_send(sim.sysid, 1, 2, m.MAV_MISSION_TYPE_MISSION)
        req = b.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=1.0)
    assert req is not None and (req.target_system, req.target_component) == (201, 192)


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_auto_reaches_each_waypoint_then_holds(start_sim):
    sim = start_sim("--world", "open-field", "--speedup", "10")
    c = sim.connect()
    home = load_world("open-field").home
    pts = [(5.0, 2.0), (5.0, 6.0), (9.0, 6.0), (12.0, 12.0)]
    assert upload_mission(c, pts, home) == m.MAV_MISSION_ACCEPTED
    assert command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert set_mode(c, AUTO) == m.MAV_RESULT_ACCEPTED
    reached, positions = [], {}
    last_pos = None
    deadline = time.monotonic() + 30
    while len(reached) < 4 and time.monotonic() < deadline:
        msg = c.recv_match(type=["MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT"], blocking=True,
                           timeout=1)
        if msg is None:
            continue
        if msg.get_type() == "GLOBAL_POSITION_INT":
            last_pos = enu_of(msg, home)
        else:
            reached.append(msg.seq)
            positions[msg.seq] = last_pos
    assert reached == [1, 2, 3, 4]
    for seq, p in zip(range(1, 5), pts):
        assert dist(positions[seq], p) < 0.3 + 0.25     # WP_RADIUS + one 10 Hz sample at 2 m/s
    hb = wait_for(c, lambda x: x.custom_mode == HOLD, 10, "HOLD after the mission",
                  types="HEARTBEAT")
    assert hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    cur = wait_for(c, lambda x: True, 5, "MISSION_CURRENT", types="MISSION_CURRENT")
    assert cur.seq == 4 and cur.total == 4 and cur.mission_state == m.MISSION_STATE_COMPLETE
    gp = wait_for(c, lambda x: x.vx == 0 and x.vy == 0, 10, "at rest", types="GLOBAL_POSITION_INT")
    assert dist(enu_of(gp, home), pts[-1]) < 0.35


def test_hold_stops_within_the_braking_distance(start_sim):
    sim = start_sim("--world", "open-field", "--speedup", "1")
    c = sim.connect()
    home = load_world("open-field").home
    c.mav.param_set_send(sim.sysid, 1, b"CRUISE_SPEED", 2.0, m.MAV_PARAM_TYPE_REAL32)
    pv = wait_for(c, lambda x: x.param_id == "CRUISE_SPEED", 5, "PARAM_VALUE", types="PARAM_VALUE")
    assert pv.param_value == 2.0
    c.mav.param_request_read_send(sim.sysid, 1, b"ATC_DECEL_MAX", -1)
    decel = wait_for(c, lambda x: x.param_id == "ATC_DECEL_MAX", 5, "decel",
                     types="PARAM_VALUE").param_value
    assert upload_mission(c, [(18.0, 2.0)], home) == m.MAV_MISSION_ACCEPTED
    command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    set_mode(c, AUTO)
    gp = wait_for(c, lambda x: math.hypot(x.vx, x.vy) >= 190, 15, "cruise speed",
                  types="GLOBAL_POSITION_INT")
    speed = math.hypot(gp.vx, gp.vy) / 100
    p0 = enu_of(gp, home)
    c.mav.command_long_send(sim.sysid, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, HOLD, 0, 0, 0, 0, 0)
    stopped = wait_for(c, lambda x: x.vx == 0 and x.vy == 0, 10, "stop", types="GLOBAL_POSITION_INT")
    travelled = dist(enu_of(stopped, home), p0)
    braking = speed ** 2 / (2 * decel)
    # the command reaches the mock at most a couple of 10 Hz samples after p0 was sent
    assert braking * 0.8 < travelled <= braking + speed * 0.3
    hb = wait_for(c, lambda x: True, 5, "HEARTBEAT", types="HEARTBEAT")
    assert hb.custom_mode == HOLD


def test_arming_rules(start_sim):
    sim = start_sim("--world", "open-field", "--speedup", "5")
    c = sim.connect()
    home = load_world("open-field").home
    assert set_mode(c, AUTO) == m.MAV_RESULT_FAILED                  # no mission: AUTO refused
    upload_mission(c, [(8.0, 2.0)], home)
    assert set_mode(c, AUTO) == m.MAV_RESULT_ACCEPTED
    t0 = wait_for(c, lambda x: True, 5, "GPI", types="GLOBAL_POSITION_INT")
    t1 = wait_for(c, lambda x: x.time_boot_ms > t0.time_boot_ms + 2000, 10, "2 s later",
                  types="GLOBAL_POSITION_INT")
    assert dist(enu_of(t1, home), (2.0, 2.0)) < 0.02                 # disarmed: does not move
    assert (t1.lat, t1.lon) == (t0.lat, t0.lon)
    assert command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 7) == m.MAV_RESULT_DENIED
    # component 0 means any component (MAVProxy's disarm targets it)
    assert command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1, target_component=0) == \
        m.MAV_RESULT_ACCEPTED
    wait_for(c, lambda x: x.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 5, "armed heartbeat",
             types="HEARTBEAT")
    wait_for(c, lambda x: math.hypot(x.vx, x.vy) > 50, 10, "moving", types="GLOBAL_POSITION_INT")
    assert command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, target_component=0) == \
        m.MAV_RESULT_ACCEPTED
    wait_for(c, lambda x: not x.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 5, "disarmed heartbeat",
             types="HEARTBEAT")
    wait_for(c, lambda x: x.vx == 0 and x.vy == 0, 10, "stopped after disarm",
             types="GLOBAL_POSITION_INT")
    # addressed to another system or component: ignored, no ACK
    c.mav.command_long_send(sim.sysid + 1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    c.mav.command_long_send(sim.sysid, 99, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert c.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5) is None
    hb = wait_for(c, lambda x: True, 5, "HEARTBEAT", types="HEARTBEAT")
    assert not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    # SET_MODE (the legacy message) works too and is acknowledged
    c.mav.set_mode_send(sim.sysid, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    ack = wait_for(c, lambda x: x.command == m.MAVLINK_MSG_ID_SET_MODE, 5, "SET_MODE ack",
                   types="COMMAND_ACK")
    assert ack.result == m.MAV_RESULT_ACCEPTED
    wait_for(c, lambda x: x.custom_mode == GUIDED, 5, "GUIDED heartbeat", types="HEARTBEAT")


def _expected_sector_cm(world, x, y, yaw_rad, sector):
    """Independent brute force: min over the wedge of exact ray hits on the world's shapes."""
    best = math.inf
    sx, sy = world.size_m
    for k in range(51):
        body = math.radians(-2.5 + 0.1 * k + 5.0 * sector)
        a = yaw_rad - body
        dx, dy = math.cos(a), math.sin(a)
        ts = []
        if dx > 0:
            ts.append((sx - x) / dx)
        if dx < 0:
            ts.append(-x / dx)
        if dy > 0:
            ts.append((sy - y) / dy)
        if dy < 0:
            ts.append(-y / dy)
        for o in world.obstacles:
            if hasattr(o, "width_m"):
                lo = (o.x_m - o.width_m / 2, o.y_m - o.height_m / 2)
                hi = (o.x_m + o.width_m / 2, o.y_m + o.height_m / 2)
                tmin, tmax = 0.0, math.inf
                for p, d, l, h in ((x, dx, lo[0], hi[0]), (y, dy, lo[1], hi[1])):
                    if abs(d) < 1e-12:
                        if not l <= p <= h:
                            tmin = math.inf
                        continue
                    t1, t2 = sorted(((l - p) / d, (h - p) / d))
                    tmin, tmax = max(tmin, t1), min(tmax, t2)
                if tmin <= tmax:
                    ts.append(tmin)
            else:
                rx, ry = o.x_m - x, o.y_m - y
                b = rx * dx + ry * dy
                disc = b * b - (rx * rx + ry * ry - o.radius_m ** 2)
                if disc >= 0 and b - math.sqrt(disc) >= 0:
                    ts.append(b - math.sqrt(disc))
        best = min(best, min(ts))
    return best * 100


def test_obstacle_distance_agrees_with_the_world_within_one_cell(start_sim):
    sim = start_sim("--world", "paper-fig14", "--speedup", "4")
    c = sim.connect()
    world = load_world("paper-fig14")
    home = world.home
    # drive (in a straight, free line) to where obstacles stand all around, then read one scan
    command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    set_mode(c, GUIDED)
    lat, lon = enu_to_int(7.0, 2.0, home)
    c.mav.set_position_target_global_int_send(0, sim.sysid, 1,
                                              m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000,
                                              lat, lon, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    wait_for(c, lambda x: dist(enu_of(x, home), (7.0, 2.0)) < 0.3 and x.vx == 0 and x.vy == 0,
             30, "arrival at (7, 2)", types="GLOBAL_POSITION_INT")
    gp = wait_for(c, lambda x: True, 5, "GPI", types="GLOBAL_POSITION_INT")
    od = wait_for(c, lambda x: True, 5, "OBSTACLE_DISTANCE", types="OBSTACLE_DISTANCE")
    assert len(od.distances) == 72 and od.increment == 5 and od.angle_offset == 0
    assert (od.min_distance, od.max_distance, od.frame) == (20, 1200, m.MAV_FRAME_BODY_FRD)
    x, y = enu_of(gp, home)
    yaw = math.pi / 2 - math.radians(gp.hdg / 100)
    cell_cm = world.resolution_m * 100
    compared = 0
    for i, got in enumerate(od.distances):
        want = _expected_sector_cm(world, x, y, yaw, i)
        if want > 1200 + cell_cm:
            assert got == 1201, f"sector {i}: nothing within range expected, got {got}"
        elif want < 1200 - cell_cm:
            assert abs(got - want) <= cell_cm + 2, f"sector {i}: got {got} cm, geometry {want:.0f}"
            compared += 1
    assert compared > 40


def test_collisions_counted_and_results_written_on_sigterm(start_sim, tmp_path):
    world = tmp_path / "wall.toml"
    world.write_text("""
[world]
size_m = [12.0, 6.0]
resolution_m = 0.25
[home]
lat_deg = -35.363262
lon_deg = 149.165237
[rover]
x_m = 1.0
y_m = 3.0
[goal]
x_m = 11.0
y_m = 3.0
tolerance_m = 0.75
[[obstacle]]
kind = "box"
x_m = 6.0
y_m = 3.0
width_m = 0.5
height_m = 2.0
""")
    results = tmp_path / "out" / "results.json"
    sim = start_sim("--world", str(world), "--speedup", "10", "--results", str(results))
    c = sim.connect()
    home = load_world(world).home
    upload_mission(c, [(11.0, 3.0)], home)          # straight through the wall
    command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    set_mode(c, AUTO)
    wait_for(c, lambda x: x.vx == 0 and x.vy == 0 and enu_of(x, home)[0] > 4.0, 30,
             "rover stopped by the wall", types="GLOBAL_POSITION_INT")
    assert sim.stop() == 0
    r = json.loads(results.read_text())
    assert set(r) == {"schema", "world", "reached_goal", "collisions", "min_clearance_m",
                      "sim_time_s", "path_length_m", "missions_received", "final_x_m",
                      "final_y_m", "mode", "armed", "mover_contacts"}
    assert r["schema"] == 1 and r["world"] == "wall"
    assert r["collisions"] == 1 and r["min_clearance_m"] < 0
    assert r["reached_goal"] is False and r["missions_received"] == 1
    assert r["mode"] == "AUTO" and r["armed"] is True and r["mover_contacts"] == 0
    assert 5.75 - 0.3 - 0.15 < r["final_x_m"] < 5.75 and r["sim_time_s"] > 1
    assert r["path_length_m"] == pytest.approx(r["final_x_m"] - 1.0, abs=0.05)


def test_stop_when_reached_in_guided(start_sim, tmp_path):
    results = tmp_path / "r.json"
    sim = start_sim("--world", "open-field", "--speedup", "10", "--stop-when-reached",
                    "--results", str(results))
    c = sim.connect()
    home = load_world("open-field").home
    command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    set_mode(c, GUIDED)
    lat, lon = enu_to_int(15.0, 15.0, home)
    c.mav.mission_item_int_send(sim.sysid, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                m.MAV_CMD_NAV_WAYPOINT, 2, 1, 0, 0, 0, 0, lat, lon, 0.0, 0)
    assert sim.proc.wait(timeout=60) == 0
    r = json.loads(results.read_text())
    assert r["reached_goal"] is True and r["mode"] == "GUIDED" and r["collisions"] == 0
    assert dist((r["final_x_m"], r["final_y_m"]), (15.0, 15.0)) <= 0.75 + 0.05


def test_reboot_fault_drops_links_keeps_mission_loses_arming(start_sim):
    sim = start_sim("--world", "open-field", "--speedup", "2", "--reboot-at-s", "6")
    c = sim.connect()
    home = load_world("open-field").home
    upload_mission(c, [(6.0, 2.0), (6.0, 8.0)], home)
    command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    wait_for(c, lambda x: x.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 5, "armed", types="HEARTBEAT")
    before = wait_for(c, lambda x: x.time_boot_ms > 4000, 10, "4 s of sim time",
                      types="GLOBAL_POSITION_INT").time_boot_ms
    # the link drops: the socket closes under us
    deadline = time.monotonic() + 20
    dropped = False
    while time.monotonic() < deadline and not dropped:
        try:
            c.recv_match(blocking=True, timeout=0.5)
            dropped = c.port.fileno() == -1
        except (OSError, ConnectionError):
            dropped = True
        if not dropped:
            try:
                c.port.send(b"")
                data = c.port.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
                dropped = data == b""
            except BlockingIOError:
                pass
            except OSError:
                dropped = True
    assert dropped, "the link did not drop at the reboot"
    sim.conns.remove(c)
    c.close()
    c2 = None
    deadline = time.monotonic() + 20
    while c2 is None and time.monotonic() < deadline:
        try:
            c2 = sim.connect()
        except (OSError, AssertionError):
            time.sleep(0.2)
    assert c2 is not None, "could not reconnect after the reboot"
    gp = wait_for(c2, lambda x: True, 5, "GPI", types="GLOBAL_POSITION_INT")
    assert gp.time_boot_ms < before                          # time_boot_ms restarted
    hb = wait_for(c2, lambda x: True, 5, "HEARTBEAT", types="HEARTBEAT")
    assert not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == MANUAL
    c2.mav.mission_request_list_send(sim.sysid, 1, m.MAV_MISSION_TYPE_MISSION)
    assert wait_for(c2, lambda x: True, 5, "count", types="MISSION_COUNT").count == 3
    hp = wait_for(c2, lambda x: True, 5, "HOME_POSITION", types="HOME_POSITION")
    assert (hp.latitude, hp.longitude) == enu_to_int(0.0, 0.0, home)


def test_corrupt_and_unknown_frames_are_counted_not_fatal(start_sim):
    sim = start_sim("--world", "open-field", "--speedup", "5")
    c = sim.connect()
    good = m.MAVLink_command_long_message(sim.sysid, 1, 31998, 0, 0, 0, 0, 0, 0, 0, 0).pack(c.mav)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(good)
    unknown[7:10] = (60123).to_bytes(3, "little")        # a message id nobody defines
    # a frame header promising a long signed frame swallows what follows until its CRC fails,
    # as in any MAVLink parser; the padding lets the parser resynchronise
    c.port.send(b"\xfd\x09garbage\xfe\x00\x00" + b"\x00" * 300 + bytes(bad_crc) + bytes(unknown))
    assert command(c, 31997) == m.MAV_RESULT_UNSUPPORTED   # still answering
    assert command(c, m.MAV_CMD_DO_SET_MODE, 1, float("nan")) == m.MAV_RESULT_DENIED
    st = wait_for(c, lambda x: x.errors_comm >= 2, 10, "errors_comm counted", types="SYS_STATUS")
    assert st.errors_comm >= 2
    # what a ground station asks for at connect time
    assert command(c, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == \
        m.MAV_RESULT_ACCEPTED
    av = wait_for(c, lambda x: True, 5, "AUTOPILOT_VERSION", types="AUTOPILOT_VERSION")
    assert av.capabilities & m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    c.mav.timesync_send(0, 123456789)
    ts = wait_for(c, lambda x: x.ts1 == 123456789, 5, "TIMESYNC reply", types="TIMESYNC")
    assert ts.tc1 > 0
    c.mav.param_request_list_send(sim.sysid, 1)
    names = set()
    first = wait_for(c, lambda x: True, 5, "PARAM_VALUE", types="PARAM_VALUE")
    names.add(first.param_id)
    while len(names) < first.param_count:
        names.add(wait_for(c, lambda x: True, 5, "PARAM_VALUE", types="PARAM_VALUE").param_id)
    assert {"WP_RADIUS", "CRUISE_SPEED"} <= names


def test_loss_drops_frames_and_lidar_dropout(start_sim):
    sim = start_sim("--world", "open-field", "--speedup", "5", "--loss", "0.5",
                    "--lidar-dropout", "1.0", "--seed", "3")
    c = sim.connect()
    stamps = []
    while len(stamps) < 60:
        msg = c.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5)
        assert msg is not None
        stamps.append(msg.time_boot_ms)
    rate = 59 / ((stamps[-1] - stamps[0]) / 1000)
    assert 3.0 < rate < 7.0                                    # 10 Hz, half of it lost
    od = wait_for(c, lambda x: True, 10, "OBSTACLE_DISTANCE", types="OBSTACLE_DISTANCE")
    assert set(od.distances) == {65535}


def test_fence_served_and_udp_output_and_no_obstacle_distance(start_sim):
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gport = gcs.getsockname()[1]
    gcs.close()
    sim = start_sim("--world", "fenced", "--out", f"udp:127.0.0.1:{gport}",
                    "--no-obstacle-distance", "--speedup", "4")
    u = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gport}", source_system=250)
    sim.conns.append(u)
    assert u.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
    u.target_system, u.target_component = sim.sysid, 1
    u.mav.mission_request_list_send(sim.sysid, 1, m.MAV_MISSION_TYPE_FENCE)   # replies accepted
    cnt = wait_for(u, lambda x: x.mission_type == m.MAV_MISSION_TYPE_FENCE, 5, "fence count",
                   types="MISSION_COUNT")
    assert cnt.count == 4
    u.mav.mission_request_int_send(sim.sysid, 1, 2, m.MAV_MISSION_TYPE_FENCE)
    item = wait_for(u, lambda x: x.seq == 2, 5, "fence item", types="MISSION_ITEM_INT")
    home = load_world("fenced").home
    assert item.command == m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    assert dist(int_to_enu(item.x, item.y, home), (19.0, 19.0)) < 0.01
    c = sim.connect()
    assert c.recv_match(type="OBSTACLE_DISTANCE", blocking=True, timeout=2) is None


def test_bad_input_is_one_line_and_exit_2():
    for args in (["--world", "no-such-world"], ["--loss", "2"], ["--listen", "tcp:nowhere"]):
        p = subprocess.run([sys.executable, "-m", "sitl_mock", *args], capture_output=True,
                           text=True, timeout=30)
        assert p.returncode == 2, args
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_latency_is_one_way_sim_time_in_each_direction(start_sim):
    sim = start_sim("--world", "open-field", "--latency-ms", "500", "--speedup", "2")
    c = sim.connect()
    t0 = wait_for(c, lambda x: True, 5, "GPI", types="GLOBAL_POSITION_INT").time_boot_ms
    c.mav.command_long_send(sim.sysid, 1, 31996, 0, 0, 0, 0, 0, 0, 0, 0)
    while True:   # the ACK, then the first position sent after it
        msg = c.recv_match(type=["COMMAND_ACK", "GLOBAL_POSITION_INT"], blocking=True, timeout=10)
        assert msg is not None
        if msg.get_type() == "COMMAND_ACK":
            assert msg.command == 31996
            break
        last = msg.time_boot_ms
    after = wait_for(c, lambda x: True, 5, "GPI", types="GLOBAL_POSITION_INT").time_boot_ms
    # GPI(t0) reached us 0.5 s after t0; the command took 0.5 s to arrive: the ACK left at
    # >= t0 + 1 s; everything after it too (one tick of slack)
    assert after >= t0 + 1000 - 20
    assert last >= t0 + 500     # positions kept streaming while the command was in flight


def test_upload_in_auto_goes_on_from_the_current_index_clamped(start_sim):
    sim = start_sim("--world", "open-field", "--speedup", "8")
    c = sim.connect()
    home = load_world("open-field").home
    upload_mission(c, [(4.0, 2.0), (6.0, 2.0), (8.0, 2.0), (10.0, 2.0)], home)
    command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    set_mode(c, AUTO)
    wait_for(c, lambda x: x.seq == 2, 20, "waypoint 2 reached", types="MISSION_ITEM_REACHED")
    # current is 3 now; the new mission has items 1..2 only: the rover goes on with item 2
    new = [(6.0, 8.0), (9.0, 9.0)]
    assert upload_mission(c, new, home) == m.MAV_MISSION_ACCEPTED
    cur = wait_for(c, lambda x: x.total == 2, 5, "MISSION_CURRENT of the new mission",
                   types="MISSION_CURRENT")
    assert cur.seq == 2 and cur.mission_state == m.MISSION_STATE_ACTIVE
    hb = wait_for(c, lambda x: True, 5, "HEARTBEAT", types="HEARTBEAT")
    assert hb.custom_mode == AUTO
    reached = wait_for(c, lambda x: True, 20, "new item 2 reached", types="MISSION_ITEM_REACHED")
    assert reached.seq == 2
    gp = wait_for(c, lambda x: x.vx == 0 and x.vy == 0, 10, "at rest", types="GLOBAL_POSITION_INT")
    assert dist(enu_of(gp, home), new[1]) < 0.35
    # MISSION_SET_CURRENT then AUTO again flies item 1 of the new mission
    c.mav.mission_set_current_send(sim.sysid, 1, 1)
    wait_for(c, lambda x: x.seq == 1, 5, "current = 1", types="MISSION_CURRENT")
    set_mode(c, AUTO)
    assert wait_for(c, lambda x: True, 20, "item 1", types="MISSION_ITEM_REACHED").seq == 1

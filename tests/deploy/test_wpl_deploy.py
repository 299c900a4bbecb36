"""QGC WPL 110 round trips: the companion's save path -> MAVProxy's parser (pymavlink mavwp)
and the mock's own reader -> the same items; `plan --wpl` -> `sim --mission` -> the mission
the mock serves."""

import dataclasses
import os
import zlib

import pytest

os.environ.setdefault("MAVLINK20", "1")   # mavwp builds MAVLink 2 items (mission_type)
from pymavlink import mavutil, mavwp  # noqa: E402

from companion.geodesy import Home, enu_to_geodetic
from companion.mission import waypoint_items
from companion.mission_files import MissionSaver, mission_crc32, mission_items, wpl_items
from companion.wpl import read_wpl
from sitl_mock.sim import read_wpl as sim_read_wpl

m = mavutil.mavlink
#: a waypoint file holds float frames; the wire the *_INT frames of the same meaning
FLOAT_FRAME = {m.MAV_FRAME_GLOBAL_INT: m.MAV_FRAME_GLOBAL,
               m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: m.MAV_FRAME_GLOBAL_RELATIVE_ALT}


def _same_frame(frame: int) -> int:
    return FLOAT_FRAME.get(frame, frame)
HOME = Home(-35.363262, 149.165237, 584.0)
ROUTE_M = [(0.4, 0.1), (1.7, 2.25), (3.0, 2.25), (5.123, -4.5), (-7.0, 12.75)]


@pytest.fixture
def uploaded():
    """The MAVLink items the companion uploads for ROUTE_M (item 0 = home)."""
    return waypoint_items(ROUTE_M, HOME)


def test_saved_file_parses_in_mavproxy_loader_to_the_uploaded_items(tmp_path, uploaded):
    path = MissionSaver(tmp_path / "missions", clock=lambda: 1765700000.25).save(uploaded)
    assert path.name == "mission-20251214T081320.250Z-0001.waypoints"
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(uploaded)
    for it in uploaded:
        w = loader.wp(it.seq)
        assert w.seq == it.seq and w.command == it.command
        assert w.frame == _same_frame(it.frame)
        assert round(w.x * 1e7) == it.x and round(w.y * 1e7) == it.y
        assert w.z == pytest.approx(it.z)
        assert w.autocontinue == 1
    assert loader.wp(0).current == 1      # home, as MAVProxy writes it


def test_saved_file_reads_back_in_the_sim_and_the_companion_as_the_same_items(tmp_path, uploaded):
    path = MissionSaver(tmp_path).save(uploaded)
    sim_items = sim_read_wpl(path)
    assert [(s.seq, _same_frame(s.frame), s.command, s.x, s.y, s.z) for s in sim_items] == \
        [(u.seq, _same_frame(u.frame), u.command, u.x, u.y, u.z) for u in uploaded]
    back = mission_items(read_wpl(path))
    assert [dataclasses.replace(b, frame=_same_frame(b.frame)) for b in back] == \
        [dataclasses.replace(u, frame=_same_frame(u.frame)) for u in uploaded]
    assert zlib.crc32(path.read_bytes()) == mission_crc32(uploaded)


def test_each_upload_gets_its_own_file(tmp_path, uploaded):
    saver = MissionSaver(tmp_path, clock=lambda: 1765700000.0)
    a, b = saver.save(uploaded), saver.save(uploaded[:3])
    assert a != b and sorted(p.name for p in tmp_path.iterdir()) == [a.name, b.name]
    assert len(read_wpl(b)) == 3


def test_degree_digits_keep_a_centimetre(uploaded):
    # 8 decimals in the file (about 1 mm); the wire has degE7: a round trip is exact
    for w, it in zip(wpl_items(uploaded), uploaded):
        assert round(w.lat_deg * 1e7) == it.x and round(w.lon_deg * 1e7) == it.y


@pytest.mark.e2e
def test_plan_wpl_loads_into_sim_mission(tmp_path, start_sim):
    from deploy_helpers import rover_planner

    from planner import GridMap

    world = "sitl_mock/worlds/open-field.toml"
    wpl = tmp_path / "route.waypoints"
    done = rover_planner("plan", "--map", world, "--start", "8,8", "--goal", "60,20", "--json",
                         "--wpl", str(wpl), "--home=-35.363262,149.165237,584")
    assert done.returncode == 0, done.stderr
    items = read_wpl(wpl)
    assert items[0].lat_deg == HOME.lat_deg and items[0].alt_m == 584.0
    # the path's ends, in ENU via the map's placement, then lat/lon around home
    grid = GridMap.load(world)
    ends_m = grid.cells_to_world([(8, 8), (60, 20)])
    for it, (x, y) in ((items[1], ends_m[0]), (items[-1], ends_m[1])):
        lat, lon = enu_to_geodetic(x, y, HOME)
        assert it.lat_deg == pytest.approx(lat, abs=2e-8) and it.lon_deg == pytest.approx(lon, abs=2e-8)

    sim = start_sim("--world", "open-field", "--mission", str(wpl))
    conn = mavutil.mavlink_connection(sim.address, source_system=255, source_component=190,
                                      autoreconnect=False)
    try:
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
        conn.mav.mission_request_list_send(1, 1, m.MAV_MISSION_TYPE_MISSION)
        count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=10)
        assert count is not None and count.count == len(items)
        for it in items[1:]:
            conn.mav.mission_request_int_send(1, 1, it.seq, m.MAV_MISSION_TYPE_MISSION)
            got = conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=10,
                                  condition=f"MISSION_ITEM_INT.seq=={it.seq}")
            assert got is not None
            assert (got.x, got.y) == (round(it.lat_deg * 1e7), round(it.lon_deg * 1e7))
            assert got.command == m.MAV_CMD_NAV_WAYPOINT
            assert got.frame == m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        conn.mav.mission_ack_send(1, 1, m.MAV_MISSION_ACCEPTED, m.MAV_MISSION_TYPE_MISSION)
    finally:
        conn.close()

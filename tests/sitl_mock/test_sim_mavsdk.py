"""A second standard client against the mock: MAVSDK (the native C++ library, v4 Python binding).

MAVSDK is stricter than MAVProxy about what an autopilot must answer before it counts as one
(heartbeat with autopilot and vehicle type, AUTOPILOT_VERSION, home, the mission protocol's
acks and types, flight-mode mapping for ArduPilot Rover). Here it connects as a ground station
over loopback TCP, reads telemetry, uploads and downloads a mission, arms, starts the mission
(which sets AUTO through ArduPilot Rover's mode numbers) and watches the rover reach the last
waypoint, then holds and disarms.
"""

from __future__ import annotations

import math
import time

import pytest
from sim_helpers import SimProcess

from sitl_mock.geodesy import enu_to_int, int_to_enu
from sitl_mock.world import load_world

mavsdk = pytest.importorskip("mavsdk", minversion="4.1",
                             reason="mavsdk (native binding, test extra) not installed")

from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.info import Info  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

NAV_WAYPOINT = 16
FRAME_GLOBAL_RELATIVE_ALT_INT = 6


def _known(lat_deg: float) -> bool:
    """MAVSDK reports an unknown position or home as NaN (or 0 before the first message)."""
    return math.isfinite(lat_deg) and lat_deg != 0.0


def _until(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture
def sim(tmp_path):
    s = SimProcess(["--world", "open-field", "--speedup", "4"], tmp_path)
    yield s
    s.stop()


@pytest.fixture
def ground_station(sim):
    gcs = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        assert gcs.add_any_connection(f"tcpout://127.0.0.1:{sim.port}") == \
            mavsdk.ConnectionResult.SUCCESS
        system = gcs.first_autopilot(10.0)
        assert system is not None, "MAVSDK saw no autopilot within 10 s"
        yield system
    finally:
        gcs.destroy()


def _item(seq: int, lat_e7: int, lon_e7: int) -> MissionItem:
    return MissionItem(seq=seq, frame=FRAME_GLOBAL_RELATIVE_ALT_INT, command=NAV_WAYPOINT,
                       current=1 if seq == 0 else 0, autocontinue=1, param1=0.0, param2=0.0,
                       param3=0.0, param4=math.nan, x=lat_e7, y=lon_e7, z=0.0, mission_type=0)


def test_mavsdk_sees_an_ardupilot_rover_at_the_worlds_start(ground_station):
    world = load_world("open-field")
    assert ground_station.autopilot_type() == mavsdk.Autopilot.ARDUPILOT
    assert ground_station.vehicle_type() == mavsdk.Vehicle.ROVER
    tel = Telemetry(ground_station)
    home = _until(lambda: tel.home() if _known(tel.home().latitude_deg) else None, 10.0,
                  "home")
    assert abs(home.latitude_deg - world.home.lat_deg) < 1e-6
    assert abs(home.longitude_deg - world.home.lon_deg) < 1e-6
    pos = _until(lambda: tel.position() if _known(tel.position().latitude_deg) else None,
                 10.0, "a position")
    x_m, y_m = int_to_enu(round(pos.latitude_deg * 1e7), round(pos.longitude_deg * 1e7),
                          world.home)
    assert math.hypot(x_m - world.rover.x_m, y_m - world.rover.y_m) < 0.05
    assert not tel.armed()
    assert Info(ground_station).get_version().flight_sw_major >= 4


def test_mavsdk_uploads_flies_and_downloads_a_mission(ground_station):
    world = load_world("open-field")
    tel, mission, action = (Telemetry(ground_station), MissionRaw(ground_station),
                            Action(ground_station))
    _until(lambda: _known(tel.position().latitude_deg), 10.0, "a position")
    x0, y0 = world.rover.x_m, world.rover.y_m
    targets = [(x0 + 3.0, y0), (x0 + 3.0, y0 + 3.0)]
    home_int = enu_to_int(0.0, 0.0, world.home)
    items = [_item(0, *home_int)] + [_item(i + 1, *enu_to_int(x, y, world.home))
                                     for i, (x, y) in enumerate(targets)]
    mission.upload_mission(items)
    back = mission.download_mission()
    assert [(b.seq, b.command) for b in back] == [(i, NAV_WAYPOINT) for i in range(3)]
    assert [(b.x, b.y) for b in back[1:]] == [(it.x, it.y) for it in items[1:]]

    action.arm()
    _until(tel.armed, 5.0, "armed")
    mission.start_mission()
    _until(lambda: tel.flight_mode() == FlightMode.MISSION, 5.0, "MISSION flight mode")

    def near_last():
        p = tel.position()
        x, y = int_to_enu(round(p.latitude_deg * 1e7), round(p.longitude_deg * 1e7), world.home)
        return math.hypot(x - targets[-1][0], y - targets[-1][1]) < 1.0

    _until(near_last, 60.0, "the rover at the last waypoint")
    action.hold()
    _until(lambda: tel.flight_mode() == FlightMode.HOLD, 5.0, "HOLD flight mode")
    action.disarm()
    _until(lambda: not tel.armed(), 5.0, "disarmed")

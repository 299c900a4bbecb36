"""A lidar driver beside ArduPilot: OBSTACLE_DISTANCE from another component of the vehicle
reaches the companion (ArduPilot consumes it with PRX1_TYPE = 2 but never sends it), while
another vehicle's, or another companion's, does not. Real UDP sockets on loopback."""

import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.link import Link  # noqa: E402

m = mavutil.mavlink


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _obstacle(conn, first_cm: int) -> None:
    conn.mav.obstacle_distance_send(int(time.monotonic() * 1e6), m.MAV_DISTANCE_SENSOR_LASER,
                                    [first_cm] + [1201] * 71, 5, 20, 1200, 5.0, 0.0,
                                    m.MAV_FRAME_BODY_FRD)


def test_obstacle_distance_from_a_lidar_component_is_accepted():
    port = _free_udp_port()
    link = Link(f"udpin:127.0.0.1:{port}")
    senders = {name: mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                                source_component=compid)
               for name, sysid, compid in (("autopilot", 1, 1), ("lidar", 1, 196),
                                           ("other_vehicle", 2, 196), ("other_companion", 1, 191))}
    seen = []
    link.on("OBSTACLE_DISTANCE", lambda msg: seen.append(
        (msg.get_srcSystem(), msg.get_srcComponent(), msg.distances[0])))
    try:
        ap = senders["autopilot"]
        deadline = time.monotonic() + 10
        while link.target is None and time.monotonic() < deadline:
            ap.mav.heartbeat_send(m.MAV_TYPE_GROUND_ROVER, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3)
            link.poll(0.1)
        assert (link.target.sysid, link.target.compid) == (1, 1)
        for cm, name in ((300, "lidar"), (400, "other_vehicle"), (500, "other_companion"),
                         (600, "autopilot")):
            _obstacle(senders[name], cm)
        deadline = time.monotonic() + 10
        while len(seen) < 2 and time.monotonic() < deadline:
            link.poll(0.1)
        link.poll(0.3)   # anything else would have arrived by now
        assert sorted(seen) == [(1, 1, 600), (1, 196, 300)]
        assert link.counters["other_sources"] >= 2
    finally:
        for c in senders.values():
            c.close()
        link.close()

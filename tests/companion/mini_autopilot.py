"""A minimal MAVLink autopilot for protocol tests of the companion: real pymavlink over TCP.

It serves one client on a `tcpin` port: heartbeats (plus a ground station's heartbeat from
sysid 255 first, which the companion must ignore), GLOBAL_POSITION_INT / ATTITUDE /
HOME_POSITION, COMMAND_ACK for every COMMAND_LONG, and the mission protocol server side.
`drop_first_request_answer` swallows the first MISSION_ITEM_INT it is sent (a lost frame) to
exercise the client's retry. Not a mock of pymavlink: it is a peer speaking MAVLink.
"""

from __future__ import annotations

import os
import socket
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class MiniAutopilot(threading.Thread):
    def __init__(self, sysid=1, signing_key=None, drop_first_item=False, fence=()):
        super().__init__(daemon=True)
        self.port = free_port()
        self.sysid = sysid
        self.conn = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{self.port}",
                                               source_system=sysid, source_component=1,
                                               dialect="ardupilotmega")
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True,
                                    allow_unsigned_callback=lambda m, i: False)
        self.stop_flag = threading.Event()
        self.drop_first_item = drop_first_item
        self.mission: list = []
        self.fence = list(fence)
        self.commands: list = []
        self.current = 0
        self.mode = 4
        self.t0 = time.monotonic()
        self.rx_items = []
        self.heard_companion_heartbeat = None
        self._upload = None
        self.armed = False
        self.scans_paused = threading.Event()
        self.mode_log: list = []  # (time_boot_ms, mode) for every DO_SET_MODE received

    def boot_ms(self):
        return int((time.monotonic() - self.t0) * 1000)

    def run(self):
        next_tick = 0.0
        tick = 0
        while not self.stop_flag.is_set():
            now = time.monotonic()
            if now >= next_tick:
                next_tick = now + 0.1
                tick += 1
                m = self.conn.mav
                try:
                    if tick % 5 == 1:
                        # a ground station on the same link first: must be ignored
                        m.srcSystem = 255
                        m.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                         0, 0, 0)
                        m.srcSystem = self.sysid
                        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                        if self.armed:
                            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                        m.heartbeat_send(mavlink.MAV_TYPE_GROUND_ROVER,
                                         mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode, 4)
                    if not self.scans_paused.is_set():
                        m.obstacle_distance_send(self.boot_ms() * 1000,
                                                 mavlink.MAV_DISTANCE_SENSOR_LASER, [1201] * 72,
                                                 5, 20, 1200, 5.0, 0.0,
                                                 mavlink.MAV_FRAME_BODY_FRD)
                    m.global_position_int_send(self.boot_ms(), -353632620, 1491652370, 584000,
                                               0, 0, 0, 0, 9000)
                    m.attitude_send(self.boot_ms(), 0.0, 0.0, 1.5707963, 0, 0, 0)
                    m.home_position_send(-353632620, 1491652370, 584000, 0, 0, 0,
                                         [1, 0, 0, 0], 0, 0, 0)
                except OSError:
                    pass
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            if msg is not None:
                self.handle(msg)

    def handle(self, msg):
        t = msg.get_type()
        m = self.conn.mav
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if t == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER:
            self.heard_companion_heartbeat = src
        elif t == "COMMAND_LONG":
            self.commands.append((msg.command, msg.param1, msg.param2))
            if msg.command == mavlink.MAV_CMD_DO_SET_MODE:
                self.mode = int(msg.param2)
                self.mode_log.append((self.boot_ms(), self.mode))
            if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = msg.param1 == 1
            if msg.command == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
                self.current = int(msg.param1)
            m.command_ack_send(msg.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, *src)
        elif t == "MISSION_COUNT":
            self._upload = {"n": msg.count, "items": [None] * msg.count, "type": msg.mission_type,
                            "src": src}
            self.rx_items = []
            if msg.count == 0:
                m.mission_ack_send(*src, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)
            else:
                m.mission_request_int_send(*src, 0, msg.mission_type)
        elif t == "MISSION_ITEM_INT" and self._upload is not None:
            if self.drop_first_item:
                self.drop_first_item = False
                return  # lost: the client must send it again
            up = self._upload
            self.rx_items.append(msg.seq)
            up["items"][msg.seq] = msg
            nxt = next((k for k, v in enumerate(up["items"]) if v is None), None)
            if nxt is None:
                if up["type"] == mavlink.MAV_MISSION_TYPE_FENCE:
                    self.fence = up["items"]
                else:
                    self.mission = up["items"]
                m.mission_ack_send(*src, mavlink.MAV_MISSION_ACCEPTED, up["type"])
                self._upload = None
            else:
                m.mission_request_int_send(*src, nxt, up["type"])
        elif t == "MISSION_REQUEST_LIST":
            items = self.fence if msg.mission_type == mavlink.MAV_MISSION_TYPE_FENCE else self.mission
            m.mission_count_send(*src, len(items), msg.mission_type)
        elif t == "MISSION_REQUEST_INT":
            items = self.fence if msg.mission_type == mavlink.MAV_MISSION_TYPE_FENCE else self.mission
            it = items[msg.seq]
            m.mission_item_int_send(*src, msg.seq, it.frame, it.command, 0, 1, it.param1,
                                    it.param2, it.param3, it.param4, it.x, it.y, it.z,
                                    msg.mission_type)

    def stop(self):
        self.stop_flag.set()
        self.join(timeout=5)
        self.conn.close()

"""What the autopilot says and hears on a link (ArduPilot's GCS_MAVLink, for the mock).

Telemetry builders (one per streamed message, sim-time stamped), the per-link stream table
(MAV_CMD_SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM), and the handlers for commands, modes,
parameters, guided targets and time sync. Every COMMAND_LONG / COMMAND_INT gets a COMMAND_ACK
(UNSUPPORTED for commands the mock does not know). Messages addressed to another system or
component are ignored; component 0 means any.
"""

from __future__ import annotations

import logging
import math
import struct
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import autopilot as ap
from sitl_mock.geodesy import enu_to_int, enu_velocity_to_ned_cms, enu_yaw_to_hdg_cdeg, \
    enu_yaw_to_ned, int_to_enu
from sitl_mock.lidar import MAX_CM, MIN_CM, SECTOR_DEG
from sitl_mock.mission import MISSION

if TYPE_CHECKING:
    from sitl_mock.endpoint import Link
    from sitl_mock.sim import Simulation

log = logging.getLogger(__name__)

#: streamed message -> default interval in sim seconds (None = off until asked for)
DEFAULT_INTERVALS: dict[str, float | None] = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "GPS_RAW_INT": 0.2, "GLOBAL_POSITION_INT": 0.1,
    "ATTITUDE": 0.1, "HOME_POSITION": 1.0, "OBSTACLE_DISTANCE": 0.1, "MISSION_CURRENT": 1.0,
    "SYSTEM_TIME": 1.0,
}
#: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM_*) -> messages, as ArduPilot groups them
STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT"),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT",),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "OBSTACLE_DISTANCE"),
}
MSG_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_INTERVALS}
MSG_NAMES = {v: k for k, v in MSG_IDS.items()}
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255   # 4.5.7 official, as ArduPilot packs it
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
_SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_GPS
            | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_AHRS)
_PARAM_NAMES = list(ap.PARAMS)


class Gcs:
    """Builds telemetry and handles inbound messages for one `Simulation`."""

    def __init__(self, sim: "Simulation"):
        self.sim = sim

    # --------------------------------------------------------------------- telemetry
    def build(self, name: str):
        """The current value of streamed message `name` (None when there is nothing to say)."""
        sim = self.sim
        ap_ = sim.autopilot
        rover = sim.scene.rover
        boot_ms = sim.time_boot_ms()
        if name == "HEARTBEAT":
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            if ap_.armed:
                base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            if ap_.mode in (ap.AUTO, ap.GUIDED, ap.RTL, 12):
                base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            if ap_.mode == ap.AUTO:
                base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
            if ap_.mode == ap.MANUAL:
                base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            status = mavlink.MAV_STATE_ACTIVE if ap_.armed else mavlink.MAV_STATE_STANDBY
            return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GROUND_ROVER,
                                                     mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                                     ap_.mode, status, 3)
        if name == "SYS_STATUS":
            errors = min(sum(link.bad_frames for link in sim.wire.links), 65535)
            frames = sum(link.frames_in + link.lost_in for link in sim.wire.links)
            lost = sum(link.lost_in for link in sim.wire.links)
            drop = int(10000 * lost / frames) if frames else 0
            return mavlink.MAVLink_sys_status_message(_SENSORS, _SENSORS, _SENSORS, 150, 12600, 100,
                                                      95, drop, errors, 0, 0, 0, 0)
        lat, lon = enu_to_int(rover.x_m, rover.y_m, sim.home)
        alt_mm = int(round(sim.home.alt_m * 1000))
        if name == "GPS_RAW_INT":
            speed = abs(rover.speed_mps)
            return mavlink.MAVLink_gps_raw_int_message(
                int(sim.clock.now_s * 1e6), mavlink.GPS_FIX_TYPE_RTK_FIXED, lat, lon, alt_mm, 30, 50,
                int(round(speed * 100)), enu_yaw_to_hdg_cdeg(rover.yaw_rad), 16, alt_mm, 20, 30, 10,
                0, 0)
        if name == "GLOBAL_POSITION_INT":
            vx, vy = enu_velocity_to_ned_cms(*rover.velocity_mps)
            return mavlink.MAVLink_global_position_int_message(
                boot_ms, lat, lon, alt_mm, 0, vx, vy, 0, enu_yaw_to_hdg_cdeg(rover.yaw_rad))
        if name == "ATTITUDE":
            return mavlink.MAVLink_attitude_message(boot_ms, 0.0, 0.0, enu_yaw_to_ned(rover.yaw_rad),
                                                    0.0, 0.0, -rover.yaw_rate_rps)
        if name == "HOME_POSITION":
            hlat, hlon = enu_to_int(0.0, 0.0, sim.home)
            return mavlink.MAVLink_home_position_message(hlat, hlon, alt_mm, 0.0, 0.0, 0.0,
                                                         [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                         int(sim.clock.now_s * 1e6))
        if name == "OBSTACLE_DISTANCE":
            if not sim.obstacle_distance:
                return None
            return mavlink.MAVLink_obstacle_distance_message(
                int(sim.scan_time_s * 1e6), mavlink.MAV_DISTANCE_SENSOR_LASER,
                [int(v) for v in sim.scan_cm], int(SECTOR_DEG), MIN_CM, MAX_CM, float(SECTOR_DEG),
                0.0, mavlink.MAV_FRAME_BODY_FRD)
        if name == "MISSION_CURRENT":
            return self.mission_current()
        if name == "SYSTEM_TIME":
            return mavlink.MAVLink_system_time_message(int((sim.unix0_s + sim.clock.now_s) * 1e6),
                                                       boot_ms)
        return None

    def mission_current(self):
        """MISSION_CURRENT with the total and ArduPilot's mission state."""
        ap_ = self.sim.autopilot
        count = self.sim.store.count(MISSION)
        if count <= 1:
            state = mavlink.MISSION_STATE_NO_MISSION
        elif ap_.mission_complete:
            state = mavlink.MISSION_STATE_COMPLETE
        elif ap_.mode == ap.AUTO:
            state = mavlink.MISSION_STATE_ACTIVE
        elif ap_.current_seq <= 1:
            state = mavlink.MISSION_STATE_NOT_STARTED
        else:
            state = mavlink.MISSION_STATE_PAUSED
        return mavlink.MAVLink_mission_current_message(ap_.current_seq, max(count - 1, 0), state,
                                                       1 if ap_.mode == ap.AUTO else 0)

    def autopilot_version(self):
        """AUTOPILOT_VERSION as ArduPilot Rover 4.5.7 would describe itself."""
        uid2 = list(struct.pack("<Q", 0x5349544C4D4F434B + self.sim.sysid)) + [0] * 10
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741,
            0x4D4F434B00000000 + self.sim.sysid, uid2)

    def param_value(self, name: str):
        """PARAM_VALUE for one parameter."""
        return mavlink.MAVLink_param_value_message(
            name.encode(), float(self.sim.autopilot.params[name]), mavlink.MAV_PARAM_TYPE_REAL32,
            len(_PARAM_NAMES), _PARAM_NAMES.index(name))

    # ---------------------------------------------------------------------- inbound
    def handle(self, link: "Link", msg) -> None:
        """Act on one message from a client on `link`."""
        sim = self.sim
        kind = msg.get_type()
        target_sys = getattr(msg, "target_system", None)
        if target_sys is not None and target_sys not in (0, sim.sysid):
            return
        target_comp = getattr(msg, "target_component", None)
        if target_comp is not None and target_comp not in (0, 1) and kind != "SET_MODE":
            return
        handler = getattr(self, "_on_" + kind.lower(), None)
        if handler is not None:
            handler(link, msg)
            return
        if kind.startswith("MISSION_"):
            sim.mission_server.handle(link, msg)

    def _reply(self, link, msg) -> None:
        self.sim.wire.send(link, msg, self.sim.clock.now_s)

    def _ack(self, link, msg, command: int, result: int) -> None:
        self._reply(link, mavlink.MAVLink_command_ack_message(
            command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_mission_item_int(self, link, msg) -> None:
        if msg.current == 2:   # ArduPilot's "guided mode waypoint" (MAVProxy `guided`)
            self._guided_to_int(link, msg, msg.x, msg.y, msg.frame, ack_mission=True)
            return
        self.sim.mission_server.handle(link, msg)

    def _on_mission_item(self, link, msg) -> None:
        if msg.current == 2:
            self._guided_to_int(link, msg, int(msg.x * 1e7), int(msg.y * 1e7), msg.frame,
                                ack_mission=True)
            return
        self.sim.mission_server.handle(link, msg)

    def _guided_to_int(self, link, msg, lat_e7: int, lon_e7: int, frame: int,
                       ack_mission: bool) -> bool:
        sim = self.sim
        x, y = int_to_enu(lat_e7, lon_e7, sim.home)
        ok = sim.autopilot.set_guided_target(x, y, sim.scene.rover)
        if ack_mission:
            result = mavlink.MAV_MISSION_ACCEPTED if ok else mavlink.MAV_MISSION_ERROR
            self._reply(link, mavlink.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), result, MISSION))
        return ok

    def _on_mission_set_current(self, link, msg) -> None:
        sim = self.sim
        if sim.autopilot.set_current(msg.seq, sim.scene.rover):
            sim.flush_events()
        else:
            self._reply(link, self.mission_current())

    def _on_set_mode(self, link, msg) -> None:
        ok = False
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            ok, _why = self.sim.autopilot.set_mode(int(msg.custom_mode), self.sim.scene.rover)
        self._ack(link, msg, mavlink.MAVLINK_MSG_ID_SET_MODE,
                  mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED)
        self.sim.flush_events()

    def _on_set_position_target_global_int(self, link, msg) -> None:
        if msg.type_mask & 0b111 == 0b111:
            return   # position ignored: velocity / yaw targets are not modelled
        self._guided_to_int(link, msg, msg.lat_int, msg.lon_int, msg.coordinate_frame, False)

    def _on_set_position_target_local_ned(self, link, msg) -> None:
        if msg.type_mask & 0b111 == 0b111:
            return
        sim = self.sim
        x, y = msg.y, msg.x    # NED north, east -> ENU east, north
        if msg.coordinate_frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED,
                                    mavlink.MAV_FRAME_LOCAL_OFFSET_NED):
            r = sim.scene.rover
            if msg.coordinate_frame == mavlink.MAV_FRAME_LOCAL_OFFSET_NED:
                x, y = r.x_m + msg.y, r.y_m + msg.x
            else:   # body: x forward, y right
                c, s = math.cos(r.yaw_rad), math.sin(r.yaw_rad)
                x, y = r.x_m + msg.x * c + msg.y * s, r.y_m + msg.x * s - msg.y * c
        sim.autopilot.set_guided_target(x, y, sim.scene.rover)

    def _on_param_request_list(self, link, msg) -> None:
        for name in _PARAM_NAMES:
            self._reply(link, self.param_value(name))

    def _on_param_request_read(self, link, msg) -> None:
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
        if msg.param_index >= 0:
            if msg.param_index < len(_PARAM_NAMES):
                self._reply(link, self.param_value(_PARAM_NAMES[msg.param_index]))
            return
        if name in self.sim.autopilot.params:
            self._reply(link, self.param_value(name))

    def _on_param_set(self, link, msg) -> None:
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
        if self.sim.autopilot.set_param(name, float(msg.param_value)):
            self.sim.wire.broadcast(self.param_value(name), self.sim.clock.now_s)

    def _on_request_data_stream(self, link, msg) -> None:
        if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL:
            names = [n for group in STREAM_GROUPS.values() for n in group]
        else:
            names = list(STREAM_GROUPS.get(msg.req_stream_id, ()))
        on = msg.start_stop and msg.req_message_rate > 0
        for name in names:
            self.sim.set_interval(link, name, 1.0 / msg.req_message_rate if on else None)

    def _on_timesync(self, link, msg) -> None:
        if msg.tc1 == 0:
            now_ns = int(self.sim.time_boot_ms() * 1_000_000)
            self._reply(link, mavlink.MAVLink_timesync_message(now_ns, msg.ts1))

    def _on_file_transfer_protocol(self, link, msg) -> None:
        # MAVFTP is optional: NAK every request (UnknownCommand) so a client falls back at once
        payload = bytes(msg.payload)
        seq = int.from_bytes(payload[0:2], "little")
        session, opcode = payload[2], payload[3]
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2], reply[3], reply[4], reply[5] = session, 129, 1, opcode   # NAK, size 1, req_opcode
        reply[12] = 7                                                       # UnknownCommand
        self._reply(link, mavlink.MAVLink_file_transfer_protocol_message(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)))

    def _on_command_long(self, link, msg) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(link, msg, msg.command, p, None)

    def _on_command_int(self, link, msg) -> None:
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
        self._command(link, msg, msg.command, p, msg.frame)

    def _command(self, link, msg, command: int, p: list, int_frame: int | None) -> None:
        try:
            self._command_checked(link, msg, command, p, int_frame)
        except (ValueError, OverflowError, IndexError):   # NaN / out-of-range parameters
            self._ack(link, msg, command, mavlink.MAV_RESULT_DENIED)

    def _command_checked(self, link, msg, command: int, p: list, int_frame: int | None) -> None:
        sim = self.sim
        ap_ = sim.autopilot
        rover = sim.scene.rover
        ok_ = mavlink.MAV_RESULT_ACCEPTED
        result = mavlink.MAV_RESULT_UNSUPPORTED
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] in (0.0, 1.0):
                ok, _why = ap_.arm(p[0] == 1.0)
                result = ok_ if ok else mavlink.MAV_RESULT_FAILED
            else:
                result = mavlink.MAV_RESULT_DENIED
        elif command == mavlink.MAV_CMD_DO_SET_MODE:
            if int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                ok, _why = ap_.set_mode(int(p[1]), rover)
                result = ok_ if ok else mavlink.MAV_RESULT_FAILED
            else:
                result = mavlink.MAV_RESULT_DENIED
        elif command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = MSG_NAMES.get(int(p[0]))
            if name is None:
                result = mavlink.MAV_RESULT_FAILED
            else:
                interval_us = p[1]
                value = None if interval_us < 0 else (DEFAULT_INTERVALS[name] if interval_us == 0
                                                      else interval_us / 1e6)
                sim.set_interval(link, name, value)
                result = ok_
        elif command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = MSG_NAMES.get(int(p[0]))
            if name is None:
                result = mavlink.MAV_RESULT_FAILED
            else:
                value = link.intervals.get(name)
                self._reply(link, mavlink.MAVLink_message_interval_message(
                    int(p[0]), -1 if value is None else int(value * 1e6)))
                result = ok_
        elif command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            out = self._requested(int(p[0]), p)
            if out is None:
                result = mavlink.MAV_RESULT_FAILED
            else:
                self._ack(link, msg, command, ok_)
                self._reply(link, out)
                return
        elif command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(link, msg, command, ok_)
            self._reply(link, self.autopilot_version())
            return
        elif command == mavlink.MAV_CMD_GET_HOME_POSITION:
            self._ack(link, msg, command, ok_)
            self._reply(link, self.build("HOME_POSITION"))
            return
        elif command == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            result = ok_ if ap_.set_current(int(p[0]), rover) else mavlink.MAV_RESULT_DENIED
        elif command == mavlink.MAV_CMD_MISSION_START:
            first = int(p[0]) if p[0] >= 1 else 1
            ok = ap_.set_current(first, rover) if first < sim.store.count(MISSION) else False
            ok = ok and ap_.set_mode(ap.AUTO, rover)[0]
            result = ok_ if ok else mavlink.MAV_RESULT_FAILED
        elif command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] > 0:
                ap_.speed_override_mps = float(p[1])
            result = ok_
        elif command == mavlink.MAV_CMD_DO_REPOSITION:
            if int_frame is not None:
                lat_e7, lon_e7 = int(p[4]), int(p[5])
            else:
                lat_e7, lon_e7 = int(round(p[4] * 1e7)), int(round(p[5] * 1e7))
            if ap_.mode != ap.GUIDED:
                ap_.set_mode(ap.GUIDED, rover)
            x, y = int_to_enu(lat_e7, lon_e7, sim.home)
            result = ok_ if ap_.set_guided_target(x, y, rover) else mavlink.MAV_RESULT_FAILED
        elif command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = ok_ if ap_.set_mode(ap.RTL, rover)[0] else mavlink.MAV_RESULT_FAILED
        elif command == mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if int(p[0]) != 1:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            elif ap_.armed:
                result = mavlink.MAV_RESULT_FAILED
            else:
                self._ack(link, msg, command, ok_)
                sim.request_reboot()
                return
        self._ack(link, msg, command, result)
        sim.flush_events()

    def _requested(self, msg_id: int, p: list):
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        if msg_id == mavlink.MAVLINK_MSG_ID_PARAM_VALUE:
            idx = int(p[1])
            return self.param_value(_PARAM_NAMES[idx]) if 0 <= idx < len(_PARAM_NAMES) else None
        name = MSG_NAMES.get(msg_id)
        return self.build(name) if name else None

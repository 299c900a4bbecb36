"""The MAVLink link to the autopilot: connection, heartbeats, streams, commands, signing.

One `Link` wraps one pymavlink connection (any connection string: `tcp:H:P`, `udpin:H:P`,
`udpout:H:P`, `/dev/ttyACM0,115200` ...). It waits for the autopilot's heartbeat (by system and
component id, ignoring ground stations and other companions), then identifies itself as
`MAV_TYPE_ONBOARD_CONTROLLER` with the vehicle's system id and component id
`MAV_COMP_ID_ONBOARD_COMPUTER` (191), sends its own HEARTBEAT at 1 Hz of autopilot time, and
requests streams with MAV_CMD_SET_MESSAGE_INTERVAL.

Every receive has a timeout. Frames that fail to parse, unsigned frames while signing is on,
and messages carrying NaN or out-of-range values are dropped and counted in `counters`.

Time: `AutopilotClock` turns the autopilot's `time_boot_ms` into a clock the companion runs on,
extrapolated between messages at the measured autopilot-to-wall rate (about the sim speed-up),
so that timeouts and rates mean the same thing against a sim at speed-up as on a real rover.
A clock jump backwards (or a reconnect after the link dropped) is an autopilot
reboot: `Link.reboots` counts it and the owner re-synchronises (streams, home, mission).
"""

from __future__ import annotations

import hashlib
import logging
import math
import time
from collections import defaultdict
from dataclasses import dataclass
from typing import Callable

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega

mavlink = ardupilotmega
log = logging.getLogger(__name__)

COMPANION_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191

#: heartbeat types that are never the autopilot we want
_NOT_AUTOPILOT_TYPES = frozenset({
    mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_TYPE_GIMBAL,
    mavlink.MAV_TYPE_ADSB, mavlink.MAV_TYPE_CAMERA,
})


class LinkError(RuntimeError):
    """The link could not be opened or the autopilot never answered."""


class CommandFailed(RuntimeError):
    """A COMMAND_LONG was refused or never acknowledged."""


def open_connection(conn: str, source_system: int = 255, source_component: int = COMPANION_COMPID):
    """A pymavlink connection for any connection string, serial given as `DEVICE,BAUD`.

    TCP connections try once (no sleeping retry loop); `Link` reconnects itself.
    """
    kwargs = dict(source_system=source_system, source_component=source_component,
                  dialect="ardupilotmega", autoreconnect=False)
    if "," in conn and not conn.startswith(("tcp:", "udp", "tcpin:")):
        device, baud_text = conn.rsplit(",", 1)
        try:
            baud = int(baud_text)
        except ValueError:
            raise ValueError(f"serial connection {conn!r}: baud {baud_text!r} is not an integer") from None
        return mavutil.mavlink_connection(device, baud=baud, **kwargs)
    if conn.startswith("tcp:"):
        return mavutil.mavlink_connection(conn, retries=0, **kwargs)
    return mavutil.mavlink_connection(conn, **kwargs)


def parse_signing_key(text: str) -> bytes:
    """A MAVLink 2 signing key from 64 hex digits (32 bytes); ValueError naming the problem."""
    t = text.strip()
    try:
        key = bytes.fromhex(t)
    except ValueError:
        raise ValueError("--signing-key must be hexadecimal") from None
    if len(key) != 32:
        raise ValueError(f"--signing-key must be 32 bytes (64 hex digits), got {len(key)} bytes")
    return key


class AutopilotClock:
    """Seconds of autopilot time from `time_boot_ms`, extrapolated between samples.

    The rate of autopilot time to wall time is measured (it is the sim's speed-up, 1 on a real
    rover), so `now_s()` keeps running at the right pace when messages are late or lost.
    """

    def __init__(self, wall: Callable[[], float] = time.monotonic) -> None:
        self._wall = wall
        self.reset()

    def reset(self) -> None:
        """Forget everything (after a reboot)."""
        self._last_ap_s: float | None = None
        self._last_wall_s = self._wall()
        self._ref: tuple[float, float] | None = None
        self.rate = 1.0

    @property
    def started(self) -> bool:
        """True once one sample has been seen."""
        return self._last_ap_s is not None

    def observe(self, time_boot_ms: int) -> bool:
        """Feed one `time_boot_ms`; returns True when the clock jumped back > 1 s (a reboot)."""
        ap_s = time_boot_ms / 1000.0
        wall_s = self._wall()
        if self._last_ap_s is not None and ap_s < self._last_ap_s - 1.0:
            self.reset()
            self._last_ap_s, self._last_wall_s, self._ref = ap_s, wall_s, (ap_s, wall_s)
            return True
        if self._ref is None:
            self._ref = (ap_s, wall_s)
        else:
            d_wall = wall_s - self._ref[1]
            if d_wall > 0.5:
                self.rate = min(max((ap_s - self._ref[0]) / d_wall, 0.05), 200.0)
            if d_wall > 20.0:  # keep the estimate recent
                self._ref = (ap_s - self.rate * 10.0, wall_s - 10.0)
        if self._last_ap_s is None or ap_s >= self._last_ap_s:
            self._last_ap_s, self._last_wall_s = ap_s, wall_s
        return False

    def now_s(self) -> float:
        """Current autopilot time in seconds (0 before the first sample)."""
        if self._last_ap_s is None:
            return 0.0
        return self._last_ap_s + (self._wall() - self._last_wall_s) * self.rate

    def wall_for(self, ap_dt_s: float) -> float:
        """Wall seconds that `ap_dt_s` autopilot seconds take at the measured rate."""
        return ap_dt_s / self.rate


def _finite(*values) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


#: ground speed above which a GLOBAL_POSITION_INT is a corrupt frame, not a rover (cm/s)
MAX_GROUND_SPEED_CMS = 5000


def message_is_sane(msg) -> bool:
    """False for a message whose values are NaN or physically out of range (then dropped)."""
    t = msg.get_type()
    if t == "GLOBAL_POSITION_INT":
        return (abs(msg.lat) <= 900_000_000 and abs(msg.lon) <= 1_800_000_000
                and (msg.lat, msg.lon) != (0, 0)
                and math.hypot(msg.vx, msg.vy) <= MAX_GROUND_SPEED_CMS)
    if t == "ATTITUDE":
        return _finite(msg.roll, msg.pitch, msg.yaw) and abs(msg.yaw) <= 2 * math.pi + 1e-3
    if t == "HOME_POSITION":
        return (abs(msg.latitude) <= 900_000_000 and abs(msg.longitude) <= 1_800_000_000
                and (msg.latitude, msg.longitude) != (0, 0))
    if t == "OBSTACLE_DISTANCE":
        return (len(msg.distances) == 72 and msg.max_distance > msg.min_distance
                and _finite(msg.increment_f, msg.angle_offset)
                and msg.increment_f >= 0 and abs(msg.angle_offset) <= 360)
    if t in ("MISSION_ITEM_INT",):
        return _finite(msg.param1, msg.param2, msg.param3, msg.param4, msg.z)
    return True


def _check_signature_first(mav) -> None:
    """Make `mav` (a pymavlink MAVLink) verify a frame's signature before it trusts the
    frame's timestamp.

    pymavlink's `MAVLink.check_signature` records a stream's timestamp before it compares the
    signature, so one forged frame on the autopilot's (link, system, component) with a recent
    timestamp turned every later genuine frame into an "old timestamp" reject: the companion
    went blind of its own autopilot. Checked here first, a forgery changes nothing.
    """
    check_timestamp_and_signature = mav.check_signature

    def check(msgbuf, src_system, src_component) -> bool:
        digest = hashlib.sha256(mav.signing.secret_key + bytes(msgbuf[:-6])).digest()
        return (digest[:6] == bytes(msgbuf[-6:])
                and check_timestamp_and_signature(msgbuf, src_system, src_component))

    mav.check_signature = check


@dataclass
class Target:
    """The autopilot we talk to."""

    sysid: int
    compid: int


class Link:
    """One MAVLink link to one autopilot (see the module docstring)."""

    def __init__(self, conn: str, *, signing_key: bytes | None = None,
                 heartbeat_period_s: float = 1.0, link_timeout_s: float = 3.0,
                 target_sysid: int | None = None,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.conn_str = conn
        self.signing_key = signing_key
        self.heartbeat_period_s = heartbeat_period_s
        self.link_timeout_s = link_timeout_s
        self.want_sysid = target_sysid
        self._wall = wall
        self.clock = AutopilotClock(wall)
        self.counters: dict[str, int] = defaultdict(int)
        self.target: Target | None = None
        self.reboots = 0
        self.last_heartbeat = None
        self._last_hb_wall = -math.inf
        self._last_rx_wall = wall()
        self._next_own_hb_ap = -math.inf
        self._next_own_hb_wall = -math.inf
        self._handlers: dict[str, list[Callable]] = defaultdict(list)
        self._eof = False
        self._last_reconnect_wall = -math.inf
        self._reboot_pending = False
        self.master = None
        try:
            self._open()
        except LinkError:
            if not conn.startswith("tcp:"):
                raise
            # the autopilot may not listen yet: keep trying while waiting for its heartbeat
            log.warning("cannot connect to %s yet; retrying", conn)
            self._eof = True

    # --- connection ----------------------------------------------------------------------
    def _open(self) -> None:
        try:
            self.master = open_connection(self.conn_str)
        except OSError as exc:
            raise LinkError(f"cannot open {self.conn_str}: {exc}") from exc
        if self.conn_str.startswith("tcp:"):
            # pymavlink prints and (with autoreconnect) sleeps on EOF; the link reconnects itself
            self.master.handle_eof = self._on_eof
            self.master.handle_disconnect = self._on_eof
        if self.signing_key is not None:
            self.master.setup_signing(self.signing_key, sign_outgoing=True,
                                      allow_unsigned_callback=lambda _mav, _msg_id: False)
            _check_signature_first(self.master.mav)
        if self.target is not None:
            self.master.mav.srcSystem = self.target.sysid
        self._eof = False

    def _on_eof(self) -> None:
        if not self._eof:
            log.warning("link %s closed by the autopilot", self.conn_str)
            self.counters["disconnects"] += 1
        self._eof = True

    def _reconnect(self) -> None:
        now = self._wall()
        if now - self._last_reconnect_wall < 0.2:
            return
        self._last_reconnect_wall = now
        if self.master is not None:
            try:
                self.master.close()
            except OSError:
                pass
            self.master = None
        try:
            self._open()
            log.info("link %s reconnected", self.conn_str)
            if self.target is not None:
                self._reboot_pending = True  # whatever happened meanwhile: re-synchronise
        except LinkError:
            self.counters["reconnect_failures"] += 1

    def close(self) -> None:
        """Close the connection."""
        if self.master is None:
            return
        try:
            self.master.close()
        except OSError:
            pass

    # --- receive -------------------------------------------------------------------------
    def on(self, msg_type: str, handler: Callable) -> None:
        """Call `handler(msg)` for every sane message of `msg_type` from the autopilot."""
        self._handlers[msg_type].append(handler)

    def _recv_one(self):
        try:
            return self.master.recv_msg()
        except (OSError, ValueError) as exc:
            self.counters["recv_errors"] += 1
            log.debug("recv error on %s: %s", self.conn_str, exc)
            if self.conn_str.startswith("tcp:"):
                self._eof = True
            return None

    def poll(self, timeout_s: float = 0.0, until: Callable[[], bool] | None = None) -> int:
        """Receive and dispatch every message that arrives within `timeout_s` wall seconds
        (returning early once `until()` is true).

        Returns the number of messages dispatched. Sends the own heartbeat when due.
        """
        deadline = self._wall() + max(timeout_s, 0.0)
        n = 0
        while True:
            if self._eof:
                self._reconnect()
            msg = None if self._eof else self._recv_one()
            if msg is not None:
                self._dispatch(msg)
                n += 1
                if until is not None and until():
                    return n
                continue
            self.send_heartbeat_if_due()
            remaining = deadline - self._wall()
            if remaining <= 0:
                return n
            if self._eof:
                time.sleep(min(remaining, 0.05))
            else:
                self.master.select(min(remaining, 0.05))

    def _dispatch(self, msg) -> None:
        t = msg.get_type()
        if t == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.counters["rejected_unsigned" if "ignature" in reason else "bad_frames"] += 1
            return
        self._last_rx_wall = self._wall()
        if self.target is None:
            if t == "HEARTBEAT" and self._is_autopilot_heartbeat(msg):
                self.target = Target(msg.get_srcSystem(), msg.get_srcComponent())
                self.master.mav.srcSystem = self.target.sysid
                self.master.target_system = self.target.sysid
                self.master.target_component = self.target.compid
                self.last_heartbeat = msg
                self._last_hb_wall = self._wall()
            return
        if msg.get_srcSystem() != self.target.sysid or (
                msg.get_srcComponent() != self.target.compid and not (
                    t == "OBSTACLE_DISTANCE" and msg.get_srcComponent() != COMPANION_COMPID)):
            # OBSTACLE_DISTANCE may come from another component of the vehicle: ArduPilot
            # consumes it (PRX1_TYPE = 2) but does not send it, so on a rover it is a lidar
            # driver's (e.g. MAV_COMP_ID_OBSTACLE_AVOIDANCE), routed past the autopilot
            self.counters["other_sources"] += 1
            return
        if not message_is_sane(msg):
            self.counters[f"dropped_{t.lower()}"] += 1
            return
        if t == "HEARTBEAT":
            now = self._wall()
            gap_ap_s = (now - self._last_hb_wall) * self.clock.rate
            if self.last_heartbeat is not None and gap_ap_s > self.link_timeout_s:
                # not by itself a reboot (a busy companion reads late too): a reboot shows as
                # time_boot_ms going backwards, or as a reconnect after the link dropped
                log.warning("autopilot heartbeat back after %.1f s (autopilot time)", gap_ap_s)
                self.counters["heartbeat_gaps"] += 1
            self.last_heartbeat = msg
            self._last_hb_wall = now
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and t in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            if self.clock.observe(tb):
                log.warning("autopilot time went backwards: reboot")
                self._reboot_pending = True
        for h in self._handlers.get(t, ()):
            h(msg)

    @property
    def own_ids(self) -> tuple[int, int]:
        """(system id, component id) the companion sends as: the vehicle's sysid and 191."""
        return (self.target.sysid if self.target else 255), COMPANION_COMPID

    def take_reboot(self) -> bool:
        """True once per detected autopilot reboot (or link return after a gap)."""
        if self._reboot_pending:
            self._reboot_pending = False
            self.reboots += 1
            return True
        return False

    def _is_autopilot_heartbeat(self, msg) -> bool:
        if msg.type in _NOT_AUTOPILOT_TYPES or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return False
        if self.want_sysid is not None and msg.get_srcSystem() != self.want_sysid:
            return False
        return True

    def wait_autopilot(self, timeout_s: float = 30.0) -> Target:
        """Block until the autopilot's heartbeat arrives (wall timeout); LinkError otherwise."""
        deadline = self._wall() + timeout_s
        while self.target is None:
            if self._wall() > deadline:
                raise LinkError(f"no autopilot heartbeat on {self.conn_str} within {timeout_s:.0f} s")
            self.poll(0.1)
        self.send_heartbeat_if_due()
        return self.target

    def link_lost(self) -> bool:
        """True when no heartbeat came for `link_timeout_s` of autopilot time."""
        return (self._wall() - self._last_hb_wall) * self.clock.rate > self.link_timeout_s

    # --- send ----------------------------------------------------------------------------
    def send_heartbeat_if_due(self) -> None:
        """Own HEARTBEAT (ONBOARD_CONTROLLER) once per `heartbeat_period_s` of autopilot time."""
        if self.target is None or self._eof:
            return
        now_wall = self._wall()
        if now_wall < self._next_own_hb_wall:
            return
        self._next_own_hb_wall = now_wall + self.clock.wall_for(self.heartbeat_period_s)
        try:
            self.master.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                           mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                           mavlink.MAV_STATE_ACTIVE)
            self.counters["heartbeats_sent"] += 1
        except OSError:
            self._eof = True

    def send(self, fn_name: str, *args) -> None:
        """Send one message with `master.mav.<fn_name>(*args)`, tolerating a dead socket."""
        if self.master is None:
            self.counters["send_errors"] += 1
            return
        try:
            getattr(self.master.mav, fn_name)(*args)
        except OSError:
            self.counters["send_errors"] += 1
            if self.conn_str.startswith("tcp:"):
                self._eof = True

    def wait_for(self, predicate: Callable, types: tuple[str, ...], timeout_ap_s: float):
        """Poll until a message of `types` from the autopilot satisfies `predicate`, or None.

        The timeout is in autopilot seconds (converted with the measured clock rate).
        """
        found = []

        def grab(msg):
            if not found and predicate(msg):
                found.append(msg)

        for t in types:
            self._handlers[t].append(grab)
        try:
            deadline = self._wall() + self.clock.wall_for(timeout_ap_s)
            while not found:
                remaining = deadline - self._wall()
                if remaining <= 0:
                    return None
                self.poll(min(remaining, 0.05), until=lambda: bool(found))
            return found[0]
        finally:
            for t in types:
                self._handlers[t].remove(grab)

    def command_long(self, command: int, params=(0, 0, 0, 0, 0, 0, 0), *,
                     timeout_ap_s: float = 1.5, retries: int = 3,
                     accept=(mavlink.MAV_RESULT_ACCEPTED,)) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK (retrying with `confirmation`+1).

        Returns the MAV_RESULT. Raises CommandFailed when refused or never acknowledged.
        """
        if self.target is None:
            raise CommandFailed("no autopilot yet")
        p = list(params) + [0] * (7 - len(params))
        result = None
        for attempt in range(retries + 1):
            self.send("command_long_send", self.target.sysid, self.target.compid, command,
                      attempt, *p)
            ack = self.wait_for(lambda m: m.command == command, ("COMMAND_ACK",), timeout_ap_s)
            if ack is None:
                self.counters["command_timeouts"] += 1
                continue
            if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                continue
            result = ack.result
            break
        if result is None:
            raise CommandFailed(f"command {command} not acknowledged after {retries + 1} tries")
        if result not in accept:
            raise CommandFailed(f"command {command} refused with MAV_RESULT {result}")
        return result

    def request_message_interval(self, msg_id: int, rate_hz: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL for one message; True when accepted."""
        interval_us = -1 if rate_hz <= 0 else int(1e6 / rate_hz)
        try:
            self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us),
                              timeout_ap_s=1.0, retries=2)
            return True
        except CommandFailed as exc:
            log.warning("stream request for message %d failed: %s", msg_id, exc)
            return False

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING) -> None:
        """Send a STATUSTEXT (up to 50 characters) from the companion."""
        self.send("statustext_send", severity, text[:50].encode("ascii", "replace"))

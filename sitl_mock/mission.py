"""Mission storage and the mission protocol, server side (what ArduPilot does for a GCS).

Upload: MISSION_COUNT -> MISSION_REQUEST_INT (seq) ... -> MISSION_ITEM_INT (or legacy
MISSION_ITEM) -> MISSION_ACK; requests are addressed to whoever sent MISSION_COUNT, re-sent after
a timeout and abandoned after a few retries, as the MAVLink spec says. Download:
MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST_INT / MISSION_REQUEST -> the item.
Waypoint missions keep ArduPilot's item 0 = home (rewritten to the current home on download);
fence and rally lists are stored as sent. Items are kept in their wire form (degE7 integers).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
REQUEST_TIMEOUT_S = 1.5     # MAVLink mission protocol default timeout (wall seconds)
REQUEST_RETRIES = 5


@dataclass(frozen=True)
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it (x, y = lat, lon in degE7 for global frames)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MISSION

    @classmethod
    def from_msg(cls, msg) -> "MissionItem":
        """From a MISSION_ITEM_INT, or a legacy MISSION_ITEM (float degrees converted to degE7)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            if msg.frame in _GLOBAL_FRAMES:
                x, y = int(round(x * 1e7)), int(round(y * 1e7))
            else:
                x, y = int(round(x * 1e4)), int(round(y * 1e4))
        frame = _INT_FRAME.get(msg.frame, msg.frame)
        return cls(msg.seq, frame, msg.command, msg.current, msg.autocontinue, msg.param1,
                   msg.param2, msg.param3, msg.param4, int(x), int(y), float(msg.z),
                   getattr(msg, "mission_type", MISSION))


_GLOBAL_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_INT,
                  mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
_INT_FRAME = {mavlink.MAV_FRAME_GLOBAL: mavlink.MAV_FRAME_GLOBAL_INT,
              mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
              mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}


def is_global(frame: int) -> bool:
    """True for frames whose x/y are latitude/longitude."""
    return frame in _GLOBAL_FRAMES


def home_item(lat_e7: int, lon_e7: int, alt_m: float) -> MissionItem:
    """ArduPilot's item 0: a NAV_WAYPOINT at home, absolute altitude."""
    return MissionItem(0, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
                       x=lat_e7, y=lon_e7, z=alt_m)


class MissionStore:
    """The vehicle's stored lists: waypoints (item 0 = home), fence and rally points.

    Survives a reboot (ArduPilot keeps missions in storage). `version` counts replacements of the
    waypoint list, so the autopilot can tell that a new mission arrived.
    """

    def __init__(self, home: MissionItem):
        self.home = home
        self.lists: dict[int, list[MissionItem]] = {MISSION: [home], FENCE: [], RALLY: []}
        self.version = 0
        self._views: dict[int, tuple[MissionItem, ...]] = {}

    def items(self, mission_type: int = MISSION) -> tuple[MissionItem, ...]:
        """The stored items of one mission type (waypoints: item 0 rewritten to home)."""
        view = self._views.get(mission_type)
        if view is None:
            items = self.lists.get(mission_type, [])
            if mission_type == MISSION and items:
                items = [self.home] + items[1:]
            view = self._views[mission_type] = tuple(items)
        return view

    def count(self, mission_type: int = MISSION) -> int:
        """Number of stored items of one type (waypoints count home)."""
        return len(self.lists.get(mission_type, []))

    def replace(self, mission_type: int, items: list[MissionItem]) -> None:
        """Store a complete list (an accepted upload, or a clear with `items=[]`)."""
        items = [replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items)]
        if mission_type == MISSION:
            if not items:
                items = [self.home]
            self.version += 1
        self.lists[mission_type] = items
        self._views.pop(mission_type, None)


Send = Callable[[object, object], None]   # (link, MAVLink message) -> None


@dataclass
class _Upload:
    link: object
    sysid: int
    compid: int
    mission_type: int
    count: int
    items: list
    legacy: bool
    next_seq: int = 0
    sent_wall: float = 0.0
    retries: int = 0


class MissionServer:
    """The mission protocol state machine; one upload at a time, downloads stateless.

    `send(link, msg)` transmits a message on one link; `on_accepted(mission_type)` is called
    after a complete upload or a clear has been stored.
    """

    def __init__(self, store: MissionStore, send: Send,
                 on_accepted: Callable[[int], None] = lambda _t: None,
                 wall_clock: Callable[[], float] = time.monotonic):
        self.store = store
        self.send = send
        self.on_accepted = on_accepted
        self.wall = wall_clock
        self.upload: _Upload | None = None
        self.uploads_completed = 0

    # --- helpers --------------------------------------------------------------------------
    def _ack(self, link, sysid: int, compid: int, result: int, mission_type: int) -> None:
        self.send(link, mavlink.MAVLink_mission_ack_message(sysid, compid, result, mission_type))

    def _request(self) -> None:
        up = self.upload
        if up.legacy:
            msg = mavlink.MAVLink_mission_request_message(up.sysid, up.compid, up.next_seq,
                                                          up.mission_type)
        else:
            msg = mavlink.MAVLink_mission_request_int_message(up.sysid, up.compid, up.next_seq,
                                                              up.mission_type)
        up.sent_wall = self.wall()
        self.send(up.link, msg)

    def _is_partner(self, link, msg) -> bool:
        up = self.upload
        return (up is not None and up.link is link and up.sysid == msg.get_srcSystem()
                and up.compid == msg.get_srcComponent())

    def cancel(self) -> None:
        """Drop an upload in progress (links dropped, reboot)."""
        self.upload = None

    # --- inbound --------------------------------------------------------------------------
    def handle(self, link, msg) -> bool:
        """Process one mission-protocol message; returns False when it is not one."""
        kind = msg.get_type()
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        mtype = getattr(msg, "mission_type", MISSION)
        if kind == "MISSION_COUNT":
            if self.upload is not None and not self._is_partner(link, msg):
                self._ack(link, src, comp, mavlink.MAV_MISSION_DENIED, mtype)
                return True
            if mtype not in self.store.lists:
                self._ack(link, src, comp, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
                return True
            if msg.count == 0:
                self.upload = None
                self.store.replace(mtype, [])
                self._ack(link, src, comp, mavlink.MAV_MISSION_ACCEPTED, mtype)
                self.on_accepted(mtype)
                return True
            self.upload = _Upload(link, src, comp, mtype, msg.count, [None] * msg.count,
                                  legacy=False)
            self._request()
            return True
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if not self._is_partner(link, msg):
                return True   # not ours to take (ArduPilot ignores stray items)
            up = self.upload
            if msg.seq != up.next_seq or getattr(msg, "mission_type", MISSION) != up.mission_type:
                self._request()       # ask again for the one we want
                return True
            if kind == "MISSION_ITEM":
                up.legacy = True
            up.items[msg.seq] = MissionItem.from_msg(msg)
            up.next_seq += 1
            up.retries = 0
            if up.next_seq < up.count:
                self._request()
                return True
            self.store.replace(up.mission_type, up.items)
            self.upload = None
            if up.mission_type == MISSION:
                self.uploads_completed += 1
            self._ack(link, up.sysid, up.compid, mavlink.MAV_MISSION_ACCEPTED, up.mission_type)
            self.on_accepted(up.mission_type)
            return True
        if kind == "MISSION_ACK":
            if self._is_partner(link, msg) and msg.type != mavlink.MAV_MISSION_ACCEPTED:
                self.upload = None   # the client gave up
            return True
        if kind == "MISSION_REQUEST_LIST":
            self.send(link, mavlink.MAVLink_mission_count_message(src, comp, self.store.count(mtype),
                                                                  mtype))
            return True
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.store.items(mtype)
            if not 0 <= msg.seq < len(items):
                self._ack(link, src, comp, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
                return True
            it = items[msg.seq]
            if kind == "MISSION_REQUEST_INT":
                out = mavlink.MAVLink_mission_item_int_message(
                    src, comp, it.seq, it.frame, it.command, it.current, it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype)
            else:
                scale = 1e7 if is_global(it.frame) else 1e4
                out = mavlink.MAVLink_mission_item_message(
                    src, comp, it.seq, it.frame, it.command, it.current, it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x / scale, it.y / scale, it.z,
                    mtype)
            self.send(link, out)
            return True
        if kind == "MISSION_CLEAR_ALL":
            if mtype == mavlink.MAV_MISSION_TYPE_ALL:
                for t in list(self.store.lists):
                    self.store.replace(t, [])
                    self.on_accepted(t)
            elif mtype in self.store.lists:
                self.store.replace(mtype, [])
                self.on_accepted(mtype)
            self._ack(link, src, comp, mavlink.MAV_MISSION_ACCEPTED, mtype)
            return True
        return False

    def poll(self) -> None:
        """Re-send a request that went unanswered; give up after REQUEST_RETRIES (wall time)."""
        up = self.upload
        if up is not None and hasattr(up.link, "connected") and not up.link.connected():
            self.upload = None     # the uploader hung up: free the protocol for the next client
            return
        if up is None or self.wall() - up.sent_wall < REQUEST_TIMEOUT_S:
            return
        if up.retries >= REQUEST_RETRIES:
            self._ack(up.link, up.sysid, up.compid, mavlink.MAV_MISSION_OPERATION_CANCELLED,
                      up.mission_type)
            self.upload = None
            return
        up.retries += 1
        self._request()

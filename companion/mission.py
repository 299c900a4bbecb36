"""Mission protocol client: upload, download (verify), set current item, fence download.

Upload (MAVLink mission protocol): MISSION_COUNT -> the autopilot asks for each item with
MISSION_REQUEST_INT (or the legacy MISSION_REQUEST) -> we answer with MISSION_ITEM_INT -> it
ends with MISSION_ACK. When nothing comes for `item_timeout_s` (autopilot seconds, 1.5 s by
default as the spec recommends) the last message is sent again, at most `retries` times; a
MISSION_ACK with an error result ends the upload with `MissionError` naming the result.

Waypoints are MISSION_ITEM_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_CMD_NAV_WAYPOINT, and
item 0 is home (ArduPilot overwrites it with its own home; it is never driven to).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega

from companion.geodesy import Home, enu_to_int, int_to_enu

mavlink = ardupilotmega
log = logging.getLogger(__name__)

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE


class MissionError(RuntimeError):
    """A mission transfer that failed (refused, timed out, or verified different)."""


@dataclass(frozen=True)
class Item:
    """One mission item in MAVLink terms (x/y degE7 for global frames)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1
    mission_type: int = MISSION


def waypoint_items(points_m, home: Home) -> list[Item]:
    """Mission items for ENU waypoints (x_m, y_m): item 0 = home, then NAV_WAYPOINTs."""
    lat0, lon0 = int(round(home.lat_deg * 1e7)), int(round(home.lon_deg * 1e7))
    items = [Item(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, x=lat0, y=lon0,
                  z=home.alt_m, current=0)]
    for i, (x_m, y_m) in enumerate(points_m, start=1):
        lat, lon = enu_to_int(float(x_m), float(y_m), home)
        items.append(Item(i, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                          mavlink.MAV_CMD_NAV_WAYPOINT, x=lat, y=lon, z=0.0))
    return items


def items_to_enu(items: list[Item], home: Home) -> list[tuple[float, float]]:
    """ENU (x_m, y_m) of the NAV_WAYPOINT items after item 0."""
    return [int_to_enu(it.x, it.y, home) for it in items[1:]
            if it.command == mavlink.MAV_CMD_NAV_WAYPOINT]


def _item_from_msg(msg) -> Item:
    return Item(msg.seq, msg.frame, msg.command, msg.param1, msg.param2, msg.param3, msg.param4,
                msg.x, msg.y, msg.z, msg.current, msg.autocontinue,
                getattr(msg, "mission_type", MISSION))


class MissionClient:
    """The mission protocol over one `companion.link.Link`."""

    def __init__(self, link, item_timeout_s: float = 1.5, retries: int = 5) -> None:
        self.link = link
        self.item_timeout_s = item_timeout_s
        self.retries = retries
        self.uploads = 0
        self.upload_failures = 0

    def _target(self):
        if self.link.target is None:
            raise MissionError("no autopilot")
        return self.link.target.sysid, self.link.target.compid

    def _send_item(self, item: Item, mission_type: int) -> None:
        sysid, compid = self._target()
        self.link.send("mission_item_int_send", sysid, compid, item.seq, item.frame, item.command,
                       item.current, item.autocontinue, item.param1, item.param2, item.param3,
                       item.param4, item.x, item.y, item.z, mission_type)

    def upload(self, items: list[Item], mission_type: int = MISSION) -> None:
        """Upload `items` (seq 0..N-1); returns when the autopilot ACKs them all accepted."""
        sysid, compid = self._target()
        n = len(items)
        if [it.seq for it in items] != list(range(n)):
            raise MissionError("items must be numbered 0..N-1")

        def send_count():
            self.link.send("mission_count_send", sysid, compid, n, mission_type)

        send_count()
        # a hard bound however the autopilot behaves: every item may take all its retries
        deadline_ap = self.link.clock.now_s() + (n + 1) * self.item_timeout_s * (self.retries + 1)
        last_sent: int | None = None
        sent_last_item = False
        tries = 0
        types = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")

        def mine(m):
            me = self.link.own_ids
            return (getattr(m, "mission_type", MISSION) == mission_type
                    and m.target_system == me[0] and m.target_component in (0, me[1]))

        while True:
            if self.link.clock.now_s() > deadline_ap:
                self.upload_failures += 1
                raise MissionError(f"upload of {n} items did not finish in time")
            msg = self.link.wait_for(mine, types, self.item_timeout_s)
            if msg is not None:
                log.debug("upload: %s", msg)
            if msg is None:
                tries += 1
                self.link.counters["mission_timeouts"] += 1
                if tries > self.retries:
                    self.upload_failures += 1
                    raise MissionError(f"upload of {n} items timed out "
                                       f"(last item sent: {last_sent})")
                if last_sent is None:
                    send_count()
                else:
                    self._send_item(items[last_sent], mission_type)
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink.MAV_MISSION_ACCEPTED and (sent_last_item or n == 0):
                    self.uploads += 1
                    return
                if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                    continue  # a stale ACK of an earlier transfer
                self.upload_failures += 1
                name = mavlink.enums["MAV_MISSION_RESULT"].get(msg.type)
                raise MissionError(f"upload refused: {name.name if name else msg.type}")
            seq = msg.seq
            if not 0 <= seq < n:
                self.link.counters["mission_bad_requests"] += 1
                continue
            tries = 0
            self._send_item(items[seq], mission_type)
            last_sent = seq
            if seq == n - 1:
                sent_last_item = True

    def download(self, mission_type: int = MISSION) -> list[Item]:
        """Download the autopilot's list of `mission_type` items."""
        sysid, compid = self._target()
        me = self.link.own_ids

        def to_me(m):
            return (getattr(m, "mission_type", MISSION) == mission_type
                    and m.target_system == me[0] and m.target_component in (0, me[1]))

        count = None
        for _ in range(self.retries + 1):
            self.link.send("mission_request_list_send", sysid, compid, mission_type)
            msg = self.link.wait_for(to_me, ("MISSION_COUNT",), self.item_timeout_s)
            if msg is not None:
                count = msg.count
                break
            self.link.counters["mission_timeouts"] += 1
        if count is None:
            raise MissionError("no MISSION_COUNT in answer to MISSION_REQUEST_LIST")
        items: list[Item] = []
        for seq in range(count):
            got = None
            for _ in range(self.retries + 1):
                self.link.send("mission_request_int_send", sysid, compid, seq, mission_type)
                got = self.link.wait_for(lambda m, s=seq: to_me(m) and m.seq == s,
                                         ("MISSION_ITEM_INT",), self.item_timeout_s)
                if got is not None:
                    break
                self.link.counters["mission_timeouts"] += 1
            if got is None:
                raise MissionError(f"item {seq} of {count} never arrived")
            items.append(_item_from_msg(got))
        self.link.send("mission_ack_send", sysid, compid, mavlink.MAV_MISSION_ACCEPTED,
                       mission_type)
        return items

    def verify(self, items: list[Item], mission_type: int = MISSION) -> None:
        """Download and compare with `items` (item 0, home, may be rewritten by ArduPilot)."""
        got = self.download(mission_type)
        if len(got) != len(items):
            raise MissionError(f"verify: autopilot holds {len(got)} items, uploaded {len(items)}")
        for a, b in zip(items[1:], got[1:]):
            if (a.command, a.frame, a.x, a.y) != (b.command, b.frame, b.x, b.y):
                raise MissionError(f"verify: item {a.seq} differs")

    def set_current(self, seq: int) -> None:
        """Make `seq` the current item: MAV_CMD_DO_SET_MISSION_CURRENT, else MISSION_SET_CURRENT."""
        from companion.link import CommandFailed

        try:
            self.link.command_long(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (seq,),
                                   timeout_ap_s=self.item_timeout_s, retries=self.retries)
            return
        except CommandFailed as exc:
            log.info("DO_SET_MISSION_CURRENT failed (%s); trying MISSION_SET_CURRENT", exc)
        sysid, compid = self._target()
        for _ in range(self.retries + 1):
            self.link.send("mission_set_current_send", sysid, compid, seq)
            if self.link.wait_for(lambda m: m.seq == seq, ("MISSION_CURRENT",),
                                  self.item_timeout_s) is not None:
                return
        raise MissionError(f"set current item {seq}: not confirmed")

    def fence(self, home: Home) -> dict:
        """The geofence as ENU shapes: {"inclusion": [polygons], "exclusion": [polygons],
        "inclusion_circles": [(x, y, r)], "exclusion_circles": [(x, y, r)]} (metres)."""
        items = self.download(FENCE)
        out = {"inclusion": [], "exclusion": [], "inclusion_circles": [], "exclusion_circles": []}
        i = 0
        poly_cmds = {mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: "inclusion",
                     mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: "exclusion"}
        circle_cmds = {mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: "inclusion_circles",
                       mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: "exclusion_circles"}
        while i < len(items):
            it = items[i]
            if it.command in poly_cmds:
                count = max(int(it.param1), 1)
                verts = [int_to_enu(v.x, v.y, home) for v in items[i:i + count]]
                if len(verts) >= 3:
                    out[poly_cmds[it.command]].append(verts)
                i += count
                continue
            if it.command in circle_cmds:
                x_m, y_m = int_to_enu(it.x, it.y, home)
                out[circle_cmds[it.command]].append((x_m, y_m, float(it.param1)))
            i += 1
        return out

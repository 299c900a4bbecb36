"""`rover-planner companion --check`: is everything the companion needs there on this link?

The first thing to run on a new rover. It connects (any pymavlink connection string, serial as
`/dev/ttyXXX,BAUD`), waits for the autopilot's heartbeat, asks for AUTOPILOT_VERSION, requests
the companion's streams with MAV_CMD_SET_MESSAGE_INTERVAL (exactly as the companion does),
listens for `listen_s` wall seconds, asks for HOME_POSITION, downloads the geofence and reads a
few parameters. It never changes the autopilot's mode, arming, mission or parameters (the stream
intervals it requests are the ones the companion would request anyway).

What the companion needs (anything missing makes the check fail, exit 1, naming it):
- an autopilot heartbeat that is ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA, so the Rover mode
  numbers HOLD 4 / AUTO 10 mean what the companion sends) on a ground rover or boat;
- GLOBAL_POSITION_INT and ATTITUDE at least twice per `loop.telemetry_max_age_s`, and
  OBSTACLE_DISTANCE at least twice per `loop.lidar_max_age_s` (rates in autopilot time), from
  the vehicle's system id (any component: ArduPilot does not send OBSTACLE_DISTANCE itself, a
  lidar driver beside it does; the mock sends it from the autopilot's component);
- HOME_POSITION (home set);
- when AUTOPILOT_VERSION arrives: the MISSION_INT capability (uploads are MISSION_ITEM_INT).
Reported without failing: firmware version, mode and arming, MISSION_CURRENT, the fence
(the companion plans without one), WP_RADIUS, FENCE_ENABLE, PRX1_TYPE, and which components
send OBSTACLE_DISTANCE (another system's are ignored).
"""

from __future__ import annotations

import logging
import time
from collections import defaultdict
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega

from companion.config import Config
from companion.control import ROVER_MODES, mode_name
from companion.geodesy import Home
from companion.link import CommandFailed, Link, LinkError
from companion.mission import MissionClient, MissionError

mavlink = ardupilotmega
log = logging.getLogger(__name__)

#: wall seconds spent counting streams (about 30 samples at 10 Hz)
DEFAULT_LISTEN_S = 3.0
#: parameters reported when the autopilot has them
REPORTED_PARAMS = ("WP_RADIUS", "FENCE_ENABLE", "PRX1_TYPE", "SERIAL2_PROTOCOL", "SERIAL2_BAUD")
_ROVER_TYPES = (mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_TYPE_SURFACE_BOAT)


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum} {value}"


def companion_streams(cfg: Config) -> list[tuple[str, float]]:
    """(message name, requested rate in Hz) of every stream the companion asks for."""
    r = cfg.link.stream_rate_hz
    return [("GLOBAL_POSITION_INT", r), ("ATTITUDE", r), ("OBSTACLE_DISTANCE", r),
            ("HOME_POSITION", 1.0), ("MISSION_CURRENT", 2.0)]


def firmware_text(flight_sw_version: int) -> str:
    """ArduPilot's packed `flight_sw_version` (major<<24 | minor<<16 | patch<<8 | type) as text."""
    major, minor = (flight_sw_version >> 24) & 0xFF, (flight_sw_version >> 16) & 0xFF
    patch, kind = (flight_sw_version >> 8) & 0xFF, flight_sw_version & 0xFF
    kinds = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}
    return f"{major}.{minor}.{patch} {kinds.get(kind, f'type {kind}')}"


@dataclass
class StreamStat:
    """One stream: what was asked, whether the autopilot accepted, what arrived."""

    name: str
    requested_hz: float
    accepted: bool | None = None
    count: int = 0
    rate_hz: float = 0.0
    needed_hz: float = 0.0


@dataclass
class HealthReport:
    """Everything `--check` saw; `missing` names what the companion needs and did not get."""

    conn: str
    sysid: int | None = None
    compid: int | None = None
    vehicle_type: str = "?"
    autopilot: str = "?"
    firmware: str | None = None
    capabilities: list[str] = field(default_factory=list)
    mode: str | None = None
    armed: bool | None = None
    streams: list[StreamStat] = field(default_factory=list)
    obstacle_sources: dict[tuple[int, int], int] = field(default_factory=dict)
    obstacle_info: str | None = None
    home: Home | None = None
    fence: dict | None = None
    fence_error: str | None = None
    params: dict[str, float | None] = field(default_factory=dict)
    mission_current: tuple[int, int] | None = None
    window_ap_s: float = 0.0
    missing: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when nothing the companion needs is missing."""
        return not self.missing

    def lines(self) -> list[str]:
        """The report as text lines (what `--check` prints)."""
        out = [f"check {self.conn}"]
        if self.sysid is None:
            out.append("  autopilot   none: no autopilot heartbeat")
        else:
            out.append(f"  autopilot   sysid {self.sysid} compid {self.compid}: "
                       f"{self.vehicle_type}, {self.autopilot}")
            out.append(f"  firmware    {self.firmware or 'unknown (no AUTOPILOT_VERSION)'}"
                       + (f"; {', '.join(self.capabilities)}" if self.capabilities else ""))
            armed = "armed" if self.armed else "disarmed"
            out.append(f"  mode        {self.mode} ({armed}); companion uses HOLD "
                       f"{ROVER_MODES['HOLD']}, AUTO {ROVER_MODES['AUTO']}")
            out.append(f"  streams     counted over {self.window_ap_s:.1f} s of autopilot time")
            for s in self.streams:
                acc = {True: "accepted", False: "REFUSED", None: "not asked"}[s.accepted]
                need = f", needs >= {s.needed_hz:.1f} Hz" if s.needed_hz else ""
                out.append(f"    {s.name:<20} asked {s.requested_hz:g} Hz ({acc}): "
                           f"{s.count} msgs, {s.rate_hz:.1f} Hz{need}")
            if self.obstacle_info:
                out.append(f"  lidar       {self.obstacle_info}")
            if self.obstacle_sources:
                src = ", ".join(f"{s}/{c}: {n}" for (s, c), n in sorted(self.obstacle_sources.items()))
                out.append(f"  OBSTACLE_DISTANCE by sysid/compid: {src}")
            if self.home is not None:
                h = self.home
                out.append(f"  home        {h.lat_deg:.7f} {h.lon_deg:.7f} {h.alt_m:.1f} m")
            else:
                out.append("  home        not set")
            out.append(f"  fence       {self._fence_text()}")
            for name, value in self.params.items():
                out.append(f"  param       {name} = "
                           + ("not present" if value is None else f"{value:g}"))
            if self.mission_current is not None:
                out.append(f"  mission     current item {self.mission_current[0]} "
                           f"of {self.mission_current[1]}")
        for note in self.notes:
            out.append(f"  note: {note}")
        if self.ok:
            out.append("OK: everything the companion needs is there")
        else:
            out.append("MISSING: " + "; ".join(self.missing))
        return out

    def _fence_text(self) -> str:
        if self.fence is None:
            return f"unknown ({self.fence_error})" if self.fence_error else "unknown"
        parts = []
        for key, what in (("inclusion", "inclusion polygon"), ("exclusion", "exclusion polygon"),
                          ("inclusion_circles", "inclusion circle"),
                          ("exclusion_circles", "exclusion circle")):
            n = len(self.fence.get(key, []))
            if n:
                parts.append(f"{n} {what}{'s' if n > 1 else ''}")
        return ", ".join(parts) if parts else "none (the companion plans within pad_m of rover and goal)"


def _read_params(link: Link, names, timeout_s: float = 1.5) -> dict[str, float | None]:
    """Parameters by name (PARAM_REQUEST_READ -> PARAM_VALUE); None for those that never came."""
    sysid, compid = link.target.sysid, link.target.compid
    got: dict[str, float | None] = {n: None for n in names}

    def on_value(msg):
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
        if name in got:
            got[name] = float(msg.param_value)

    link.on("PARAM_VALUE", on_value)
    for _ in range(2):
        for name in names:
            if got[name] is None:
                link.send("param_request_read_send", sysid, compid, name.encode("ascii"), -1)
        link.poll(timeout_s / 2, until=lambda: all(v is not None for v in got.values()))
    return got


def _request_message(link: Link, msg_id: int, msg_type: str, timeout_s: float = 1.5):
    """MAV_CMD_REQUEST_MESSAGE and wait for the message (None when it never comes)."""
    try:
        link.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (msg_id,), timeout_ap_s=timeout_s,
                          retries=1)
    except CommandFailed as exc:
        log.debug("REQUEST_MESSAGE %s: %s", msg_type, exc)
    return link.wait_for(lambda m: True, (msg_type,), timeout_s)


def check_link(link: Link, cfg: Config, listen_s: float = DEFAULT_LISTEN_S) -> HealthReport:
    """Run the check on an open `Link` (see the module docstring); never raises LinkError."""
    rep = HealthReport(conn=link.conn_str)
    try:
        link.wait_autopilot(cfg.link.wait_heartbeat_s)
    except LinkError as exc:
        rep.missing.append(f"autopilot heartbeat ({exc})")
        return rep
    target = link.target
    hb = link.last_heartbeat
    rep.sysid, rep.compid = target.sysid, target.compid
    rep.vehicle_type = _enum_name("MAV_TYPE", hb.type)
    rep.autopilot = _enum_name("MAV_AUTOPILOT", hb.autopilot)
    if hb.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        rep.missing.append(f"ArduPilot firmware (heartbeat says {rep.autopilot}; the companion "
                           "sends ArduPilot Rover mode numbers)")
    if hb.type not in _ROVER_TYPES:
        rep.missing.append(f"a rover (heartbeat says {rep.vehicle_type})")

    counts: dict[str, int] = defaultdict(int)
    last: dict[str, object] = {}
    state = {"mode": hb.custom_mode, "armed": bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)}

    def counter(name):
        def on_msg(msg):
            counts[name] += 1
            last[name] = msg
        return on_msg

    def on_heartbeat(msg):
        state["mode"] = msg.custom_mode
        state["armed"] = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    streams = companion_streams(cfg)
    for name, _hz in streams:
        link.on(name, counter(name))
    link.on("HEARTBEAT", on_heartbeat)
    sources: dict[tuple[int, int], int] = defaultdict(int)

    def od_hook(_master, msg):   # every OBSTACLE_DISTANCE on the wire, whoever sent it
        if msg.get_type() == "OBSTACLE_DISTANCE":
            sources[(msg.get_srcSystem(), msg.get_srcComponent())] += 1

    link.master.message_hooks.append(od_hook)

    version = _request_message(link, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
    if version is not None:
        rep.firmware = f"ArduPilot {firmware_text(version.flight_sw_version)}" \
            if hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA \
            else firmware_text(version.flight_sw_version)
        caps = int(version.capabilities)
        for flag, text in ((mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2, "MAVLink 2"),
                           (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT, "MISSION_INT"),
                           (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE, "fence protocol")):
            if caps & flag:
                rep.capabilities.append(text)
        if not caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT:
            rep.missing.append("MISSION_INT capability (the companion uploads MISSION_ITEM_INT)")
    else:
        rep.notes.append("no AUTOPILOT_VERSION in answer to MAV_CMD_REQUEST_MESSAGE")

    stats = []
    for name, hz in streams:
        st = StreamStat(name, hz)
        st.accepted = link.request_message_interval(getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), hz)
        stats.append(st)
    counts.clear()
    sources.clear()
    t0_ap = link.clock.now_s()
    link.poll(listen_s)
    span_s = link.clock.now_s() - t0_ap if link.clock.started else listen_s
    rep.window_ap_s = span_s
    need_telemetry = 2.0 / cfg.loop.telemetry_max_age_s
    need_lidar = 2.0 / cfg.loop.lidar_max_age_s
    for st in stats:
        st.count = counts.get(st.name, 0)
        st.rate_hz = st.count / span_s if span_s > 0 else 0.0
        if st.name in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            st.needed_hz = need_telemetry
        elif st.name == "OBSTACLE_DISTANCE":
            st.needed_hz = need_lidar
        if st.needed_hz and st.rate_hz < st.needed_hz:
            if st.count == 0:
                why = "never arrived"
            else:
                why = f"{st.rate_hz:.1f} Hz < {st.needed_hz:.1f} Hz"
            if st.name == "OBSTACLE_DISTANCE":
                others = sorted(k for k in sources if k[0] != target.sysid)
                if others:
                    who = ", ".join(f"{s}/{c}" for s, c in others)
                    why += (f" from system {target.sysid}; seen from sysid/compid {who} only, "
                            "which the companion ignores")
            rep.missing.append(f"{st.name} ({why})")
    rep.streams = stats
    rep.obstacle_sources = dict(sources)
    od = last.get("OBSTACLE_DISTANCE")
    if od is not None:
        n_sectors = sum(1 for d in od.distances if d != 65535)
        inc = od.increment_f or od.increment
        rep.obstacle_info = (f"OBSTACLE_DISTANCE {n_sectors} sectors of {inc:g} deg, "
                             f"{od.min_distance}-{od.max_distance} cm, frame "
                             f"{_enum_name('MAV_FRAME', od.frame)}")
    mc = last.get("MISSION_CURRENT")
    if mc is not None:
        rep.mission_current = (int(mc.seq), int(getattr(mc, "total", 0) or 0))

    home_msg = last.get("HOME_POSITION") or _request_message(
        link, mavlink.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION")
    if home_msg is not None:
        rep.home = Home.from_int(home_msg.latitude, home_msg.longitude, home_msg.altitude)
    else:
        rep.missing.append("HOME_POSITION (home not set: GPS fix, then arm once or set home)")
    rep.mode = mode_name(int(state["mode"]))
    rep.armed = state["armed"]

    if rep.home is not None:
        client = MissionClient(link, item_timeout_s=cfg.mission.item_timeout_s, retries=1)
        try:
            rep.fence = client.fence(rep.home)
        except MissionError as exc:
            rep.fence_error = str(exc)
    rep.params = _read_params(link, REPORTED_PARAMS)
    wp = rep.params.get("WP_RADIUS")
    if wp is not None and wp > 2 * cfg.mission.turn_spacing_m:
        rep.notes.append(f"WP_RADIUS {wp:g} m is large for the companion's dense routes "
                         f"(turn spacing {cfg.mission.turn_spacing_m:g} m): corners get cut; "
                         "0.3-0.5 m suits it")
    if rep.fence is not None and not any(rep.fence.values()):
        rep.notes.append("no geofence: the companion's grid reaches only world.pad_m beyond "
                         "rover and goal")
    if link.master is not None and od_hook in link.master.message_hooks:
        link.master.message_hooks.remove(od_hook)
    return rep


def run_check(conn: str, cfg: Config, *, signing_key: bytes | None = None,
              listen_s: float = DEFAULT_LISTEN_S) -> HealthReport:
    """Open `conn`, run `check_link`, close; a link that cannot open is reported as missing."""
    try:
        link = Link(conn, signing_key=signing_key, heartbeat_period_s=1.0,
                    link_timeout_s=cfg.link.heartbeat_timeout_s)
    except LinkError as exc:
        rep = HealthReport(conn=conn)
        rep.missing.append(f"a link ({exc})")
        return rep
    try:
        t0 = time.monotonic()
        rep = check_link(link, cfg, listen_s)
        log.info("check took %.1f s", time.monotonic() - t0)
        return rep
    finally:
        link.close()

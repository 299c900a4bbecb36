"""The rover as the autopilot reports it: pose in local ENU, mode, armed, mission progress.

Pose comes from GLOBAL_POSITION_INT (position, velocity) and ATTITUDE (yaw), each stamped with
the autopilot's `time_boot_ms`; the pose's stamp is that of its position. Staleness is judged on
the autopilot clock (`Link.clock`).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass

from companion.control import is_armed, mode_name
from companion.geodesy import Home, hdg_cdeg_to_enu_yaw, int_to_enu, ned_velocity_cms_to_enu_mps, \
    ned_yaw_to_enu

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Pose:
    """Rover pose in local ENU: metres, radians CCW from east, m/s; stamp in autopilot seconds."""

    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float
    stamp_s: float


class Telemetry:
    """Latest state of the autopilot, fed by a `Link`'s message handlers."""

    def __init__(self, link) -> None:
        self.link = link
        self.home: Home | None = None
        self._gpi = None
        self._yaw_ned: float | None = None
        self._yaw_rate_ned = 0.0
        self._yaw_stamp_s = -math.inf
        self.mode: str | None = None
        self.custom_mode: int | None = None
        self.armed = False
        self.mission_current: int | None = None
        self.mission_total: int | None = None
        self.last_reached: int | None = None
        self.mission_state: int | None = None   # MISSION_CURRENT.mission_state (MISSION_STATE_*)
        self.statustexts: list[str] = []
        self._history: deque = deque(maxlen=40)  # recent poses, for scans stamped in between
        for t, h in (("GLOBAL_POSITION_INT", self._on_gpi), ("ATTITUDE", self._on_attitude),
                     ("HOME_POSITION", self._on_home), ("HEARTBEAT", self._on_heartbeat),
                     ("MISSION_CURRENT", self._on_mission_current),
                     ("MISSION_ITEM_REACHED", self._on_reached), ("STATUSTEXT", self._on_text)):
            link.on(t, h)

    def reset(self) -> None:
        """Forget pose and home (after an autopilot reboot)."""
        self._gpi = None
        self._yaw_ned = None
        self._yaw_rate_ned = 0.0
        self._yaw_stamp_s = -math.inf
        self.home = None

    def _on_gpi(self, msg) -> None:
        if self._gpi is not None and msg.time_boot_ms < self._gpi.time_boot_ms:
            self._history.clear()  # reboot: time went backwards
        self._gpi = msg
        pose = self.pose()
        if pose is not None:
            self._history.append(pose)

    def _on_attitude(self, msg) -> None:
        self._yaw_ned = float(msg.yaw)
        rate = float(msg.yawspeed)
        self._yaw_rate_ned = rate if math.isfinite(rate) and abs(rate) < 20.0 else 0.0
        self._yaw_stamp_s = msg.time_boot_ms / 1000.0
        h = self._history
        if h and abs(h[-1].stamp_s - self._yaw_stamp_s) < 1e-6:  # same instant: better yaw
            last = h[-1]
            h[-1] = Pose(last.x_m, last.y_m, ned_yaw_to_enu(self._yaw_ned), last.vx_mps,
                         last.vy_mps, last.stamp_s)

    def _on_home(self, msg) -> None:
        home = Home.from_int(msg.latitude, msg.longitude, msg.altitude)
        if self.home is None or (home.lat_deg, home.lon_deg) != (self.home.lat_deg, self.home.lon_deg):
            log.info("home %.7f %.7f %.1f m", home.lat_deg, home.lon_deg, home.alt_m)
        self.home = home

    def _on_heartbeat(self, msg) -> None:
        self.custom_mode = int(msg.custom_mode)
        self.mode = mode_name(self.custom_mode)
        self.armed = is_armed(msg)

    def _on_mission_current(self, msg) -> None:
        self.mission_current = int(msg.seq)
        total = getattr(msg, "total", None)
        self.mission_total = int(total) if total not in (None, 65535) else None
        state = getattr(msg, "mission_state", 0)
        self.mission_state = int(state) if state else None   # 0: not sent (older autopilots)

    def _on_reached(self, msg) -> None:
        self.last_reached = int(msg.seq)

    def _on_text(self, msg) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", "replace")
        self.statustexts.append(text.rstrip("\x00"))
        del self.statustexts[:-50]
        log.info("autopilot says: %s", text)

    def pose(self) -> Pose | None:
        """Latest pose in ENU (None before home and a position are known)."""
        if self._gpi is None or self.home is None:
            return None
        g = self._gpi
        x_m, y_m = int_to_enu(g.lat, g.lon, self.home)
        vx, vy = ned_velocity_cms_to_enu_mps(g.vx, g.vy)
        stamp_s = g.time_boot_ms / 1000.0
        if self._yaw_ned is not None and abs(self._yaw_stamp_s - stamp_s) < 1.0:
            # ATTITUDE and GLOBAL_POSITION_INT need not share an instant: carry the yaw to the
            # position's stamp with the reported yaw rate (a turning rover at 1 rad/s turns
            # 6 deg in 0.1 s, which would smear an 8 m hit sideways by 0.8 m)
            dt = min(max(stamp_s - self._yaw_stamp_s, -0.5), 0.5)
            yaw = ned_yaw_to_enu(self._yaw_ned + self._yaw_rate_ned * dt)
        else:
            yaw = hdg_cdeg_to_enu_yaw(g.hdg)
            if yaw is None:
                yaw = ned_yaw_to_enu(self._yaw_ned) if self._yaw_ned is not None else 0.0
        return Pose(x_m, y_m, yaw, vx, vy, stamp_s)

    def pose_at(self, t_s: float, max_extrapolation_s: float = 0.3) -> Pose | None:
        """The pose at autopilot time `t_s`, interpolated between reported poses (position
        linearly, yaw along the shorter arc), extrapolated at most `max_extrapolation_s`
        past the latest; None when `t_s` lies outside what is known."""
        h = self._history
        if not h:
            return None
        if t_s >= h[-1].stamp_s:
            last = h[-1]
            dt = t_s - last.stamp_s
            if dt > max_extrapolation_s:
                return None
            return Pose(last.x_m + last.vx_mps * dt, last.y_m + last.vy_mps * dt, last.yaw_rad,
                        last.vx_mps, last.vy_mps, t_s)
        if t_s < h[0].stamp_s:
            return None
        for a, b in zip(reversed(list(h)[:-1]), reversed(h)):
            if a.stamp_s <= t_s <= b.stamp_s:
                span = b.stamp_s - a.stamp_s
                f = 0.0 if span <= 0 else (t_s - a.stamp_s) / span
                dyaw = (b.yaw_rad - a.yaw_rad + math.pi) % (2 * math.pi) - math.pi
                return Pose(a.x_m + (b.x_m - a.x_m) * f, a.y_m + (b.y_m - a.y_m) * f,
                            a.yaw_rad + dyaw * f, b.vx_mps, b.vy_mps, t_s)
        return None

    def pose_age_s(self, now_s: float) -> float:
        """Autopilot seconds since the latest position (inf when none)."""
        if self._gpi is None:
            return math.inf
        return now_s - self._gpi.time_boot_ms / 1000.0

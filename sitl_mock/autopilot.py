"""The mock's flight code: Rover modes, arming, parameters and mission execution (no wire).

It mirrors what ArduPilot Rover does where a companion or a ground station can see it: mode
numbers, AUTO refused without a mission, waypoints reached within WP_RADIUS (or once passed),
MISSION_ITEM_REACHED and "Mission Complete", HOLD at the end, an upload in AUTO taking over from
the current index (clamped), GUIDED going to a position target and waiting there. Everything is
ENU metres; the endpoint turns the `events` it leaves behind into MAVLink.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_mock.geodesy import Home, int_to_enu
from sitl_mock.mission import MISSION, MissionStore, is_global
from sitl_mock.physics import STOP, Command, NavParams, RoverLimits, RoverState, follow_segment, \
    waypoint_reached

#: ArduPilot Rover custom modes the mock implements (mode number -> name)
MODE_NAMES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 10: "AUTO",
              11: "RTL", 12: "SMART_RTL", 15: "GUIDED"}
MODES = {name: number for number, name in MODE_NAMES.items()}
MANUAL, HOLD, AUTO, GUIDED, RTL = 0, 4, 10, 15, 11

# MAV_CMD numbers the mission executor understands
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_RTL = 16, 17, 18, 19, 20
NAV_SPLINE_WAYPOINT = 82
DO_CHANGE_SPEED = 178
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_RTL,
                NAV_SPLINE_WAYPOINT}
SHARP_TURN_RAD = math.radians(75.0)
CRAWL_MPS = 0.3

#: parameter name -> (default, minimum, maximum); units as ArduPilot's (m, m/s, m/s/s, deg/s)
PARAMS = {
    "WP_RADIUS": (0.3, 0.05, 100.0),
    "WP_SPEED": (0.0, 0.0, 100.0),
    "CRUISE_SPEED": (1.0, 0.0, 100.0),
    "ATC_ACCEL_MAX": (1.0, 0.05, 20.0),
    "ATC_DECEL_MAX": (2.0, 0.05, 50.0),
    "ATC_STR_RAT_MAX": (120.0, 5.0, 1000.0),
    "INITIAL_MODE": (0.0, 0.0, 20.0),
    "SYSID_THISMAV": (1.0, 1.0, 255.0),
    "FENCE_ENABLE": (0.0, 0.0, 1.0),
}


@dataclass(frozen=True)
class Event:
    """Something the wire should tell: kind "reached" (seq), "current", "text" (severity, text)."""

    kind: str
    seq: int = 0
    severity: int = 6
    text: str = ""


class Autopilot:
    """Modes, arming, parameters, and AUTO / GUIDED navigation over a `MissionStore`."""

    def __init__(self, store: MissionStore, home: Home, max_speed_mps: float, sysid: int = 1,
                 fence_enabled: bool = False):
        self.store = store
        self.home = home
        self.max_speed_mps = max_speed_mps
        self.params = {name: spec[0] for name, spec in PARAMS.items()}
        self.params["SYSID_THISMAV"] = float(sysid)
        self.params["FENCE_ENABLE"] = 1.0 if fence_enabled else 0.0
        self.events: list[Event] = []
        self._enu_cache: dict[tuple[int, int], tuple[float, float]] = {}
        self.reboot()

    # --- state --------------------------------------------------------------------------
    def reboot(self) -> None:
        """Power cycle: disarmed, INITIAL_MODE, mission index 0; mission, home, params kept."""
        self.armed = False
        mode = int(self.params["INITIAL_MODE"])
        self.mode = mode if mode in MODE_NAMES else MANUAL
        self.current_seq = 0
        self.mission_complete = False
        self.nav_origin: tuple[float, float] | None = None
        self.guided_target: tuple[float, float] | None = None
        self.target_reached = False
        self.wait_until_s: float | None = None
        self.speed_override_mps: float | None = None

    @property
    def mode_name(self) -> str:
        """The current mode's name (e.g. "HOLD")."""
        return MODE_NAMES.get(self.mode, str(self.mode))

    def limits(self) -> RoverLimits:
        """The rover's limits as the parameters set them (speed capped by the world's rover)."""
        return RoverLimits(max_speed_mps=self.max_speed_mps,
                           accel_mps2=self.params["ATC_ACCEL_MAX"],
                           decel_mps2=self.params["ATC_DECEL_MAX"],
                           max_turn_rate_rps=math.radians(self.params["ATC_STR_RAT_MAX"]))

    def nav_params(self) -> NavParams:
        """Waypoint-follower tuning from WP_RADIUS and CRUISE_SPEED / WP_SPEED."""
        speed = self.params["WP_SPEED"] or self.params["CRUISE_SPEED"]
        return NavParams(wp_radius_m=self.params["WP_RADIUS"], cruise_speed_mps=speed)

    def set_param(self, name: str, value: float) -> bool:
        """Set a known parameter (clamped to its range); False for unknown names."""
        if name not in PARAMS or not math.isfinite(value):
            return False
        _default, lo, hi = PARAMS[name]
        self.params[name] = float(min(max(value, lo), hi))
        return True

    def _text(self, text: str, severity: int = 6) -> None:
        self.events.append(Event("text", severity=severity, text=text))

    # --- arming and modes -----------------------------------------------------------------
    def arm(self, arm: bool) -> tuple[bool, str]:
        """Arm or disarm; returns (accepted, reason). Arming is refused only while rebooting."""
        if arm == self.armed:
            return True, "already " + ("armed" if arm else "disarmed")
        self.armed = arm
        self._text("Arming motors" if arm else "Disarming motors")
        return True, ""

    def set_mode(self, mode: int, rover: RoverState) -> tuple[bool, str]:
        """Change mode as ArduPilot Rover would; returns (accepted, reason)."""
        if mode not in MODE_NAMES:
            return False, f"unknown mode {mode}"
        if mode == AUTO:
            if self.store.count(MISSION) <= 1:
                self._text("No Mission. Can't set AUTO.", severity=5)
                return False, "no mission"
            if self.mission_complete or not 1 <= self.current_seq < self.store.count(MISSION):
                self.current_seq = 1
            self.mission_complete = False
            self.nav_origin = (rover.x_m, rover.y_m)
            self.wait_until_s = None
            self.mode = AUTO
            self._skip_non_nav(rover)
            self.events.append(Event("current"))
            return True, ""
        self.mode = mode
        self.wait_until_s = None
        if mode == GUIDED:
            self.guided_target = None
            self.target_reached = False
        elif mode in (RTL, 12):
            self.guided_target = (0.0, 0.0)
            self.nav_origin = (rover.x_m, rover.y_m)
            self.target_reached = False
        return True, ""

    def set_guided_target(self, x_m: float, y_m: float, rover: RoverState) -> bool:
        """A GUIDED position target (ENU metres); refused outside GUIDED."""
        if self.mode != GUIDED:
            return False
        self.guided_target = (x_m, y_m)
        self.nav_origin = (rover.x_m, rover.y_m)
        self.target_reached = False
        return True

    # --- missions -------------------------------------------------------------------------
    def item_xy(self, seq: int, rover: RoverState) -> tuple[float, float]:
        """ENU position of a waypoint item (lat = lon = 0 means "here", as ArduPilot)."""
        it = self.store.items(MISSION)[seq]
        if it.command == NAV_RTL:
            return 0.0, 0.0
        if not is_global(it.frame) or (it.x == 0 and it.y == 0):
            return rover.x_m, rover.y_m
        key = (it.x, it.y)
        xy = self._enu_cache.get(key)
        if xy is None:
            if len(self._enu_cache) > 4096:
                self._enu_cache.clear()
            xy = self._enu_cache[key] = int_to_enu(it.x, it.y, self.home)
        return xy

    def set_current(self, seq: int, rover: RoverState) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: go on from item `seq`."""
        count = self.store.count(MISSION)
        if not 0 <= seq < count:
            return False
        self.current_seq = max(seq, 1) if count > 1 else 0
        self.mission_complete = False
        self.wait_until_s = None
        self.nav_origin = (rover.x_m, rover.y_m)
        if self.mode == AUTO:
            self._skip_non_nav(rover)
        self.events.append(Event("current"))
        return True

    def mission_replaced(self, rover: RoverState) -> None:
        """A new waypoint list was stored: in AUTO go on from the current index, clamped."""
        count = self.store.count(MISSION)
        if self.mode == AUTO:
            if count <= 1:
                self.mode = HOLD
                self._text("Mission cleared: HOLD", severity=5)
            else:
                self.current_seq = min(max(self.current_seq, 1), count - 1)
                self.nav_origin = (rover.x_m, rover.y_m)
                self.wait_until_s = None
                self._skip_non_nav(rover)
        else:
            self.current_seq = min(self.current_seq, count - 1)
        self.events.append(Event("current"))

    def _skip_non_nav(self, rover: RoverState) -> None:
        items = self.store.items(MISSION)
        while self.current_seq < len(items) and items[self.current_seq].command not in NAV_COMMANDS:
            it = items[self.current_seq]
            if it.command == DO_CHANGE_SPEED and it.param2 > 0:
                self.speed_override_mps = float(it.param2)
            self.current_seq += 1
        if self.current_seq >= len(items):
            self._complete()

    def _complete(self) -> None:
        self.current_seq = max(self.store.count(MISSION) - 1, 0)
        self.mission_complete = True
        self.mode = HOLD
        self._text("Mission Complete")

    def _end_speed(self, seq: int, rover: RoverState) -> float | None:
        """Speed to arrive at waypoint `seq` with: 0 at the last one, a crawl before sharp turns."""
        items = self.store.items(MISSION)
        it = items[seq]
        if it.command != NAV_WAYPOINT or it.param1 > 0:
            return 0.0
        nxt = next((k for k in range(seq + 1, len(items)) if items[k].command in NAV_COMMANDS), None)
        if nxt is None:
            return 0.0
        here = self.nav_origin or (rover.x_m, rover.y_m)
        wx, wy = self.item_xy(seq, rover)
        nx, ny = self.item_xy(nxt, rover)
        a = math.atan2(wy - here[1], wx - here[0])
        b = math.atan2(ny - wy, nx - wx)
        turn = abs((b - a + math.pi) % (2 * math.pi) - math.pi)
        return CRAWL_MPS if turn > SHARP_TURN_RAD else None

    # --- control --------------------------------------------------------------------------
    def command(self, rover: RoverState) -> Command:
        """The demand for this physics step (disarmed, MANUAL and HOLD brake to a stop)."""
        if not self.armed:
            return STOP
        limits, nav = self.limits(), self.nav_params()
        if self.mode == AUTO and not self.mission_complete:
            if self.wait_until_s is not None:
                return STOP
            items = self.store.items(MISSION)
            if items[self.current_seq].command == NAV_LOITER_UNLIM and self.target_reached:
                return STOP
            wp = self.item_xy(self.current_seq, rover)
            return follow_segment(rover, self.nav_origin or (rover.x_m, rover.y_m), wp, nav, limits,
                                  end_speed_mps=self._end_speed(self.current_seq, rover),
                                  speed_mps=self.speed_override_mps)
        if self.mode in (GUIDED, RTL, 12) and self.guided_target and not self.target_reached:
            return follow_segment(rover, self.nav_origin or (rover.x_m, rover.y_m),
                                  self.guided_target, nav, limits, end_speed_mps=0.0)
        return STOP

    def after_step(self, rover: RoverState, now_s: float) -> None:
        """Check arrival after a physics step: report reached items, advance, finish the mission."""
        if self.mode == AUTO and not self.mission_complete and self.armed:
            items = self.store.items(MISSION)
            it = items[self.current_seq]
            if self.wait_until_s is not None:
                if now_s >= self.wait_until_s:
                    self.wait_until_s = None
                    self._advance(rover)
                return
            if self.target_reached:
                return
            wp = self.item_xy(self.current_seq, rover)
            if waypoint_reached(rover, self.nav_origin or (rover.x_m, rover.y_m), wp,
                                self.params["WP_RADIUS"]):
                dist = math.hypot(wp[0] - rover.x_m, wp[1] - rover.y_m)
                self.events.append(Event("reached", seq=self.current_seq))
                self._text(f"Reached waypoint #{self.current_seq} dist {int(round(dist))}m")
                if it.command == NAV_LOITER_UNLIM:
                    self.target_reached = True
                    return
                hold_s = it.param1 if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
                self.nav_origin = wp
                if hold_s > 0:
                    self.wait_until_s = now_s + hold_s
                    return
                self._advance(rover)
        elif self.mode in (GUIDED, RTL, 12) and self.guided_target and not self.target_reached:
            gx, gy = self.guided_target
            if math.hypot(gx - rover.x_m, gy - rover.y_m) <= self.params["WP_RADIUS"]:
                self.target_reached = True
                if self.mode != GUIDED:
                    self.mode = HOLD
                    self._text("Reached home: HOLD")
                else:
                    self._text("Reached destination")

    def _advance(self, rover: RoverState) -> None:
        self.target_reached = False
        self.current_seq += 1
        self._skip_non_nav(rover)
        self.events.append(Event("current"))

"""The replanning loop: telemetry + world model -> FusedPlanner -> checked route -> mission.

Clock: the loop runs at `rate_hz` on the autopilot's clock (time_boot_ms of its telemetry,
extrapolated by `link.AutopilotClock`), so against a sim at speed-up K it runs K times as many
cycles per wall second, as it would in real time on the rover. When the CPU cannot keep that
rate, a cycle starts as soon as the previous one ends; missed ticks are skipped, never queued
(no burst of catch-up cycles), so the effective rate drops and `cycle_overruns` counts it. The
route age checks below still use autopilot time, so a companion too slow for its sim uploads
nothing rather than a stale route: it holds (no route) instead of driving blind.

Each cycle:
1. fail-safes: telemetry older than `telemetry_max_age_s` or no range scan for
   `lidar_max_age_s` (a scan with data in fewer than `world.min_valid_fraction` of its
   sectors does not count: the rover is blind) -> HOLD and a STATUSTEXT naming the reason;
   resumes (re-upload, AUTO) when fresh again, after `sensor_warmup_s` of scans.
2. goal reached (within `goal_tolerance_m`) -> HOLD, exit 0; a tracked mover about to come
   within `mover_stop_m` of the rover (`mover_guard.MoverGuard`) -> HOLD until it has passed.
3. `FusedPlanner.update` on the current world (the inflated grid is handed over every
   `grid_update_period_s`, or at once when the route in use is blocked).
4. the route is stamped with the autopilot time at which it was planned; it is dropped
   when older than `route_max_age_s` at upload time or built on telemetry older than
   `telemetry_max_age_s` at that time, and dropped when its waypoint polyline crosses the current grid
   inflated by the rover radius.
5. re-upload only on a material change (see `Companion._upload_reason`): no mission yet,
   resuming from HOLD, after an autopilot reboot, the mission in use is now blocked, the new
   route deviates by more than `deviation_m` from the mission in use within the next
   `deviation_horizon_m` metres, or fewer than `end_margin_m` of mission remain ahead while the
   goal lies beyond it. Deviation uploads are at least `min_upload_interval_s` apart. After an
   upload the current item is set to 1: the first waypoint, which by construction lies at
   least `first_wp_min_m` ahead of the rover (the nearest item ahead). A blocked mission in
   use is replaced with the rover in HOLD; a route blocked further on is uploaded up to
   `blocked_standoff_m` short of the blockage when that leaves `min_prefix_m`; missions get
   shorter (to 8 items) while uploads take over 1 s of autopilot time.
6. no route -> HOLD ("no route"); no route on the known map for `unreachable_after_s` ->
   once per goal the sensed map beyond `CLEAR_KEEP_M` of the rover is forgotten and the
   search starts again (ghosts of movers seen from afar can close a way); then STATUSTEXT
   "unreachable", HOLD, exit 1. A search that fails only because of confirmed
   movers (it succeeds without their cells), a goal a mover stands on, or a route check that
   keeps failing, holds on the longer `blocked_give_up_s` clock instead.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega

from companion import memory, routing
from companion.config import Config
from companion.control import AUTO, HOLD, Control
from companion.geodesy import Home, enu_to_geodetic, geodetic_to_enu
from companion.link import CommandFailed, Link, LinkError
from companion.mission import MissionClient, MissionError, items_to_enu, waypoint_items
from companion.mission_files import mission_crc32
from companion.mover_guard import MoverGuard
from companion.shared_obstacles import FleetObstacles
from companion.telemetry import Telemetry
from companion.world_model import WorldModel
from planner.errors import PlanningError
from planner.grid import GridMap

mavlink = ardupilotmega
log = logging.getLogger(__name__)

EXIT_REACHED, EXIT_UNREACHABLE = 0, 1
CLEAR_KEEP_M = 2.0  # the sensed map within this of the rover survives the once-per-goal clear
GROW_AFTER_S = 1.0   # the global search must fail this long (autopilot s) before the grid grows


@dataclass
class GoalSpec:
    """A goal in ENU metres, or as lat/lon degrees (converted once home is known)."""

    x_m: float | None = None
    y_m: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None

    def enu(self, home: Home) -> tuple[float, float]:
        """The goal in ENU metres around `home`."""
        if self.x_m is not None:
            return float(self.x_m), float(self.y_m)
        return geodetic_to_enu(self.lat_deg, self.lon_deg, home)


def planner_params(cfg: Config):
    """The companion's `planner.fused.FusedParams`: for a grid already grown by the rover
    radius, so the planner's own robot radius and inflation are only the margin
    (`world.margin_m`), and its "is the rest of my path blocked" test sees exactly what the
    companion's route check sees. `[planner]` keys of the config override any field."""
    from planner.fused import FusedParams

    w = cfg.world
    margin_cells = w.margin_m / w.resolution_m
    # weighted-contour A* (A* on length * (1 + w * height / 10), DESIGN's principled variant)
    # keeps the contour map's preference for open space at A*'s cost: on the 400 x 240 corridor
    # grid it plans in ~20 ms where the paper's greedy improved A* took ~0.9 s, and the loop
    # replans globally whenever a new wall blocks the path.
    # movers are avoided where they will be over the next 1.5 s, not only where they are
    params = {"robot_radius_cells": margin_cells, "inflation_cells": margin_cells,
              "global_algorithm": "weighted-contour-astar", "predict_s": 1.5}
    params.update(cfg.planner)
    return FusedParams(**params)


def make_planner(grid: GridMap, goal_cells, cfg: Config):
    """A `planner.fused.FusedPlanner` on `grid` (the occupancy already grown by the rover
    radius) with `planner_params(cfg)`."""
    from planner.fused import FusedPlanner

    return FusedPlanner(grid, goal_cells, planner_params(cfg))


def warm_up_planner(cfg: Config) -> float:
    """Load every compiled kernel the companion's planner may call before the rover drives
    (`planner.fused.warm_up`); wall seconds taken. Without it the first cycle of each rare
    path loads one, or on a cold numba cache (the first run after an install) compiles it:
    seconds in which the rover follows an old mission blind."""
    from planner.fused import warm_up

    t0 = time.perf_counter()
    warm_up(planner_params(cfg))
    return time.perf_counter() - t0


def warm_up_in_background(cfg: Config) -> threading.Event:
    """Run `warm_up_planner` in a daemon thread, then (`loop.release_compiler_pages`) hand
    LLVM's code pages back (`companion.memory`); the event is set when it has finished (also
    if it failed: the failure is logged and the planner's own errors come later). The link
    meanwhile connects and heartbeats, and `Companion.cycle` holds ("planner loading")."""
    ready = threading.Event()

    def work() -> None:
        try:
            log.info("planner kernels loaded in %.1f s", warm_up_planner(cfg))
            if cfg.loop.release_compiler_pages:
                log.info("compiler code pages released: %.0f MB",
                         memory.release_code_pages())
        except Exception:
            log.exception("planner warm-up failed")
        finally:
            ready.set()

    threading.Thread(target=work, name="planner-warm-up", daemon=True).start()
    return ready


class Companion:
    """The companion process around one `Link` (see the module docstring)."""

    def __init__(self, cfg: Config, link: Link, goal: GoalSpec | None = None,
                 prior_map: GridMap | None = None, bus=None,
                 planner_ready: threading.Event | None = None) -> None:
        self.cfg = cfg
        #: set once the planner's kernels are loaded (`warm_up_in_background`); None = ready
        self.planner_ready = planner_ready
        self.link = link
        self.bus = bus
        self.goal_spec = goal
        self.prior_map = prior_map
        self.telemetry = Telemetry(link)
        self.mission = MissionClient(link, cfg.mission.item_timeout_s, cfg.mission.retries)
        self.control = Control(link, cfg.mission.item_timeout_s, 3, self.telemetry)
        self.world: WorldModel | None = None
        self.planner = None
        self.goal_m: tuple[float, float] | None = None
        self.home: Home | None = None
        self._goal_queue: queue.Queue = queue.Queue()
        self._stop_requested = False
        self.uploaded_m: np.ndarray | None = None   # waypoints 1..N of the mission in use (ENU)
        self.uploaded_to_goal = False
        self._last_upload_s = -math.inf
        self._need_upload = "first mission"
        self.holding_reason: str | None = None
        self._hold_sent = False
        self._no_route_since: float | None = None
        lc, wc = cfg.loop, cfg.world
        self._top_speed_mps = 0.0   # fastest ground speed seen (mover guard's resume check)
        self.guard = MoverGuard(lc.mover_horizon_s, lc.mover_stop_m, lc.mover_clear_s,
                                wc.rover_radius_m, wc.mover_min_hits, wc.mover_min_speed_mps)
        self._seeing_since: float | None = None
        self._blocked_since: float | None = None
        self._map_cleared_for_goal = False
        self._movers_checked_s = -math.inf
        self._no_growth_why: str | None = None   # last reason logged for not growing
        self._movers_block = False
        self._last_grid_s = -math.inf
        self._last_forced_replan_s = -math.inf
        self._items_cap = cfg.mission.max_items
        self._grid_version = -1
        self._pending_scan = None
        self._engaged = False
        self._paused_by_mode: str | None = None
        self._armed_warned = False
        self.route = None
        self.route_stamp_s: float | None = None
        self.cycle_times_s: list[float] = []
        self.counters = {"cycles": 0, "cycle_overruns": 0, "uploads": 0, "upload_failures": 0,
                         "stale_routes": 0, "blocked_routes": 0, "no_route_cycles": 0,
                         "holds": 0, "resyncs": 0, "scans": 0, "scans_without_pose": 0,
                         "scans_unstamped": 0}
        # hooks of --log-file, --record and --save-missions: on_event(kind, fields) per event,
        # on_cycle() after each cycle; `last_items` is the mission last uploaded (MAVLink items)
        self.on_event: list = []
        self.on_cycle: list = []
        self.last_items = None
        link.on("OBSTACLE_DISTANCE", self._on_scan)
        # fleet (issue 7): share what we see over the bus, plan around what other rovers saw
        self.fleet: FleetObstacles | None = None
        if bus is not None:
            try:
                self.fleet = FleetObstacles(bus, bus.sysid)
            except Exception:  # the bus is optional; never let it stop the rover
                log.exception("fleet obstacle sharing unavailable")
        if bus is not None:
            try:
                bus.on_goal(lambda g: self._goal_queue.put((g.x_m, g.y_m)))
            except Exception:  # the bus is optional; never let it stop the rover
                log.exception("bus goal subscription failed")

    # --- sensing --------------------------------------------------------------------------
    def _on_scan(self, msg) -> None:
        self.counters["scans"] += 1
        pose = self.telemetry.pose()
        if self.world is None or pose is None:
            self.counters["scans_without_pose"] += 1
            return
        now = self.link.clock.now_s()
        if now - pose.stamp_s > self.cfg.loop.telemetry_max_age_s:
            self.counters["scans_without_pose"] += 1
            return
        # the scan's own stamp (time since boot) picks the pose it was taken from, so a turning
        # rover does not smear far hits sideways; a stamp on another clock falls back to the latest
        t_scan = msg.time_usec / 1e6
        at = self.telemetry.pose_at(t_scan) if abs(t_scan - pose.stamp_s) < 2.0 else None
        if at is not None:
            pose = at
        else:
            self.counters["scans_unstamped"] += 1
        scan = self.world.integrate(msg, pose.x_m, pose.y_m, pose.yaw_rad, now)
        if scan is None or len(scan.angle_rad) == 0:
            return

    # --- setup ----------------------------------------------------------------------------
    def request_streams(self) -> None:
        """Ask the autopilot for the streams the companion needs."""
        r = self.cfg.link.stream_rate_hz
        for msg_id, rate in ((mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, r),
                             (mavlink.MAVLINK_MSG_ID_ATTITUDE, r),
                             (mavlink.MAVLINK_MSG_ID_OBSTACLE_DISTANCE, r),
                             (mavlink.MAVLINK_MSG_ID_HOME_POSITION, 1.0),
                             (mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, 2.0)):
            self.link.request_message_interval(msg_id, rate)

    def fetch_home(self) -> Home:
        """Wait for HOME_POSITION (asking with MAV_CMD_REQUEST_MESSAGE); LinkError on timeout."""
        self.telemetry.home = None
        deadline = time.monotonic() + self.cfg.link.home_timeout_s
        while self.telemetry.home is None:
            try:
                self.link.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE,
                                       (mavlink.MAVLINK_MSG_ID_HOME_POSITION,),
                                       timeout_ap_s=1.0, retries=0)
            except CommandFailed as exc:
                log.debug("REQUEST_MESSAGE HOME_POSITION: %s", exc)
            self.link.wait_for(lambda m: True, ("HOME_POSITION",), 1.0)
            if time.monotonic() > deadline:
                raise LinkError("no HOME_POSITION from the autopilot")
        return self.telemetry.home

    def sync(self, first: bool) -> None:
        """(Re)synchronise with the autopilot: streams, home, fence, world, forced upload."""
        self.request_streams()
        home = self.fetch_home()
        if self.bus is not None:
            try:
                self.bus.set_home(home.lat_deg, home.lon_deg, home.alt_m)
                if self.fleet is not None:
                    self.fleet.set_home(home.lat_deg, home.lon_deg, home.alt_m)
            except Exception:
                log.exception("bus set_home failed")
        fence = None
        try:
            fence = self.mission.fence(home)
        except MissionError as exc:
            log.warning("no geofence: %s", exc)
        if first or self.home is None or home != self.home:
            self.home = home
            self._build_world(fence)
        self._need_upload = "first mission" if first else "autopilot re-sync"
        self._engaged = False

    def _build_world(self, fence: dict | None) -> None:
        home = self.home
        pts = [(0.0, 0.0)]
        deadline = time.monotonic() + self.cfg.link.home_timeout_s
        while self.telemetry.pose() is None and time.monotonic() < deadline:
            self.link.poll(0.05)
        pose = self.telemetry.pose()
        if pose is not None:
            pts.append((pose.x_m, pose.y_m))
        if self.goal_spec is not None:
            pts.append(self.goal_spec.enu(home))
        extent = None
        boxes = []
        if self.prior_map is not None:
            g = self.prior_map
            boxes.append((np.array(g.origin), np.array(g.origin) + [g.width * g.resolution,
                                                                     g.height * g.resolution]))
        if fence:
            for poly in fence.get("inclusion", []) + fence.get("exclusion", []):
                a = np.asarray(poly, float)
                boxes.append((a.min(axis=0), a.max(axis=0)))
        if boxes:
            extent = (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))
        cfg = self.cfg.world
        self.world = WorldModel.around(pts, cfg, extent)
        if self.prior_map is not None:
            self.world.add_prior_map(self.prior_map)
        if fence and any(fence.values()):
            self.world.add_fence(fence)
        log.info("world grid %dx%d at %.2f m, origin %s", self.world.shape[1],
                 self.world.shape[0], cfg.resolution_m, self.world.origin)
        self.planner = None
        if self.goal_spec is not None:
            self.set_goal_m(*self.goal_spec.enu(home))

    def set_goal_m(self, x_m: float, y_m: float) -> None:
        """Drive to (x_m, y_m) ENU from now on."""
        self.goal_m = (float(x_m), float(y_m))
        self._no_route_since = None
        self._blocked_since = None
        self._map_cleared_for_goal = False
        self._need_upload = "new goal"
        if self.world is not None and not self.world.contains_m(x_m, y_m):
            pad = self.cfg.world.pad_m
            goal = np.array(self.goal_m)
            self.world = self.world.expanded(goal - pad, goal + pad)
            log.warning("goal outside the grid: grown to %dx%d cells", self.world.shape[1],
                        self.world.shape[0])
        self.planner = None
        self._event("goal", x_m=self.goal_m[0], y_m=self.goal_m[1])

    # --- outputs --------------------------------------------------------------------------
    def _event(self, kind: str, **fields) -> None:
        for hook in self.on_event:
            try:
                hook(kind, fields)
            except Exception:  # a log or record failing must never stop the rover
                log.exception("event hook failed")
        if self.bus is None:
            return
        try:
            self.bus.publish_event(kind, **fields)
        except Exception:
            log.exception("bus event failed")

    def state(self) -> dict:
        """The companion's state as a plain dict (what `planner/state` carries)."""
        pose = self.telemetry.pose()
        now = self.link.clock.now_s()
        out = {
            "x_m": pose.x_m if pose else None, "y_m": pose.y_m if pose else None,
            "yaw_rad": pose.yaw_rad if pose else None,
            "mode": self.telemetry.mode, "armed": self.telemetry.armed,
            "goal": {"x_m": self.goal_m[0], "y_m": self.goal_m[1]} if self.goal_m else None,
            "route_age_s": (now - self.route_stamp_s) if self.route_stamp_s is not None else None,
            "cycle_s": self.cycle_times_s[-1] if self.cycle_times_s else None,
            "holding": self.holding_reason,
            "counters": {**self.counters, **dict(self.link.counters),
                         **(self.world.counters if self.world else {})},
        }
        if pose is not None and self.home is not None:
            out["lat_deg"], out["lon_deg"] = enu_to_geodetic(pose.x_m, pose.y_m, self.home)
        return out

    def _publish(self) -> None:
        if self.bus is None:
            return
        try:
            self.bus.publish_state(self.state())
            if self.world is not None and self.fleet is not None:
                pose = self.telemetry.pose()
                self.fleet.share(self.world.occupied(), self.world.res, self.world.origin,
                                 near_m=(pose.x_m, pose.y_m) if pose else None,
                                 movers=[{"x_m": t.x_m, "y_m": t.y_m, "radius_m": t.r_m,
                                          "vx_mps": t.vx_mps, "vy_mps": t.vy_mps}
                                         for t in self.world.movers()])
                self.bus.publish_map(GridMap(self.world.occupied(), self.world.res,
                                             self.world.origin), self.link.clock.now_s())
        except Exception:
            log.exception("bus publish failed")

    def _publish_path(self, points_m) -> None:
        if self.bus is None:
            return
        try:
            glob = []
            if self.route is not None and self.world is not None:
                g = self.world.grid_template()
                glob = g.cells_to_world(self.route.global_points).tolist()
            self.bus.publish_path({"points": np.asarray(points_m).tolist(), "global": glob})
        except Exception:
            log.exception("bus path failed")

    # --- fail-safes -----------------------------------------------------------------------
    def hold(self, reason: str) -> None:
        """Put the rover in HOLD once per reason and say why (STATUSTEXT, event)."""
        if self.holding_reason == reason and self._hold_sent:
            return
        self.holding_reason = reason
        self.counters["holds"] += 1
        self._hold_sent = self.control.try_set_mode(HOLD)
        self.control.say(f"rover-planner HOLD: {reason}")
        self._event("hold", reason=reason)
        # a pending upload keeps its reason (after a reboot the telemetry gap holds the rover
        # before the re-sync mission goes up: it is still the re-sync's)
        self._need_upload = self._need_upload or "resume after hold"

    def _resume(self) -> None:
        if self.holding_reason is not None:
            log.info("resuming after hold (%s)", self.holding_reason)
            self.holding_reason = None
            self._hold_sent = False

    def _mode_allows_commands(self) -> bool:
        mode = self.telemetry.mode
        if not self._engaged or mode in (None, "AUTO", "HOLD", "INITIALISING"):
            self._paused_by_mode = None
            return True
        if self._paused_by_mode != mode:
            self._paused_by_mode = mode
            self.control.say(f"rover-planner paused: mode {mode}", mavlink.MAV_SEVERITY_INFO)
        return False

    # --- the loop -------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask `run` to return (0) at the end of the current wait; thread-safe."""
        self._stop_requested = True

    def run_forever(self) -> int:
        """Like `run`, but a reached or unreachable goal only ends that goal; runs until stopped."""
        return self.run(exit_when_done=False)

    def run(self, exit_when_done: bool = True) -> int:
        """Connect, sync and replan until the goal is reached (0) or unreachable (1)."""
        self.link.wait_autopilot(self.cfg.link.wait_heartbeat_s)
        log.info("autopilot sysid %d compid %d", self.link.target.sysid, self.link.target.compid)
        self.sync(first=True)
        self._event("started")
        period = 1.0 / self.cfg.loop.rate_hz
        next_tick = self.link.clock.now_s()
        while not self._stop_requested:
            now = self.link.clock.now_s()
            if now < next_tick:
                self.link.poll(self.link.clock.wall_for(min(next_tick - now, period)))
                continue
            t0 = time.perf_counter()
            rc = self.cycle()
            dt = time.perf_counter() - t0
            self.cycle_times_s.append(dt)
            del self.cycle_times_s[:-2000]
            if rc is not None:
                if exit_when_done:
                    return rc
                log.info("goal done (exit code %d); waiting for the next goal", rc)
                self.goal_m = None
                self.uploaded_m = None
            next_tick += period
            now = self.link.clock.now_s()
            if now > next_tick:
                self.counters["cycle_overruns"] += 1
                next_tick = now  # skip missed ticks, never burst
            self._publish()
            for hook in self.on_cycle:
                try:
                    hook()
                except Exception:
                    log.exception("cycle hook failed")
        return 0  # stopped from outside

    def cycle(self) -> int | None:
        """One replanning cycle; returns an exit code when the run is over."""
        self.counters["cycles"] += 1
        self.link.poll(0.0)
        if self.link.take_reboot():
            self.counters["resyncs"] += 1
            log.warning("re-synchronising after autopilot reboot / link gap")
            self.control.say("rover-planner: autopilot re-sync", mavlink.MAV_SEVERITY_INFO)
            try:
                self.sync(first=False)
            except LinkError as exc:
                log.warning("re-sync failed (%s); will retry", exc)
                self.link._reboot_pending = True
                return None
        while not self._goal_queue.empty():
            self.set_goal_m(*self._goal_queue.get_nowait())
        if self.goal_m is None or self.world is None:
            return None
        lc = self.cfg.loop
        now = self.link.clock.now_s()
        pose = self.telemetry.pose()
        if pose is None or now - pose.stamp_s > lc.telemetry_max_age_s:
            self.hold("telemetry stale")
            return None
        last_scan = self.world.last_scan_s
        if last_scan is None or now - last_scan > lc.lidar_max_age_s:
            self._seeing_since = None
            self.hold("range sensor stale")
            return None
        if self._seeing_since is None:
            self._seeing_since = last_scan
        if now - self._seeing_since < lc.sensor_warmup_s:
            # a map of one scan knows no free space yet, so nothing can be told moving: wait
            # for a few scans before driving (at start and after the sensor was lost)
            self.hold("range sensor warming up")
            return None
        dist = math.hypot(self.goal_m[0] - pose.x_m, self.goal_m[1] - pose.y_m)
        if dist <= lc.goal_tolerance_m:
            self.control.try_set_mode(HOLD)
            self.control.say("rover-planner: goal reached", mavlink.MAV_SEVERITY_INFO)
            self._event("goal_reached", x_m=pose.x_m, y_m=pose.y_m)
            return EXIT_REACHED
        if self._mover_guard(pose, now):
            # movers close by: a search failing now says nothing lasting about the map, so the
            # 8 s "unreachable" clock starts again after the hold (the 120 s one runs on)
            self._no_route_since = None
            return None
        if self.planner_ready is not None and not self.planner_ready.is_set():
            self.hold("planner loading")
            return None
        return self._plan_and_upload(pose, now)

    def _mover_guard(self, pose, now: float) -> bool:
        """HOLD while `companion.mover_guard.MoverGuard` sees a tracked mover about to come
        within `loop.mover_stop_m` of the rover's edge in the next `loop.mover_horizon_s`;
        True while holding for it."""
        w = self.world
        holding = self.holding_reason == "mover closing in"
        speed = math.hypot(pose.vx_mps, pose.vy_mps)
        self._top_speed_mps = max(self._top_speed_mps, speed if math.isfinite(speed) else 0.0)
        hold, threat = self.guard.check(w.tracks, w.movers(), pose, now, holding,
                                        self._resume_velocity(pose))
        if threat is not None:
            t = threat.track
            log.info("mover at (%.1f, %.1f) moving (%.2f, %.2f) m/s comes within %.2f m in "
                     "%.1f s: stop", t.x_m, t.y_m, t.vx_mps, t.vy_mps, threat.gap_m, threat.in_s)
        if hold:
            self.hold("mover closing in")
        return hold

    def _resume_velocity(self, pose) -> tuple[float, float] | None:
        """ENU velocity (m/s) the rover would drive at from `pose` if let go now: towards the
        mission's current waypoint at the fastest ground speed seen so far (None before it
        has driven or without a mission)."""
        cur = self.telemetry.mission_current
        if self.uploaded_m is None or cur is None or self._top_speed_mps < 0.1:
            return None
        k = min(max(cur - 1, 0), len(self.uploaded_m) - 1)
        dx, dy = self.uploaded_m[k][0] - pose.x_m, self.uploaded_m[k][1] - pose.y_m
        d = math.hypot(dx, dy)
        if d < 1e-6:
            return None
        return self._top_speed_mps * dx / d, self._top_speed_mps * dy / d

    def _planning_inputs(self, without_movers: bool | None = None):
        world = self.world
        hard = world.hard_grid(without_movers)
        if self.fleet is not None:   # obstacles other rovers have seen, grown by our radius
            pose = self.telemetry.pose()
            hard = hard | self.fleet.mask(world.xs_m, world.ys_m,
                                          world.cfg.rover_radius_m + world.cfg.margin_m,
                                          near_m=(pose.x_m, pose.y_m) if pose else None)
        # sensed cells on the goal: a mover standing there, or the ghost of one that no ray has
        # cleared since (behind Fig. 14's posts, from afar). The goal stays a goal: the route
        # check stops the rover short of whatever is still there, and from nearer its sensor
        # tells which it was. Only the static layers (map, fence) make the goal unreachable.
        if world.open_sensed_around(hard, *self.goal_m):
            log.debug("goal cells blocked by sensed occupancy only: planned to all the same")
        grid = GridMap(hard, world.res, world.origin)
        goal_cell = grid.cell_of(*grid.world_to_cell(*self.goal_m))
        return grid, goal_cell

    def _plan_and_upload(self, pose, now: float) -> int | None:
        lc = self.cfg.loop
        world = self.world
        g0 = world.grid_template()
        goal_i, goal_j = g0.cell_of(*g0.world_to_cell(*self.goal_m))
        if world.static[goal_j, goal_i]:
            return self._unreachable("goal inside a known obstacle")
        # the mission in use is held to the new route's test less a quarter cell: a route that
        # passed it and came back from the autopilot rounded is not "blocked" the next cycle
        uploaded_blocked = (self.uploaded_m is not None and not world.route_is_clear(
            self._remaining_mission(pose), skip_m=world.res * 2, slack_m=world.res * 0.25))
        if uploaded_blocked:
            log.debug("mission in use blocked (%s) near %s, item %s", world.last_block_kind,
                      world.last_block_m, self.telemetry.mission_current)
        need_grid = (self.planner is None or uploaded_blocked
                     or now - self._last_grid_s >= lc.grid_update_period_s)
        try:
            if need_grid:
                grid, goal_cell = self._planning_inputs()
                if self.planner is None:
                    self.planner = make_planner(grid, goal_cell, self.cfg)
                else:
                    self.planner.set_grid(grid)
                self._last_grid_s = now
            x_c, y_c = g0.world_to_cell(pose.x_m, pose.y_m)
            movers = [(*g0.world_to_cell(t.x_m, t.y_m), t.r_m / world.res,
                       t.vx_mps / world.res, t.vy_mps / world.res) for t in world.movers()]
            route = self.planner.update(pose=(x_c, y_c, pose.yaw_rad), obstacles=movers,
                                        now_s=now)
        except (PlanningError, TypeError) as exc:
            log.info("planner: %s", exc)
            route = None
        self.route = route
        if route is None or not route.found or len(route.points) == 0:
            self.counters["no_route_cycles"] += 1
            log.info("no route: %s %s", route.reason if route else "error",
                     route.info if route else "")
            reason = route.reason if route is not None else "planning error"
            if (reason == "unreachable" and self._no_route_since is not None
                    and now - self._no_route_since >= GROW_AFTER_S and self._grow_world(pose)):
                return self._no_route(now, "grid grown")
            if reason == "unreachable" and self._movers_in_the_way(pose, now):
                reason = "movers in the way"
            if route is not None and "goal" in str(route.info.get("why", "")):
                # the goal cell is blocked: for good only when the static layers block it
                # (map, fence); a mover standing on it will leave
                if not world.static_blocked_m(*self.goal_m):
                    reason = "goal occupied for now"
            return self._no_route(now, reason)
        self.route_stamp_s = route.stamp_s
        route_m = g0.cells_to_world(route.points)
        mc = self.cfg.mission
        wps = routing.waypoints_from_route(
            route_m, (pose.x_m, pose.y_m), horizon_m=mc.horizon_m, simplify_tol_m=mc.simplify_tol_m,
            max_spacing_m=mc.max_spacing_m, first_wp_min_m=mc.first_wp_min_m,
            max_items=self._items_cap, turn_spacing_m=mc.turn_spacing_m)
        if len(wps) == 0:
            return None
        check = np.vstack([[pose.x_m, pose.y_m], wps])
        truncated = False
        if not world.route_is_clear(check, skip_m=world.res * 2):
            # never upload a route known to be blocked: keep its clear beginning when that is
            # long enough (the map ahead sharpens as the rover gets closer), else hold
            self.counters["blocked_routes"] += 1
            log.info("route blocked (%s) near %s", world.last_block_kind, world.last_block_m)
            if now - self._last_forced_replan_s >= 1.0:
                # the planner did not know: make it search again on the grid as it is now
                self._last_forced_replan_s = now
                self.planner = None
            clear_m = self._clear_prefix_m(check)
            if clear_m - mc.blocked_standoff_m < mc.min_prefix_m:
                if uploaded_blocked or self.uploaded_m is None or self.holding_reason:
                    return self._no_route(now, "route blocked")
                return None
            wps = routing.truncate(check, clear_m - mc.blocked_standoff_m)[1:]
            truncated = True
        self._no_route_since = None
        self._blocked_since = None
        to_goal = not truncated and routing.mission_reaches_goal(
            wps, route_m, self.goal_m, mc.horizon_m, world.res)
        reason = self._upload_reason(pose, wps, now, uploaded_blocked, route)
        if reason is None:
            if self.holding_reason is None:
                self._ensure_moving()
            return None
        if not self._mode_allows_commands():
            return None
        t_now = self.link.clock.now_s()
        if (t_now - route.stamp_s > lc.route_max_age_s
                or t_now - pose.stamp_s > lc.telemetry_max_age_s):
            self.counters["stale_routes"] += 1
            log.debug("route %.2f s old (pose %.2f s): not uploaded", t_now - route.stamp_s,
                      t_now - pose.stamp_s)
            return None
        self._upload(wps, reason, to_goal)
        return None

    def _movers_in_the_way(self, pose, now: float) -> bool:
        """True when the global search that just failed finds a way once the confirmed movers'
        cells are taken out of the grid: movers in a gap (Fig. 14's ring) block it for now,
        they do not make the goal unreachable. Searched at most once a second (the answer is
        kept meanwhile); the rover holds while it is True, on the `blocked_give_up_s` clock."""
        if now - self._movers_checked_s < 1.0:
            return self._movers_block
        self._movers_checked_s = now
        self._movers_block = False
        if not self.world.movers():
            return False
        grid, goal_cell = self._planning_inputs(without_movers=True)
        g0 = self.world.grid_template()
        x_c, y_c = g0.world_to_cell(pose.x_m, pose.y_m)
        try:
            route = make_planner(grid, goal_cell, self.cfg).update(
                pose=(x_c, y_c, pose.yaw_rad), obstacles=[], now_s=now)
        except (PlanningError, TypeError):
            return False
        self._movers_block = bool(route.found)
        if self._movers_block:
            log.info("no way past the movers for now (there is one without them)")
        return self._movers_block

    def _grow_world(self, pose) -> bool:
        """Grow the grid by `world.pad_m` a side (up to `world.max_cells`) when the global
        search has failed for `GROW_AFTER_S` (a wall misjudged for a moment is no reason) but
        the free space around both the rover and the goal reaches the grid's
        edge, in different regions: without a map the way round may lie beyond the grid first
        drawn around them. A goal (or rover) walled in by what is known stays unreachable, and
        one in the rover's own region was missed for another reason: no growth helps them
        (each step costs every later cycle time, so it is not spent on hope)."""
        w = self.world
        pad_m = max(self.cfg.world.pad_m, 10 * w.res)
        pad = int(math.ceil(pad_m / w.res))
        if (w.shape[0] + 2 * pad) * (w.shape[1] + 2 * pad) > self.cfg.world.max_cells:
            return False
        if self.planner is None:
            return False
        occ = self.planner.search_occupancy()   # what the failed search saw
        band = int(math.ceil((w.cfg.rover_radius_m + w.cfg.margin_m) / w.res)) + 2
        why = w.growth_may_help(occ, ("rover", (pose.x_m, pose.y_m)), ("goal", self.goal_m),
                                band)
        if why is not None:
            if why != self._no_growth_why:
                log.info("no growth of the grid for the goal at (%.2f, %.2f): %s",
                         *self.goal_m, why)
            self._no_growth_why = why
            return False
        lo, hi = w.extent_m()
        self.world = w.expanded(lo - pad_m, hi + pad_m)
        self.planner = None
        log.info("no way to the goal on the %dx%d grid, but free space reaches its edge: "
                 "grown to %dx%d", w.shape[1], w.shape[0], self.world.shape[1],
                 self.world.shape[0])
        self._event("grid_grown", cols=self.world.shape[1], rows=self.world.shape[0])
        return True

    def _clear_prefix_m(self, check) -> float:
        """Metres of the polyline `check` (rover first) that pass the route check (bisection)."""
        lo, hi = 0.0, routing.polyline_length(check)
        for _ in range(8):
            mid = 0.5 * (lo + hi)
            if self.world.route_is_clear(routing.truncate(check, mid), skip_m=self.world.res * 2):
                lo = mid
            else:
                hi = mid
        return lo

    def _remaining_mission(self, pose) -> np.ndarray:
        wps = self.uploaded_m
        cur = self.telemetry.mission_current
        k = 0 if cur is None else max(min(cur - 1, len(wps) - 1), 0)
        return np.vstack([[pose.x_m, pose.y_m], wps[k:]])

    def _upload_reason(self, pose, wps, now, uploaded_blocked, route) -> str | None:
        lc = self.cfg.loop
        if self._need_upload:
            return self._need_upload
        if self.uploaded_m is None:
            return "first mission"
        if uploaded_blocked:
            if self._is_mission_in_use(wps):
                return None   # the new route is the mission in use, and it passed the full test
            return "mission in use blocked"
        remaining = self._remaining_mission(pose)
        if now - self._last_upload_s < lc.min_upload_interval_s:
            return None
        if not self.uploaded_to_goal and routing.polyline_length(remaining) < lc.end_margin_m:
            return "extend horizon"
        new = np.vstack([[pose.x_m, pose.y_m], wps])
        horizon = lc.deviation_horizon_m
        if getattr(route, "replanned_global", False):
            horizon = max(horizon, self.cfg.mission.horizon_m)
        dev = routing.deviation_m(new, remaining, horizon)
        if dev > lc.deviation_m:
            return f"route moved {dev:.2f} m"
        return None

    def _is_mission_in_use(self, wps, tol_m: float = 0.02) -> bool:
        """True when the waypoints `wps` (ENU) are those of the mission in use from its current
        item on, each within `tol_m` (the autopilot's 1e-7 degree rounding)."""
        cur = self.telemetry.mission_current
        k = 0 if cur is None else max(cur - 1, 0)
        rest = self.uploaded_m[k:]
        wps = np.asarray(wps, dtype=float).reshape(-1, 2)
        return (len(rest) == len(wps) and len(wps) > 0
                and bool(np.all(np.hypot(*(rest - wps).T) <= tol_m)))

    def _upload(self, wps, reason: str, to_goal: bool) -> None:
        if reason == "mission in use blocked" and self.telemetry.mode == "AUTO":
            # safety first: on a lossy link an upload can take seconds; do not drive the old,
            # blocked mission meanwhile (AUTO is set again once the new one is in)
            self.control.try_set_mode(HOLD)
        items = waypoint_items(wps, self.home)
        t0 = time.perf_counter()
        try:
            self.mission.upload(items)
            if self.cfg.mission.verify:
                self.mission.verify(items)
        except MissionError as exc:
            self.counters["upload_failures"] += 1
            log.warning("mission upload failed: %s", exc)
            return
        took_ap_s = (time.perf_counter() - t0) * self.link.clock.rate
        log.info("uploaded %d waypoints (%s) in %.0f ms", len(wps), reason,
                 1000 * (time.perf_counter() - t0))
        # a slow link (loss, latency) gets shorter missions, a fast one the configured length
        if took_ap_s > 1.0:
            self._items_cap = max(8, self._items_cap // 2)
        elif took_ap_s < 0.3:
            self._items_cap = min(self.cfg.mission.max_items, self._items_cap + 4)
        log.debug("waypoints %s", np.round(wps, 2).tolist())
        self.counters["uploads"] += 1
        self.last_items = items
        self.uploaded_m = np.asarray(items_to_enu(items, self.home))
        self.telemetry.last_reached = None      # of the mission before
        self.telemetry.mission_state = None
        self.uploaded_to_goal = to_goal
        self._last_upload_s = self.link.clock.now_s()
        self._need_upload = None
        self._publish_path(wps)
        self._event("mission_uploaded", items=len(items), reason=reason,
                    crc32=f"{mission_crc32(items):08x}")
        # the rover drove on during the upload (seconds on a lossy link): go on from the next
        # waypoint ahead of where it is now, and only if the way there is clear
        pose = self.telemetry.pose()
        k = 0
        if pose is not None:
            k = self._waypoint_ahead_if_clear(pose)
            if k is None:
                log.info("the way from the rover to the waypoint ahead is blocked now (the "
                         "upload took %.0f ms): HOLD, plan again",
                         1000 * (time.perf_counter() - t0))
                self.hold("mission overtaken")
                self._need_upload = "mission overtaken"
                self.planner = None
                return
        try:
            self.mission.set_current(k + 1)
        except (MissionError, CommandFailed) as exc:
            log.warning("set current item: %s", exc)
        self.telemetry.mission_current = k + 1
        self._resume()
        self._ensure_moving(current_checked=True)

    def _waypoint_ahead_if_clear(self, pose) -> int | None:
        """Index into `uploaded_m` of the next waypoint ahead of `pose`, or None when the way
        from the rover through it and on along the mission fails the route check."""
        k = routing.next_waypoint_ahead((pose.x_m, pose.y_m), self.uploaded_m,
                                        self.cfg.mission.first_wp_min_m)
        ahead = np.vstack([[pose.x_m, pose.y_m], self.uploaded_m[k:]])
        return k if self.world.route_is_clear(ahead, skip_m=self.world.res * 2) else None

    def _mission_done(self) -> bool:
        """True when the autopilot has finished the mission in use: MISSION_CURRENT says so
        (mission_state COMPLETE), or it reported its last item reached, or its current item
        is the last and the rover is at it (both messages lost)."""
        if self.uploaded_m is None or len(self.uploaded_m) == 0:
            return False
        if self.telemetry.mission_state == mavlink.MISSION_STATE_COMPLETE:
            return True
        last = len(self.uploaded_m)            # item 0 is home
        if self.telemetry.last_reached is not None and self.telemetry.last_reached >= last:
            return True
        pose = self.telemetry.pose()
        return (self.telemetry.mission_current == last and pose is not None
                and math.hypot(pose.x_m - self.uploaded_m[-1][0],
                               pose.y_m - self.uploaded_m[-1][1]) < 1.0)

    def _ensure_moving(self, current_checked: bool = False) -> None:
        """AUTO (and arming with `--auto-arm`) when the rover is not moving on the mission.
        Unless the current item was just set from the rover's pose and checked
        (`current_checked`, after an upload), the mission goes on from the waypoint ahead of
        the rover, set before AUTO and only if the way there is clear: AUTO alone resumes
        wherever the autopilot's current item is, and on a finished mission starts again
        from item 1, back along waypoints the rover has left behind."""
        if not self._mode_allows_commands():
            return
        if self.telemetry.mode != "AUTO" and self.uploaded_m is not None and not current_checked:
            if self._mission_done():
                self._need_upload = self._need_upload or "mission done"
                return
            pose = self.telemetry.pose()
            if pose is None:
                return
            k = self._waypoint_ahead_if_clear(pose)
            if k is None:
                self._need_upload = self._need_upload or "mission in use blocked"
                return
            if self.telemetry.mission_current != k + 1:
                try:
                    self.mission.set_current(k + 1)
                except (MissionError, CommandFailed) as exc:
                    log.warning("set current item before AUTO: %s", exc)
                    return
                self.telemetry.mission_current = k + 1
        if self.telemetry.mode != "AUTO":
            if self.control.try_set_mode(AUTO):
                self._engaged = True
        else:
            self._engaged = True
        if not self.telemetry.armed:
            if self.cfg.loop.auto_arm:
                try:
                    self.control.arm(True)
                except CommandFailed as exc:
                    log.warning("arming: %s", exc)
            elif not self._armed_warned:
                self._armed_warned = True
                self.control.say("rover-planner: waiting for arming", mavlink.MAV_SEVERITY_INFO)

    def _no_route(self, now: float, reason: str) -> int | None:
        """HOLD while there is no route. The goal is given up as unreachable after
        `unreachable_after_s` of the global search failing on the known map (static), or after
        `blocked_give_up_s` of local blockage (movers in the way, route checks failing)."""
        # "start-blocked" is not among them: a rover touching something may still back out
        static = reason in ("unreachable", "goal-blocked", "goal inside")
        if static:
            if self._no_route_since is None:
                self._no_route_since = now
        else:
            self._no_route_since = None
        if self._blocked_since is None:
            self._blocked_since = now
        log.debug("no route: %s", reason)
        self.hold("no route")
        if static and now - self._no_route_since >= self.cfg.loop.unreachable_after_s:
            if not self._map_cleared_for_goal:
                return self._clear_map_once(now)
            return self._unreachable(reason)
        if now - self._blocked_since >= self.cfg.loop.blocked_give_up_s:
            return self._unreachable(f"blocked for {self.cfg.loop.blocked_give_up_s:.0f} s")
        return None

    def _clear_map_once(self, now: float) -> None:
        """Once per goal, before "unreachable": forget what was sensed beyond
        `CLEAR_KEEP_M` of the rover (what it sees now comes back with the next scan), and
        search again. A way closed only by ghosts of movers seen from afar opens; walls that
        really close it are met again, and the goal is then given up."""
        self._map_cleared_for_goal = True
        pose = self.telemetry.pose()
        if pose is None:
            return None
        n = self.world.forget_sensed(pose.x_m, pose.y_m, CLEAR_KEEP_M)
        log.info("no way to the goal for %.0f s: forgot %d sensed cells beyond %.0f m of the "
                 "rover, searching again", self.cfg.loop.unreachable_after_s, n, CLEAR_KEEP_M)
        self._event("map_cleared", cells=n)
        self._no_route_since = now
        self.planner = None
        return None

    def _unreachable(self, reason: str) -> int:
        self.control.try_set_mode(HOLD)
        self.control.say(f"rover-planner: goal unreachable: {reason}", mavlink.MAV_SEVERITY_ERROR)
        self._event("unreachable", reason=reason)
        return EXIT_UNREACHABLE

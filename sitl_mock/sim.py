"""The mock autopilot process: world + autopilot + wire, stepped on the sim clock.

One `Simulation` is one rover. Each physics step (50 Hz sim) runs the autopilot's command
through the rover model, moves the movers, updates the results' figures, scans the lidar at
10 Hz, and sends whatever telemetry is due on each link. Between steps it waits on the sockets.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Callable

import numpy as np

from sitl_mock.autopilot import Autopilot
from sitl_mock.clock import SimClock
from sitl_mock.endpoint import Link, TcpServerLink, UdpLink, Wire
from sitl_mock.faults import Faults
from sitl_mock.gcs import DEFAULT_INTERVALS, Gcs
from sitl_mock.geodesy import enu_to_int
from sitl_mock.lidar import NO_DATA, SECTORS, Lidar
from sitl_mock.mission import FENCE, MISSION, MissionItem, MissionServer, MissionStore, home_item
from sitl_mock.physics import RoverState
from sitl_mock.results import make_results
from sitl_mock.scene import Scene
from sitl_mock.world import StaticWorld, WorldSpec, place_random_movers

log = logging.getLogger(__name__)
PHYSICS_DT_S = 0.02
LIDAR_PERIOD_S = 0.1
MAX_STEPS_PER_POLL = 25
FENCE_VERTEX_INCLUSION = 5001


class Simulation:
    """One mock rover: its world, autopilot, links and clock."""

    def __init__(self, spec: WorldSpec, links: list[Link], *, sysid: int = 1, speedup: float = 1.0,
                 seed: int | None = None, faults: Faults = Faults(),
                 duration_s: float | None = None, stop_when_reached: bool = False,
                 obstacle_distance: bool = True, mission: list[MissionItem] | None = None,
                 wall: Callable[[], float] = time.monotonic):
        self.spec = spec
        self.sysid = sysid
        self.home = spec.home
        self.faults = faults
        self.duration_s = duration_s
        self.stop_when_reached = stop_when_reached
        self.obstacle_distance = obstacle_distance
        self.rng = np.random.default_rng(seed if seed is not None else 0)
        self.static = StaticWorld(spec)
        movers = list(spec.movers)
        if spec.random_movers is not None:
            avoid = [(spec.rover.x_m, spec.rover.y_m)]
            if spec.goal is not None:
                avoid.append((spec.goal.x_m, spec.goal.y_m))
            movers += place_random_movers(self.static, spec.random_movers, avoid, movers, seed)
        rover = RoverState(spec.rover.x_m, spec.rover.y_m, math.radians(spec.rover.yaw_deg))
        goal = (spec.goal.x_m, spec.goal.y_m) if spec.goal else None
        self.scene = Scene(self.static, rover, spec.rover.radius_m, movers, goal,
                           spec.goal.tolerance_m if spec.goal else 0.75)
        hlat, hlon = enu_to_int(0.0, 0.0, self.home)
        self.store = MissionStore(home_item(hlat, hlon, self.home.alt_m))
        if spec.fence_m:
            fence = []
            for k, (x, y) in enumerate(spec.fence_m):
                lat, lon = enu_to_int(x, y, self.home)
                fence.append(MissionItem(k, 5, FENCE_VERTEX_INCLUSION, param1=len(spec.fence_m),
                                         x=lat, y=lon, mission_type=FENCE))
            self.store.replace(FENCE, fence)
        if mission:
            self.store.replace(MISSION, mission)
        self.autopilot = Autopilot(self.store, self.home, spec.rover.max_speed_mps, sysid,
                                   fence_enabled=bool(spec.fence_m))
        self.clock = SimClock(speedup, wall=wall)
        self.wire = Wire(links, faults.loss, faults.latency_ms / 1000.0, self.rng)
        self.mission_server = MissionServer(self.store, self._send_from_server,
                                            self._mission_accepted, wall_clock=wall)
        self.gcs = Gcs(self)
        self.lidar = Lidar(self.static.raster, self.static.resolution_m, self.static.size_m)
        self.scan_cm = np.full(SECTORS, NO_DATA, dtype=np.uint16)
        self.scan_time_s = 0.0
        self._next_scan_s = 0.0
        self.boot_s = 0.0
        self.unix0_s = time.time()
        self.down_until_s: float | None = None
        self._reboot_done = faults.reboot_at_s is None
        self._reboot_now = False
        self._generations: dict[int, int] = {}
        self.reboots = 0
        for link in links:
            link.reset_streams(DEFAULT_INTERVALS)

    # ------------------------------------------------------------------------ helpers
    def time_boot_ms(self) -> int:
        """Milliseconds of sim time since the autopilot (last) booted."""
        return max(0, int((self.clock.now_s - self.boot_s) * 1000))

    def set_interval(self, link: Link, name: str, interval_s: float | None) -> None:
        """Stream `name` on `link` every interval_s sim seconds (None: stop)."""
        link.intervals[name] = interval_s
        link.next_due[name] = self.clock.now_s

    def _send_from_server(self, link, msg) -> None:
        self.wire.send(link, msg, self.clock.now_s)

    def _mission_accepted(self, mission_type: int) -> None:
        if mission_type == MISSION:
            self.autopilot.mission_replaced(self.scene.rover)
            self.flush_events()

    @property
    def missions_received(self) -> int:
        """Complete waypoint-mission uploads accepted so far."""
        return self.mission_server.uploads_completed

    def flush_events(self) -> None:
        """Turn the autopilot's events into MISSION_ITEM_REACHED / MISSION_CURRENT / STATUSTEXT."""
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        now = self.clock.now_s
        for ev in self.autopilot.events:
            if ev.kind == "reached":
                self.wire.broadcast(mavlink.MAVLink_mission_item_reached_message(ev.seq), now)
            elif ev.kind == "current":
                self.wire.broadcast(self.gcs.mission_current(), now)
            elif ev.kind == "text":
                self.wire.broadcast(mavlink.MAVLink_statustext_message(
                    ev.severity, ev.text.encode()[:50], 0, 0), now)
        self.autopilot.events.clear()

    def request_reboot(self) -> None:
        """Reboot at the next step (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)."""
        self._reboot_now = True

    def _reboot(self) -> None:
        log.info("reboot at sim %.2f s", self.clock.now_s)
        self.reboots += 1
        self.autopilot.reboot()
        self.autopilot.events.clear()
        self.mission_server.cancel()
        for link in self.wire.links:
            link.drop()
            if isinstance(link, TcpServerLink):
                link.accepting = False
            if isinstance(link, UdpLink):
                link.paused = True
        self.down_until_s = self.clock.now_s + self.faults.reboot_downtime_s
        self.boot_s = self.clock.now_s

    def _boot_done(self) -> None:
        self.down_until_s = None
        self.boot_s = self.clock.now_s
        for link in self.wire.links:
            if isinstance(link, TcpServerLink):
                link.accepting = True
            if isinstance(link, UdpLink):
                link.paused = False
            link.reset_streams(DEFAULT_INTERVALS)
        self.autopilot._text("ArduRover V4.5.7 (sitl_mock) rebooted")

    # ---------------------------------------------------------------------- stepping
    def tick(self) -> None:
        """One physics step: faults, rover, movers, lidar, then the telemetry that is due."""
        self.clock.advance(PHYSICS_DT_S)
        now = self.clock.now_s
        if self._reboot_now or (not self._reboot_done and now >= self.faults.reboot_at_s):
            self._reboot_now = False
            self._reboot_done = True
            self._reboot()
        if self.down_until_s is not None and now >= self.down_until_s:
            self._boot_done()
        ap_ = self.autopilot
        limits = ap_.limits()
        self.scene.step(ap_.command(self.scene.rover), PHYSICS_DT_S, limits)
        ap_.after_step(self.scene.rover, now)
        if self.obstacle_distance and now >= self._next_scan_s:
            r = self.scene.rover
            self.scan_cm = self.lidar.sectors_cm(r.x_m, r.y_m, r.yaw_rad, self.scene.movers,
                                                 self.faults.lidar_dropout, self.rng)
            self.scan_time_s = now
            self._next_scan_s = now + LIDAR_PERIOD_S
        if self.down_until_s is not None:
            ap_.events.clear()
            return
        self.flush_events()
        self._send_streams(now)

    def _send_streams(self, now: float) -> None:
        for link in self.wire.links:
            if not link.connected():
                continue
            if self._generations.get(id(link)) != link.generation:
                self._generations[id(link)] = link.generation
                link.reset_streams(DEFAULT_INTERVALS)
            for name, interval in link.intervals.items():
                if interval is None:
                    continue
                due = link.next_due.get(name, now)
                if due > now + 1e-9:
                    continue
                msg = self.gcs.build(name)
                if msg is not None:
                    self.wire.send(link, msg, now)
                nxt = due + interval
                link.next_due[name] = nxt if nxt > now else now + interval

    def finished(self) -> bool:
        """True when --duration-s has elapsed or the goal was reached with --stop-when-reached."""
        if self.duration_s is not None and self.clock.now_s >= self.duration_s:
            return True
        return self.stop_when_reached and self.scene.reached_goal

    def run(self, should_stop: Callable[[], bool], on_ready: Callable[[], None] | None = None
            ) -> None:
        """Run until `should_stop()` or `finished()`; `on_ready` is called once links are up."""
        if on_ready:
            on_ready()
        clock = self.clock
        clock._wall0 = clock.wall()
        while not should_stop() and not self.finished():
            target = clock.target_s()
            steps = 0
            while clock.now_s + PHYSICS_DT_S <= target + 1e-12 and steps < MAX_STEPS_PER_POLL:
                self.tick()
                steps += 1
                if self.finished():
                    break
            wait = clock.wall_until(clock.now_s + PHYSICS_DT_S)
            for link, msg in self.wire.poll(min(max(wait, 0.0), 0.01), clock.now_s):
                if self.down_until_s is None:
                    try:
                        self.gcs.handle(link, msg)
                    except Exception:  # noqa: BLE001 - one odd message must not stop the rover
                        log.exception("error handling %s", msg.get_type())
            self.mission_server.poll()

    def results(self) -> dict:
        """The results object (DESIGN: `--results FILE`)."""
        sc = self.scene
        clearance = sc.min_clearance_m if sc.min_clearance_m is not None else sc.clearance_m()
        if not math.isfinite(clearance):
            clearance = 1e6
        return make_results(world=self.spec.name, reached_goal=sc.reached_goal,
                            collisions=sc.collisions, min_clearance_m=clearance,
                            sim_time_s=self.clock.now_s, path_length_m=sc.path_length_m,
                            missions_received=self.missions_received, final_x_m=sc.rover.x_m,
                            final_y_m=sc.rover.y_m, mode=self.autopilot.mode_name,
                            armed=self.autopilot.armed, mover_contacts=sc.mover_contacts)


def read_wpl(path: Path) -> list[MissionItem]:
    """Read a QGC WPL 110 mission file into mission items (item 0 = home, as written)."""
    lines = [ln.strip() for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
    if not lines or not lines[0].startswith("QGC WPL 110"):
        raise ValueError(f"{path}: not a QGC WPL 110 file (first line must be 'QGC WPL 110')")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        f = line.split()
        if len(f) != 12:
            raise ValueError(f"{path}:{n}: expected 12 tab-separated fields, got {len(f)}")
        try:
            seq, cur, frame, cmd = int(f[0]), int(f[1]), int(f[2]), int(f[3])
            p1, p2, p3, p4, lat, lon, alt = (float(v) for v in f[4:11])
            auto = int(float(f[11]))
        except ValueError:
            raise ValueError(f"{path}:{n}: bad number") from None
        frame_int = {0: 5, 3: 6, 10: 11}.get(frame, frame)
        items.append(MissionItem(seq, frame_int, cmd, cur, auto, p1, p2, p3, p4,
                                 int(round(lat * 1e7)), int(round(lon * 1e7)), alt))
    return items

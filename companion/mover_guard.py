"""The last line against movers: stop while a tracked one is about to reach the rover.

The planner already steers round movers; the guard is for one that cuts in faster than a
route can be changed and uploaded. A stopped rover is the safe state, so it errs on stopping,
with one way out: a "mover" that holds the rover for `MAX_HOLD_S` and has moved less than
`HOLD_MOVED_M` meanwhile is no mover (a post whose hits jitter: the rover stands still, so
its view of a fixed thing does not move), and is ignored while it stays within `STAY_M` of
where it was; once it has moved that far it is guarded again. One that has moved during the
hold is a mover (a slow one, or one waiting beside the rover) and keeps holding it.
Times are autopilot seconds, positions ENU metres, velocities m/s.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

log = logging.getLogger(__name__)

RANGE_M = 6.0     # movers farther than this are left to the planner
NEAR_M = 2.0      # moving tracks this near count before they are confirmed movers
MAX_HOLD_S = 5.0  # one track holds the rover at most this long without going anywhere
HOLD_MOVED_M = 0.3  # ... "anywhere": this far from where it was when the hold began
STAY_M = 0.6      # ... and is ignored from then on only while it stays this near


@dataclass(frozen=True)
class Threat:
    """A track about to come within the stop distance: `gap_m` to the rover's edge (< 0 is
    contact) at the closest approach, `in_s` seconds from now."""

    track: object
    gap_m: float
    in_s: float


class MoverGuard:
    """Decides each cycle whether to hold for a mover (`check`).

    `horizon_s`: how far ahead constant-velocity closest approaches are looked for (0 turns the
    guard off); `stop_m`: the gap to the rover's edge that stops it; `clear_s`: how long no
    threat must be seen before a guard hold ends; `rover_radius_m`; `min_hits` and
    `min_speed_mps`: what makes an unconfirmed track near the rover count as moving.
    """

    def __init__(self, horizon_s: float, stop_m: float, clear_s: float, rover_radius_m: float,
                 min_hits: int, min_speed_mps: float):
        self.horizon_s = float(horizon_s)
        self.stop_m = float(stop_m)
        self.clear_s = float(clear_s)
        self.rover_radius_m = float(rover_radius_m)
        self.min_hits = int(min_hits)
        self.min_speed_mps = float(min_speed_mps)
        self.track = None               # the track holding the rover now
        self.since_s = 0.0              # ... since then
        self.since_xy = (0.0, 0.0)      # ... where it was then (ENU m)
        self.clear_since_s: float | None = None
        self.ignored: dict[int, tuple[float, float]] = {}   # id(track) -> where it was ignored

    def check(self, tracks, movers, pose, now_s: float, holding: bool,
              resume_v: tuple[float, float] | None = None) -> tuple[bool, Threat | None]:
        """(hold, threat) for this cycle. `tracks`: every track of the world model, `movers`:
        the confirmed ones, `pose`: the rover's (x_m, y_m, vx_mps, vy_mps attributes),
        `holding`: whether the rover is in a guard hold now, `resume_v`: the ENU velocity
        (m/s) it would drive at were it let go (a held rover stands still, so a mover it would
        close on at once looks harmless; with `resume_v` that mover keeps it held instead of
        letting it start and stop again). A threat is returned only when it starts a stop
        (for the log); hold stays True for `clear_s` after the last one."""
        if self.horizon_s <= 0:
            return False, None
        # confirmed movers, the track that stopped us (until it has passed, even if it lost
        # its confirmation), and any moving track already close: a late confirmation costs
        # metres
        near = [t for t in tracks if t.hits >= self.min_hits and t.moved_in >= 1
                and t.speed_mps >= self.min_speed_mps
                and math.hypot(t.x_m - pose.x_m, t.y_m - pose.y_m) < NEAR_M]
        candidates = list(movers) + [t for t in tracks if t is self.track] + near
        alive = {id(t) for t in tracks}
        self.ignored = {k: v for k, v in self.ignored.items() if k in alive}
        threat = None
        for t in candidates:
            if self._still_ignored(t):
                continue
            threat = self._threat(t, pose, (pose.vx_mps, pose.vy_mps))
            if threat is None and holding and resume_v is not None:
                threat = self._threat(t, pose, resume_v)
            if threat is not None:
                break
        if threat is not None:
            self.clear_since_s = None
            t = threat.track
            if t is not self.track:
                self.track, self.since_s, self.since_xy = t, now_s, (t.x_m, t.y_m)
            elif now_s - self.since_s > MAX_HOLD_S:
                moved = math.hypot(t.x_m - self.since_xy[0], t.y_m - self.since_xy[1])
                if moved >= HOLD_MOVED_M:   # a mover: hold on, and judge it again later
                    self.since_s, self.since_xy = now_s, (t.x_m, t.y_m)
                else:
                    log.info("track at (%.1f, %.1f) has held the rover %.0f s without moving "
                             "(%.2f m): no longer guarded", t.x_m, t.y_m, now_s - self.since_s,
                             moved)
                    self.ignored[id(t)] = (t.x_m, t.y_m)
                    self.track = None
                    return False, None
            return True, (None if holding else threat)
        if holding:
            if self.clear_since_s is None:
                self.clear_since_s = now_s
            if now_s - self.clear_since_s < self.clear_s:
                return True, None
        self.track = None
        return False, None

    def _still_ignored(self, t) -> bool:
        spot = self.ignored.get(id(t))
        if spot is None:
            return False
        if math.hypot(t.x_m - spot[0], t.y_m - spot[1]) < STAY_M:
            return True
        del self.ignored[id(t)]
        log.info("track ignored at (%.1f, %.1f) has moved to (%.1f, %.1f): guarded again",
                 *spot, t.x_m, t.y_m)
        return False

    def _threat(self, t, pose, rover_v: tuple[float, float]) -> Threat | None:
        """The constant-velocity closest approach of track `t` within the horizon, the rover
        at `pose` moving at `rover_v` (ENU m/s), when it comes within `stop_m` of the rover's
        edge while closing (or overlaps already)."""
        px, py = t.x_m - pose.x_m, t.y_m - pose.y_m
        if math.hypot(px, py) > RANGE_M:
            return None
        vx, vy = t.vx_mps - rover_v[0], t.vy_mps - rover_v[1]
        vv = vx * vx + vy * vy
        tc = 0.0 if vv < 1e-9 else min(max(-(px * vx + py * vy) / vv, 0.0), self.horizon_s)
        gap = math.hypot(px + vx * tc, py + vy * tc) - t.r_m - self.rover_radius_m
        closing = px * vx + py * vy < 0.0
        if gap < self.stop_m and (closing or gap < 0.0):
            return Threat(t, gap, tc)
        return None

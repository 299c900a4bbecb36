"""The moving world: the rover's body, the movers that bounce, and the figures the results report.

Per DESIGN ("What the mock's figures and faults mean"): a collision is the rover's disc
overlapping a static obstacle, the border or a mover while the rover moves (speed > 0.05 m/s),
counted once per contact; movers bounce off the border, the static obstacles, each other and
the rover (a parked rover is never hit); `mover_contacts` counts every rover-mover overlap;
`min_clearance_m` is the smallest rover-edge to obstacle-edge distance while moving.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from sitl_mock.physics import Command, RoverLimits, RoverState, step
from sitl_mock.world import MoverSpec, StaticWorld

log = logging.getLogger(__name__)
MOVING_MPS = 0.05
MAX_PENETRATION_M = 0.1   # a rover driving into a wall stops this deep in it
NEAR_M = 0.5              # below this clearance the exact distance replaces the sampled field


class Scene:
    """Rover + movers + static world, stepped together; keeps the results' running figures."""

    def __init__(self, static: StaticWorld, rover: RoverState, rover_radius_m: float,
                 movers: list[MoverSpec], goal_xy: tuple[float, float] | None = None,
                 goal_tolerance_m: float = 0.75):
        self.static = static
        self.rover = rover
        self.rover_radius_m = float(rover_radius_m)
        self.mover_pos = np.array([[m.x_m, m.y_m] for m in movers], float).reshape(-1, 2)
        self.mover_vel = np.array([[m.vx_mps, m.vy_mps] for m in movers], float).reshape(-1, 2)
        self.mover_r = np.array([m.radius_m for m in movers], float)
        self.goal_xy = goal_xy
        self.goal_tolerance_m = goal_tolerance_m
        self.collisions = 0
        self.mover_contacts = 0
        self.min_clearance_m: float | None = None
        self.path_length_m = 0.0
        self.reached_goal = False
        self._static_contact = False
        self._static_counted = False
        self._mover_contact = np.zeros(len(self.mover_r), bool)
        self._mover_counted = np.zeros(len(self.mover_r), bool)
        self._static_clear_now = self._static_clearance()
        self._pairs: tuple[np.ndarray, np.ndarray] | None = None
        self._mover_phase = 0
        self._update_figures(moving=False)

    @property
    def movers(self) -> np.ndarray:
        """(N, 3) array of mover discs (x_m, y_m, radius_m)."""
        return np.column_stack([self.mover_pos, self.mover_r]) if len(self.mover_r) else \
            np.zeros((0, 3))

    def clearance_m(self) -> float:
        """The rover edge's distance to the nearest obstacle edge (static, border or mover) now."""
        return min(self._static_clear_now, self._mover_clearances().min(initial=math.inf))

    def _static_clearance(self, x_m: float | None = None, y_m: float | None = None) -> float:
        x = self.rover.x_m if x_m is None else x_m
        y = self.rover.y_m if y_m is None else y_m
        d, _ = self.static.field_distance(np.array([[x, y]]))
        if d[0] - self.rover_radius_m < NEAR_M:       # close: the exact geometry decides
            return self.static.distance_at(x, y) - self.rover_radius_m
        return float(d[0]) - self.rover_radius_m

    def _mover_clearances(self) -> np.ndarray:
        if not len(self.mover_r):
            return np.zeros(0)
        d = self.mover_pos - (self.rover.x_m, self.rover.y_m)
        return np.hypot(d[:, 0], d[:, 1]) - self.mover_r - self.rover_radius_m

    def step(self, command: Command, dt_s: float, limits: RoverLimits) -> None:
        """Advance rover and movers by dt_s seconds and update collisions and clearance."""
        old = self.rover
        new = step(old, command, dt_s, limits)
        if new.x_m != old.x_m or new.y_m != old.y_m:
            new_clear = self._static_clearance(new.x_m, new.y_m)
            if new_clear < -MAX_PENETRATION_M and new_clear < self._static_clear_now:
                new = RoverState(old.x_m, old.y_m, new.yaw_rad, 0.0, new.yaw_rate_rps)  # blocked
            else:
                self._static_clear_now = new_clear
        self.path_length_m += math.hypot(new.x_m - old.x_m, new.y_m - old.y_m)
        self.rover = new
        self._mover_phase ^= 1
        if self._mover_phase:      # movers step at half the physics rate (they are slow)
            self._step_movers(2 * dt_s)
        self._update_figures(moving=abs(new.speed_mps) > MOVING_MPS)

    def _step_movers(self, dt_s: float) -> None:
        n = len(self.mover_r)
        if n == 0:
            return
        p, v, r = self.mover_pos, self.mover_vel, self.mover_r
        rp = np.array([self.rover.x_m, self.rover.y_m])
        cand = p + v * dt_s
        # static obstacles and border: reflect when the next position would touch
        sd, normal = self.static.field_distance(cand)
        vn = np.einsum("ij,ij->i", v, normal)
        hit = (sd < r) & (vn < 0)
        if hit.any():
            v[hit] -= 2 * vn[hit, None] * normal[hit]
        # the rover: a mover heading at it bounces off (as off a wall), so a parked rover is never
        # hit; a moving rover is not a bat, though: driving into a mover is a collision
        rel = cand - rp
        dist = np.hypot(rel[:, 0], rel[:, 1])
        nr = rel / np.maximum(dist, 1e-9)[:, None]
        vrel = np.einsum("ij,ij->i", v, nr)
        bump = (dist < r + self.rover_radius_m + 0.02) & (vrel < 0)
        if bump.any():
            v[bump] -= 2 * vrel[bump, None] * nr[bump]
        # each other: equal masses, swap the normal components when approaching
        if n > 1:
            if self._pairs is None:
                self._pairs = np.triu_indices(n, 1)
            a, b = self._pairs
            d = cand[a] - cand[b]
            dd = np.hypot(d[:, 0], d[:, 1])
            for k in np.nonzero(dd < r[a] + r[b])[0]:
                i, j = a[k], b[k]
                nij = d[k] / max(dd[k], 1e-9)
                approach = float(np.dot(v[i] - v[j], nij))
                if approach < 0:
                    v[i] -= approach * nij
                    v[j] += approach * nij
        new = p + v * dt_s
        rel = new - rp
        dist_new = np.hypot(rel[:, 0], rel[:, 1])
        old = p - rp
        blocked = (dist_new < r + self.rover_radius_m) & (dist_new < np.hypot(old[:, 0], old[:, 1]))
        new[blocked] = p[blocked]
        self.mover_pos = new

    def _update_figures(self, moving: bool) -> None:
        static_clear = self._static_clear_now
        mover_clear = self._mover_clearances()
        static_hit = static_clear < 0
        mover_hit = mover_clear < 0
        # mover_contacts: every new rover-mover overlap
        self.mover_contacts += int(np.count_nonzero(mover_hit & ~self._mover_contact))
        self._mover_contact = mover_hit
        # collisions: an overlap while moving, once per contact
        if static_hit and moving and not self._static_counted:
            self.collisions += 1
            self._static_counted = True
            log.warning("collision %d: static obstacle or border at (%.2f, %.2f), clearance %.2f m",
                        self.collisions, self.rover.x_m, self.rover.y_m, static_clear)
        if not static_hit:
            self._static_counted = False
        if len(mover_hit):
            new = mover_hit & ~self._mover_counted & moving
            for k in np.nonzero(new)[0]:
                self.collisions += 1
                log.warning("collision %d: mover %d at (%.2f, %.2f), rover at (%.2f, %.2f) "
                            "moving %.2f m/s", self.collisions, k, self.mover_pos[k, 0],
                            self.mover_pos[k, 1], self.rover.x_m, self.rover.y_m,
                            self.rover.speed_mps)
            self._mover_counted = (self._mover_counted | new) & mover_hit
        if moving:
            clear = min(static_clear, mover_clear.min(initial=math.inf))
            self.min_clearance_m = clear if self.min_clearance_m is None else \
                min(self.min_clearance_m, clear)
        if self.goal_xy is not None and not self.reached_goal:
            gx, gy = self.goal_xy
            if math.hypot(self.rover.x_m - gx, self.rover.y_m - gy) <= self.goal_tolerance_m:
                self.reached_goal = True

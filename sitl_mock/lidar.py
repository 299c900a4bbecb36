"""The simulated 2-D lidar: a vectorised ray-cast into the world, binned as OBSTACLE_DISTANCE.

72 sectors of 5 degrees; sector i is centred on i * 5 degrees clockwise from the rover's nose
(MAV_FRAME_BODY_FRD, angle_offset 0). Each reading is the minimum range over its wedge, cast
from the rover centre: rays every 1 degree (six per wedge, edges included) are marched through the
static raster (the hit cell's entry distance is exact), intersected analytically with the
border and with the movers' discs. Ranges are reported in cm: min 20, max 1200, max + 1 means
nothing within range, UINT16_MAX means no data (a dropped-out sector).
"""

from __future__ import annotations

import math

import numpy as np

SECTORS = 72
SECTOR_DEG = 5.0
MIN_CM = 20
MAX_CM = 1200
NOTHING_CM = MAX_CM + 1
NO_DATA = 65535
_RAYS_PER_DEG = 1
_DIRECTIONS = 3600          # the march's direction table: 0.1 degree apart
_FIX = 256                  # fixed-point sub-cell units of the march
_RAY_BODY_DEG = -SECTOR_DEG / 2 + np.arange(int(360 * _RAYS_PER_DEG)) / _RAYS_PER_DEG
# sector i takes rays i*5 .. i*5+5 (both wedge edges), wrapping at 360
_SECTOR_RAYS = (np.arange(SECTORS)[:, None] * 5 * _RAYS_PER_DEG
                + np.arange(5 * _RAYS_PER_DEG + 1)[None, :]) % len(_RAY_BODY_DEG)


class Lidar:
    """A ray-caster bound to one static raster (cells of resolution_m from the origin)."""

    def __init__(self, raster: np.ndarray, resolution_m: float, size_m: tuple[float, float],
                 max_range_m: float = MAX_CM / 100.0):
        self.raster = np.asarray(raster, bool)
        self.resolution_m = float(resolution_m)
        self.size_m = (float(size_m[0]), float(size_m[1]))
        self.max_range_m = float(max_range_m)
        step = max(self.resolution_m / 2.0, 0.1)   # the hit cell's entry is exact anyway
        self._t = np.arange(step / 2, self.max_range_m + step, step)  # sample distances
        # sample offsets along 3600 world directions (0.1 deg apart) in 1/256 cells, integers:
        # a scan picks the rows of its 360 rays and adds the rover's cell position (fixed point)
        ang = np.arange(_DIRECTIONS) * (2 * np.pi / _DIRECTIONS)
        t_cells = self._t / self.resolution_m
        self._tab_x = np.rint(np.cos(ang)[:, None] * t_cells[None, :] * _FIX).astype(np.int32)
        self._tab_y = np.rint(np.sin(ang)[:, None] * t_cells[None, :] * _FIX).astype(np.int32)
        self._padded = np.pad(self.raster, 1, constant_values=True)
        self._flat = self._padded.ravel()
        self._body = np.radians(_RAY_BODY_DEG)

    def ranges_m(self, x_m: float, y_m: float, yaw_rad: float,
                 movers: np.ndarray | None = None) -> np.ndarray:
        """Range (m) along each 1-degree ray (body angle clockwise from the nose), inf if none."""
        ang = yaw_rad - self._body                      # ENU ray directions
        dx, dy = np.cos(ang), np.sin(ang)
        sx, sy = self.size_m
        # border: exact exit distance of the rectangle [0, sx] x [0, sy]
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(dx > 0, (sx - x_m) / dx, np.where(dx < 0, -x_m / dx, np.inf))
            ty = np.where(dy > 0, (sy - y_m) / dy, np.where(dy < 0, -y_m / dy, np.inf))
        best = np.maximum(np.minimum(tx, ty), 0.0)
        rows = np.rint(ang * (_DIRECTIONS / (2 * np.pi))).astype(np.intp) % _DIRECTIONS
        self._march(x_m, y_m, dx, dy, rows, best)
        return self._movers(x_m, y_m, dx, dy, movers, best)

    def _march(self, x_m, y_m, dx, dy, rows, best) -> None:
        """Exact static ranges by marching the raster along each ray; lowers `best` in place.

        `rows` picks each ray's direction in the fixed-point sample table. The raster is padded
        with a ring of blocked cells, so samples beyond the border need no bounds mask (they hit
        the ring, whose entry is the border itself).
        """
        res = self.resolution_m
        sub = best
        prow, pcol = self._padded.shape
        fx = int(math.floor(x_m / res * _FIX))
        fy = int(math.floor(y_m / res * _FIX))
        ci = (self._tab_x[rows] + fx) >> 8
        cj = (self._tab_y[rows] + fy) >> 8
        np.clip(ci, -1, pcol - 2, out=ci)
        np.clip(cj, -1, prow - 2, out=cj)
        hit = np.take(self._flat, (cj + 1) * pcol + (ci + 1))
        any_hit = hit.any(axis=1)
        if any_hit.any():
            k = np.argmax(hit, axis=1)
            r = np.nonzero(any_hit)[0]
            hi_, hj = ci[r, k[r]].astype(float), cj[r, k[r]].astype(float)
            rdx, rdy = dx[r], dy[r]
            with np.errstate(divide="ignore", invalid="ignore"):
                t1x = (hi_ * res - x_m) / rdx
                t2x = ((hi_ + 1) * res - x_m) / rdx
                t1y = (hj * res - y_m) / rdy
                t2y = ((hj + 1) * res - y_m) / rdy
            entry_x = np.where(rdx == 0, -np.inf, np.minimum(t1x, t2x))
            entry_y = np.where(rdy == 0, -np.inf, np.minimum(t1y, t2y))
            entry = np.clip(np.maximum(entry_x, entry_y), 0.0, None)
            sub[r] = np.minimum(sub[r], entry)

    def _movers(self, x_m, y_m, dx, dy, movers, best) -> np.ndarray:
        """Lower `best` by the exact ray / disc hits on the movers; cut at the range limit."""
        if movers is not None and len(movers):
            m = np.asarray(movers, float)
            relx = m[:, 0] - x_m
            rely = m[:, 1] - y_m
            b = dx[:, None] * relx[None, :] + dy[:, None] * rely[None, :]
            c2 = relx ** 2 + rely ** 2 - m[:, 2] ** 2
            disc = b * b - c2[None, :]
            with np.errstate(invalid="ignore"):
                t = b - np.sqrt(disc)
            t = np.where(c2[None, :] <= 0, 0.0, t)   # centre inside a mover
            valid = (disc >= 0) & (t >= 0)
            tm = np.where(valid, t, np.inf).min(axis=1)
            best = np.minimum(best, tm)
        best[best > self.max_range_m] = np.inf
        return best

    def sectors_cm(self, x_m: float, y_m: float, yaw_rad: float, movers: np.ndarray | None = None,
                   dropout: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
        """The 72 OBSTACLE_DISTANCE readings (uint16 cm) for the rover at (x_m, y_m, yaw_rad).

        `dropout` is the probability that a sector reads UINT16_MAX (no data), drawn from `rng`.
        """
        per_ray = self.ranges_m(x_m, y_m, yaw_rad, movers)
        sector_m = per_ray[_SECTOR_RAYS].min(axis=1)
        cm = np.full(SECTORS, NOTHING_CM, dtype=np.int64)
        seen = np.isfinite(sector_m)
        cm[seen] = np.clip(np.round(sector_m[seen] * 100.0), MIN_CM, MAX_CM)
        if dropout > 0 and rng is not None:
            cm[rng.random(SECTORS) < dropout] = NO_DATA
        return cm.astype(np.uint16)


def sector_of_bearing(bearing_body_cw_deg: float) -> int:
    """Index of the sector whose wedge holds a body bearing (degrees clockwise from the nose)."""
    return int(math.floor((bearing_body_cw_deg + SECTOR_DEG / 2) / SECTOR_DEG)) % SECTORS

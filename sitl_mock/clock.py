"""The sim clock: sim seconds run `speedup` times faster than the wall clock.

Everything the mock does is scheduled on sim time (physics, message rates, time_boot_ms,
latency, the reboot fault, the run's duration). When the host cannot keep up, the clock slips
rather than bursting: sim time never runs more than `max_lag_s` of sim time behind the target.
"""

from __future__ import annotations

import time
from typing import Callable


class SimClock:
    """Maps wall time to sim time at a fixed speed-up; `now_s` is the sim time reached so far."""

    def __init__(self, speedup: float = 1.0, wall: Callable[[], float] = time.monotonic,
                 max_lag_s: float = 0.5):
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.speedup = float(speedup)
        self.wall = wall
        self.max_lag_s = max_lag_s
        self.now_s = 0.0
        self._wall0 = wall()
        self._sim0 = 0.0
        self.slipped_s = 0.0

    def target_s(self) -> float:
        """The sim time the wall clock says we should have reached (slipping if far behind)."""
        target = self._sim0 + (self.wall() - self._wall0) * self.speedup
        if target - self.now_s > self.max_lag_s * max(1.0, self.speedup / 10):
            lag = target - self.now_s - self.max_lag_s
            self.slipped_s += lag
            self._sim0 -= lag
            target -= lag
        return target

    def advance(self, dt_s: float) -> None:
        """Move sim time on by one physics step."""
        self.now_s += dt_s

    def wall_until(self, sim_s: float) -> float:
        """Wall seconds from now until sim time `sim_s` is due (<= 0 when already due)."""
        return (sim_s - self._sim0) / self.speedup + self._wall0 - self.wall()

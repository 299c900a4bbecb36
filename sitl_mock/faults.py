"""Fault injection on the links: whole-frame loss both ways, one-way latency, reboot, lidar dropout.

`--loss P` drops each MAVLink frame (in and out) with probability P; `--latency-ms L` holds each
frame L ms of sim time in each direction; `--reboot-at-s S` power-cycles the autopilot at sim
time S (links drop, mission and home kept, arming lost, time_boot_ms restarts);
`--lidar-dropout P` makes each OBSTACLE_DISTANCE sector read UINT16_MAX with probability P.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Faults:
    """The configured faults (probabilities in [0, 1], latency in sim ms, reboot time in sim s)."""

    loss: float = 0.0
    latency_ms: float = 0.0
    reboot_at_s: float | None = None
    lidar_dropout: float = 0.0
    reboot_downtime_s: float = 2.0

    def __post_init__(self) -> None:
        for name in ("loss", "lidar_dropout"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be within [0, 1], got {value}")
        if self.latency_ms < 0:
            raise ValueError(f"latency_ms must be >= 0, got {self.latency_ms}")
        if self.reboot_at_s is not None and self.reboot_at_s < 0:
            raise ValueError(f"reboot_at_s must be >= 0, got {self.reboot_at_s}")


class DelayLine:
    """Items held until a sim time; `drop(rng)` decides loss. Ordered by release time."""

    def __init__(self) -> None:
        self._heap: list = []
        self._n = itertools.count()

    def put(self, release_s: float, item) -> None:
        """Hold `item` until sim time release_s."""
        heapq.heappush(self._heap, (release_s, next(self._n), item))

    def pop_due(self, now_s: float) -> list:
        """Every item whose release time has come, oldest first."""
        out = []
        while self._heap and self._heap[0][0] <= now_s:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def clear(self) -> None:
        """Forget everything held (the link dropped)."""
        self._heap.clear()

    def __len__(self) -> int:
        return len(self._heap)


def lose(rng: np.random.Generator, p: float) -> bool:
    """True with probability p (a lost frame)."""
    return p > 0 and bool(rng.random() < p)

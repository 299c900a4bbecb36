"""The typed outcome of one planning call."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _as_path(path) -> np.ndarray:
    arr = np.asarray(path, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=float)
    return arr.reshape(-1, 2)


def path_length(path: np.ndarray) -> float:
    """Sum of segment lengths of an (N, 2) polyline, in the path's units."""
    p = _as_path(path)
    if len(p) < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


@dataclass(frozen=True)
class PlanResult:
    """What a planner returns.

    `path` is an (N, 2) float array of (x, y) cell coordinates, start first and goal last,
    empty when `found` is False; `length` is in cells; `expanded` counts nodes closed by the
    search and `computed` nodes whose cost was evaluated (the paper's "nodes computed");
    `elapsed_s` is the wall time of the call in seconds.
    """

    found: bool
    path: np.ndarray
    length: float
    expanded: int = 0
    computed: int = 0
    elapsed_s: float = 0.0
    algorithm: str = ""
    info: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        p = _as_path(self.path)
        p.setflags(write=False)
        object.__setattr__(self, "path", p)

    @classmethod
    def not_found(cls, algorithm: str, expanded: int = 0, computed: int = 0,
                  elapsed_s: float = 0.0, **info) -> "PlanResult":
        """A result for "no path": empty path, infinite length."""
        return cls(False, np.zeros((0, 2)), float("inf"), expanded, computed, elapsed_s,
                   algorithm, dict(info))

    def with_elapsed(self, elapsed_s: float) -> "PlanResult":
        """A copy with `elapsed_s` set (seconds)."""
        return PlanResult(self.found, self.path, self.length, self.expanded, self.computed,
                          elapsed_s, self.algorithm, self.info)

    def to_dict(self) -> dict:
        """JSON-ready dict with the contract keys (`path` as a list of [x, y])."""
        return {
            "found": bool(self.found),
            "path": self.path.tolist(),
            "length": float(self.length) if self.found else None,
            "expanded": int(self.expanded),
            "computed": int(self.computed),
            "elapsed_s": float(self.elapsed_s),
            "algorithm": self.algorithm,
        }

"""rover-planner's pure planning core: grids, contour maps, searches, local planning, fitting.

No I/O beyond reading map files, no sleeping, no MAVLink or Zenoh, no global state.
"""

from planner.api import algorithm_names, plan
from planner.errors import (GoalOccupied, GoalOutOfBounds, MapFormatError, PlanningError,
                            StartOccupied, StartOutOfBounds, UnknownAlgorithm)
from planner.grid import GridMap
from planner.result import PlanResult

__all__ = [
    "GridMap", "plan", "algorithm_names", "PlanResult", "PlanningError", "MapFormatError",
    "StartOutOfBounds", "GoalOutOfBounds", "StartOccupied", "GoalOccupied", "UnknownAlgorithm",
]

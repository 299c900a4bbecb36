"""Typed failures of the planner (STYLE: outcomes as results, failures as exceptions)."""

from __future__ import annotations


class PlanningError(ValueError):
    """A planning request that cannot be answered (bad start, goal or parameters)."""


class StartOutOfBounds(PlanningError):
    """The start point lies outside the map."""


class GoalOutOfBounds(PlanningError):
    """The goal point lies outside the map."""


class StartOccupied(PlanningError):
    """The start point lies in a blocked cell."""


class GoalOccupied(PlanningError):
    """The goal point lies in a blocked cell."""


class UnknownAlgorithm(PlanningError):
    """The algorithm name is not one `plan` knows."""


class MapFormatError(ValueError):
    """A map file that cannot be read; the message names the file and the line or field."""

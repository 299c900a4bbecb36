"""Every tunable of the companion, as frozen dataclasses read from TOML (tomllib).

A config file has the sections `[link]`, `[mission]`, `[world]`, `[loop]` and `[planner]`
(the last is handed to `planner.fused.FusedParams` as keyword arguments). Unknown sections or
keys, wrong types and out-of-range values raise `ConfigError` naming the key (and the file
line when it can be found). Command-line flags override the file (`with_overrides`).

Example (the defaults)::

    [link]
    heartbeat_timeout_s = 3.0     # no autopilot heartbeat for this long (autopilot time): link lost
    wait_heartbeat_s = 30.0       # wall seconds to wait for the first autopilot heartbeat
    stream_rate_hz = 10.0         # GLOBAL_POSITION_INT, ATTITUDE, OBSTACLE_DISTANCE
    [mission]
    item_timeout_s = 1.5          # per-item timeout of the mission protocol (autopilot time)
    retries = 5
    verify = false                # download every upload again and compare
    simplify_tol_m = 0.05         # route -> waypoints: Douglas-Peucker tolerance
    max_spacing_m = 2.0           # ... and no leg longer than this
    turn_spacing_m = 0.5          # ... nor than this next to a turn of more than 20 deg
    first_wp_min_m = 0.4          # the first waypoint is at least this far ahead of the rover
    horizon_m = 10.0              # upload the route this far ahead of the rover
    max_items = 30
    [world]
    resolution_m = 0.1
    pad_m = 8.0                   # without a map or fence: grid reaches this far beyond rover and goal
    rover_radius_m = 0.3
    margin_m = 0.1                # planning inflation = rover_radius_m + margin_m
    ...
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path


class ConfigError(ValueError):
    """A bad config value; the message names the key (and file line when known)."""


@dataclass(frozen=True)
class LinkConfig:
    """MAVLink link tunables."""

    heartbeat_timeout_s: float = 3.0
    wait_heartbeat_s: float = 30.0
    stream_rate_hz: float = 10.0
    home_timeout_s: float = 10.0


@dataclass(frozen=True)
class MissionConfig:
    """Mission protocol and route-to-waypoint tunables."""

    item_timeout_s: float = 1.5
    retries: int = 5
    verify: bool = False
    simplify_tol_m: float = 0.05
    max_spacing_m: float = 2.0
    turn_spacing_m: float = 0.5
    first_wp_min_m: float = 0.4
    horizon_m: float = 12.0
    max_items: int = 30
    min_prefix_m: float = 1.5       # a blocked route's clear beginning is uploaded when this long
    blocked_standoff_m: float = 1.0  # ... stopping this far before the blockage


@dataclass(frozen=True)
class WorldConfig:
    """World model tunables (occupancy grid, inflation, tracker)."""

    resolution_m: float = 0.1
    pad_m: float = 8.0
    rover_radius_m: float = 0.3
    margin_m: float = 0.1
    l_hit: float = 1.0
    l_miss: float = -0.6
    l_min: float = -2.0
    l_max: float = 2.0
    l_occupied: float = 0.5
    decay_s: float = 600.0          # unseen cells fade to unknown (ray clearing removes ghosts in view)
    join_max_m: float = 9.0         # hits of adjacent sectors within this range are joined ...
    join_gap_m: float = 0.6         # ... when closer than this (2 * rover radius: no gap)
    end_extend_max_m: float = 3.0   # a wall's last sector is drawn on into its wedge within this range
    cluster_gap_m: float = 0.5
    cluster_max_span_m: float = 1.5
    track_gate_m: float = 0.8
    track_timeout_s: float = 1.0
    mover_min_speed_mps: float = 0.15
    mover_min_hits: int = 3
    mover_min_travel_m: float = 0.3   # ... and this far from where it was first seen
    mover_clear_m: float = 0.3
    min_valid_fraction: float = 0.5   # a scan with fewer sectors of data does not count as fresh
    static_shadow_m: float = 0.5      # sensed hits this near the prior map / fence are not planned on
    static_shadow_far_m: float = 0.8  # ... nor recorded at all within this, when farther than far_hit_m
    far_hit_m: float = 4.0
    max_cells: int = 2_000_000        # the grid grows (pad_m a side) up to this many cells
    remove_movers: bool = False   # take confirmed movers out of the grid (planner sees them only as circles)


@dataclass(frozen=True)
class LoopConfig:
    """Replanning loop and fail-safe tunables (seconds are autopilot seconds)."""

    rate_hz: float = 10.0
    route_max_age_s: float = 0.3
    telemetry_max_age_s: float = 1.0
    lidar_max_age_s: float = 1.0
    goal_tolerance_m: float = 0.5
    deviation_m: float = 0.3
    deviation_horizon_m: float = 5.0
    min_upload_interval_s: float = 1.0
    end_margin_m: float = 5.0
    unreachable_after_s: float = 8.0
    blocked_give_up_s: float = 120.0
    grid_update_period_s: float = 0.5
    sensor_warmup_s: float = 1.0      # scans for this long before driving (start, sensor back)
    mover_horizon_s: float = 1.5      # stop while a mover will come within mover_stop_m this soon (0: off)
    mover_stop_m: float = 0.25
    mover_clear_s: float = 0.5        # ... and resume once none has for this long
    auto_arm: bool = False
    release_compiler_pages: bool = True  # after the warm-up, unmap LLVM's code (companion.memory)


@dataclass(frozen=True)
class Config:
    """The whole companion configuration."""

    link: LinkConfig = field(default_factory=LinkConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    planner: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        validate(self)

    def with_overrides(self, **loop_overrides) -> "Config":
        """A copy with `[loop]` keys replaced (None values are ignored)."""
        changes = {k: v for k, v in loop_overrides.items() if v is not None}
        return dataclasses.replace(self, loop=dataclasses.replace(self.loop, **changes))


_SECTIONS = {"link": LinkConfig, "mission": MissionConfig, "world": WorldConfig,
             "loop": LoopConfig}

#: key -> (low, high, low_inclusive); values must lie in the range
_RANGES = {
    "link.heartbeat_timeout_s": (0.1, 60, True), "link.wait_heartbeat_s": (0.1, 3600, True),
    "link.stream_rate_hz": (0.5, 100, True), "link.home_timeout_s": (0.1, 600, True),
    "mission.item_timeout_s": (0.05, 30, True), "mission.retries": (0, 50, True),
    "mission.simplify_tol_m": (0.0, 1.0, True), "mission.max_spacing_m": (0.1, 100, True),
    "mission.first_wp_min_m": (0.0, 5.0, True), "mission.turn_spacing_m": (0.05, 100, True), "mission.horizon_m": (1.0, 10000, True),
    "mission.max_items": (2, 10000, True), "mission.min_prefix_m": (0.1, 1000, True),
    "mission.blocked_standoff_m": (0.0, 100, True),
    "world.resolution_m": (0.01, 2.0, True), "world.pad_m": (0.0, 1000, True),
    "world.rover_radius_m": (0.01, 10, True), "world.margin_m": (0.0, 5, True),
    "world.l_hit": (0.0, 10, False), "world.l_miss": (-10, 0.0, True),
    "world.l_min": (-50, 0.0, True), "world.l_max": (0.0, 50, False),
    "world.l_occupied": (-50, 50, True), "world.decay_s": (0.1, 1e6, True),
    "world.join_max_m": (0.0, 100, True), "world.join_gap_m": (0.0, 10, True), "world.end_extend_max_m": (0.0, 100, True), "world.cluster_gap_m": (0.01, 10, True), "world.cluster_max_span_m": (0.1, 100, True),
    "world.track_gate_m": (0.01, 10, True), "world.track_timeout_s": (0.05, 60, True),
    "world.mover_min_speed_mps": (0.0, 100, True), "world.mover_min_hits": (1, 1000, True),
    "world.mover_min_travel_m": (0.0, 100, True),
    "world.mover_clear_m": (0.0, 10, True), "world.min_valid_fraction": (0.0, 1.0, True),
    "world.static_shadow_m": (0.0, 10, True),
    "world.static_shadow_far_m": (0.0, 10, True), "world.far_hit_m": (0.0, 100, True), "world.max_cells": (1, 100_000_000, True),
    "loop.rate_hz": (0.1, 100, True), "loop.route_max_age_s": (0.01, 10, True),
    "loop.telemetry_max_age_s": (0.05, 60, True), "loop.lidar_max_age_s": (0.05, 60, True),
    "loop.goal_tolerance_m": (0.01, 100, True), "loop.deviation_m": (0.01, 100, True),
    "loop.deviation_horizon_m": (0.1, 1000, True), "loop.min_upload_interval_s": (0.0, 60, True),
    "loop.end_margin_m": (0.0, 100, True), "loop.unreachable_after_s": (0.0, 3600, True),
    "loop.blocked_give_up_s": (0.0, 36000, True),
    "loop.grid_update_period_s": (0.0, 60, True), "loop.mover_horizon_s": (0.0, 60, True),
    "loop.sensor_warmup_s": (0.0, 60, True),
    "loop.mover_stop_m": (0.0, 10, True), "loop.mover_clear_s": (0.0, 60, True),
}


def _check_range(key: str, value) -> None:
    lo, hi, lo_incl = _RANGES[key]
    ok = (value >= lo if lo_incl else value > lo) and value <= hi
    if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
        raise ConfigError(f"{key} = {value!r} is out of range [{lo}, {hi}]")


def validate(cfg: Config) -> None:
    """Raise ConfigError for any value out of range or inconsistent with another."""
    for section in _SECTIONS:
        obj = getattr(cfg, section)
        for f in dataclasses.fields(obj):
            key = f"{section}.{f.name}"
            value = getattr(obj, f.name)
            want = f.type if isinstance(f.type, type) else {"float": float, "int": int,
                                                              "bool": bool}[f.type]
            if want is bool:
                if not isinstance(value, bool):
                    raise ConfigError(f"{key} must be true or false, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{key} must be a number, got {value!r}")
            if want is int and not isinstance(value, int):
                raise ConfigError(f"{key} must be an integer, got {value!r}")
            if key in _RANGES:
                _check_range(key, value)
    w = cfg.world
    if w.l_min >= w.l_occupied or w.l_occupied >= w.l_max:
        raise ConfigError("world.l_occupied must lie strictly between world.l_min and world.l_max")
    budget = 0.25 - w.resolution_m
    if w.margin_m > max(budget, 0.0) + 1e-9:
        raise ConfigError(
            f"world.margin_m = {w.margin_m} breaks the clearance budget: gaps of 2*rover radius"
            f" + 0.5 m must stay passable, so margin_m <= 0.25 - resolution_m = {max(budget, 0.0):.3f}")
    if cfg.mission.first_wp_min_m >= cfg.mission.horizon_m:
        raise ConfigError("mission.first_wp_min_m must be below mission.horizon_m")
    if not isinstance(cfg.planner, dict):
        raise ConfigError("[planner] must be a table")


def _line_of(text: str, section: str, key: str | None) -> int | None:
    current = None
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        m = re.match(r"^\[\s*([A-Za-z0-9_\-]+)\s*\]", s)
        if m:
            current = m.group(1)
            if key is None and current == section:
                return n
            continue
        if key is not None and current == section and re.match(rf"^{re.escape(key)}\s*=", s):
            return n
        # dotted keys at the top level: `loop.rate_hz = 5`
        if current is None and re.match(
                rf"^{re.escape(section)}\s*\.\s*{re.escape(key or '')}\s*[=.]" if key
                else rf"^{re.escape(section)}\s*\.", s):
            return n
    return None


def _check_planner(table: dict, where) -> None:
    """`[planner]` keys must be FusedParams fields with values FusedParams accepts."""
    import difflib

    from planner.fused import FusedParams

    names = [f.name for f in dataclasses.fields(FusedParams) if f.name != "apf"]
    for key in table:
        if key not in names:
            close = difflib.get_close_matches(key, names, n=1)
            hint = f" (did you mean planner.{close[0]}?)" if close else ""
            raise ConfigError(f"{where('planner', key)}: unknown key planner.{key}{hint}")
    try:
        FusedParams(**table)
    except (TypeError, ValueError) as exc:
        m = re.search(r"FusedParams\.(\w+)", str(exc))
        key = m.group(1) if m and m.group(1) in table else None
        raise ConfigError(f"{where('planner', key)}: planner: {exc}") from None


def load_config(path: str | Path | None) -> Config:
    """Read a TOML config (None: the defaults). Raises ConfigError / FileNotFoundError."""
    if path is None:
        return Config()
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return config_from_dict(data, text=text, source=str(p))


def config_from_dict(data: dict, *, text: str = "", source: str = "config") -> Config:
    """A Config from parsed TOML; errors name the file, key and line when known."""

    def where(section: str, key: str | None) -> str:
        line = _line_of(text, section, key) if text else None
        return f"{source}:{line}" if line else source

    parts = {}
    for section, value in data.items():
        if section == "planner":
            if not isinstance(value, dict):
                raise ConfigError(f"{where(section, None)}: [planner] must be a table")
            _check_planner(value, where)
            parts["planner"] = dict(value)
            continue
        cls = _SECTIONS.get(section)
        if cls is None:
            raise ConfigError(f"{where(section, None)}: unknown section [{section}] "
                              f"(known: {', '.join(list(_SECTIONS) + ['planner'])})")
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: {section} must be a table")
        names = {f.name for f in dataclasses.fields(cls)}
        for key in value:
            if key not in names:
                import difflib

                close = difflib.get_close_matches(key, sorted(names), n=1)
                hint = f" (did you mean {section}.{close[0]}?)" if close else ""
                raise ConfigError(f"{where(section, key)}: unknown key {section}.{key}{hint}")
        kwargs = {}
        for key, v in value.items():
            default = getattr(cls(), key)
            if isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            kwargs[key] = v
        parts[section] = cls(**kwargs)
    try:
        return Config(**parts)
    except ConfigError as exc:
        msg = str(exc)
        m = re.match(r"^([a-z]+)\.([a-z_0-9]+)", msg)
        if m:
            raise ConfigError(f"{where(m.group(1), m.group(2))}: {msg}") from None
        raise ConfigError(f"{source}: {msg}") from None

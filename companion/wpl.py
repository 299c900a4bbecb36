"""QGroundControl / MAVProxy waypoint files (`QGC WPL 110`), written and read.

One item per line after the header, tab-separated:
`seq current frame command p1 p2 p3 p4 lat_deg lon_deg alt_m autocontinue`.
Item 0 is home (frame MAV_FRAME_GLOBAL, current 1), as ArduPilot and MAVProxy expect; route
waypoints are MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL_RELATIVE_ALT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

HEADER = "QGC WPL 110"
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_CMD_NAV_WAYPOINT = 16


class WplFormatError(ValueError):
    """A waypoint file that cannot be read; the message names the file and line."""


@dataclass(frozen=True)
class WplItem:
    """One mission item as a waypoint file holds it (lat/lon in degrees, alt in metres)."""

    seq: int
    current: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    autocontinue: int = 1


def route_items(home_latlon_alt: Sequence[float], route_latlon: Iterable[Sequence[float]],
                alt_m: float = 0.0) -> list[WplItem]:
    """Home as item 0, then one NAV_WAYPOINT per (lat_deg, lon_deg) of the route."""
    lat0, lon0, *rest = home_latlon_alt
    alt0 = float(rest[0]) if rest else 0.0
    items = [WplItem(0, 1, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0,
                     float(lat0), float(lon0), alt0, 1)]
    for lat, lon in route_latlon:
        items.append(WplItem(len(items), 0, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_WAYPOINT,
                             0, 0, 0, 0, float(lat), float(lon), float(alt_m), 1))
    return items


def _num(v: float) -> str:
    # enough digits for 1e-8 degrees (about 1 mm), no trailing noise
    return f"{v:.8f}".rstrip("0").rstrip(".") if math.isfinite(v) else "nan"


def format_wpl(items: Sequence[WplItem]) -> str:
    """The text of a QGC WPL 110 file holding `items`."""
    lines = [HEADER]
    for it in items:
        fields = [str(it.seq), str(it.current), str(it.frame), str(it.command),
                  *(_num(p) for p in (it.param1, it.param2, it.param3, it.param4)),
                  _num(it.lat_deg), _num(it.lon_deg), _num(it.alt_m), str(it.autocontinue)]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def write_wpl(path: Path, items: Sequence[WplItem]) -> None:
    """Write `items` to `path` atomically (temporary file, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(format_wpl(items), encoding="ascii")
    tmp.replace(path)


def parse_wpl(text: str, source: str = "<wpl>") -> list[WplItem]:
    """Parse a QGC WPL 110 text; raises WplFormatError naming `source` and the line."""
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise WplFormatError(f"{source}:1: not a waypoint file (expected '{HEADER}')")
    version = lines[0].split()[-1]
    if version != "110":
        raise WplFormatError(f"{source}:1: unsupported waypoint file version {version!r}")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) != 12:
            raise WplFormatError(f"{source}:{n}: expected 12 fields, got {len(parts)}")
        try:
            ints = [int(parts[i]) for i in (0, 1, 2, 3)]
            floats = [float(p) for p in parts[4:11]]
            autocontinue = int(parts[11])
        except ValueError as exc:
            raise WplFormatError(f"{source}:{n}: {exc}") from None
        if ints[0] != len(items):
            raise WplFormatError(f"{source}:{n}: item number {ints[0]}, expected {len(items)}")
        items.append(WplItem(*ints, *floats, autocontinue))
    return items


def read_wpl(path: Path) -> list[WplItem]:
    """Read a waypoint file; raises WplFormatError (bad content) or OSError (unreadable)."""
    path = Path(path)
    return parse_wpl(path.read_text(encoding="ascii", errors="replace"), str(path))

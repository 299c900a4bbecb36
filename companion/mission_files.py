"""`--save-missions DIR`: every mission the companion uploads, as a QGC WPL 110 file.

One file per upload, named `mission-<UTC time>-<upload number>.waypoints`, written atomically
through `companion.wpl`, so MAVProxy (`wp load FILE`), QGroundControl or `rover-planner sim
--mission FILE` can replay exactly what the rover was given. The checksum logged with each
upload (`mission_crc32`) is the CRC-32 of that file's bytes (`python -c "import zlib;
print(hex(zlib.crc32(open(F, 'rb').read())))"` checks a file against the log).
"""

from __future__ import annotations

import time
import zlib
from pathlib import Path
from typing import Sequence

from pymavlink.dialects.v20 import ardupilotmega

from companion.mission import Item
from companion.wpl import WplItem, format_wpl, write_wpl

mavlink = ardupilotmega

#: MAVLink *_INT frames (x/y degE7) -> the float frames a waypoint file is written in
_FILE_FRAME = {mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
               mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
               mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT}


def wpl_items(items: Sequence[Item]) -> list[WplItem]:
    """Mission items (degE7) as waypoint-file items (degrees); item 0 (home) is `current` 1."""
    out = []
    for it in items:
        out.append(WplItem(it.seq, 1 if it.seq == 0 else 0, _FILE_FRAME.get(it.frame, it.frame),
                           it.command, float(it.param1), float(it.param2), float(it.param3),
                           float(it.param4), it.x / 1e7, it.y / 1e7, float(it.z), it.autocontinue))
    return out


def mission_items(wpl: Sequence[WplItem]) -> list[Item]:
    """Inverse of `wpl_items`: waypoint-file items back to mission items (degE7, *_INT frames)."""
    back = {v: k for k, v in _FILE_FRAME.items()}
    return [Item(w.seq, back.get(w.frame, w.frame), w.command, w.param1, w.param2, w.param3,
                 w.param4, int(round(w.lat_deg * 1e7)), int(round(w.lon_deg * 1e7)), w.alt_m,
                 0, w.autocontinue) for w in wpl]


def mission_text(items: Sequence[Item]) -> str:
    """The QGC WPL 110 text of a mission."""
    return format_wpl(wpl_items(items))


def mission_crc32(items: Sequence[Item]) -> int:
    """CRC-32 of the mission's waypoint-file bytes (what `MissionSaver` writes)."""
    return zlib.crc32(mission_text(items).encode("ascii"))


class MissionSaver:
    """Writes each uploaded mission to `directory` (created on first use)."""

    def __init__(self, directory: str | Path, clock=time.time) -> None:
        self.directory = Path(directory)
        self.clock = clock
        self.saved = 0

    def save(self, items: Sequence[Item]) -> Path:
        """Write `items` as the next timestamped file; returns its path."""
        self.directory.mkdir(parents=True, exist_ok=True)
        t = self.clock()
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(t)) + f"{t % 1:.3f}"[1:] + "Z"
        self.saved += 1
        path = self.directory / f"mission-{stamp}-{self.saved:04d}.waypoints"
        write_wpl(path, wpl_items(items))
        return path

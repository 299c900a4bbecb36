"""The results file (DESIGN, `rover-planner sim --results FILE`), written atomically."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

RESULT_KEYS = ("schema", "world", "reached_goal", "collisions", "min_clearance_m", "sim_time_s",
               "path_length_m", "missions_received", "final_x_m", "final_y_m", "mode", "armed",
               "mover_contacts")


def make_results(*, world: str, reached_goal: bool, collisions: int, min_clearance_m: float,
                 sim_time_s: float, path_length_m: float, missions_received: int,
                 final_x_m: float, final_y_m: float, mode: str, armed: bool,
                 mover_contacts: int) -> dict:
    """The results object with exactly the contract's keys (metres, seconds)."""
    return {"schema": 1, "world": str(world), "reached_goal": bool(reached_goal),
            "collisions": int(collisions), "min_clearance_m": round(float(min_clearance_m), 4),
            "sim_time_s": round(float(sim_time_s), 3), "path_length_m": round(float(path_length_m), 3),
            "missions_received": int(missions_received), "final_x_m": round(float(final_x_m), 3),
            "final_y_m": round(float(final_y_m), 3), "mode": str(mode), "armed": bool(armed),
            "mover_contacts": int(mover_contacts)}


def write_results(path: str | Path, results: dict) -> None:
    """Write `results` as JSON to `path` atomically (temp file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=2)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise

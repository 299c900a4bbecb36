"""`--record FILE`: a JSON-lines flight record of one companion run, one sample a second.

Every line is one JSON object with `"schema": 1` and a `"kind"`:
- `start`: `home` {lat_deg, lon_deg, alt_m}, `goal` {x_m, y_m} or null, `sysid`, `time_unix_s`;
- `sample` (one per second of autopilot time, at the first replanning cycle after it is due): `t_s` (autopilot seconds), `time_unix_s`, `x_m`, `y_m`,
  `yaw_rad` (ENU around home), `mode`, `armed`, `holding` (reason or null), `goal`,
  `route` [[x_m, y_m], ...] (waypoints of the mission in use), `obstacles` [[x_m, y_m,
  radius_m], ...] (tracked moving obstacles);
- `event`: `t_s`, `event` (the companion's event kind) and its fields;
- `map` (every `map_period_s` and at close): the sensed occupancy grid in the encoding of the
  Zenoh `planner/map` payload (`companion.bus_payloads.map_payload`).
Each line is flushed when written, so a record cut short by a power loss stays readable up to
its last line. `rover-planner figures --record FILE --out DIR` draws it.
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)
SCHEMA = 1


def _num(v):
    if v is None:
        return None
    v = float(v)
    return round(v, 4) if math.isfinite(v) else None


class FlightRecorder:
    """Writes the record of one run; feed it the `Companion` every cycle (`sample`)."""

    def __init__(self, path: str | Path, *, period_s: float = 1.0, map_period_s: float = 10.0,
                 wall=time.time) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        cut = False
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, "rb") as f:       # a run cut by a power loss left half a line
                f.seek(-1, 2)
                cut = f.read(1) != b"\n"
        self._f = open(self.path, "a", encoding="utf-8")
        if cut:
            self._f.write("\n")
        self.period_s = period_s
        self.map_period_s = map_period_s
        self._wall = wall
        self._next_s = -math.inf
        self._next_map_s = -math.inf
        self._started = False
        self.samples = 0

    def _write(self, obj: dict) -> None:
        if self._f.closed:
            return
        obj = {"schema": SCHEMA, **obj}
        self._f.write(json.dumps(obj, separators=(",", ":")) + "\n")
        self._f.flush()

    def _start(self, comp) -> None:
        home = comp.home
        self._write({"kind": "start", "time_unix_s": self._wall(),
                     "sysid": comp.link.target.sysid if comp.link.target else None,
                     "home": None if home is None else {"lat_deg": home.lat_deg,
                                                        "lon_deg": home.lon_deg,
                                                        "alt_m": home.alt_m},
                     "goal": None if comp.goal_m is None else {"x_m": comp.goal_m[0],
                                                               "y_m": comp.goal_m[1]}})
        self._started = True

    def sample(self, comp, force: bool = False) -> bool:
        """Write a sample when one is due (1 per `period_s` of autopilot time) or `force`d;
        True if written."""
        now = comp.link.clock.now_s()
        if comp.home is None or (now < self._next_s and not force):
            return False
        if not self._started:
            self._start(comp)
        self._next_s = now + self.period_s   # at most one sample per period, never bunched
        pose = comp.telemetry.pose()
        movers = comp.world.movers() if comp.world is not None else []
        route = [] if comp.uploaded_m is None else np.round(
            np.asarray(comp.uploaded_m, float), 3).tolist()
        self._write({
            "kind": "sample", "t_s": _num(now), "time_unix_s": round(self._wall(), 3),
            "x_m": _num(pose.x_m) if pose else None, "y_m": _num(pose.y_m) if pose else None,
            "yaw_rad": _num(pose.yaw_rad) if pose else None,
            "mode": comp.telemetry.mode, "armed": comp.telemetry.armed,
            "holding": comp.holding_reason,
            "goal": None if comp.goal_m is None else [_num(comp.goal_m[0]), _num(comp.goal_m[1])],
            "route": route,
            "obstacles": [[_num(t.x_m), _num(t.y_m), _num(t.r_m)] for t in movers],
        })
        self.samples += 1
        if now >= self._next_map_s:
            self._next_map_s = now + self.map_period_s
            self.write_map(comp)
        return True

    def event(self, comp, kind: str, fields: dict) -> None:
        """Write one event line (as the companion publishes it)."""
        if not self._started and comp.home is not None:
            self._start(comp)
        safe = {k: v for k, v in fields.items() if isinstance(v, (str, int, float, bool, type(None)))}
        self._write({"kind": "event", "t_s": _num(comp.link.clock.now_s()), "event": kind, **safe})

    def write_map(self, comp) -> None:
        """Write the sensed occupancy grid (nothing before the world exists)."""
        if comp.world is None:
            return
        from companion.bus_payloads import map_payload
        from planner.grid import GridMap

        w = comp.world
        payload = map_payload(0, GridMap(w.occupied(), w.res, w.origin), comp.link.clock.now_s(),
                              self._wall())
        self._write({"kind": "map", **{k: payload[k] for k in (
            "stamp_s", "encoding", "width", "height", "resolution_m", "origin_m", "data")}})

    def close(self, comp=None) -> None:
        """Write the final pose and map (when `comp` is given) and close the file."""
        if self._f.closed:
            return
        if comp is not None:
            try:
                self.sample(comp, force=True)   # the record ends where the run ended
                self.write_map(comp)
            except Exception:  # a record must never keep the companion from exiting
                log.exception("final map of the record")
        self._f.close()


def read_record(path: str | Path) -> dict:
    """The last run of a record file as {"start": dict|None, "samples": [...], "events": [...],
    "map": dict|None (its last map), "runs": int, "skipped": int}. A file the companion appended
    to over several runs (a service) holds one `start` line per run; only the last run is
    returned. Lines that are not JSON objects of schema 1 (a line cut by a power loss) are
    skipped and counted in "skipped"."""
    out = {"start": None, "samples": [], "events": [], "map": None, "runs": 0, "skipped": 0}
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                out["skipped"] += 1
                continue
            if not isinstance(obj, dict) or obj.get("schema") != SCHEMA:
                out["skipped"] += 1
                continue
            kind = obj.get("kind")
            if kind == "start":
                out.update(start=obj, samples=[], events=[], map=None, runs=out["runs"] + 1)
            elif kind == "sample":
                out["samples"].append(obj)
            elif kind == "event":
                out["events"].append(obj)
            elif kind == "map":
                out["map"] = obj
            else:
                out["skipped"] += 1
    return out

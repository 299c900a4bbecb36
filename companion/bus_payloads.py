"""Pure payload builders and parsers of the Zenoh bus (no network, no clock, no globals).

Key expressions (all under `rover/<sysid>/`):

| key | direction | payload |
| --- | --- | --- |
| `planner/state` | out, 10 Hz | JSON state (`state_payload`) |
| `planner/path` | out, on change and 1 Hz | JSON route (`path_payload`) |
| `planner/map` | out, <= 1 Hz | JSON, occupancy bits packed and base64-coded (`map_payload`) |
| `planner/events` | out | JSON event (`event_payload`) |
| `planner/obstacles` | out | JSON obstacles with lat/lon and unix time (`obstacles_payload`) |
| `goal` | in | JSON goal (`parse_goal`) |
| `alive` | liveliness token | none |

Every JSON object carries `"schema": 1`, `"sysid"` and `"time_unix_s"` (sender's wall clock,
seconds since the Unix epoch). Numbers that are not finite are sent as `null` (strict JSON).
"""

from __future__ import annotations

import base64
import json
import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np
import pymap3d

SCHEMA = 1

#: the leaves published under rover/<sysid>/planner/
PLANNER_LEAVES = ("state", "path", "map", "events", "obstacles")

#: how the map's cells are coded in `map_payload`
MAP_ENCODING = "packbits-base64"

#: largest goal payload accepted, bytes
MAX_GOAL_BYTES = 4096

#: most obstacles carried by one obstacles payload (nearest-first is the caller's choice)
MAX_OBSTACLES = 4096


class PayloadError(ValueError):
    """A payload that does not follow the documented shape; the message says why."""


def key(sysid: int, leaf: str) -> str:
    """Key expression `rover/<sysid>/<leaf>` (leaf e.g. "planner/state", "goal", "alive")."""
    return f"rover/{int(sysid)}/{leaf}"


def sysid_of_key(key_expr: str) -> int | None:
    """The sysid in a key `rover/<sysid>/...`, or None when the key is not of that form."""
    parts = str(key_expr).split("/")
    if len(parts) < 2 or parts[0] != "rover":
        return None
    try:
        return int(parts[1])
    except ValueError:
        return None


def jsonable(value: Any) -> Any:
    """`value` with numpy scalars/arrays turned into Python and non-finite floats into None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def dumps(obj: dict) -> bytes:
    """Compact strict JSON (UTF-8) of a payload dict."""
    return json.dumps(jsonable(obj), separators=(",", ":"), allow_nan=False).encode()


def loads(payload: bytes | str) -> dict:
    """Parse a JSON payload into a dict with `schema == 1`; raises `PayloadError` saying why."""
    try:
        obj = json.loads(payload)
    except (ValueError, UnicodeDecodeError) as exc:
        raise PayloadError(f"not JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise PayloadError(f"not a JSON object but {type(obj).__name__}")
    if "schema" not in obj:
        raise PayloadError("missing 'schema'")
    if obj["schema"] != SCHEMA or isinstance(obj["schema"], bool):
        raise PayloadError(f"unsupported schema {obj['schema']!r} (expected {SCHEMA})")
    return obj


def _header(sysid: int, time_unix_s: float) -> dict:
    return {"schema": SCHEMA, "sysid": int(sysid), "time_unix_s": float(time_unix_s)}


# --- state --------------------------------------------------------------------------------
#: fields the companion is expected to fill in `planner/state` (others are passed through)
STATE_FIELDS = ("x_m", "y_m", "yaw_rad", "lat_deg", "lon_deg", "mode", "armed", "goal",
                "route_age_s", "cycle_s", "counters")


def state_payload(sysid: int, state: dict, time_unix_s: float) -> dict:
    """`planner/state`: the caller's fields (see STATE_FIELDS) under the common header.

    Typical fields: x_m, y_m (ENU m), yaw_rad (ENU, CCW from east), lat_deg, lon_deg, mode
    (str), armed (bool), goal ({"x_m", "y_m"} or None), route_age_s, cycle_s, counters (dict
    of int). The header's schema/sysid win over the caller's; time_unix_s is kept if given.
    """
    out = dict(state)
    out.update(schema=SCHEMA, sysid=int(sysid))
    out.setdefault("time_unix_s", float(time_unix_s))
    return out


# --- path ---------------------------------------------------------------------------------
def _points(points) -> list[list[float]]:
    arr = np.asarray(points if points is not None else [], dtype=float).reshape(-1, 2)
    return arr.tolist()


def enu_to_latlon(points_m, home_latlon) -> list[list[float]]:
    """ENU points [[x_m, y_m], ...] around home (lat_deg, lon_deg[, alt_m]) -> [[lat, lon]]."""
    arr = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if arr.size == 0:
        return []
    lat0, lon0, alt0 = _home3(home_latlon)
    lat, lon, _ = pymap3d.enu2geodetic(arr[:, 0], arr[:, 1], np.zeros(len(arr)), lat0, lon0, alt0)
    return np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon)]).tolist()


def latlon_to_enu(latlon, home_latlon, alt_m=None) -> list[list[float]]:
    """[[lat_deg, lon_deg], ...] -> ENU [[x_m, y_m], ...] around home (lat, lon[, alt_m]).

    `alt_m` is the points' altitude (default: home's, i.e. points on the ground plane).
    """
    arr = np.asarray(latlon, dtype=float).reshape(-1, 2)
    if arr.size == 0:
        return []
    lat0, lon0, alt0 = _home3(home_latlon)
    h = np.full(len(arr), alt0 if alt_m is None else float(alt_m))
    e, n, _ = pymap3d.geodetic2enu(arr[:, 0], arr[:, 1], h, lat0, lon0, alt0)
    return np.column_stack([np.atleast_1d(e), np.atleast_1d(n)]).tolist()


def _home3(home) -> tuple[float, float, float]:
    vals = [float(v) for v in home]
    if len(vals) == 2:
        vals.append(0.0)
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"home must be (lat_deg, lon_deg[, alt_m]) finite, got {home!r}")
    return vals[0], vals[1], vals[2]


def path_payload(sysid: int, path: dict, time_unix_s: float, home_latlon=None) -> dict:
    """`planner/path` from the caller's {"points": [[x_m, y_m], ...], "global": .., "local": ..}.

    `points` is the route uploaded (ENU m); `global` and `local` are the global search's and
    the local planner's routes (ENU m point lists, or None). `points_latlon` ([[lat, lon]])
    is computed from `home_latlon` when the caller did not give it (None without a home).
    Other caller fields (e.g. "stamp_s", "length_m", "planner") are passed through.
    """
    out = dict(path)
    out.update(_header(sysid, time_unix_s))
    if "time_unix_s" in path:
        out["time_unix_s"] = path["time_unix_s"]
    out["points"] = _points(path.get("points"))
    for name in ("global", "local"):
        out[name] = _points(path[name]) if path.get(name) is not None else None
    if path.get("points_latlon") is not None:
        out["points_latlon"] = _points(path["points_latlon"])
    elif home_latlon is not None:
        out["points_latlon"] = enu_to_latlon(out["points"], home_latlon)
    else:
        out["points_latlon"] = None
    return out


# --- map ----------------------------------------------------------------------------------
def map_payload(sysid: int, grid, stamp_s: float, time_unix_s: float) -> dict:
    """`planner/map`: the occupancy grid as JSON with the cells bit-packed and base64-coded.

    Layout: `occupied[row, col]` (row = y index, north-up, row 0 southmost) flattened in C
    order, `np.packbits(..., bitorder="big")` (first cell = most significant bit of byte 0,
    padding zero bits at the end), then standard base64 in "data". Fields: width, height
    (cells), resolution_m, origin_m ([x_m, y_m] ENU of the lower-left corner), stamp_s (the
    caller's clock, e.g. the autopilot's), encoding = "packbits-base64". A 800 x 800 grid is
    ~107 kB of base64. `grid` is a GridMap (occupied/resolution/origin) or a 2-D bool array
    (resolution 1 m, origin 0).
    """
    occ = np.asarray(getattr(grid, "occupied", grid), dtype=bool)
    if occ.ndim != 2:
        raise ValueError(f"map must be 2-D, got shape {occ.shape}")
    resolution = float(getattr(grid, "resolution", 1.0))
    origin = [float(v) for v in getattr(grid, "origin", (0.0, 0.0))]
    bits = np.packbits(occ.ravel(order="C"), bitorder="big")
    out = _header(sysid, time_unix_s)
    out.update(stamp_s=float(stamp_s), encoding=MAP_ENCODING, width=int(occ.shape[1]),
               height=int(occ.shape[0]), resolution_m=resolution, origin_m=origin,
               data=base64.b64encode(bits.tobytes()).decode("ascii"))
    return out


def decode_map(obj: dict) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Inverse of `map_payload`: (occupied[row, col] bool, resolution_m, origin_m)."""
    if obj.get("encoding") != MAP_ENCODING:
        raise PayloadError(f"unknown map encoding {obj.get('encoding')!r}")
    try:
        width, height = int(obj["width"]), int(obj["height"])
        raw = base64.b64decode(obj["data"], validate=True)
        resolution = float(obj["resolution_m"])
        origin = (float(obj["origin_m"][0]), float(obj["origin_m"][1]))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise PayloadError(f"bad map payload: {exc}") from None
    n = width * height
    if width <= 0 or height <= 0 or len(raw) != (n + 7) // 8:
        raise PayloadError(f"map data holds {len(raw)} bytes, "
                           f"{width}x{height} needs {(n + 7) // 8}")
    bits = np.unpackbits(np.frombuffer(raw, dtype=np.uint8), count=n, bitorder="big")
    return bits.reshape(height, width).astype(bool), resolution, origin


# --- events -------------------------------------------------------------------------------
#: event kinds the companion emits (others are allowed)
EVENT_KINDS = ("started", "mission_uploaded", "replanned", "hold", "goal_reached",
               "goal_received", "goal_rejected", "unreachable")


def event_payload(sysid: int, kind: str, seq: int, time_unix_s: float, **fields) -> dict:
    """`planner/events`: {"kind": str, "seq": n (per session, from 1), ...fields}.

    E.g. kind "hold" with reason="telemetry stale", "goal_rejected" with reason=..., payload=...
    """
    if not isinstance(kind, str) or not kind:
        raise ValueError("event kind must be a non-empty string")
    out = _header(sysid, time_unix_s)
    reserved = set(out) | {"kind", "seq"}
    clash = reserved & set(fields)
    if clash:
        raise ValueError(f"event fields may not override {sorted(clash)}")
    out.update(kind=kind, seq=int(seq))
    out.update(fields)
    return out


# --- goal ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Goal:
    """A goal received on `rover/<sysid>/goal`, in ENU metres around home.

    `lat_deg`/`lon_deg` are set when it was sent as lat/lon (then x_m/y_m are converted).
    """

    x_m: float
    y_m: float
    lat_deg: float | None = None
    lon_deg: float | None = None


def _finite(obj: dict, name: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    v = obj[name]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PayloadError(f"'{name}' must be a number, got {type(v).__name__}")
    v = float(v)
    if not math.isfinite(v):
        raise PayloadError(f"'{name}' is not finite")
    if not lo <= v <= hi:
        raise PayloadError(f"'{name}' = {v} out of range [{lo}, {hi}]")
    return v


def parse_goal(payload: bytes | str, home_latlon=None, max_range_m: float = 100_000.0) -> Goal:
    """Validate a goal payload: {"schema":1,"x_m","y_m"} or {"schema":1,"lat_deg","lon_deg"}.

    Raises `PayloadError` naming why: not JSON, wrong schema, both or neither form, a
    non-number or non-finite coordinate, lat/lon out of range, lat/lon with no home known
    yet, farther than `max_range_m` from home, unknown fields, or larger than MAX_GOAL_BYTES.
    """
    if len(payload) > MAX_GOAL_BYTES:
        raise PayloadError(f"payload of {len(payload)} bytes exceeds {MAX_GOAL_BYTES}")
    obj = loads(payload)
    unknown = set(obj) - {"schema", "x_m", "y_m", "lat_deg", "lon_deg"}
    if unknown:
        raise PayloadError(f"unknown fields {sorted(unknown)}")
    has_xy = "x_m" in obj or "y_m" in obj
    has_ll = "lat_deg" in obj or "lon_deg" in obj
    if has_xy and has_ll:
        raise PayloadError("give either x_m/y_m or lat_deg/lon_deg, not both")
    if not (has_xy or has_ll):
        raise PayloadError("missing x_m/y_m or lat_deg/lon_deg")
    try:
        if has_xy:
            x_m = _finite(obj, "x_m", -max_range_m, max_range_m)
            y_m = _finite(obj, "y_m", -max_range_m, max_range_m)
            return Goal(x_m, y_m)
        lat = _finite(obj, "lat_deg", -90.0, 90.0)
        lon = _finite(obj, "lon_deg", -180.0, 180.0)
    except KeyError as exc:
        raise PayloadError(f"missing {exc.args[0]!r}") from None
    if home_latlon is None:
        raise PayloadError("lat/lon goal but the home position is not known yet")
    (x_m, y_m), = latlon_to_enu([[lat, lon]], home_latlon)
    if math.hypot(x_m, y_m) > max_range_m:
        raise PayloadError(f"goal is {math.hypot(x_m, y_m):.0f} m from home "
                           f"(max {max_range_m:.0f})")
    return Goal(x_m, y_m, lat, lon)


# --- obstacles ----------------------------------------------------------------------------
def obstacles_payload(sysid: int, obstacles: Iterable[dict], time_unix_s: float,
                      home_latlon) -> dict:
    """`planner/obstacles`: the obstacles this rover has seen, in a frame any rover can use.

    Each input obstacle: {"x_m", "y_m" (our ENU), "radius_m", "seen_unix_s" (unix time it
    was last seen)[, "vx_mps", "vy_mps"]}. Output adds "lat_deg"/"lon_deg" via `home_latlon`
    (lat, lon[, alt]) and a "home" {lat_deg, lon_deg, alt_m}. At most MAX_OBSTACLES, in the
    order given.
    """
    lat0, lon0, alt0 = _home3(home_latlon)
    obs = list(obstacles)[:MAX_OBSTACLES]
    xy = [[float(o["x_m"]), float(o["y_m"])] for o in obs]
    ll = enu_to_latlon(xy, (lat0, lon0, alt0)) if xy else []
    items = []
    for o, (lat, lon) in zip(obs, ll):
        item = {"lat_deg": lat, "lon_deg": lon, "x_m": float(o["x_m"]), "y_m": float(o["y_m"]),
                "radius_m": float(o["radius_m"]), "seen_unix_s": float(o["seen_unix_s"])}
        for extra in ("vx_mps", "vy_mps"):
            if extra in o:
                item[extra] = float(o[extra])
        items.append(item)
    out = _header(sysid, time_unix_s)
    out.update(home={"lat_deg": lat0, "lon_deg": lon0, "alt_m": alt0}, obstacles=items)
    return out


def parse_obstacles(payload: bytes | str) -> dict:
    """Validate an obstacles payload; returns it with the obstacles list checked.

    Raises `PayloadError` when the header or any obstacle lacks a finite lat_deg, lon_deg,
    radius_m (>= 0) or seen_unix_s.
    """
    obj = loads(payload)
    sysid = obj.get("sysid")
    if isinstance(sysid, bool) or not isinstance(sysid, int):
        raise PayloadError("'sysid' must be an integer")
    items = obj.get("obstacles")
    if not isinstance(items, list):
        raise PayloadError("'obstacles' must be a list")
    home = obj.get("home")
    if not isinstance(home, dict):
        raise PayloadError("'home' must be an object")
    try:
        _finite(home, "alt_m")
        for o in items:
            if not isinstance(o, dict):
                raise PayloadError("each obstacle must be an object")
            _finite(o, "lat_deg", -90.0, 90.0)
            _finite(o, "lon_deg", -180.0, 180.0)
            _finite(o, "radius_m", 0.0)
            _finite(o, "seen_unix_s")
    except KeyError as exc:
        raise PayloadError(f"missing {exc.args[0]!r}") from None
    return obj

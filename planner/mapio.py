"""Map file readers behind `GridMap.load`: MovingAI `.map`, ASCII `.txt`, ROS `.yaml`+`.pgm`,
world `.toml`.

Row conventions: MovingAI and ASCII grids keep row = line index (so MovingAI `.scen`
coordinates apply unchanged); ROS images are flipped so row 0 is the southern edge (the image's
row 0 is north). World files are ENU with row 0 at y = 0 (south).
Every malformed input raises `MapFormatError` naming the file and the line or field.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from planner.errors import MapFormatError
from planner.grid import GridMap

UNKNOWN_CHOICES = ("blocked", "free")
MOVINGAI_PASSABLE = frozenset(".GS")


def load_map(path: Path, unknown: str = "blocked") -> GridMap:
    """Read the map file at `path` (format chosen by suffix) into a `GridMap`.

    `unknown` ("blocked" or "free") decides what ROS unknown cells become; they are kept as
    `grid.unknown`. Raises `FileNotFoundError` for a missing file, `MapFormatError` for a
    malformed or unsupported one.
    """
    path = Path(path)
    if unknown not in UNKNOWN_CHOICES:
        raise ValueError(f"unknown must be one of {UNKNOWN_CHOICES}, got {unknown!r}")
    if not path.is_file():
        raise FileNotFoundError(f"map file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".map":
        return load_movingai(path)
    if suffix == ".txt":
        return load_ascii(path)
    if suffix in (".yaml", ".yml"):
        return load_ros(path, unknown=unknown)
    if suffix == ".toml":
        return load_world(path, unknown=unknown)
    raise MapFormatError(f"{path}: unsupported map format {suffix!r} "
                         "(expected .map, .txt, .yaml or .toml)")


def _read_text(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise MapFormatError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


# --- MovingAI -------------------------------------------------------------------------------
def load_movingai(path: Path) -> GridMap:
    """MovingAI `.map` (`type octile`, `height H`, `width W`, `map`, then H rows).

    Passable: `.`, `G`, `S`; anything else is blocked. Row = line index after the header.
    """
    lines = _read_text(path)
    header: dict[str, str] = {}
    i = 0
    while i < len(lines):
        text = lines[i].strip()
        i += 1
        if not text:
            continue
        if text.lower() == "map":
            break
        key, _, value = text.partition(" ")
        if key.lower() not in ("type", "height", "width"):
            raise MapFormatError(f"{path}: line {i}: unexpected header line {text!r}")
        header[key.lower()] = value.strip()
    else:
        raise MapFormatError(f"{path}: line {i}: no 'map' line ending the header")
    dims = {}
    for key in ("height", "width"):
        if key not in header:
            raise MapFormatError(f"{path}: header field '{key}' is missing")
        try:
            dims[key] = int(header[key])
        except ValueError:
            raise MapFormatError(f"{path}: header field '{key}' is not an integer: "
                                 f"{header[key]!r}") from None
        if dims[key] <= 0:
            raise MapFormatError(f"{path}: header field '{key}' must be positive, got {dims[key]}")
    h, w = dims["height"], dims["width"]
    rows = lines[i:i + h]
    if len(rows) < h:
        raise MapFormatError(f"{path}: line {i + len(rows) + 1}: expected {h} map rows, "
                             f"found {len(rows)}")
    for k, row in enumerate(rows):
        if len(row) != w:
            raise MapFormatError(f"{path}: line {i + k + 1}: map row has {len(row)} "
                                 f"characters, expected width {w}")
    for k, extra in enumerate(lines[i + h:]):
        if extra.strip():
            raise MapFormatError(f"{path}: line {i + h + k + 1}: text after the last map row")
    chars = np.array([list(r) for r in rows])
    occupied = ~np.isin(chars, list(MOVINGAI_PASSABLE))
    return GridMap(occupied)


# --- ASCII ----------------------------------------------------------------------------------
def load_ascii(path: Path) -> GridMap:
    """Plain ASCII grid: `#` or `@` blocked, `.` free, one row per line, row = line index.

    Trailing blank lines are ignored; every row must have the same width.
    """
    lines = _read_text(path)
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MapFormatError(f"{path}: line 1: empty grid")
    w = len(lines[0])
    for k, row in enumerate(lines):
        if len(row) != w or w == 0:
            raise MapFormatError(f"{path}: line {k + 1}: row has {len(row)} characters, "
                                 f"expected {w}")
        bad = set(row) - {"#", "@", "."}
        if bad:
            raise MapFormatError(f"{path}: line {k + 1}: unexpected character "
                                 f"{sorted(bad)[0]!r} (use '#' or '@' blocked, '.' free)")
    chars = np.array([list(r) for r in lines])
    return GridMap(chars != ".")


# --- ROS map_server ---------------------------------------------------------------------------
def _parse_simple_yaml(path: Path) -> dict[str, object]:
    """The flat `key: value` subset of YAML that map_server files use (lists as [a, b, c])."""
    out: dict[str, object] = {}
    for n, raw in enumerate(_read_text(path), start=1):
        text = raw.split("#", 1)[0].strip()
        if not text:
            continue
        key, sep, value = text.partition(":")
        if not sep or not key.strip():
            raise MapFormatError(f"{path}: line {n}: expected 'key: value', got {raw.strip()!r}")
        key, value = key.strip(), value.strip()
        if value.startswith("["):
            if not value.endswith("]"):
                raise MapFormatError(f"{path}: line {n}: field '{key}': unterminated list")
            items = [v.strip() for v in value[1:-1].split(",") if v.strip()]
            try:
                out[key] = [float(v) for v in items]
            except ValueError:
                raise MapFormatError(f"{path}: line {n}: field '{key}': list of numbers "
                                     f"expected, got {value!r}") from None
        else:
            if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
                value = value[1:-1]
            out[key] = value
        out[f"__line_{key}"] = n
    return out


def _yaml_float(data: dict, key: str, path: Path, default=None) -> float:
    if key not in data:
        if default is None:
            raise MapFormatError(f"{path}: field '{key}' is missing")
        return default
    try:
        value = float(data[key])  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise MapFormatError(f"{path}: line {data.get(f'__line_{key}', '?')}: field '{key}' "
                             f"is not a number: {data[key]!r}") from None
    if not math.isfinite(value):
        raise MapFormatError(f"{path}: line {data.get(f'__line_{key}', '?')}: field '{key}' "
                             "must be finite")
    return value


def read_pgm(path: Path) -> tuple[np.ndarray, int]:
    """Read a binary (P5) or ASCII (P2) PGM: (pixel values as floats, image rows; maxval)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MapFormatError(f"{path}: image file not found") from None
    tokens: list[bytes] = []
    i = 0
    n = len(data)
    while len(tokens) < 4:
        while i < n and data[i:i + 1].isspace():
            i += 1
        if i < n and data[i:i + 1] == b"#":
            while i < n and data[i:i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        if i >= n:
            raise MapFormatError(f"{path}: header: truncated PGM header")
        j = i
        while j < n and not data[j:j + 1].isspace() and data[j:j + 1] != b"#":
            j += 1
        tokens.append(data[i:j])
        i = j
    magic = tokens[0]
    if magic not in (b"P5", b"P2"):
        raise MapFormatError(f"{path}: header: magic {magic!r} is not a P5 or P2 PGM")
    try:
        width, height, maxval = (int(t) for t in tokens[1:4])
    except ValueError:
        raise MapFormatError(f"{path}: header: width/height/maxval are not integers") from None
    if width <= 0 or height <= 0 or not (0 < maxval < 65536):
        raise MapFormatError(f"{path}: header: bad size {width}x{height} or maxval {maxval}")
    count = width * height
    if magic == b"P5":
        i += 1  # exactly one whitespace byte after maxval
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")
        raw = data[i:i + count * dtype.itemsize]
        if len(raw) < count * dtype.itemsize:
            raise MapFormatError(f"{path}: pixel data: expected {count} pixels, file is truncated")
        pixels = np.frombuffer(raw, dtype=dtype).astype(float)
    else:
        body = data[i:].split()
        if len(body) < count:
            raise MapFormatError(f"{path}: pixel data: expected {count} pixels, found {len(body)}")
        try:
            pixels = np.array([int(v) for v in body[:count]], dtype=float)
        except ValueError:
            raise MapFormatError(f"{path}: pixel data: non-integer pixel value") from None
    if pixels.max(initial=0) > maxval:
        raise MapFormatError(f"{path}: pixel data: value above maxval {maxval}")
    return pixels.reshape(height, width), maxval


def load_ros(path: Path, unknown: str = "blocked") -> GridMap:
    """ROS map_server `.yaml` with its `.pgm` image (P5 or P2).

    Occupancy p = (maxval - value) / maxval (or value / maxval with `negate: 1`);
    p > occupied_thresh is occupied, p < free_thresh is free, anything between is unknown
    (`mode: trinary`, the default, and `mode: scale`, which only differs in the costs it would
    give the in-between cells). `mode: raw` reads the pixel as an occupancy percentage
    (0..100, negate ignored, as map_server does; above 100 is unknown). The image's
    row 0 is north, so rows are flipped to make row 0 the southern edge. `origin` [x, y, yaw]
    places the lower-left corner (yaw must be 0).
    """
    data = _parse_simple_yaml(path)
    if "image" not in data:
        raise MapFormatError(f"{path}: field 'image' is missing")
    resolution = _yaml_float(data, "resolution", path)
    if resolution <= 0:
        raise MapFormatError(f"{path}: line {data['__line_resolution']}: field 'resolution' "
                             "must be positive")
    origin = data.get("origin", [0.0, 0.0, 0.0])
    if not isinstance(origin, list) or len(origin) not in (2, 3):
        raise MapFormatError(f"{path}: line {data.get('__line_origin', '?')}: field 'origin' "
                             "must be [x, y, yaw]")
    if len(origin) == 3 and abs(origin[2]) > 1e-9:
        raise MapFormatError(f"{path}: line {data['__line_origin']}: field 'origin': a "
                             "rotated map (yaw != 0) is not supported")
    occ_t = _yaml_float(data, "occupied_thresh", path, default=0.65)
    free_t = _yaml_float(data, "free_thresh", path, default=0.196)
    if not (0 <= free_t <= occ_t <= 1):
        raise MapFormatError(f"{path}: fields 'free_thresh'/'occupied_thresh' must satisfy "
                             f"0 <= free_thresh <= occupied_thresh <= 1, got {free_t}, {occ_t}")
    negate_raw = str(data.get("negate", "0")).strip().lower()
    if negate_raw not in ("0", "1", "true", "false"):
        raise MapFormatError(f"{path}: line {data.get('__line_negate', '?')}: field 'negate' "
                             f"must be 0 or 1, got {negate_raw!r}")
    negate = negate_raw in ("1", "true")
    mode = str(data.get("mode", "trinary")).strip().lower()
    if mode not in ("trinary", "scale", "raw"):
        raise MapFormatError(f"{path}: line {data.get('__line_mode', '?')}: field 'mode' must "
                             f"be trinary, scale or raw, got {mode!r}")
    image = path.parent / str(data["image"])
    if not image.is_file():
        raise MapFormatError(f"{path}: line {data['__line_image']}: field 'image': file "
                             f"{image} not found")
    pixels, maxval = read_pgm(image)
    if mode == "raw":
        p = pixels / 100.0
        occupied = (p > occ_t) & (p <= 1.0)
        unknown_mask = ~occupied & ~(p < free_t)
    else:
        value = pixels / maxval
        p = value if negate else 1.0 - value
        occupied = p > occ_t
        unknown_mask = ~occupied & ~(p < free_t)
    occupied = occupied | unknown_mask if unknown == "blocked" else occupied
    return GridMap(occupied[::-1], resolution=resolution,
                   origin=(float(origin[0]), float(origin[1])),
                   unknown=unknown_mask[::-1])


# --- world TOML -------------------------------------------------------------------------------
_WORLD_KEYS = {
    "world": {"size_m", "resolution_m", "map"},
    "home": {"lat_deg", "lon_deg", "alt_m"},
    "rover": {"x_m", "y_m", "yaw_deg", "radius_m", "max_speed_mps"},
    "goal": {"x_m", "y_m", "tolerance_m"},
    "obstacle": {"kind", "x_m", "y_m", "radius_m", "width_m", "height_m"},
    "mover": {"x_m", "y_m", "radius_m", "vx_mps", "vy_mps"},
    "random_movers": {"count", "seed", "radius_m", "speed_mps"},
    "fence": {"polygon_m"},   # sitl_mock's optional geofence (served over MAVLink, not rastered)
}


def _num(table: dict, key: str, where: str, path: Path, default=None) -> float:
    if key not in table:
        if default is None:
            raise MapFormatError(f"{path}: field '{where}.{key}' is missing")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MapFormatError(f"{path}: field '{where}.{key}' must be a finite number, got {v!r}")
    return float(v)


def _check_keys(table, section: str, path: Path) -> None:
    if not isinstance(table, dict):
        raise MapFormatError(f"{path}: field '{section}' must be a table")
    for key in table:
        if key not in _WORLD_KEYS[section]:
            raise MapFormatError(f"{path}: unknown key '{section}.{key}'")


def load_world(path: Path, unknown: str = "blocked") -> GridMap:
    """World `.toml` (DESIGN.md "World files"): the area `size_m` rastered at `resolution_m`.

    Static obstacles (circles, axis-aligned boxes) block every cell whose centre lies inside
    them; an optional `map` grid file (relative to the TOML's folder) is laid at the origin,
    its cells resampled by nearest neighbour onto the world raster (its own `origin`, e.g. a
    ROS map's, is honoured: the map's frame is the world's; MovingAI and ASCII grids have
    origin (0, 0) and 1 m cells, their line 0 at y = 0). Movers are ignored.
    The map edge is the border (no extra fence cells). Unknown keys are an error.
    """
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise MapFormatError(f"{path}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise MapFormatError(f"{path}: not UTF-8 text ({exc.reason})") from None
    for section in doc:
        if section not in _WORLD_KEYS:
            raise MapFormatError(f"{path}: unknown key '{section}'")
    for section in ("world", "home", "rover", "goal", "random_movers"):
        if section in doc:
            _check_keys(doc[section], section, path)
    for section in ("obstacle", "mover"):
        items = doc.get(section, [])
        if not isinstance(items, list):
            raise MapFormatError(f"{path}: field '{section}' must be an array of tables ([[{section}]])")
        for k, item in enumerate(items):
            _check_keys(item, section, path)
    world = doc.get("world")
    if world is None:
        raise MapFormatError(f"{path}: field 'world' is missing")
    size = world.get("size_m")
    if (not isinstance(size, list) or len(size) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in size)
            or not all(math.isfinite(v) and v > 0 for v in size)):
        raise MapFormatError(f"{path}: field 'world.size_m' must be [x_m, y_m] > 0, got {size!r}")
    res = _num(world, "resolution_m", "world", path)
    if res <= 0:
        raise MapFormatError(f"{path}: field 'world.resolution_m' must be positive, got {res}")
    cols, rows = int(round(size[0] / res)), int(round(size[1] / res))
    if cols < 1 or rows < 1:
        raise MapFormatError(f"{path}: field 'world.size_m' is smaller than one cell")
    occ = np.zeros((rows, cols), dtype=bool)
    unk = np.zeros((rows, cols), dtype=bool)
    xc = (np.arange(cols) + 0.5) * res
    yc = (np.arange(rows) + 0.5) * res
    if "map" in world:
        ref = world["map"]
        if not isinstance(ref, str):
            raise MapFormatError(f"{path}: field 'world.map' must be a file name")
        sub_path = path.parent / ref
        if not sub_path.is_file():
            raise MapFormatError(f"{path}: field 'world.map': file {sub_path} not found")
        if sub_path.suffix.lower() == ".toml":
            raise MapFormatError(f"{path}: field 'world.map': a world file cannot nest another")
        sub = load_map(sub_path, unknown=unknown)
        # nearest source cell of each world cell centre (sub grid placed at the world origin)
        sx = np.floor((xc - sub.origin[0]) / sub.resolution).astype(int)
        sy = np.floor((yc - sub.origin[1]) / sub.resolution).astype(int)
        inx = (sx >= 0) & (sx < sub.width)
        iny = (sy >= 0) & (sy < sub.height)
        yy, xx = np.meshgrid(np.where(iny)[0], np.where(inx)[0], indexing="ij")
        occ[yy, xx] = sub.occupied[sy[yy], sx[xx]]
        if sub.unknown is not None:
            unk[yy, xx] = sub.unknown[sy[yy], sx[xx]]
    ys, xs = np.meshgrid(yc, xc, indexing="ij")
    for k, ob in enumerate(doc.get("obstacle", [])):
        where = f"obstacle[{k}]"
        kind = ob.get("kind")
        x = _num(ob, "x_m", where, path)
        y = _num(ob, "y_m", where, path)
        if kind == "circle":
            r = _num(ob, "radius_m", where, path)
            if r <= 0:
                raise MapFormatError(f"{path}: field '{where}.radius_m' must be positive")
            occ |= (xs - x) ** 2 + (ys - y) ** 2 <= r * r
        elif kind == "box":
            bw = _num(ob, "width_m", where, path)
            bh = _num(ob, "height_m", where, path)
            if bw <= 0 or bh <= 0:
                raise MapFormatError(f"{path}: field '{where}.width_m/height_m' must be positive")
            occ |= (np.abs(xs - x) <= bw / 2) & (np.abs(ys - y) <= bh / 2)
        else:
            raise MapFormatError(f"{path}: field '{where}.kind' must be 'circle' or 'box', "
                                 f"got {kind!r}")
    return GridMap(occ, resolution=res, origin=(0.0, 0.0), unknown=unk if unk.any() else None)

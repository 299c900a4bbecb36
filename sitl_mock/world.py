"""World files: TOML scenarios parsed into frozen dataclasses, their static geometry and raster.

A world is the local ENU frame around home (metres, x east, y north, origin = home): a fenced
rectangle `size_m`, static obstacles (circles, axis-aligned boxes, an optional grid file laid at
the origin), moving circles and an optional seeded set of random movers. The format is the
contract in DESIGN.md ("World files"); unknown keys are an error naming the key. One addition,
optional and documented here: a `[fence]` table with `polygon_m = [[x, y], ...]`, an inclusion
fence (ENU metres) that the mock serves over the fence mission protocol.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sitl_mock.geodesy import Home

WORLDS_DIR = Path(__file__).resolve().parent / "worlds"


class WorldError(ValueError):
    """A world file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Circle:
    """A static disc: centre (x_m, y_m), radius_m."""

    x_m: float
    y_m: float
    radius_m: float


@dataclass(frozen=True)
class Box:
    """A static axis-aligned box centred on (x_m, y_m); width_m along x, height_m along y."""

    x_m: float
    y_m: float
    width_m: float
    height_m: float


@dataclass(frozen=True)
class MoverSpec:
    """A moving disc's initial state: centre (x_m, y_m), radius_m, velocity (vx_mps, vy_mps)."""

    x_m: float
    y_m: float
    radius_m: float
    vx_mps: float
    vy_mps: float


@dataclass(frozen=True)
class RandomMovers:
    """`count` movers at seeded random free spots, each moving at speed_mps in a random direction."""

    count: int
    seed: int
    radius_m: float
    speed_mps: float


@dataclass(frozen=True)
class RoverSpec:
    """The rover's start pose (ENU metres, yaw_deg counter-clockwise from east) and its size/speed."""

    x_m: float
    y_m: float
    yaw_deg: float
    radius_m: float
    max_speed_mps: float


@dataclass(frozen=True)
class GoalSpec:
    """The scenario's goal (ENU metres) and the distance within which it counts as reached."""

    x_m: float
    y_m: float
    tolerance_m: float


@dataclass(frozen=True)
class WorldSpec:
    """A parsed world file (all lengths in metres, ENU around home)."""

    name: str
    size_m: tuple[float, float]
    resolution_m: float
    home: Home
    rover: RoverSpec
    goal: GoalSpec | None = None
    obstacles: tuple[Circle | Box, ...] = ()
    movers: tuple[MoverSpec, ...] = ()
    random_movers: RandomMovers | None = None
    map_path: Path | None = None
    fence_m: tuple[tuple[float, float], ...] = ()
    source: Path | None = field(default=None, compare=False)


# ---------------------------------------------------------------------------------- parsing
_SCHEMA = {
    "world": ({"size_m"}, {"resolution_m", "map"}),
    "home": ({"lat_deg", "lon_deg"}, {"alt_m"}),
    "rover": ({"x_m", "y_m"}, {"yaw_deg", "radius_m", "max_speed_mps"}),
    "goal": ({"x_m", "y_m"}, {"tolerance_m"}),
    "random_movers": ({"count"}, {"seed", "radius_m", "speed_mps"}),
    "fence": ({"polygon_m"}, set()),
}
_OBSTACLE_KEYS = {"circle": {"kind", "x_m", "y_m", "radius_m"},
                  "box": {"kind", "x_m", "y_m", "width_m", "height_m"}}
_MOVER = ({"x_m", "y_m"}, {"radius_m", "vx_mps", "vy_mps"})


def _check_keys(where: str, table, required: set[str], optional: set[str], src: str) -> None:
    if not isinstance(table, dict):
        raise WorldError(f"{src}: [{where}] must be a table")
    for key in table:
        if key not in required and key not in optional:
            raise WorldError(f"{src}: unknown key '{key}' in [{where}]")
    for key in sorted(required):
        if key not in table:
            raise WorldError(f"{src}: missing key '{key}' in [{where}]")


def _num(table: dict, key: str, where: str, src: str, default=None, positive=False,
         nonneg=False) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise WorldError(f"{src}: '{key}' in [{where}] must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise WorldError(f"{src}: '{key}' in [{where}] must be > 0, got {value}")
    if nonneg and value < 0:
        raise WorldError(f"{src}: '{key}' in [{where}] must be >= 0, got {value}")
    return float(value)


def _pair(value, key: str, where: str, src: str) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise WorldError(f"{src}: '{key}' in [{where}] must be a pair of numbers, got {value!r}")
    return float(value[0]), float(value[1])


def parse_world(text: str, name: str = "world", base_dir: Path | None = None,
                source: Path | None = None) -> WorldSpec:
    """Parse world TOML text into a `WorldSpec`; raises `WorldError` naming the bad key.

    `base_dir` is where a relative `map = ...` is resolved (the TOML file's folder).
    """
    src = str(source) if source else name
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"{src}: not valid TOML: {exc}") from None
    allowed_top = set(_SCHEMA) | {"obstacle", "mover"}
    for key in data:
        if key not in allowed_top:
            raise WorldError(f"{src}: unknown key '{key}'")
    for table in ("world", "home", "rover"):
        if table not in data:
            raise WorldError(f"{src}: missing table [{table}]")
    for table, (req, opt) in _SCHEMA.items():
        if table in data:
            _check_keys(table, data[table], req, opt, src)

    w = data["world"]
    size = _pair(w["size_m"], "size_m", "world", src)
    if size[0] <= 0 or size[1] <= 0:
        raise WorldError(f"{src}: 'size_m' in [world] must be positive, got {list(size)}")
    resolution = _num(w, "resolution_m", "world", src, default=0.25, positive=True)
    map_path = None
    if "map" in w:
        if not isinstance(w["map"], str):
            raise WorldError(f"{src}: 'map' in [world] must be a string path")
        map_path = Path(w["map"])
        if not map_path.is_absolute():
            map_path = (base_dir or Path.cwd()) / map_path
        if not map_path.exists():
            raise WorldError(f"{src}: map file '{w['map']}' not found (looked at {map_path})")

    h = data["home"]
    lat = _num(h, "lat_deg", "home", src)
    lon = _num(h, "lon_deg", "home", src)
    if not -90 <= lat <= 90 or not -180 <= lon <= 180:
        raise WorldError(f"{src}: [home] lat_deg/lon_deg out of range")
    home = Home(lat, lon, _num(h, "alt_m", "home", src, default=0.0))

    r = data["rover"]
    rover = RoverSpec(_num(r, "x_m", "rover", src), _num(r, "y_m", "rover", src),
                      _num(r, "yaw_deg", "rover", src, default=0.0),
                      _num(r, "radius_m", "rover", src, default=0.3, positive=True),
                      _num(r, "max_speed_mps", "rover", src, default=2.0, positive=True))
    if not (0 <= rover.x_m <= size[0] and 0 <= rover.y_m <= size[1]):
        raise WorldError(f"{src}: rover start ({rover.x_m}, {rover.y_m}) is outside the world")

    goal = None
    if "goal" in data:
        g = data["goal"]
        goal = GoalSpec(_num(g, "x_m", "goal", src), _num(g, "y_m", "goal", src),
                        _num(g, "tolerance_m", "goal", src, default=0.75, positive=True))

    obstacles: list[Circle | Box] = []
    raw_obs = data.get("obstacle", [])
    if not isinstance(raw_obs, list):
        raise WorldError(f"{src}: 'obstacle' must be an array of tables [[obstacle]]")
    for k, o in enumerate(raw_obs):
        where = f"obstacle {k}"
        if not isinstance(o, dict):
            raise WorldError(f"{src}: [[obstacle]] {k} must be a table")
        kind = o.get("kind")
        if kind not in _OBSTACLE_KEYS:
            raise WorldError(f"{src}: 'kind' in [{where}] must be \"circle\" or \"box\", got {kind!r}")
        _check_keys(where, o, _OBSTACLE_KEYS[kind], set(), src)
        if kind == "circle":
            obstacles.append(Circle(_num(o, "x_m", where, src), _num(o, "y_m", where, src),
                                    _num(o, "radius_m", where, src, positive=True)))
        else:
            obstacles.append(Box(_num(o, "x_m", where, src), _num(o, "y_m", where, src),
                                 _num(o, "width_m", where, src, positive=True),
                                 _num(o, "height_m", where, src, positive=True)))

    movers: list[MoverSpec] = []
    raw_movers = data.get("mover", [])
    if not isinstance(raw_movers, list):
        raise WorldError(f"{src}: 'mover' must be an array of tables [[mover]]")
    for k, m in enumerate(raw_movers):
        where = f"mover {k}"
        _check_keys(where, m, *_MOVER, src)
        movers.append(MoverSpec(_num(m, "x_m", where, src), _num(m, "y_m", where, src),
                                _num(m, "radius_m", where, src, default=0.3, positive=True),
                                _num(m, "vx_mps", where, src, default=0.0),
                                _num(m, "vy_mps", where, src, default=0.0)))

    random_movers = None
    if "random_movers" in data:
        rm = data["random_movers"]
        count = rm["count"]
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise WorldError(f"{src}: 'count' in [random_movers] must be an integer >= 0")
        seed = rm.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise WorldError(f"{src}: 'seed' in [random_movers] must be an integer")
        random_movers = RandomMovers(count, seed,
                                     _num(rm, "radius_m", "random_movers", src, 0.3, positive=True),
                                     _num(rm, "speed_mps", "random_movers", src, 0.3, nonneg=True))

    fence: tuple[tuple[float, float], ...] = ()
    if "fence" in data:
        poly = data["fence"]["polygon_m"]
        if not isinstance(poly, list) or len(poly) < 3:
            raise WorldError(f"{src}: 'polygon_m' in [fence] must list at least 3 [x, y] points")
        fence = tuple(_pair(p, "polygon_m", "fence", src) for p in poly)

    return WorldSpec(name=name, size_m=size, resolution_m=resolution, home=home, rover=rover,
                     goal=goal, obstacles=tuple(obstacles), movers=tuple(movers),
                     random_movers=random_movers, map_path=map_path, fence_m=fence,
                     source=source)


def list_worlds() -> list[str]:
    """Names (file stems) of the worlds bundled in `sitl_mock/worlds/`, sorted."""
    return sorted(p.stem for p in WORLDS_DIR.glob("*.toml"))


def load_world(name_or_file: str | Path) -> WorldSpec:
    """Load a bundled world by name (`paper-fig14`) or any world TOML file by path."""
    path = Path(name_or_file)
    if not path.suffix and not path.exists():
        path = WORLDS_DIR / f"{name_or_file}.toml"
        if not path.exists():
            raise WorldError(f"unknown world '{name_or_file}' (bundled: {', '.join(list_worlds())})")
    if not path.exists():
        raise WorldError(f"world file '{name_or_file}' not found")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldError(f"{path}: cannot read: {exc}") from None
    return parse_world(text, name=path.stem, base_dir=path.parent, source=path)


# ---------------------------------------------------------------------------- grid files
_BLOCKED_CHARS = set("@OTW#X1")
_FREE_CHARS = set(".GS0 _-")


def _rows_to_grid(rows: list[str]) -> np.ndarray:
    """Text rows -> occupied[row, col] with row = line index (line 0 at y = 0)."""
    width = max(len(r) for r in rows)
    occ = np.ones((len(rows), width), dtype=bool)
    for i, row in enumerate(rows):
        for j, ch in enumerate(row):
            occ[i, j] = ch not in _FREE_CHARS
    return occ


def read_grid_file(path: Path) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Read a grid map: MovingAI `.map`, ASCII `.txt`, or ROS `.yaml` (+ its `.pgm`).

    Returns (occupied[row, col], metres per cell, ENU origin of cell (0, 0)'s corner), placed
    as `planner`'s loader places them so that `GridMap.load(world.toml)` and the mock agree:
    MovingAI and ASCII grids have 1 m cells at origin (0, 0) with line 0 at y = 0 (row = line,
    as `.scen` coordinates assume); a ROS map keeps its `resolution` and `origin`, its image is
    flipped so row 0 is south, and unknown cells are blocked. Raises `WorldError`.
    """
    src = str(path)
    suffix = path.suffix.lower()
    try:
        if suffix in (".yaml", ".yml"):
            return _read_ros(path)
        if suffix == ".pgm":
            return _read_pgm(path, 0.65, 0.196, False), 1.0, (0.0, 0.0)
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldError(f"{src}: cannot read: {exc}") from None
    if suffix == ".map":
        if len(lines) < 4 or lines[3].strip() != "map":
            raise WorldError(f"{src}: not a MovingAI map (expected 'type/height/width/map' header)")
        header = dict(line.split(None, 1) for line in lines[1:3] if " " in line)
        try:
            h, w = int(header["height"]), int(header["width"])
        except (KeyError, ValueError):
            raise WorldError(f"{src}: bad MovingAI header") from None
        rows = lines[4:4 + h]
        if len(rows) != h or any(len(r) < w for r in rows):
            raise WorldError(f"{src}: expected {h} rows of {w} characters")
        return _rows_to_grid([r[:w] for r in rows]), 1.0, (0.0, 0.0)
    rows = [r.rstrip("\n") for r in lines if r.strip()]
    if not rows:
        raise WorldError(f"{src}: empty grid")
    if all(set(r.split()) <= {"0", "1"} and " " in r.strip() for r in rows):
        rows = ["".join(r.split()) for r in rows]
    return _rows_to_grid(rows), 1.0, (0.0, 0.0)


def _read_pgm(path: Path, occupied_thresh: float, free_thresh: float, negate: bool) -> np.ndarray:
    data = path.read_bytes()
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            while pos < len(data) and data[pos:pos + 1] != b"\n":
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace():
            pos += 1
        tokens.append(data[start:pos])
    magic, w, h, maxval = tokens[0], int(tokens[1]), int(tokens[2]), int(tokens[3])
    pos += 1
    if magic == b"P5":
        dtype = np.uint8 if maxval < 256 else np.dtype(">u2")
        img = np.frombuffer(data, dtype=dtype, count=w * h, offset=pos).reshape(h, w)
    elif magic == b"P2":
        img = np.array(data[pos:].split(), dtype=np.int64)[: w * h].reshape(h, w)
    else:
        raise WorldError(f"{path}: not a PGM image")
    value = img.astype(float) / maxval
    p_occ = value if negate else 1.0 - value
    free = p_occ < free_thresh
    return (~free)[::-1].copy()  # occupied and unknown are blocked; row 0 = south


def _read_ros(path: Path) -> tuple[np.ndarray, float, tuple[float, float]]:
    meta: dict[str, str] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0]
        if ":" in line:
            k, v = line.split(":", 1)
            meta[k.strip()] = v.strip().strip("'\"")
    try:
        image = path.parent / meta["image"]
        resolution = float(meta["resolution"])
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.196))
        negate = meta.get("negate", "0").lower() in ("1", "true")
        origin_txt = meta.get("origin", "[0, 0, 0]").strip("[] ")
        origin = tuple(float(v) for v in origin_txt.split(",")[:2])
    except (KeyError, ValueError) as exc:
        raise WorldError(f"{path}: bad ROS map yaml ({exc})") from None
    return _read_pgm(image, occ_t, free_t, negate), resolution, (origin[0], origin[1])


# --------------------------------------------------------------------------- static field
class StaticWorld:
    """The static part of a world: border, shapes and grid, with distance queries and a raster.

    `raster[row, col]` (True = blocked) has `resolution_m` cells laid from the origin: a cell is
    blocked when its centre lies in a shape or in a blocked grid-file cell (the raster
    `GridMap.load` makes of the same file). Distances use the exact shapes.
    """

    def __init__(self, spec: WorldSpec):
        self.spec = spec
        self.size_m = spec.size_m
        self.resolution_m = spec.resolution_m
        circles = [o for o in spec.obstacles if isinstance(o, Circle)]
        boxes = [o for o in spec.obstacles if isinstance(o, Box)]
        self.circles = np.array([[c.x_m, c.y_m, c.radius_m] for c in circles], float).reshape(-1, 3)
        self.boxes = np.array([[b.x_m - b.width_m / 2, b.y_m - b.height_m / 2,
                                b.x_m + b.width_m / 2, b.y_m + b.height_m / 2] for b in boxes],
                              float).reshape(-1, 4)
        res = spec.resolution_m
        cols = max(1, int(round(spec.size_m[0] / res)))
        rows = max(1, int(round(spec.size_m[1] / res)))
        self.grid_cells = np.zeros((rows, cols), dtype=bool)
        if spec.map_path is not None:
            # nearest map cell of each world cell centre (the map in the world's frame)
            occ, map_res, (ox, oy) = read_grid_file(spec.map_path)
            xs = (np.arange(cols) + 0.5) * res
            ys = (np.arange(rows) + 0.5) * res
            mi = np.floor((xs - ox) / map_res).astype(int)
            mj = np.floor((ys - oy) / map_res).astype(int)
            ok_i = (mi >= 0) & (mi < occ.shape[1])
            ok_j = (mj >= 0) & (mj < occ.shape[0])
            sub = occ[np.clip(mj, 0, occ.shape[0] - 1)][:, np.clip(mi, 0, occ.shape[1] - 1)]
            self.grid_cells = sub & ok_j[:, None] & ok_i[None, :]
        self._circle_list = [tuple(map(float, c)) for c in self.circles]
        self._box_list = [tuple(map(float, b)) for b in self.boxes]
        self.raster = self.grid_cells | self._rasterise_shapes(rows, cols)
        self.raster.setflags(write=False)
        # exact-box distance to grid-file cells: the blocked cells' lower-left corners
        self._cell_boxes = None
        if self.grid_cells.any():
            jj, ii = np.nonzero(self.grid_cells)
            self._cell_boxes = np.stack([ii * res, jj * res, (ii + 1) * res, (jj + 1) * res], 1)

    def _rasterise_shapes(self, rows: int, cols: int) -> np.ndarray:
        """Cells whose centre lies inside a shape (boundary included), as `planner` rasters."""
        res = self.resolution_m
        xc = (np.arange(cols)[None, :] + 0.5) * res
        yc = (np.arange(rows)[:, None] + 0.5) * res
        out = np.zeros((rows, cols), dtype=bool)
        for cx, cy, r in self.circles:
            out |= (xc - cx) ** 2 + (yc - cy) ** 2 <= r * r
        for lx, ly, hx, hy in self.boxes:
            out |= (xc >= lx) & (xc <= hx) & (yc >= ly) & (yc <= hy)
        return out

    def signed_distance(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance from each (x, y) point to the nearest static surface, and the unit normal.

        Returns (dist_m (N,), normal (N, 2)); dist is negative inside an obstacle or outside
        the border; the normal points away from the obstacle (into free space).
        """
        p = np.asarray(points_m, float).reshape(-1, 2)
        n = len(p)
        sx, sy = self.size_m
        # border: four half-planes
        bd = np.stack([p[:, 0], sx - p[:, 0], p[:, 1], sy - p[:, 1]], 1)
        bn = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
        k = np.argmin(bd, 1)
        best = bd[np.arange(n), k]
        normal = bn[k].copy()
        if len(self.circles):
            d = p[:, None, :] - self.circles[None, :, :2]
            r = np.hypot(d[..., 0], d[..., 1])
            sd = r - self.circles[None, :, 2]
            j = np.argmin(sd, 1)
            sdj = sd[np.arange(n), j]
            better = sdj < best
            rj = np.maximum(r[np.arange(n), j], 1e-12)
            nj = d[np.arange(n), j] / rj[:, None]
            best = np.where(better, sdj, best)
            normal = np.where(better[:, None], nj, normal)
        for boxes in (self.boxes, self._cell_boxes):
            if boxes is None or not len(boxes):
                continue
            sdj, nj = _box_sdf(p, boxes)
            better = sdj < best
            best = np.where(better, sdj, best)
            normal = np.where(better[:, None], nj, normal)
        return best, normal

    def _build_field(self) -> None:
        """Sample the signed distance on a fine grid once, for cheap vectorised mover queries."""
        sx, sy = self.size_m
        step = min(0.05, self.resolution_m / 2)
        while (sx / step) * (sy / step) > 400_000:
            step *= 2
        nx, ny = int(math.ceil(sx / step)) + 1, int(math.ceil(sy / step)) + 1
        xs, ys = np.arange(nx) * step, np.arange(ny) * step
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        saved = self._cell_boxes
        self._cell_boxes = None          # grid-file cells go through a distance transform below
        field = np.concatenate([self.signed_distance(pts[k:k + 8192])[0]
                                for k in range(0, len(pts), 8192)]).reshape(ny, nx)
        self._cell_boxes = saved
        if saved is not None:
            from scipy import ndimage

            up = int(round(self.resolution_m / step))
            occ = np.kron(self.grid_cells, np.ones((up, up), bool))
            occ = np.pad(occ, ((0, max(0, ny - occ.shape[0])), (0, max(0, nx - occ.shape[1]))))
            occ = occ[:ny, :nx]
            outside = ndimage.distance_transform_edt(~occ) * step
            inside = ndimage.distance_transform_edt(occ) * step
            field = np.minimum(field, np.where(occ, -inside, outside) - step / 2)
        self._field = field
        self._field_step = step
        gy_, gx_ = np.gradient(field, step)
        norm = np.maximum(np.hypot(gx_, gy_), 1e-9)
        self._field_nx, self._field_ny = gx_ / norm, gy_ / norm

    def field_distance(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Like `signed_distance`, from the precomputed field's nearest sample (within 4 cm)."""
        if not hasattr(self, "_field"):
            self._build_field()
        p = np.asarray(points_m, float).reshape(-1, 2)
        f, step = self._field, self._field_step
        i = np.rint(p[:, 0] / step).astype(np.intp)
        j = np.rint(p[:, 1] / step).astype(np.intp)
        ok = (i >= 0) & (i < f.shape[1]) & (j >= 0) & (j < f.shape[0])
        if ok.all():
            return f[j, i], np.column_stack([self._field_nx[j, i], self._field_ny[j, i]])
        d, normal = self.signed_distance(p)
        d[ok] = f[j[ok], i[ok]]
        return d, normal

    def distance_at(self, x_m: float, y_m: float, window_m: float = 2.0) -> float:
        """Exact signed distance from one point to the nearest static surface (metres).

        Shapes are checked one by one (plain floats: cheaper than arrays for a single point);
        grid-file cells only within `window_m` (farther ones count as `window_m` away).
        """
        sx, sy = self.size_m
        best = min(x_m, sx - x_m, y_m, sy - y_m)
        for cx, cy, r in self._circle_list:
            d = math.hypot(x_m - cx, y_m - cy) - r
            if d < best:
                best = d
        for lx, ly, hx, hy in self._box_list:
            qx = max(lx - x_m, x_m - hx)
            qy = max(ly - y_m, y_m - hy)
            d = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
            if d < best:
                best = d
        if self._cell_boxes is not None and best > -window_m:
            res = self.resolution_m
            w = int(math.ceil(window_m / res))
            i0, j0 = int(x_m // res), int(y_m // res)
            rows, cols = self.grid_cells.shape
            ia, ib = max(i0 - w, 0), min(i0 + w + 1, cols)
            ja, jb = max(j0 - w, 0), min(j0 + w + 1, rows)
            if ia < ib and ja < jb:
                jj, ii = np.nonzero(self.grid_cells[ja:jb, ia:ib])
                if len(ii):
                    lo_x, lo_y = (ii + ia) * res, (jj + ja) * res
                    qx = np.maximum(lo_x - x_m, x_m - (lo_x + res))
                    qy = np.maximum(lo_y - y_m, y_m - (lo_y + res))
                    d = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + \
                        np.minimum(np.maximum(qx, qy), 0)
                    best = min(best, float(d.min()))
        return best

    def is_free_disc(self, x_m: float, y_m: float, radius_m: float) -> bool:
        """True when a disc of radius_m at (x_m, y_m) touches no static obstacle nor the border."""
        d, _ = self.signed_distance(np.array([[x_m, y_m]]))
        return bool(d[0] >= radius_m)


def _box_sdf(p: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of points (N,2) to the nearest of boxes (M,4: lx, ly, hx, hy) + normal."""
    lo = boxes[None, :, :2]
    hi = boxes[None, :, 2:]
    c = (lo + hi) / 2
    half = (hi - lo) / 2
    q = np.abs(p[:, None, :] - c) - half                 # (N, M, 2)
    outside = np.hypot(np.maximum(q[..., 0], 0), np.maximum(q[..., 1], 0))
    inside = np.minimum(np.maximum(q[..., 0], q[..., 1]), 0.0)
    sd = outside + inside
    n = len(p)
    j = np.argmin(sd, 1)
    idx = np.arange(n)
    sdj = sd[idx, j]
    pj = p
    closest = np.clip(pj, lo[0, j], hi[0, j])
    diff = pj - closest
    dist = np.hypot(diff[:, 0], diff[:, 1])
    qj = q[idx, j]
    sign = np.sign(pj - c[0, j])
    sign[sign == 0] = 1.0
    axis_x = qj[:, 0] >= qj[:, 1]
    inner = np.where(axis_x[:, None], np.stack([sign[:, 0], np.zeros(n)], 1),
                     np.stack([np.zeros(n), sign[:, 1]], 1))
    normal = np.where((dist > 1e-12)[:, None], diff / np.maximum(dist, 1e-12)[:, None], inner)
    return sdj, normal


def place_random_movers(static: StaticWorld, spec: RandomMovers, avoid: list[tuple[float, float]],
                        existing: list[MoverSpec], seed: int | None = None) -> list[MoverSpec]:
    """Seeded random movers at free spots >= 1.5 m from each point in `avoid` (rover start, goal).

    Each mover keeps clear of static obstacles, the border and the other movers, and moves at
    `spec.speed_mps` in a random direction. `seed` overrides the world's seed when given.
    """
    rng = np.random.default_rng(spec.seed if seed is None else seed)
    out: list[MoverSpec] = []
    sx, sy = static.size_m
    r = spec.radius_m
    placed = [(m.x_m, m.y_m, m.radius_m) for m in existing]
    for _ in range(spec.count):
        for _attempt in range(2000):
            x = float(rng.uniform(r, sx - r))
            y = float(rng.uniform(r, sy - r))
            if any(math.hypot(x - ax, y - ay) < 1.5 + r for ax, ay in avoid):
                continue
            if any(math.hypot(x - px, y - py) < r + pr + 0.1 for px, py, pr in placed):
                continue
            if not static.is_free_disc(x, y, r + 0.05):
                continue
            break
        else:
            raise WorldError(f"{static.spec.name}: no free spot left for random mover {len(out)}")
        heading = float(rng.uniform(0, 2 * math.pi))
        out.append(MoverSpec(x, y, r, spec.speed_mps * math.cos(heading),
                             spec.speed_mps * math.sin(heading)))
        placed.append((x, y, r))
    return out

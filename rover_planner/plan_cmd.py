"""`rover-planner plan`: plan one path on a map file, print it (or JSON), optionally draw it.

Exit 0 when a path is found, 1 when none exists, 2 on bad input (one line on stderr).
`--wpl FILE --home LAT,LON[,ALT]` also writes the path as a QGC WPL 110 mission (cells ->
ENU metres with the map's placement -> lat/lon around home), readable by MAVProxy,
QGroundControl and `rover-planner sim --mission FILE`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import planner
from planner import GridMap, MapFormatError, PlanningError


def _point(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y (two numbers), got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"coordinates must be finite, got {text!r}")
    return x, y


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of `plan` (the CLI contract of DESIGN.md)."""
    parser.add_argument("--map", required=True, metavar="FILE",
                        help="map file: MovingAI .map, ASCII .txt, ROS .yaml(+.pgm), world .toml")
    parser.add_argument("--start", required=True, type=_point, metavar="X,Y",
                        help="start in cell coordinates (x = column, y = row)")
    parser.add_argument("--goal", required=True, type=_point, metavar="X,Y",
                        help="goal in cell coordinates")
    parser.add_argument("--algorithm", default="astar", choices=planner.algorithm_names(),
                        metavar="NAME",
                        help="one of: " + ", ".join(planner.algorithm_names()) + " (default astar)")
    parser.add_argument("--json", action="store_true",
                        help="print the result as one JSON object on stdout")
    parser.add_argument("--png", metavar="FILE", default=None, help="draw map and path to FILE")
    parser.add_argument("--obstacles", metavar="FILE", default=None,
                        help="JSON list of dynamic circles [x, y, r] or [x, y, r, vx, vy] in cells")
    parser.add_argument("--seed", type=int, default=None, help="seed of the random planners")
    parser.add_argument("--wpl", metavar="FILE", default=None,
                        help="write the path as a QGC WPL 110 waypoint file (needs --home)")
    parser.add_argument("--home", metavar="LAT,LON[,ALT]", default=None,
                        help="home (the map's ENU origin) in degrees and metres AMSL, for --wpl")


def _home(text: str):
    from companion.geodesy import Home
    from rover_planner.cli import CliError

    parts = text.split(",")
    try:
        if len(parts) not in (2, 3):
            raise ValueError("expected LAT,LON or LAT,LON,ALT")
        return Home(*(float(p) for p in parts))
    except ValueError as exc:
        raise CliError(f"--home {text!r}: {exc}") from None


def write_wpl_route(path: Path, grid: GridMap, path_cells, home, simplify_tol_m: float = 0.05):
    """Write a planned path (cell coordinates) as a waypoint file: item 0 = home, then the
    path simplified within `simplify_tol_m` metres (Douglas-Peucker), start point included."""
    from companion.geodesy import enu_to_geodetic
    from companion.routing import simplify
    from companion.wpl import route_items, write_wpl

    pts_m = simplify(grid.cells_to_world(path_cells), simplify_tol_m)
    latlon = [enu_to_geodetic(float(x), float(y), home) for x, y in pts_m]
    write_wpl(path, route_items((home.lat_deg, home.lon_deg, home.alt_m), latlon))
    return len(latlon)


def _load_obstacles(path_text: str) -> list[list[float]]:
    from rover_planner.cli import CliError

    path = Path(path_text)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CliError(f"obstacles file not found: {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CliError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, list):
        raise CliError(f"{path}: expected a JSON list of [x, y, r] or [x, y, r, vx, vy]")
    out = []
    for k, item in enumerate(data):
        if (not isinstance(item, list) or len(item) not in (3, 5)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in item)
                or not all(math.isfinite(v) for v in item)):
            raise CliError(f"{path}: item {k} must be [x, y, r] or [x, y, r, vx, vy] numbers")
        if item[2] <= 0:
            raise CliError(f"{path}: item {k}: radius must be positive")
        out.append([float(v) for v in item])
    return out


def draw_png(grid: GridMap, result, start, goal, path_png: Path, obstacles=()) -> None:
    """Draw the grid (blocked black), the path and start/goal to `path_png` (matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6 * grid.height / max(grid.width, 1) + 0.5))
    ax.imshow(grid.occupied, cmap="gray_r", origin="lower", interpolation="nearest",
              extent=(-0.5, grid.width - 0.5, -0.5, grid.height - 0.5))
    for ob in obstacles:
        ax.add_patch(plt.Circle((ob[0], ob[1]), ob[2], color="gold", alpha=0.7))
    if result.found and len(result.path):
        ax.plot(result.path[:, 0], result.path[:, 1], "-", color="tab:blue", lw=1.5,
                label=f"{result.algorithm} ({result.length:.2f} cells)")
    ax.plot(*start, "o", color="tab:green", label="start")
    ax.plot(*goal, "*", color="tab:red", ms=12, label="goal")
    ax.set_xlabel("x (cells)")
    ax.set_ylabel("y (cells)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("path found" if result.found else "no path")
    fig.tight_layout()
    fig.savefig(path_png, dpi=120)
    plt.close(fig)


def _report(result, as_json: bool) -> None:
    """Write the result to stdout: one JSON object, or a summary line and the path."""
    if as_json:
        sys.stdout.write(json.dumps(result.to_dict()) + "\n")
    else:
        if result.found:
            sys.stdout.write(f"{result.algorithm}: path found, length {result.length:.4f} cells, "
                             f"{len(result.path)} points, {result.expanded} expanded, "
                             f"{result.computed} computed, {result.elapsed_s * 1e3:.2f} ms\n")
            sys.stdout.write(" ".join(f"({x:g},{y:g})" for x, y in result.path) + "\n")
        else:
            reason = result.info.get("reason", "no path")
            sys.stdout.write(f"{result.algorithm}: no path ({reason}), {result.expanded} "
                             f"expanded, {result.elapsed_s * 1e3:.2f} ms\n")


def run(args: argparse.Namespace) -> int:
    """Load the map, plan, report; returns 0 (found), 1 (no path); bad input raises CliError."""
    from rover_planner.cli import CliError

    try:
        grid = GridMap.load(args.map)
    except FileNotFoundError:
        raise CliError(f"map file not found: {args.map}") from None
    except (MapFormatError, ValueError, OSError) as exc:
        raise CliError(str(exc).splitlines()[0]) from None
    obstacles = _load_obstacles(args.obstacles) if args.obstacles else []
    if (args.wpl is None) != (args.home is None):
        raise CliError("--wpl and --home go together")
    home = _home(args.home) if args.home else None
    try:
        result = planner.plan(grid, args.start, args.goal, algorithm=args.algorithm,
                              obstacles=obstacles, seed=args.seed)
    except PlanningError as exc:
        raise CliError(str(exc)) from None
    if args.png:
        try:
            draw_png(grid, result, args.start, args.goal, Path(args.png), obstacles)
        except OSError as exc:
            raise CliError(f"cannot write {args.png}: {exc.strerror or exc}") from None
    if args.wpl and result.found:
        try:
            write_wpl_route(Path(args.wpl), grid, result.path, home)
        except OSError as exc:
            raise CliError(f"cannot write {args.wpl}: {exc.strerror or exc}") from None
    try:
        _report(result, args.json)
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. `| head -1`: the reader left; not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return 0 if result.found else 1

"""`rover-planner bench movingai`: our exact searches beside pyastar2d and a heapq A* on the
MovingAI maps, the same queries in one run.

Fairness. pyastar2d 1.1.4 (`astar_path(weights, start, goal, allow_diagonal=True)`) solves an
easier problem than ours: a diagonal step costs the weight of the cell entered (1 here, not
sqrt 2), it cuts corners (no check of the orthogonal neighbours) and its heuristic is the
Chebyshev distance, exact on an empty grid under those rules. (Checked on 1.1.4 and pinned by
a test: it steps diagonally between two blocked cells, and it prefers a two-diagonal zigzag of
cost 2 to a straight pair of steps of cost 2.5.) We give it weights 1.0 (free)
and inf (blocked, never entered), the same start and goal, and time its whole call (its wrapper
flattens the weights each call; ours pads the grid each call: both pay their setup). We report
its path's true length (diagonals sqrt 2) beside the scenario's optimum: it differs because it
optimises another cost (longer where unit diagonals mislead it, shorter where it cuts corners,
as in the 1-wide maze). Ours are timed through `planner.plan`, the public API, validation
included. The target of issue 2 is `astar` within 1.5x of pyastar2d's median on every 512x512
map; `ratio to pyastar2d` is that figure. The heapq reference is the same exact search as
`astar-euclidean` in plain Python. Scenarios run longest first (the hardest); each is timed once.
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path

import numpy as np

from planner import GridMap, plan
from planner.astar import PAPER_PARAMS
from planner.astar_reference import reference_astar

_LOG = logging.getLogger(__name__)

DEFAULT_QUERIES = 10
#: our searches: row label -> (algorithm, params); astar with its default octile heuristic,
#: astar-euclidean the same search with the paper's Euclidean one (the `bench paper` baseline)
OURS = {
    "astar": ("astar", None),
    "astar-euclidean": ("astar", PAPER_PARAMS),
    "jps": ("jps", None),
    "bidirectional-astar": ("bidirectional-astar", None),
}


def find_maps_dir(explicit: str | None) -> Path:
    """The maps directory: `explicit`, else ../shared/maps from the cwd or from the repository."""
    from rover_planner.cli import CliError

    if explicit:
        p = Path(explicit)
        if not p.is_dir():
            raise CliError(f"--maps {explicit}: no such directory")
        return p
    repo = Path(__file__).resolve().parents[1]
    for cand in (Path.cwd() / ".." / "shared" / "maps", repo / ".." / "shared" / "maps",
                 Path.cwd() / "shared" / "maps"):
        if cand.is_dir():
            return cand.resolve()
    raise CliError("MovingAI maps not found in ../shared/maps (from the current directory or the "
                   "repository); pass --maps DIR")


def read_scen(path: Path) -> list[tuple[int, int, int, int, float]]:
    """(start_x, start_y, goal_x, goal_y, optimal_length) of every line of a `.scen` file."""
    out = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        parts = line.split("\t") if "\t" in line else line.split()
        if n == 1 and parts and parts[0] == "version":
            continue
        if len(parts) < 9:
            continue
        out.append((int(parts[4]), int(parts[5]), int(parts[6]), int(parts[7]), float(parts[8])))
    return out


def _polyline_length(rc: np.ndarray) -> float:
    if rc is None or len(rc) < 2:
        return 0.0
    return float(np.hypot(*np.diff(rc.astype(float), axis=0).T).sum())


def first_call_latency_s() -> dict[str, float]:
    """Seconds of the first call of each of our searches in this process (cache load/compile)."""
    grid = GridMap(np.zeros((8, 8), dtype=bool))
    out = {}
    for label, (alg, params) in OURS.items():
        t0 = time.perf_counter()
        plan(grid, (0, 0), (7, 7), algorithm=alg, params=params)
        out[label] = time.perf_counter() - t0
    return out


def collect(maps_dir: Path, queries: int, progress=None) -> list[dict]:
    """Measure every map of `maps_dir`; returns the JSON rows."""
    import pyastar2d

    from rover_planner.benchutil import median, p95

    rows: list[dict] = []
    for alg, sec in first_call_latency_s().items():
        rows.append({"name": f"first-call/{alg}", "first_call_s": sec})
    maps = sorted(p for p in maps_dir.glob("*.map") if p.with_name(p.name + ".scen").is_file())
    for map_path in maps:
        grid = GridMap.load(map_path)
        scen = sorted(read_scen(map_path.with_name(map_path.name + ".scen")),
                      key=lambda r: -r[4])[:queries]
        weights = np.where(grid.occupied, np.inf, 1.0).astype(np.float32)
        times = {k: [] for k in (*OURS, "heapq-reference", "pyastar2d")}
        optimal = {k: 0 for k in (*OURS, "heapq-reference", "pyastar2d")}
        peer_excess = []
        for sx, sy, gx, gy, opt in scen:
            for label, (alg, params) in OURS.items():
                t0 = time.perf_counter()
                r = plan(grid, (sx, sy), (gx, gy), algorithm=alg, params=params)
                times[label].append(time.perf_counter() - t0)
                optimal[label] += bool(r.found and abs(r.length - opt) <= 1e-4)
            t0 = time.perf_counter()
            _, ref_len = reference_astar(grid, (sx, sy), (gx, gy))
            times["heapq-reference"].append(time.perf_counter() - t0)
            optimal["heapq-reference"] += abs(ref_len - opt) <= 1e-4
            t0 = time.perf_counter()
            rc = pyastar2d.astar_path(weights, (sy, sx), (gy, gx), allow_diagonal=True)
            times["pyastar2d"].append(time.perf_counter() - t0)
            plen = _polyline_length(rc) if rc is not None else math.inf
            optimal["pyastar2d"] += abs(plen - opt) <= 1e-4
            peer_excess.append(plen / opt - 1.0 if opt > 0 else 0.0)
            if progress:
                progress()
        peer_median = median(times["pyastar2d"])
        for alg, ts in times.items():
            row = {"name": f"{map_path.stem}/{alg}", "map": map_path.stem,
                   "algorithm": alg, "queries": len(ts),
                   "median_s": median(ts), "p95_s": p95(ts),
                   "ratio_to_peer": median(ts) / peer_median,
                   "optimal_length_count": optimal[alg]}
            if alg == "pyastar2d":
                row["median_length_excess"] = median(peer_excess)
            rows.append(row)
    return rows


def render(rows: list[dict], console) -> None:
    """Print the rows as one table per kind."""
    from rover_planner.benchutil import fmt_s, print_table

    first = [r for r in rows if r["name"].startswith("first-call/")]
    print_table("first call of each search in this process (numba cache load or compile)",
                ["search", "first call"],
                [(r["name"].split("/", 1)[1], fmt_s(r["first_call_s"])) for r in first], console)
    body = [r for r in rows if "median_s" in r]
    print_table("MovingAI: time per query (same start/goal), longest scenarios first",
                ["map", "algorithm", "queries", "median", "p95", "ratio to pyastar2d",
                 "scen-optimal length"],
                [(r["map"], r["algorithm"], r["queries"], fmt_s(r["median_s"]),
                  fmt_s(r["p95_s"]), f"{r['ratio_to_peer']:.2f}",
                  f"{r['optimal_length_count']}/{r['queries']}"
                  + (f" ({100 * r['median_length_excess']:+.1f}% median)"
                     if "median_length_excess" in r else ""))
                 for r in body], console)


def run(args: argparse.Namespace) -> int:
    """Run the suite (`--maps`, `--queries`, `--json`); prints the tables; returns 0."""
    from rich.console import Console

    from rover_planner.benchutil import bench_object, progress, write_json
    from rover_planner.cli import CliError

    try:
        import pyastar2d  # noqa: F401
    except ImportError:
        raise CliError("pyastar2d is not installed; pip install -e '.[bench]'") from None
    maps_dir = find_maps_dir(getattr(args, "maps", None))
    queries = getattr(args, "queries", None) or DEFAULT_QUERIES
    n_maps = sum(1 for p in maps_dir.glob("*.map") if p.with_name(p.name + ".scen").is_file())
    if n_maps == 0:
        raise CliError(f"no .map files with a .map.scen beside them in {maps_dir}")
    err = Console(stderr=True)
    with progress(err) as bar:
        task = bar.add_task("movingai", total=n_maps * queries)
        rows = collect(maps_dir, queries, lambda: bar.advance(task))
    obj = bench_object(rows)
    console = Console(width=max(Console().width, 120))
    console.print(f"machine: {obj['machine']}\ndate: {obj['date']}")
    render(rows, console)
    if getattr(args, "json", None):
        write_json(args.json, obj)
    return 0

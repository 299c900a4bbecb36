"""`rover-planner bench fused`: the fused planner's two speed targets, measured in one run.

* `plan(..., "fused")` on the paper's 20x20 map (Fig. 9, start (1, 1), goal (18, 18)) with 20
  seeded random dynamic obstacles (one obstacle set per run): median and p95 (target: median
  <= 5 ms). Its peer is improved A* alone on the same query.
* `FusedPlanner.update` on an 800x800 grid (seeded random boxes, about 8 % blocked) with 20
  moving obstacles, the robot driving along each returned route: median, p95, p99 of the
  cycles after the first (target: p99 <= 50 ms). Its peer is a fresh plan (a new
  `FusedPlanner`'s first update) from the same poses, so `ratio_to_peer` is what reusing the
  global path saves. The first (planning) cycle is reported as its own row.

Every call is warmed up once first (numba compiles on first use, then caches). Wall times
are the figures; `cpu_*` (process time) beside them show what a loaded machine adds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner import GridMap, plan
from planner.fused import FusedParams, FusedPlanner
from planner.obstacles import DynamicObstacle, random_obstacles
from rover_planner import benchutil

#: targets of issue 3 (seconds)
TARGET_FUSED_20_MEDIAN_S = 5e-3
TARGET_UPDATE_800_P99_S = 50e-3


def _pct(values, q: float) -> float:
    v = np.asarray(values, dtype=float)
    return float(np.percentile(v, q)) if v.size else float("nan")


def big_world(size: int = 800, seed: int = 3) -> GridMap:
    """A `size` x `size` grid of seeded random boxes (2-20 cells a side, ~8 % blocked), with
    the corners (10, 10) and (size-11, size-11) free."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((size, size), dtype=bool)
    target = 0.08 * size * size
    while occ.sum() < target:
        w, h = rng.integers(2, 21, size=2)
        x, y = rng.integers(0, size - 20, size=2)
        occ[y:y + h, x:x + w] = True
    occ[:25, :25] = False
    occ[-25:, -25:] = False
    return GridMap(occ)


def _move(obstacles: list[DynamicObstacle], grid: GridMap, dt_s: float) -> list[DynamicObstacle]:
    out = []
    for o in obstacles:
        n = o.at(dt_s)
        vx, vy = n.vx, n.vy
        if not 0 <= n.x < grid.width:
            vx = -vx
        if not 0 <= n.y < grid.height:
            vy = -vy
        x = min(max(n.x, 0.0), grid.width - 1.0)
        y = min(max(n.y, 0.0), grid.height - 1.0)
        out.append(DynamicObstacle(x, y, n.radius, vx, vy))
    return out


def _advance(points: np.ndarray, dist: float) -> tuple[float, float]:
    """The point `dist` cells along the polyline `points` from its first point."""
    seg = np.diff(points, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    left = dist
    for p0, d, ln in zip(points[:-1], seg, lengths):
        if ln >= left and ln > 0:
            q = p0 + d * (left / ln)
            return float(q[0]), float(q[1])
        left -= ln
    return float(points[-1, 0]), float(points[-1, 1])


def bench_small(runs: int) -> list[dict]:
    """Rows for `plan(..., "fused")` on the paper's 20x20 map with 20 dynamic obstacles."""
    from planner.scenarios import SCENARIOS

    sc = SCENARIOS["paper-fig9"]
    sets = [[o.as_tuple() for o in random_obstacles(sc.grid, 20, seed=k,
                                                    keep_away=[sc.start, sc.goal])]
            for k in range(runs)]
    plan(sc.grid, sc.start, sc.goal, "fused", obstacles=sets[0])
    plan(sc.grid, sc.start, sc.goal, "improved-astar")
    times, cpu, peer, found = [], [], [], 0
    for obs in sets:
        c0 = time.process_time()
        t0 = time.perf_counter()
        r = plan(sc.grid, sc.start, sc.goal, "fused", obstacles=obs)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        found += r.found
        t0 = time.perf_counter()
        plan(sc.grid, sc.start, sc.goal, "improved-astar")
        peer.append(time.perf_counter() - t0)
    med = benchutil.median(times)
    return [{
        "name": "fused 20x20 paper-fig9, 20 dynamic obstacles",
        "median_s": med, "p95_s": _pct(times, 95), "cpu_median_s": benchutil.median(cpu),
        "runs": runs, "found_fraction": found / runs,
        "peer": "improved-astar (global path only)", "peer_median_s": benchutil.median(peer),
        "ratio_to_peer": med / benchutil.median(peer),
        "target_median_s": TARGET_FUSED_20_MEDIAN_S,
        "meets_target": bool(med <= TARGET_FUSED_20_MEDIAN_S),
    }]


def bench_big(cycles: int, size: int = 800, seed: int = 3) -> list[dict]:
    """Rows for `FusedPlanner.update` on a `size`^2 grid with 20 moving obstacles."""
    grid = big_world(size, seed)
    start = (10.0, 10.0)
    goal = (size - 11.0, size - 11.0)
    params = FusedParams(robot_radius_cells=1.2, inflation_cells=1.5, interval_cells=4.0)
    dt_s = 0.1
    speed = 8.0                                     # robot, cells/s
    movers = random_obstacles(grid, 20, seed=seed, radius=1.2, speed=4.0,
                              keep_away=[start], min_distance=6.0)
    # half of them spread along the diagonal the robot drives, so they cross its route
    rng = np.random.default_rng(seed + 1)
    for k in range(10):
        c = 20.0 + (size - 40.0) * rng.uniform(0.0, 0.15)
        if grid.is_free(c, c):
            movers[k] = DynamicObstacle(c + 3.0, c - 3.0, 1.2, movers[k].vx, movers[k].vy)
    FusedPlanner(grid, goal, params).update((*start, 0.0), movers, 0.0)  # warm-up (JIT)
    planner = FusedPlanner(grid, goal, params)
    pose = start
    t0 = time.perf_counter()
    route = planner.update((*pose, 0.0), movers, 0.0)
    first_s = time.perf_counter() - t0
    times, cpu, replans, not_found = [], [], 0, 0
    poses = []
    for k in range(1, cycles + 1):
        if route.found and len(route.points) > 1:
            pose = _advance(route.points, speed * dt_s)
        movers = _move(movers, grid, dt_s)
        poses.append((pose, list(movers)))
        c0 = time.process_time()
        t0 = time.perf_counter()
        route = planner.update((*pose, 0.0), movers, k * dt_s)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        replans += route.replanned_global
        not_found += not route.found
    fresh = []
    for pose_k, movers_k in poses[:: max(1, len(poses) // 5)][:5]:
        t0 = time.perf_counter()
        FusedPlanner(grid, goal, params).update((*pose_k, 0.0), movers_k, 0.0)
        fresh.append(time.perf_counter() - t0)
    med = benchutil.median(times)
    p99 = _pct(times, 99)
    return [
        {"name": f"FusedPlanner.update {size}x{size}, 20 moving obstacles",
         "median_s": med, "p95_s": _pct(times, 95), "p99_s": p99, "max_s": float(max(times)),
         "cpu_median_s": benchutil.median(cpu), "cpu_p99_s": _pct(cpu, 99),
         "runs": cycles, "global_replans": int(replans), "cycles_without_route": int(not_found),
         "peer": "fresh plan per cycle (new FusedPlanner)",
         "peer_median_s": benchutil.median(fresh), "ratio_to_peer": med / benchutil.median(fresh),
         "target_p99_s": TARGET_UPDATE_800_P99_S,
         "meets_target": bool(p99 <= TARGET_UPDATE_800_P99_S)},
        {"name": f"FusedPlanner first update (global plan) {size}x{size}",
         "median_s": first_s, "p95_s": first_s, "runs": 1},
    ]


def run_fused_benchmarks(runs: int) -> list[dict]:
    """Measure both targets with `runs` repetitions (20x20 plans, and 800x800 update cycles);
    returns the bench JSON rows."""
    if runs <= 0:
        raise ValueError(f"runs must be positive, got {runs}")
    return bench_small(runs) + bench_big(max(runs, 20))


def run(args: argparse.Namespace) -> int:
    """`rover-planner bench fused`: print the table, write `--json FILE` when given."""
    runs = getattr(args, "runs", None) or 200
    rows = run_fused_benchmarks(runs)
    table = [[r["name"], benchutil.fmt_s(r["median_s"]), benchutil.fmt_s(r["p95_s"]),
              benchutil.fmt_s(r["p99_s"]) if "p99_s" in r else "",
              f"{r['ratio_to_peer']:.3f}" if "ratio_to_peer" in r else "",
              {True: "yes", False: "NO"}.get(r.get("meets_target"), "")] for r in rows]
    benchutil.print_table("bench fused", ["measurement", "median", "p95", "p99",
                                          "ratio to peer", "meets target"], table)
    out = getattr(args, "json", None)
    if out:
        benchutil.write_json(out, benchutil.bench_object(rows))
    return 0

"""`rover-planner bench companion`: the companion's replanning cycle, mission upload, RSS/CPU.

Rows (one run, side by side):
1. replanning cycle on a 200 m x 200 m world at 0.25 m (800 x 800 cells) with 20 movers: one
   synthetic 72-sector OBSTACLE_DISTANCE folded into the world model, `FusedPlanner.update`
   with the tracked movers (the grid handed over every 5th cycle, as the loop does at 10 Hz
   with grid_update_period_s 0.5), waypoints built and checked against the grid. Median, p99,
   and how many cycles repaired the global path or ran the full global search.
2. 100-item mission upload over loopback TCP to `rover-planner sim`: the companion's
   `MissionClient.upload` beside MAVProxy's `wp load` of the same mission (QGC WPL file) to
   the same mock in the same run (MAVProxy timed from its "Loaded 101 waypoints from" line to
   its "Sent all 101 waypoints" line, i.e. its own protocol exchange with the mock).
3. RSS and CPU of a `rover-planner companion` process driving the mock at speed-up 1, 10 Hz,
   on paper-dynamic-20 with its map, sampled with psutil. Measured first, while this process
   has not loaded LLVM itself: as on a rover, the companion is then the only process mapping
   LLVM's code, whose pages it hands back after its warm-up (`companion.memory`; the kernel
   unmaps only pages no other process maps). `rss_llvmlite_mb` says how much stayed.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rover_planner import benchutil

WORLDS = Path(__file__).resolve().parents[1] / "sitl_mock" / "worlds"
RP = [sys.executable, "-m", "rover_planner"]


# --- 1. cycle -------------------------------------------------------------------------------
def _ray_cast(px, py, yaw, discs, max_m=12.0):
    """OBSTACLE_DISTANCE distances (cm) from discs (N, 3) for a rover at (px, py, yaw ENU)."""
    d = np.full(72, int(max_m * 100) + 1, dtype=np.int64)
    if len(discs) == 0:
        return d
    sub = np.linspace(-2.5, 2.5, 7)
    body = (np.arange(72)[:, None] * 5.0 + sub[None, :]).ravel()
    a = yaw - np.radians(body)
    ux, uy = np.cos(a), np.sin(a)
    fx = discs[:, 0][None, :] - px
    fy = discs[:, 1][None, :] - py
    r = discs[:, 2][None, :]
    t = fx * ux[:, None] + fy * uy[:, None]
    h2 = fx * fx + fy * fy - t * t
    hit = (t > 0) & (h2 <= r * r)
    dist = np.where(hit, t - np.sqrt(np.maximum(r * r - h2, 0.0)), np.inf).min(axis=1)
    dist = dist.reshape(72, -1).min(axis=1)
    ok = dist <= max_m
    d[ok] = np.round(np.maximum(dist[ok], 0.2) * 100).astype(np.int64)
    return d


def bench_cycle(n_cycles: int) -> dict:
    """Replanning cycles on 800 x 800 cells with 20 movers; per-cycle wall times."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    from companion import routing
    from companion.config import Config, WorldConfig
    from companion.loop import make_planner
    from companion.world_model import WorldModel
    from planner.grid import GridMap

    rng = np.random.default_rng(7)
    cfg = Config(world=WorldConfig(resolution_m=0.25, margin_m=0.0, pad_m=0.0))
    world = WorldModel((0.0, 0.0), (800, 800), cfg.world)
    start, goal = np.array([10.0, 10.0]), np.array([190.0, 190.0])
    static = np.column_stack([rng.uniform(15, 185, 150), rng.uniform(15, 185, 150),
                              rng.uniform(0.5, 2.0, 150)])
    occ = np.zeros((800, 800), dtype=bool)
    yy, xx = np.mgrid[0:800, 0:800]
    cx, cy = (xx + 0.5) * 0.25, (yy + 0.5) * 0.25
    for x, y, r in static:
        occ |= (cx - x) ** 2 + (cy - y) ** 2 <= r * r
    world.add_prior_map(GridMap(occ, 0.25, (0.0, 0.0)))
    movers = np.column_stack([start[0] + rng.uniform(-8, 8, 20) + 6, start[1] + rng.uniform(-8, 8, 20) + 6,
                              np.full(20, 0.3)])
    mv = rng.uniform(-0.3, 0.3, (20, 2))
    g0 = world.grid_template()
    planner = None
    pose = start.copy()
    times = []
    how = []     # per cycle: how the global path came about ("kept", "repaired", "full")
    for k in range(n_cycles):
        now = 0.1 * k
        movers[:, :2] += mv * 0.1
        discs = np.vstack([static, movers])
        near = np.hypot(discs[:, 0] - pose[0], discs[:, 1] - pose[1]) < 14
        msg = mav.MAVLink_obstacle_distance_message(
            int(now * 1e6), 0, [int(v) for v in _ray_cast(pose[0], pose[1], 0.785, discs[near])],
            5, 20, 1200, 5.0, 0.0, 12)
        t0 = time.perf_counter()
        world.integrate(msg, pose[0], pose[1], 0.785, now)
        if planner is None or k % 5 == 0:
            grid = GridMap(world.hard_grid(), world.res, world.origin)
            gc = grid.cell_of(*grid.world_to_cell(*goal))
            if planner is None:
                planner = make_planner(grid, gc, cfg)
            else:
                planner.set_grid(grid)
        obs = [(*g0.world_to_cell(t.x_m, t.y_m), t.r_m / 0.25, t.vx_mps / 0.25, t.vy_mps / 0.25)
               for t in world.movers()]
        route = planner.update(pose=(*g0.world_to_cell(*pose), 0.785), obstacles=obs, now_s=now)
        if route.found:
            pts = g0.cells_to_world(route.points)
            wps = routing.waypoints_from_route(pts, pose, horizon_m=12, simplify_tol_m=0.05,
                                               max_spacing_m=2.0, first_wp_min_m=0.4,
                                               max_items=30, turn_spacing_m=0.5)
            world.route_is_clear(np.vstack([pose, wps]), skip_m=0.5)
        times.append(time.perf_counter() - t0)
        how.append(route.info.get("global", "kept"))
        if route.found and len(route.points) > 1:
            p = g0.cells_to_world(route.points)
            step = p[1] - pose
            n = np.hypot(*step)
            if n > 1e-9:
                pose = pose + step / n * min(0.1, n)
    t = np.array(times[5:])  # the first cycles include JIT warm-up
    return {"name": "companion replanning cycle, 200 m x 200 m at 0.25 m, 20 movers",
            "cycles": int(len(t)), "median_s": float(np.median(t)),
            "p95_s": float(np.percentile(t, 95)), "p99_s": float(np.percentile(t, 99)),
            "max_s": float(t.max()), "target_p99_s": 0.05,
            "global_repairs": how[5:].count("repaired"), "global_full": how[5:].count("full")}


# --- 2. upload ------------------------------------------------------------------------------
def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_sim(world: str, listens: int, speedup: float = 1.0):
    """A mock with `listens` TCP server ports: the first picked by the mock (its ready line
    names it), the others picked here just before it starts."""
    extra = [_free_port() for _ in range(listens - 1)]
    args = RP + ["sim", "--world", world, "--speedup", str(speedup), "--listen", "tcp:127.0.0.1:0"]
    for port in extra:
        args += ["--listen", f"tcp:127.0.0.1:{port}"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = proc.stdout.readline()
    ports = re.findall(r"tcp:127\.0\.0\.1:(\d+)", line)
    if not ports:
        proc.kill()
        raise RuntimeError(f"sim did not start: {line!r}")
    return proc, [int(ports[0])] + extra


def _stop(proc) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def bench_upload(runs: int) -> list[dict]:
    """100-item uploads: ours (runs times) and MAVProxy's wp load, to the same mock."""
    import companion  # noqa: F401  (MAVLink 2 before pymavlink loads)
    from companion.geodesy import Home, enu_to_geodetic
    from companion.link import Link
    from companion.mission import MissionClient, waypoint_items
    from companion.wpl import route_items, write_wpl

    home = Home(-35.363262, 149.165237, 584.0)
    pts = [(1.0 + 0.15 * i, 1.0 + 0.15 * i) for i in range(100)]
    sim, ports = _start_sim("open-field", 2)
    rows = []
    try:
        link = Link(f"tcp:127.0.0.1:{ports[0]}")
        link.wait_autopilot(20)
        mc = MissionClient(link)
        items = waypoint_items(pts, home)
        times = []
        for _ in range(runs):
            t0 = time.perf_counter()
            mc.upload(items)
            times.append(time.perf_counter() - t0)
        mc.verify(items)
        link.close()
        ours = {"name": "mission upload 100 waypoints (+home), companion MissionClient",
                "runs": runs, "median_s": benchutil.median(times), "p95_s": benchutil.p95(times),
                "target_s": 0.15}
        rows.append(ours)
        # the peer: MAVProxy's wp load of the same mission
        tmp = Path(tempfile.mkdtemp(prefix="rp-bench-"))
        wpl = tmp / "mission.txt"
        write_wpl(wpl, route_items((home.lat_deg, home.lon_deg, home.alt_m),
                                   [enu_to_geodetic(x, y, home) for x, y in pts]))
        mp = _mavproxy_wp_load(ports[1], wpl, tmp)
        if mp is not None:
            rows.append({"name": "mission upload 100 waypoints (+home), MAVProxy wp load",
                         "runs": 1, "median_s": mp, "p95_s": mp})
            ours["ratio_to_peer"] = ours["median_s"] / mp
    finally:
        _stop(sim)
    return rows


def _mavproxy_wp_load(port: int, wpl: Path, tmp: Path) -> float | None:
    """Seconds MAVProxy's `wp load` takes for `wpl` (from its "Loaded N waypoints from" line to
    its "Sent all N waypoints" line); the command is typed once MAVProxy is online."""
    import queue
    import threading

    exe = Path(sys.executable).with_name("mavproxy.py")
    if not exe.exists():
        return None
    proc = subprocess.Popen([sys.executable, str(exe), f"--master=tcp:127.0.0.1:{port}",
                             "--state-basedir", str(tmp)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=tmp,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    t_load = t_sent = None
    sent_cmd = False
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                continue
            if not sent_cmd and "online system" in line:
                time.sleep(1.0)  # let its start-up requests (params, mission list) settle
                proc.stdin.write(f"wp load {wpl}\n")
                proc.stdin.flush()
                sent_cmd = True
            if sent_cmd and t_load is None and re.search(r"Loaded \d+ waypoints from", line):
                t_load = time.perf_counter()
            if t_load is not None and re.search(r"Sent all \d+ waypoints", line):
                t_sent = time.perf_counter()
                break
    finally:
        proc.kill()
        proc.wait(5)
    if t_load is None or t_sent is None:
        return None
    return t_sent - t_load


# --- 3. resources ---------------------------------------------------------------------------
def _memory_breakdown(p) -> dict:
    """What a process's RSS is made of (MB): file-backed pages (shared libraries, of which
    libllvmlite, numba's LLVM) and anonymous memory; USS = pages no other process maps."""
    full = p.memory_full_info()
    llvm = sum(m.rss for m in p.memory_maps(grouped=True) if "libllvmlite" in m.path)
    return {"rss_file_mb": full.shared / 2 ** 20, "rss_anon_mb": (full.rss - full.shared) / 2 ** 20,
            "rss_llvmlite_mb": llvm / 2 ** 20, "uss_mb": full.uss / 2 ** 20}


def _numba_cache_stamps() -> dict:
    """{file: mtime} of the numba cache's compiled kernels (NUMBA_CACHE_DIR, or planner's
    __pycache__ beside the sources)."""
    root = os.environ.get("NUMBA_CACHE_DIR") or Path(__file__).resolve().parents[1] / "planner"
    root = Path(root)
    return {str(f): f.stat().st_mtime for f in root.rglob("*.nbc")}


def bench_resources(seconds: float) -> dict:
    """RSS and CPU of a companion driving the mock at speed-up 1 (10 Hz): RSS median and max
    over samples every 0.5 s after start-up, and what the RSS is made of at the end.

    `kernels_compiled`: numba cache files written during the run. Non-zero means a kernel was
    compiled, not loaded from the cache (first run after an install or a planner edit; or
    another process compiling at the same time): LLVM then keeps tens of MB more, and the
    figures are not the steady state of a deployed rover."""
    import psutil

    stamps = _numba_cache_stamps()
    sim, ports = _start_sim("paper-dynamic-20", 1)
    comp = subprocess.Popen(
        RP + ["companion", "--mavlink", f"tcp:127.0.0.1:{ports[0]}", "--goal-enu", "17,18",
              "--map", str(WORLDS / "paper-dynamic-20.toml"), "--no-zenoh", "--auto-arm"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parts: dict = {}
    try:
        p = psutil.Process(comp.pid)
        time.sleep(min(8.0, seconds / 3))  # start-up (imports, JIT) is not the steady state
        p.cpu_percent(None)
        rss, t0 = [], time.monotonic()
        while time.monotonic() - t0 < seconds and comp.poll() is None:
            time.sleep(0.5)
            rss.append(p.memory_info().rss)
        cpu = p.cpu_percent(None)
        measured = time.monotonic() - t0
        if comp.poll() is None:
            parts = _memory_breakdown(p)
    finally:
        _stop(comp)
        _stop(sim)
    return {"name": "companion process at 10 Hz (speed-up 1, paper-dynamic-20 with map)",
            "seconds": round(measured, 1), "rss_samples": len(rss),
            "rss_median_mb": benchutil.median(rss) / 2 ** 20 if rss else math.nan,
            "rss_max_mb": max(rss) / 2 ** 20 if rss else math.nan, **parts,
            "kernels_compiled": sum(1 for f, t in _numba_cache_stamps().items()
                                    if stamps.get(f) != t),
            "cpu_percent_of_core": cpu, "target_rss_mb": 150, "target_cpu_percent": 25}


def run(args) -> int:
    """Run the three measurements, print them, write `--json FILE` when asked."""
    runs = int(getattr(args, "runs", None) or 20)
    # the companion's resources first, before this process loads the planner (and LLVM) for
    # the cycle row: on a rover no other process maps LLVM, and the kernel hands back only
    # pages no other process maps (companion.memory)
    rows = [bench_resources(20.0)]
    rows.append(bench_cycle(max(200, runs * 10)))
    rows += bench_upload(runs)
    table = []
    for r in rows:
        if "median_s" in r:
            table.append([r["name"], benchutil.fmt_s(r["median_s"]),
                          benchutil.fmt_s(r.get("p99_s", r.get("p95_s", math.nan))),
                          f"{r.get('ratio_to_peer', float('nan')):.2f}"])
        else:
            table.append([r["name"], f"RSS {r['rss_median_mb']:.0f} MB (max {r['rss_max_mb']:.0f})",
                          f"CPU {r['cpu_percent_of_core']:.0f} %", ""])
    benchutil.print_table("bench companion", ["series", "median", "p99 / p95", "ratio to peer"],
                          table)
    if getattr(args, "json", None):
        benchutil.write_json(args.json, benchutil.bench_object(rows))
    return 0

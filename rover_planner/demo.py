"""`rover-planner demo`: the whole system once, in one command.

Starts the mock autopilot (`rover-planner sim`, default world `paper-dynamic-20`: the paper's
Fig. 14 goal ring with 20 moving discs) at a speed-up, the companion driving to the world's
goal, and a Zenoh peer in this process that follows the companion's state, routes and
tracked obstacles (`rover_planner.closedloop`). Shows live progress (a rich view on a
terminal, plain lines otherwise), then writes `OUT/results.json` (the sim's results plus the
companion's figures and `success`) and `OUT/run.png` (`rover_planner.rundraw`).
Exit 0 when the rover reached the goal with no collision, 1 otherwise, 2 on bad input;
every child process is stopped on success, failure, Ctrl-C and SIGTERM.
"""

from __future__ import annotations

import json
import logging
import math
import signal
import sys
import time
from pathlib import Path

log = logging.getLogger(__name__)

DEFAULT_WORLD = "paper-dynamic-20"
DEFAULT_SPEEDUP = 5.0
#: sim seconds the rover gets before the demo gives up (the default world needs about 40)
SIM_BUDGET_S = 400.0


def add_arguments(parser) -> None:
    """Flags of `rover-planner demo` (all optional)."""
    parser.add_argument("--world", default=DEFAULT_WORLD, metavar="NAME|FILE",
                        help=f"bundled world name or world .toml (default {DEFAULT_WORLD})")
    parser.add_argument("--speedup", type=float, default=DEFAULT_SPEEDUP, metavar="K",
                        help=f"sim seconds per wall second (default {DEFAULT_SPEEDUP:g})")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the world's random movers (default: the world's)")
    parser.add_argument("--out", default="demo-out", metavar="DIR",
                        help="output directory for results.json and run.png (default demo-out)")
    parser.add_argument("--headless", action="store_true", help="no live view, plain lines only")
    parser.add_argument("--json", action="store_true",
                        help="print results.json on stdout (progress goes to stderr)")
    parser.add_argument("--timeout-s", type=float, default=None,
                        help=f"wall-clock limit (default {SIM_BUDGET_S:g} sim s / speed-up + 60 s)")


class _Terminated(Exception):
    """SIGTERM arrived: unwind through the cleanup like a Ctrl-C."""


# --- the live view ---------------------------------------------------------------------------
def _progress_fields(loop, goal_xy, t0: float) -> dict:
    obs = loop.observer
    st = obs.snapshot()["state"] if obs else {}
    x, y = st.get("x_m"), st.get("y_m")
    dist = (math.hypot(goal_xy[0] - x, goal_xy[1] - y)
            if isinstance(x, (int, float)) and isinstance(y, (int, float)) else None)
    counters = st.get("counters") or {}
    return {"wall_s": time.monotonic() - t0, "dist_m": dist, "mode": st.get("mode"),
            "armed": st.get("armed"), "uploads": counters.get("uploads"),
            "replans": obs.replans() if obs else None, "cycle_s": st.get("cycle_s"),
            "holding": st.get("holding"), "x_m": x, "y_m": y}


def _fmt(v, spec: str, unit: str = "") -> str:
    return "-" if v is None else f"{v:{spec}}{unit}"


def progress_line(f: dict) -> str:
    """One plain progress line from `_progress_fields`."""
    line = (f"t {f['wall_s']:5.1f} s  dist {_fmt(f['dist_m'], '.2f', ' m')}  "
            f"mode {f['mode'] or '-'}  uploads {_fmt(f['uploads'], 'd')}  "
            f"replans {_fmt(f['replans'], 'd')}  "
            f"cycle {_fmt(None if f['cycle_s'] is None else f['cycle_s'] * 1e3, '.1f', ' ms')}")
    return line + (f"  holding: {f['holding']}" if f["holding"] else "")


def ascii_map(world, raster, state_xy, goal_xy, movers, route, cols: int = 44) -> list[str]:
    """A compact character map: '#' blocked, 'o' movers, '*' route, 'R' rover, 'G' goal.

    Rows are north at the top; a character is about twice as tall as wide, so the map has
    half as many rows per metre as columns.
    """
    w_m, h_m = world.size_m
    rows = max(4, int(round(cols * h_m / w_m / 2)))
    cw, ch = w_m / cols, h_m / rows
    res = world.resolution_m
    grid = [[" "] * cols for _ in range(rows)]
    rr, cc = raster.shape
    for j in range(rows):
        for i in range(cols):
            r0, r1 = int(j * ch / res), max(int((j + 1) * ch / res), int(j * ch / res) + 1)
            c0, c1 = int(i * cw / res), max(int((i + 1) * cw / res), int(i * cw / res) + 1)
            if raster[min(r0, rr - 1):min(r1, rr), min(c0, cc - 1):min(c1, cc)].mean() > 0.3:
                grid[j][i] = "#"

    def put(x, y, ch_):
        i, j = int(x / cw), int(y / ch)
        if 0 <= i < cols and 0 <= j < rows:
            grid[j][i] = ch_

    for p in route or []:
        put(p[0], p[1], "*")
    for x, y, _r in movers or []:
        put(x, y, "o")
    put(goal_xy[0], goal_xy[1], "G")
    if state_xy[0] is not None and state_xy[1] is not None:
        put(state_xy[0], state_xy[1], "R")
    return ["".join(row) for row in reversed(grid)]


def _rich_view(world, raster, goal_xy, loop, t0: float):
    from rich.panel import Panel
    from rich.table import Table
    from rich.text import Text

    f = _progress_fields(loop, goal_xy, t0)
    snap = loop.observer.snapshot() if loop.observer else {"tracks": [], "paths_m": []}
    movers = snap["tracks"][-1] if snap["tracks"] else []
    route = snap["paths_m"][-1] if snap["paths_m"] else []
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold")
    table.add_column()
    table.add_row("distance to goal", _fmt(f["dist_m"], ".2f", " m"))
    table.add_row("mode", f"{f['mode'] or '-'}{' (armed)' if f['armed'] else ''}")
    table.add_row("missions uploaded", _fmt(f["uploads"], "d"))
    table.add_row("replans", _fmt(f["replans"], "d"))
    table.add_row("cycle", _fmt(None if f["cycle_s"] is None else f["cycle_s"] * 1e3, ".1f",
                                " ms"))
    table.add_row("movers tracked", str(len(movers)))
    table.add_row("wall time", f"{f['wall_s']:.1f} s")
    if f["holding"]:
        table.add_row("holding", f["holding"])
    art = Text("\n".join(ascii_map(world, raster, (f["x_m"], f["y_m"]), goal_xy, movers, route)))
    grid = Table.grid(padding=(0, 3))
    grid.add_row(art, table)
    return Panel(grid, title=f"rover-planner demo: {world.name} at x{loop.spec.speedup:g}",
                 subtitle="R rover  G goal  o movers  * route  # obstacles", expand=False)


# --- the command -----------------------------------------------------------------------------
def run_demo(world_name: str, speedup: float, out_dir: Path, *, seed=None, live: bool,
             timeout_s: float | None, console) -> dict:
    """Run one closed loop and write results.json and run.png into `out_dir`; the results dict.

    `live`: a rich live view on `console`, else a plain progress line every 2 s.
    """
    from rover_planner.closedloop import ClosedLoop, LoopSpec, warm_up_planner
    from rover_planner.rundraw import draw_run
    from sitl_mock.world import StaticWorld, load_world

    world = load_world(world_name)
    goal_xy = (world.goal.x_m, world.goal.y_m)
    raster = StaticWorld(world).raster
    out_dir.mkdir(parents=True, exist_ok=True)
    console.print("warming up the planner (numba compiles its kernels on the first run, "
                  "about 20 s; later runs load them from its cache)", highlight=False)
    console.print(f"planner ready in {warm_up_planner():.1f} s", highlight=False)
    timeout_s = timeout_s if timeout_s is not None else SIM_BUDGET_S / speedup + 60.0
    t0 = time.monotonic()
    with ClosedLoop(LoopSpec(world=str(world_name), speedup=speedup, seed=seed), out_dir) as loop:
        if live:
            from rich.live import Live

            with Live(_rich_view(world, raster, goal_xy, loop, t0), console=console,
                      refresh_per_second=4, transient=False) as lv:
                rc = loop.wait(timeout_s, on_tick=lambda lp: lv.update(
                    _rich_view(world, raster, goal_xy, lp, t0)))
        else:
            last = [0.0]

            def tick(lp):
                if time.monotonic() - last[0] >= 2.0:
                    last[0] = time.monotonic()
                    console.print(progress_line(_progress_fields(lp, goal_xy, t0)),
                                  highlight=False, soft_wrap=True)
            rc = loop.wait(timeout_s, on_tick=tick)
        if rc is None:
            console.print(f"timed out after {timeout_s:.0f} s: stopping", highlight=False)
        sim = loop.finish()
        figures = loop.companion_figures()
        snap = loop.observer.snapshot() if loop.observer else {"driven_m": [], "paths_m": [],
                                                                "tracks": []}
    results = {**sim, **figures}
    results["success"] = bool(sim.get("reached_goal") and sim.get("collisions") == 0
                              and figures["companion_exit_code"] == 0)
    from rover_planner.benchutil import write_json

    write_json(out_dir / "results.json", results)
    driven = snap["driven_m"]
    if not driven or math.hypot(driven[-1][0] - sim["final_x_m"],
                                driven[-1][1] - sim["final_y_m"]) > 0.02:
        driven = driven + [(sim["final_x_m"], sim["final_y_m"])]
    verdict = "goal reached" if results["success"] else "FAILED"
    draw_run(out_dir / "run.png", world, [(world.rover.x_m, world.rover.y_m)] + driven,
             snap["paths_m"], snap["tracks"],
             title=f"rover-planner demo: {world.name} ({verdict})",
             subtitle=(f"path {sim['path_length_m']:.1f} m in {sim['sim_time_s']:.0f} sim s, "
                       f"{sim['collisions']} collisions, min clearance "
                       f"{sim['min_clearance_m']:.2f} m, {figures['missions_uploaded']} missions, "
                       f"{figures['replans']} replans"))
    return results


def run(args) -> int:
    """`rover-planner demo`: 0 on success (goal reached, no collision), 1 otherwise."""
    from rich.console import Console

    from rover_planner.cli import CliError
    from rover_planner.closedloop import ClosedLoopError
    from sitl_mock.world import WorldError, load_world

    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise CliError(f"--speedup must be > 0, got {args.speedup}")
    if args.timeout_s is not None and not args.timeout_s > 0:
        raise CliError(f"--timeout-s must be > 0, got {args.timeout_s}")
    try:
        world = load_world(args.world)
    except WorldError as exc:
        raise CliError(str(exc)) from None
    if world.goal is None:
        raise CliError(f"world {args.world} has no [goal] to drive to")
    console = Console(stderr=args.json)
    live = not args.headless and console.is_terminal
    out_dir = Path(args.out)

    def on_term(_sig, _frame):
        raise _Terminated()

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        if not live:
            console.print(f"demo: world {world.name}, speed-up {args.speedup:g}, output "
                          f"{out_dir}/", highlight=False)
        results = run_demo(args.world, args.speedup, out_dir, seed=args.seed, live=live,
                           timeout_s=args.timeout_s, console=console)
    except ClosedLoopError as exc:
        sys.stderr.write(f"rover-planner demo: {exc}\n")
        return 1
    except _Terminated:
        sys.stderr.write("rover-planner demo: terminated; children stopped\n")
        return 143
    finally:
        signal.signal(signal.SIGTERM, old)
    if args.json:
        sys.stdout.write(json.dumps(results, indent=2) + "\n")
        sys.stdout.flush()
    console.print(
        f"{'success' if results['success'] else 'FAILED'}: reached_goal "
        f"{results['reached_goal']}, collisions {results['collisions']}, path "
        f"{results['path_length_m']:.1f} m, {results['sim_time_s']:.1f} sim s, "
        f"{results['missions_uploaded']} missions, {results['replans']} replans; "
        f"wrote {out_dir / 'results.json'} and {out_dir / 'run.png'}", highlight=False)
    return 0 if results["success"] else 1

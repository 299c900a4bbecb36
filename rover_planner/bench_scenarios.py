"""`rover-planner bench scenarios`: the closed loop on many worlds x seeds, sim and companion as processes.

Each scenario runs `rover-planner sim` and `rover-planner companion` (driving to the world's
goal, `--auto-arm`, goal tolerance 0.5 m) through `rover_planner.closedloop`, at most two at
a time (the machine budget), at `--speedup` (default 4). Reachable worlds pass when the sim
says `reached_goal` with 0 collisions and the companion exits 0; unreachable worlds pass when
the companion exits 1 (goal unreachable), the rover never reached the goal and hit nothing.
`--runs N` repeats the seeded worlds with N seeds each (default 6 for `paper-dynamic-20`,
3 for `movers-20-open`).

Table: reached / collisions / min clearance / sim time / path length / missions / replans /
wall time per scenario, and the totals; with `--json FILE` the rows (plus a "totals" row).
Logs (sim.log, companion.log at INFO, the flight record record.jsonl, results and run.png) of
every failed scenario are kept in a temporary directory named at the end.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from rover_planner import benchutil

log = logging.getLogger(__name__)

DEFAULT_SPEEDUP = 4.0
MAX_PARALLEL = 2
SIM_BUDGET_S = 300.0    # sim seconds a scenario may take before it counts as failed


@dataclass(frozen=True)
class Scenario:
    """One run: a bundled world, the movers' seed (None = the world's), whether a route exists."""

    name: str
    world: str
    kind: str
    seed: int | None = None
    reachable: bool = True


def scenarios(seeds_dynamic: int = 6, seeds_open: int = 3) -> list[Scenario]:
    """The suite: 23 worlds, the random-mover ones x seeds (30 scenarios by default).

    Static worlds (open field, maze, grid-file rooms, warehouse aisles, a seeded clutter field,
    a U-shaped dead end on the straight line, doorways, a goal 0.6 m from a wall), narrow
    passages (1.2 m gaps, lanes of 1.6-2.5 m, a pillar grid), fences (an inclusion fence, one
    with a no-go notch the range sensor cannot see), Fig. 14's ringed goal, 20 movers
    (`paper-dynamic-20` x `seeds_dynamic`, `movers-20-open` x `seeds_open`, 20 movers crossing
    the straight line) and four unreachable goals (walled in, closed ring, inside a block,
    outside the fence). The header of each world file says what it tests.
    """
    out = [Scenario("open-field", "open-field", "static"),
           Scenario("corridor", "corridor", "narrow + 1 mover"),
           Scenario("narrow", "narrow", "narrow passage"),
           Scenario("narrow-slalom", "narrow-slalom", "narrow passages"),
           Scenario("maze", "maze", "static maze"),
           Scenario("rooms", "rooms", "grid-file rooms"),
           Scenario("fenced", "fenced", "geofence"),
           Scenario("paper-fig14", "paper-fig14", "goal ringed (Fig. 14)")]
    out += [Scenario(f"paper-dynamic-20 s{s}", "paper-dynamic-20", "Fig. 14 + 20 movers", s)
            for s in range(1, seeds_dynamic + 1)]
    out += [Scenario(f"movers-20-open s{s}", "movers-20-open", "20 movers", s)
            for s in range(1, seeds_open + 1)]
    out += [Scenario("warehouse", "warehouse", "shelf aisles + forklift"),
            Scenario("clutter-field", "clutter-field", "seeded clutter"),
            Scenario("trap-u", "trap-u", "U dead end (local minimum)"),
            Scenario("doorways", "doorways", "1.2 m doors"),
            Scenario("pillars", "pillars", "pillar grid, 1.2 m gaps"),
            Scenario("zigzag-long", "zigzag-long", "long switchbacks"),
            Scenario("goal-near-wall", "goal-near-wall", "goal 0.6 m from a wall"),
            Scenario("fence-notch", "fence-notch", "fence notch in the way"),
            Scenario("crossing-20", "crossing-20", "20 crossing movers")]
    out += [Scenario("unreachable", "unreachable", "goal walled in", reachable=False),
            Scenario("unreachable-ring", "unreachable-ring", "closed ring", reachable=False),
            Scenario("unreachable-inside", "unreachable-inside", "goal in a block",
                     reachable=False),
            Scenario("goal-outside-fence", "goal-outside-fence", "goal outside the fence",
                     reachable=False)]
    return out


def run_scenario(sc: Scenario, speedup: float, workdir: Path) -> dict:
    """Run one scenario to its end; the row (figures, `outcome`, `ok`)."""
    from rover_planner.closedloop import ClosedLoop, ClosedLoopError, LoopSpec

    row = {"name": sc.name, "world": sc.world, "kind": sc.kind, "seed": sc.seed,
           "reachable": sc.reachable}
    timeout_s = SIM_BUDGET_S / speedup + 60.0
    try:
        # INFO logs and a flight record, so that a failed scenario kept on disk can be read
        spec = LoopSpec(world=sc.world, speedup=speedup, seed=sc.seed,
                        companion_args=("--log-level", "INFO",
                                        "--record", str(workdir / "record.jsonl")))
        with ClosedLoop(spec, workdir) as loop:
            rc = loop.wait(timeout_s)
            sim = loop.finish()
            figures = loop.companion_figures()
            snap = loop.observer.snapshot() if loop.observer else None
    except ClosedLoopError as exc:
        row.update(outcome="error", ok=False, error=str(exc).splitlines()[0])
        return row
    row.update({k: sim.get(k) for k in ("reached_goal", "collisions", "min_clearance_m",
                                        "sim_time_s", "path_length_m", "mover_contacts")})
    row.update({k: figures[k] for k in ("companion_exit_code", "missions_uploaded",
                                        "mission_upload_failures", "replans", "wall_time_s",
                                        "cycle_median_s", "cycle_p95_s",
                                        "collisions_by_kind")})
    if rc is None:
        outcome = "timeout"
    elif rc == 0 and sim.get("reached_goal"):
        outcome = "reached"
    elif rc == 1 and not sim.get("reached_goal"):
        outcome = "unreachable"
    else:
        outcome = f"exit {rc}"
    row["outcome"] = outcome
    expected = "reached" if sc.reachable else "unreachable"
    row["ok"] = outcome == expected and sim.get("collisions") == 0
    if not row["ok"] and snap is not None:
        try:
            from rover_planner.rundraw import draw_run
            from sitl_mock.world import load_world

            world = load_world(sc.world)
            draw_run(workdir / "run.png", world,
                     [(world.rover.x_m, world.rover.y_m)] + snap["driven_m"], snap["paths_m"],
                     snap["tracks"], title=f"{sc.name}: {outcome}")
        except Exception:  # the picture is a diagnosis aid; the row stands without it
            log.exception("drawing %s", sc.name)
    return row


def _f(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _collisions(r: dict) -> str:
    n = r.get("collisions")
    kinds = r.get("collisions_by_kind") or {}
    if not n:
        return _f(n, "d")
    return f"{n} ({kinds.get('mover', 0)} mover, {kinds.get('static', 0)} static)"


def totals(rows: list[dict]) -> dict:
    """The suite's totals: reached on reachable worlds, unreachable reported, collisions."""
    reach = [r for r in rows if r["reachable"]]
    unre = [r for r in rows if not r["reachable"]]
    n_reached = sum(1 for r in reach if r.get("outcome") == "reached")
    return {"name": "totals", "scenarios": len(rows), "reachable": len(reach),
            "reached": n_reached,
            "reached_pct": round(100.0 * n_reached / len(reach), 1) if reach else None,
            "unreachable": len(unre),
            "unreachable_reported": sum(1 for r in unre if r.get("outcome") == "unreachable"),
            "collisions": sum(int(r.get("collisions") or 0) for r in rows),
            "collisions_mover": sum((r.get("collisions_by_kind") or {}).get("mover", 0)
                                    for r in rows),
            "collisions_static": sum((r.get("collisions_by_kind") or {}).get("static", 0)
                                     for r in rows),
            "failed": [r["name"] for r in rows if not r["ok"]]}


def run(args) -> int:
    """Run the suite; 0 when every scenario passed, 1 otherwise."""
    from rich.console import Console

    speedup = args.speedup or DEFAULT_SPEEDUP
    n = args.runs
    suite = scenarios(*(n, n) if n else ())
    console = Console(stderr=True)
    logs = Path(tempfile.mkdtemp(prefix="rover-planner-scenarios-"))
    rows: list[dict | None] = [None] * len(suite)
    lock = threading.Lock()
    from rover_planner.closedloop import warm_up_planner

    console.print(f"bench scenarios: {len(suite)} scenarios at x{speedup:g}, "
                  f"{MAX_PARALLEL} at a time; planner warmed up in {warm_up_planner():.1f} s",
                  highlight=False)

    def one(i: int) -> None:
        sc = suite[i]
        wd = logs / sc.name.replace(" ", "_")
        row = run_scenario(sc, speedup, wd)
        with lock:
            rows[i] = row
            done = sum(r is not None for r in rows)
        console.print(f"[{done}/{len(suite)}] {sc.name}: {row['outcome']}"
                      f"{'' if row['ok'] else '  FAIL'}", highlight=False)
        if row["ok"]:
            shutil.rmtree(wd, ignore_errors=True)

    with ThreadPoolExecutor(max_workers=MAX_PARALLEL) as pool:
        list(pool.map(one, range(len(suite))))
    tot = totals(rows)
    table = []
    for r in rows:
        table.append([r["name"], r["kind"], "yes" if r["reachable"] else "no", r["outcome"],
                      _collisions(r), _f(r.get("min_clearance_m"), ".2f"),
                      _f(r.get("sim_time_s"), ".1f"), _f(r.get("path_length_m"), ".1f"),
                      _f(r.get("missions_uploaded"), "d"), _f(r.get("replans"), "d"),
                      _f(r.get("wall_time_s"), ".1f"), "ok" if r["ok"] else "FAIL"])
    out = Console()
    if not out.is_terminal:
        out = Console(width=180)     # a piped table keeps its columns instead of wrapping at 80
    benchutil.print_table(
        f"bench scenarios at x{speedup:g} (sim + companion processes; {benchutil.cpu_model()})",
        ["scenario", "kind", "route exists", "outcome", "collisions", "min clear m",
         "sim s", "path m", "missions", "replans", "wall s", "pass"], table, console=out)
    out.print(f"reached {tot['reached']}/{tot['reachable']} reachable "
              f"({tot['reached_pct']}%), unreachable reported {tot['unreachable_reported']}/"
              f"{tot['unreachable']}, collisions {tot['collisions']} ({tot['collisions_mover']} "
              f"with movers, {tot['collisions_static']} static)"
              + (f"; failed: {', '.join(tot['failed'])} (logs in {logs})" if tot["failed"]
                 else ""), highlight=False)
    if not tot["failed"]:
        shutil.rmtree(logs, ignore_errors=True)
    if args.json:
        benchutil.write_json(args.json, benchutil.bench_object(rows + [tot]))
    return 0 if not tot["failed"] else 1

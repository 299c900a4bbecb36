"""`rover-planner bench soak --minutes M`: the demo world driven back and forth for M minutes.

One `rover-planner sim` (world `paper-dynamic-20`, its 20 movers never stop) and ONE
`rover-planner companion` started without a goal, both through `rover_planner.closedloop`,
at `--speedup` (default 4). Goals go over Zenoh (`rover/1/goal`), alternating the world's goal
(inside the Fig. 14 ring) and the rover's start; a leg ends at the companion's `goal_reached`
or `unreachable` event (or a timeout). The companion's resident set size is sampled with
psutil every 5 s.

Reported: legs (reached / unreachable / timed out), missions uploaded and failed (the
companion's counters), collisions and mover contacts (the sim's results), and RSS: the
baseline is the median over the first minute after the first leg (imports, JIT caches and
the first grids are in by then), the end the median over the last minute; growth is their
ratio. Exit 0 when RSS grew < 10 %, no mission failed, no collision and every leg reached.
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from rover_planner import benchutil

log = logging.getLogger(__name__)

WORLD = "paper-dynamic-20"
DEFAULT_SPEEDUP = 4.0
DEFAULT_MINUTES = 10.0
RSS_PERIOD_S = 5.0
LEG_BUDGET_SIM_S = 300.0
MAX_GROWTH_PCT = 10.0


def rss_growth(samples: list[tuple[float, float]], warm_s: float,
               window_s: float = 60.0) -> dict:
    """RSS figures from (t_s, rss_mb) samples: baseline after `warm_s`, end, max, growth %.

    Baseline = median over [warm_s, warm_s + window_s]; end = median over the last
    `window_s`; growth_pct = 100 * (end - baseline) / baseline.
    """
    a = np.asarray(samples, float).reshape(-1, 2)
    if len(a) == 0:
        return {"rss_baseline_mb": None, "rss_end_mb": None, "rss_max_mb": None,
                "rss_growth_pct": None}
    after = a[a[:, 0] >= warm_s]
    if len(after) == 0:
        after = a[-1:]
    t0 = after[0, 0]
    base = float(np.median(after[after[:, 0] <= t0 + window_s, 1]))
    end = float(np.median(a[a[:, 0] >= a[-1, 0] - window_s, 1]))
    return {"rss_baseline_mb": round(base, 1), "rss_end_mb": round(end, 1),
            "rss_max_mb": round(float(a[:, 1].max()), 1),
            "rss_growth_pct": round(100.0 * (end - base) / base, 2)}


def run(args) -> int:
    """Run the soak; 0 when it passed (see the module docstring), 1 otherwise."""
    from rich.console import Console

    from rover_planner.closedloop import (ClosedLoop, LoopSpec, collision_kinds, rss_bytes,
                                          warm_up_planner)
    from sitl_mock.world import load_world

    minutes = args.minutes or DEFAULT_MINUTES
    speedup = args.speedup or DEFAULT_SPEEDUP
    world = load_world(WORLD)
    targets = [(world.goal.x_m, world.goal.y_m), (world.rover.x_m, world.rover.y_m)]
    console = Console(stderr=True)
    workdir = Path(tempfile.mkdtemp(prefix="rover-planner-soak-"))
    leg_timeout_s = LEG_BUDGET_SIM_S / speedup + 30.0
    legs: list[dict] = []
    rss: list[tuple[float, float]] = []
    first_leg_end_s = None
    console.print(f"bench soak: {WORLD} at x{speedup:g} for {minutes:g} min (logs in "
                  f"{workdir}); planner warmed up in {warm_up_planner():.1f} s", highlight=False)
    # the companion at INFO: a leg that ends "unreachable" or a collision can be read back
    spec = LoopSpec(world=WORLD, speedup=speedup, companion_goal=False,
                    companion_args=("--log-level", "INFO"))
    with ClosedLoop(spec, workdir) as loop:
        obs = loop.observer
        t0 = time.monotonic()
        next_rss = [t0]

        def sample(_lp=None):
            now = time.monotonic()
            if now >= next_rss[0]:
                next_rss[0] = now + RSS_PERIOD_S
                b = rss_bytes(loop.companion.pid)
                if b is not None:
                    rss.append((now - t0, b / 2**20))

        def done_events() -> int:
            return obs.event_count("goal_reached") + obs.event_count("unreachable")

        k = 0
        while time.monotonic() - t0 < minutes * 60.0 and loop.companion.poll() is None:
            target = targets[k % 2]
            before_rx = obs.event_count("goal_received")
            before_reached, before_done = obs.event_count("goal_reached"), done_events()
            leg_t0 = time.monotonic()
            resend = 0.0
            while obs.event_count("goal_received") == before_rx:
                if time.monotonic() >= resend:
                    obs.send_goal(*target)
                    resend = time.monotonic() + 1.0
                if time.monotonic() - leg_t0 > 30.0 or loop.companion.poll() is not None:
                    break
                sample()
                time.sleep(0.05)
            outcome = "timeout"
            while time.monotonic() - leg_t0 < leg_timeout_s:
                if done_events() > before_done:
                    outcome = ("reached" if obs.event_count("goal_reached") > before_reached
                               else "unreachable")
                    break
                if loop.wait(0.25, on_tick=sample) is not None:
                    outcome = "companion exited"
                    break
                sample()
            legs.append({"leg": k, "target": target, "outcome": outcome,
                         "wall_s": round(time.monotonic() - leg_t0, 2)})
            if first_leg_end_s is None:
                first_leg_end_s = time.monotonic() - t0
            c = obs.counters()
            console.print(f"leg {k} to ({target[0]:g}, {target[1]:g}): {outcome} in "
                          f"{legs[-1]['wall_s']:.1f} s; uploads {c.get('uploads')}, failed "
                          f"{c.get('upload_failures')}, rss "
                          f"{rss[-1][1] if rss else float('nan'):.1f} MB", highlight=False)
            k += 1
        counters = obs.counters()
        sim = loop.finish()
        companion_rc = loop.companion_rc
    growth = rss_growth(rss, first_leg_end_s or 0.0)
    n = {o: sum(1 for g in legs if g["outcome"] == o)
         for o in ("reached", "unreachable", "timeout", "companion exited")}
    row = {"name": "soak", "world": WORLD, "speedup": speedup, "minutes": minutes,
           "wall_s": round(rss[-1][0], 1) if rss else None, "legs": len(legs),
           "legs_reached": n["reached"], "legs_unreachable": n["unreachable"],
           "legs_timeout": n["timeout"] + n["companion exited"],
           "missions_uploaded": counters.get("uploads"),
           "mission_upload_failures": counters.get("upload_failures"),
           "collisions": sim.get("collisions"),
           "collisions_with_movers": collision_kinds(workdir / "sim.log")["mover"],
           "mover_contacts": sim.get("mover_contacts"),
           "min_clearance_m": sim.get("min_clearance_m"), "sim_time_s": sim.get("sim_time_s"),
           "path_length_m": sim.get("path_length_m"), "companion_exit_code": companion_rc,
           **growth, "rss_samples_mb": [[round(t, 1), round(m, 2)] for t, m in rss[::6]]}
    ok = (growth["rss_growth_pct"] is not None and growth["rss_growth_pct"] < MAX_GROWTH_PCT
          and row["mission_upload_failures"] == 0 and row["collisions"] == 0
          and len(legs) > 0 and n["reached"] == len(legs))
    benchutil.print_table(
        f"bench soak: {WORLD} at x{speedup:g}, {minutes:g} min ({benchutil.cpu_model()})",
        ["figure", "value"],
        [[k_, v] for k_, v in row.items() if k_ not in ("name", "rss_samples_mb")],
        console=Console(width=120))
    Console(width=120).print(f"soak {'passed' if ok else 'FAILED'}", highlight=False)
    if args.json:
        benchutil.write_json(args.json, benchutil.bench_object([row]))
    return 0 if ok else 1

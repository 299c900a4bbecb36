"""The companion's planner warm-up loads every kernel its planner then uses.

A kernel first met inside the replanning loop is loaded (or, on a cold numba cache,
compiled) in the middle of a cycle, while the rover follows an old mission. In a fresh
process (numba's dispatchers start empty) the warm-up runs, then the companion's planner
drives bundled worlds with movers crossing and grids that change; no dispatcher of `planner`
may gain a signature after the warm-up, nor run LLVM again once its code pages were released.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

WORLDS = Path(__file__).resolve().parents[2] / "sitl_mock" / "worlds"

SCRIPT = textwrap.dedent(r"""
    import json, sys
    import numpy as np
    from numba.core.registry import CPUDispatcher
    import planner.astar, planner.fitting, planner.improved_apf, planner.metrics
    from companion.config import Config
    from companion.loop import make_planner, warm_up_planner
    from planner.grid import GridMap
    from planner.mapio import load_map
    from pathlib import Path

    MODULES = (planner.astar, planner.fitting, planner.improved_apf, planner.metrics)

    def signatures():
        return {f"{m.__name__}.{k}": len(v.signatures) for m in MODULES
                for k, v in vars(m).items() if isinstance(v, CPUDispatcher)}

    cfg = Config()
    warm_up_planner(cfg)
    before = signatures()
    from companion.memory import release_code_pages, resident_mb
    llvm_loaded_mb = resident_mb()
    llvm_released_mb = release_code_pages()
    llvm_private_mb = resident_mb(private=True)
    cycles = 0
    kinds = set()
    for path in sys.argv[1:]:
        occ = load_map(Path(path)).occupied
        free = np.argwhere(~occ)
        start, goal = free[0][::-1].astype(float), free[-1][::-1].astype(float)
        # movers crossing beside the way, and something new appearing on it every 10 cycles
        fp = make_planner(GridMap(occ), tuple(goal), cfg)
        pose = start.copy()
        for k in range(30):
            mid = 0.5 * (pose + goal)
            movers = [(mid[0] + 8.0 - 0.5 * k, mid[1], 3.0, -5.0, 0.0),
                      (pose[0] + 4.0, pose[1] + 4.0, 3.0, -3.0, -3.0)]
            route = fp.update((float(pose[0]), float(pose[1]), 0.0), movers, 0.1 * k)
            cycles += 1
            kinds.add((route.reason, route.info.get("detour")))
            if route.found and len(route.points) > 1:
                pose = np.asarray(route.points[min(5, len(route.points) - 1)], dtype=float)
            if k % 10 == 9:
                o2 = fp.grid.occupied.copy()
                cx, cy = (0.5 * (pose + np.asarray(route.points[-1] if route.found else goal))
                          ).astype(int)
                o2[max(cy - 3, 0):cy + 3, max(cx - 3, 0):cx + 3] = True
                o2[int(pose[1]), int(pose[0])] = False
                fp.set_grid(GridMap(o2))
        # movers coming head-on along the route: the APF fails, the detour runs
        fp = make_planner(GridMap(occ), tuple(goal), cfg)
        pose, ahead = start.copy(), 0.5 * (start + goal)
        for k in range(10):
            d = (ahead - pose) / max(float(np.hypot(*(ahead - pose))), 1e-9)
            movers = [(ahead[0], ahead[1], 3.0, -4.0 * d[0], -4.0 * d[1]),
                      (ahead[0] - 6 * d[1], ahead[1] + 6 * d[0], 3.0, 4.0 * d[1], -4.0 * d[0])]
            route = fp.update((float(pose[0]), float(pose[1]), 0.0), movers, 0.1 * k)
            cycles += 1
            kinds.add((route.reason, route.info.get("detour")))
            if route.found and len(route.points) > 1:
                pts = np.asarray(route.points, dtype=float)
                pose, ahead = pts[min(8, len(pts) - 1)], pts[min(30, len(pts) - 1)]
    after = signatures()
    print(json.dumps({"cycles": cycles, "kinds": sorted(map(str, kinds)),
                      "llvm_loaded_mb": llvm_loaded_mb, "llvm_released_mb": llvm_released_mb,
                      "llvm_private_mb": llvm_private_mb,
                      "llvm_private_after_mb": resident_mb(private=True),
                      "new": {k: after[k] - before.get(k, 0) for k in after
                              if after[k] != before.get(k, 0)}}))
""")


def test_no_kernel_is_first_loaded_inside_the_loop():
    worlds = [str(WORLDS / f"{w}.toml") for w in ("paper-dynamic-20", "maze", "corridor",
                                                  "paper-fig14", "narrow-slalom")]
    out = subprocess.run([sys.executable, "-c", SCRIPT, *worlds], capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["cycles"] == 200
    # the drives took the loop's paths: reused, replanned on a blocked path, detoured
    kinds = " ".join(report["kinds"])
    assert "reused" in kinds and "blocked" in kinds and "True" in kinds
    assert report["new"] == {}, f"kernels first loaded after the warm-up: {report['new']}"
    # LLVM's code, resident after the loading, was handed back and the drives never ran it
    # again (companion.memory). The kernel keeps pages another process maps too (this test
    # process, when it has run planner tests itself), so what is checked is the pages only
    # the child maps: none of LLVM's code left after the release (its private dirty pages,
    # the library's relocated data, stay), and none faulted back in by the drives.
    if sys.platform.startswith("linux") and report["llvm_released_mb"] > 0:
        assert report["llvm_private_mb"] < 4.0, report
        assert report["llvm_private_after_mb"] < report["llvm_private_mb"] + 1.0, report

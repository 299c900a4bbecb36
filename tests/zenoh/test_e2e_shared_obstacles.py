"""Shared obstacle map, closed loop: rover B routes around a wall only rover A has seen.

Three sims of the same site and three companions, clients of one router, all real processes
on loopback. A is parked beside the wall; B starts 17 m from it (lidar range 12 m) and drives
past it: while B cannot have seen the wall itself, its route must not cross the face A saw
and must keep 0.3 m from it. C is parked far off; `watch --once --json` sees all three.
"""

import json
import math
import subprocess

import pytest

from companion.zenoh_config import open_session

from zenoh_helpers import (Collector, Proc, companion_proc as _companion, free_port,
                           rover_planner, sim_proc, wait_until)

pytestmark = [pytest.mark.zenoh, pytest.mark.e2e, pytest.mark.slow]


SITE = """
[world]
size_m = [40.0, 24.0]
resolution_m = 0.25
[home]
lat_deg = -35.363262
lon_deg = 149.165237
alt_m = 584.0
[rover]
x_m = {x_m}
y_m = {y_m}
yaw_deg = {yaw_deg}
radius_m = 0.3
max_speed_mps = 2.0
[goal]
x_m = 36.0
y_m = 12.0
tolerance_m = 0.75
[[obstacle]]
kind = "box"
x_m = 20.0
y_m = 12.0
width_m = 1.0
height_m = 6.0
"""
BOX = (19.5, 9.0, 20.5, 15.0)      # x0, y0, x1, y1 of the wall both sims hold
LIDAR_RANGE_M = 12.0


def _dist_to_box(x, y):
    dx = max(BOX[0] - x, 0.0, x - BOX[2])
    dy = max(BOX[1] - y, 0.0, y - BOX[3])
    return math.hypot(dx, dy)


A_AT = (13.0, 16.0)
# A's 5 deg sectors cannot tell where in its last wedge the face ends: at the bottom corner,
# 9.5 m off, a wedge is 0.83 m wide, and a wall end that far is drawn at the last sector's
# point (drawn on into the wedge only within 3 m: far off that closes real gaps). The face A
# resolves ends one wedge short of the corner.
FACE_Y0 = BOX[1] + math.hypot(BOX[0] - A_AT[0], BOX[1] - A_AT[1]) * math.radians(5.0)


def _dist_to_west_face(x, y):
    """Distance (m) to the part of the wall's west face rover A resolves from (13, 16)."""
    return math.hypot(BOX[0] - x, max(FACE_Y0 - y, 0.0, y - BOX[3])) if x <= BOX[0] else 0.0


def _route_clear_of_box(points, clearance_m):
    """True when the route never crosses the face A saw and keeps `clearance_m` from it on
    A's side. What A cannot have told B (the east and south faces nobody saw, the face's last
    wedge A cannot resolve) B rounds on its own sensor when it gets there."""
    for (xa, ya), (xb, yb) in zip(points, points[1:]):
        n = max(1, int(math.hypot(xb - xa, yb - ya) / 0.05))
        for k in range(n + 1):
            t = k / n
            x, y = xa + t * (xb - xa), ya + t * (yb - ya)
            through = _dist_to_box(x, y) == 0.0 and FACE_Y0 <= y <= BOX[3]
            if through or (x <= BOX[0] and _dist_to_west_face(x, y) < clearance_m):
                return False
    return True


def test_rover_b_avoids_a_wall_only_rover_a_has_seen(tmp_path):
    """A (parked beside the wall) shares it; B, 17 m away (lidar 12 m), routes around it.

    A third rover C, parked far off, makes it a fleet of three on one router, all of which
    `watch --once --json` sees.
    """
    # the straight route B would take without A's help runs through the wall
    assert not _route_clear_of_box([(2.0, 12.0), (36.0, 12.0)], 0.0)
    router_ep = f"tcp/127.0.0.1:{free_port()}"
    procs = []
    s = None
    try:
        router = Proc(rover_planner("router", "--listen", router_ep))
        procs.append(router)
        router.wait_line("ready router")
        s = open_session("client", [router_ep], timeout_s=20.0)
        got = Collector()
        s.declare_subscriber("rover/*/planner/*", got)
        ports = {1: free_port(), 2: free_port(), 3: free_port()}
        starts = {1: (13.0, 16.0, -45.0), 2: (2.0, 12.0, 0.0), 3: (33.0, 3.0, 90.0)}
        for sysid, (x, y, yaw) in starts.items():
            world = tmp_path / f"site{sysid}.toml"
            world.write_text(SITE.format(x_m=x, y_m=y, yaw_deg=yaw))
            procs.append(sim_proc(ports[sysid], sysid, world, tmp_path / f"r{sysid}.json",
                                  speedup=2))
            procs[-1].wait_line("ready")
        # A and C: no goal, they only look
        for sysid in (1, 3):
            procs.append(_companion(ports[sysid], "--zenoh-mode", "client", "--zenoh-connect",
                                    router_ep))

        def a_sees_wall():
            for p in reversed(got.by_key("rover/1/planner/obstacles")[-5:]):
                obs = json.loads(p)["obstacles"]
                if any(_dist_to_box(o["x_m"], o["y_m"]) < 1.0 and BOX[1] < o["y_m"] < BOX[3]
                       for o in obs):
                    return True
            return False
        wait_until(a_sees_wall, timeout_s=60.0, what="rover 1 sharing the wall's west face")
        # B: drives to (36, 12)
        procs.append(_companion(ports[2], "--zenoh-mode", "client", "--zenoh-connect",
                                router_ep, goal=(36.0, 12.0)))
        samples = []   # (B's distance to the wall when the path came, path points)

        def b_paths_while_blind():
            samples.clear()
            pos = None
            with got.lock:
                items = list(got.items)
            for k, p in items:
                if k == "rover/2/planner/state":
                    st = json.loads(p)
                    if st.get("x_m") is not None:
                        pos = (st["x_m"], st["y_m"])
                elif k == "rover/2/planner/path" and pos is not None:
                    pts = json.loads(p).get("global") or []   # the whole route to the goal
                    if len(pts) >= 2:
                        samples.append((_dist_to_box(*pos), pts))
            return any(d > LIDAR_RANGE_M + 0.5 for d, _ in samples)
        wait_until(b_paths_while_blind, timeout_s=60.0,
                   what="a route from rover 2 while it is out of lidar range of the wall")
        blind = [pts for d, pts in samples if d > LIDAR_RANGE_M + 0.5]
        # the last route B planned before it could have seen the wall already goes round it
        assert blind[-1][-1] == pytest.approx([36.0, 12.0], abs=1.0)
        a_obs = [(round(o["x_m"], 1), round(o["y_m"], 1), round(o["radius_m"], 2)) for o in
                 json.loads(got.by_key("rover/1/planner/obstacles")[-1])["obstacles"]]
        assert _route_clear_of_box(blind[-1], 0.3), \
            f"B's route {[(round(x, 1), round(y, 1)) for x, y in blind[-1][::10]]}, A shared {a_obs}"
        res = subprocess.run(rover_planner("watch", "--zenoh-mode", "client", "--connect",
                                           router_ep, "--once", "--json", "--timeout-s", "10"),
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, res.stderr
        rovers = json.loads(res.stdout)["rovers"]
        assert set(rovers) == {"1", "2", "3"}
        assert rovers["3"]["x_m"] == pytest.approx(33.0, abs=0.2)
    finally:
        if s is not None:
            s.close()
        for p in reversed(procs):
            p.__exit__(None, None, None)

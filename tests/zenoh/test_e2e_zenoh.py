"""Closed loop over Zenoh: sims and companions as real processes on loopback.

- a goal sent on `rover/<sysid>/goal` redirects a running rover, which ends at the new goal;
- a fleet of three sims and three companions shares one router; `watch --once --json` sees
  all three.
"""

import json
import math
import subprocess

import pytest
from companion.zenoh_config import open_session

from zenoh_helpers import (Collector, Proc, companion_proc as _companion, free_port,
                           rover_planner, sim_proc, wait_until)

pytestmark = [pytest.mark.zenoh, pytest.mark.e2e, pytest.mark.slow]

SPEEDUP = 4


def _latest_state(collector, sysid):
    got = collector.by_key(f"rover/{sysid}/planner/state")
    return json.loads(got[-1]) if got else None


def test_goal_over_zenoh_redirects_a_running_rover(tmp_path):
    sim_port, zep = free_port(), f"tcp/127.0.0.1:{free_port()}"
    results = tmp_path / "results.json"
    new_goal = (15.0, 4.0)      # the world's goal is (15, 15); the rover starts at (2, 2)
    with sim_proc(sim_port, 1, "open-field", results, speedup=SPEEDUP) as sim:
        sim.wait_line("ready")
        with _companion(sim_port, "--zenoh-listen", zep, goal=(15.0, 15.0)) as comp:
            s = open_session("peer", [zep], timeout_s=20.0)
            try:
                states, events = Collector(), Collector()
                s.declare_subscriber("rover/1/planner/state", states)
                s.declare_subscriber("rover/1/planner/events", events)
                moving = wait_until(
                    lambda: (st := _latest_state(states, 1)) and st.get("mode") == "AUTO"
                    and st.get("y_m") is not None and st["y_m"] > 3.0 and st,
                    timeout_s=90.0, what="rover 1 driving in AUTO toward (15, 15)")
                assert moving["goal"] == {"x_m": 15.0, "y_m": 15.0}

                def sent_and_received():
                    s.put("rover/1/goal", json.dumps({"schema": 1, "x_m": new_goal[0],
                                                      "y_m": new_goal[1]}))
                    return any(json.loads(p)["kind"] == "goal_received"
                               for p in events.by_key("rover/1/planner/events"))
                wait_until(sent_and_received, timeout_s=20.0, step_s=0.5,
                           what="goal_received event")
                wait_until(lambda: (_latest_state(states, 1) or {}).get("goal")
                           == {"x_m": new_goal[0], "y_m": new_goal[1]},
                           timeout_s=20.0, what="state showing the new goal")
                rc = comp.p.wait(120)
            finally:
                s.close()
        assert rc == 0, comp.stderr_text()[-3000:]
        assert sim.stop() == 0
    res = json.loads(results.read_text())
    assert res["collisions"] == 0
    assert math.hypot(res["final_x_m"] - new_goal[0], res["final_y_m"] - new_goal[1]) < 0.75
    assert not res["reached_goal"]     # it never went to the world's own goal (15, 15)


WORLD = """
[world]
size_m = [20.0, 20.0]
resolution_m = 0.25
[home]
lat_deg = -35.363262
lon_deg = 149.165237
alt_m = 584.0
[rover]
x_m = {x_m}
y_m = 2.0
yaw_deg = 0.0
radius_m = 0.3
max_speed_mps = 2.0
"""


def test_fleet_of_three_through_one_router(tmp_path):
    """Companions start before the router (they retry), join it as clients; watch sees all."""
    router_ep = f"tcp/127.0.0.1:{free_port()}"
    procs = []
    try:
        sim_ports = {}
        for sysid in (1, 2, 3):
            world = tmp_path / f"w{sysid}.toml"
            world.write_text(WORLD.format(x_m=2.0 + 3.0 * sysid))
            sim_ports[sysid] = free_port()
            # real time: three parked rovers need no speed-up, and six processes share the CPU
            procs.append(sim_proc(sim_ports[sysid], sysid, world, tmp_path / f"r{sysid}.json",
                                  speedup=1))
            procs[-1].wait_line("ready")
        for sysid in (1, 2, 3):
            procs.append(_companion(sim_ports[sysid], "--zenoh-mode", "client",
                                    "--zenoh-connect", router_ep))
        router = Proc(rover_planner("router", "--listen", router_ep))
        procs.append(router)
        router.wait_line("ready router")

        last = {}

        def three():
            res = subprocess.run(
                rover_planner("watch", "--zenoh-mode", "client", "--connect", router_ep,
                              "--once", "--json", "--timeout-s", "3"),
                capture_output=True, text=True, timeout=60)
            out = json.loads(res.stdout) if res.stdout.strip() else {"rovers": {}}
            last["rovers"] = sorted(out["rovers"])
            return out if set(out["rovers"]) == {"1", "2", "3"} else None
        try:
            out = wait_until(three, timeout_s=60.0, step_s=0.5,
                             what="watch seeing rovers 1, 2, 3")
        except BaseException:
            for p in procs[3:6]:
                print("companion exit", p.p.poll(), p.stderr_text()[-1500:])
            print("watch last saw", last)
            raise
        for sysid in (1, 2, 3):
            st = out["rovers"][str(sysid)]
            assert st["schema"] == 1 and st["sysid"] == sysid
            assert st["x_m"] == pytest.approx(2.0 + 3.0 * sysid, abs=0.2)
        for p in procs[3:6]:
            assert p.p.poll() is None, p.stderr_text()[-2000:]
        # SIGTERM closes each companion's bus: they exit 0 instead of hanging at exit
        rcs = [p.stop() for p in procs[3:6]]
        assert rcs == [0, 0, 0], [p.stderr_text()[-800:] for p in procs[3:6]]
    finally:
        for p in reversed(procs):
            p.__exit__(None, None, None)

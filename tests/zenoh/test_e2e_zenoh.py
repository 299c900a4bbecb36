"""Closed loop over Zenoh: sims and companions as real processes on loopback.

- a goal sent on `rover/<sysid>/goal` redirects a running rover, which ends at the new goal;
- a fleet of three sims and three companions shares one router; `watch --once --json` sees
  all three.
"""

import json
import math

import pytest
import zenoh

from companion.zenoh_config import open_session

from zenoh_helpers import Collector, Proc, free_port, rover_planner, wait_until

pytestmark = [pytest.mark.zenoh, pytest.mark.e2e, pytest.mark.slow]

SPEEDUP = "4"


def _sim(port, sysid, world, results):
    return Proc(rover_planner("sim", "--world", str(world), "--listen", f"tcp:127.0.0.1:{port}",
                              "--sysid", str(sysid), "--speedup", SPEEDUP,
                              "--results", str(results)))


def _companion(port, *zenoh_args, goal=None):
    argv = ["companion", "--mavlink", f"tcp:127.0.0.1:{port}", "--auto-arm",
            "--goal-tolerance-m", "0.5", *zenoh_args]
    if goal is not None:
        argv += ["--goal-enu", f"{goal[0]},{goal[1]}"]
    return Proc(rover_planner(*argv))


def _latest_state(collector, sysid):
    got = collector.by_key(f"rover/{sysid}/planner/state")
    return json.loads(got[-1]) if got else None


def test_goal_over_zenoh_redirects_a_running_rover(tmp_path):
    sim_port, zep = free_port(), f"tcp/127.0.0.1:{free_port()}"
    results = tmp_path / "results.json"
    new_goal = (15.0, 4.0)      # the world's goal is (15, 15); the rover starts at (2, 2)
    with _sim(sim_port, 1, "open-field", results) as sim:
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

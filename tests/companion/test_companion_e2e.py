"""Closed loop: `rover-planner sim` and `rover-planner companion` as separate processes, real
TCP MAVLink on loopback, the sim at speed-up. Outcomes are read from the sim's results file
(the world's own referee) and the companion's exit code and log.
"""

import re

import pytest
from closed_loop import run_closed_loop

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.timeout(400)]

SPEEDUP = 3.0


def assert_arrived(o):
    assert o.rc == 0, f"companion exit {o.rc}; log tail:\n{o.companion_log[-3000:]}"
    assert o.results.get("reached_goal") is True, o.results
    assert o.results["mode"] == "HOLD", o.results
    assert o.results["collisions"] == 0, (
        f"{o.results['collisions']} collision(s), mover contacts "
        f"{o.results.get('mover_contacts')}, min clearance {o.results.get('min_clearance_m')} m;"
        f" companion log tail:\n{o.companion_log[-3000:]}")


@pytest.mark.parametrize("world, use_map", [
    ("paper-fig14", True),
    ("paper-fig14", False),
    ("corridor", True),
    ("maze", True),
    ("paper-dynamic-20", True),
    ("paper-dynamic-20", False),
    ("corridor", False),
    ("maze", False),
])
def test_reaches_goal_without_collision(world, use_map):
    assert_arrived(run_closed_loop(world, use_map=use_map, speedup=SPEEDUP, timeout_s=150))


def test_unreachable_goal_exits_1_in_hold_with_statustext():
    o = run_closed_loop("unreachable", use_map=True, speedup=SPEEDUP, timeout_s=120)
    assert o.rc == 1, o.companion_log[-2000:]
    assert o.results["mode"] == "HOLD"
    assert o.results["collisions"] == 0
    assert re.search(r"STATUSTEXT: rover-planner: goal unreachable", o.companion_log)


def test_lossy_slow_link_still_arrives():
    o = run_closed_loop("paper-fig14", use_map=True, speedup=SPEEDUP, timeout_s=240,
                        sim_args=["--loss", "0.2", "--latency-ms", "100"])
    assert_arrived(o)
    assert re.search(r"uploaded \d+ waypoints", o.companion_log)


def test_reboot_resyncs_and_arrives():
    o = run_closed_loop("paper-fig14", use_map=True, speedup=SPEEDUP, timeout_s=240,
                        sim_args=["--reboot-at-s", "30"])
    assert_arrived(o)
    assert "re-synchronising" in o.companion_log
    assert re.search(r"uploaded \d+ waypoints \(autopilot re-sync\)", o.companion_log)


def test_lidar_dropout_holds_and_never_drives():
    # every sector reads "no data": the companion is blind, must hold and never arrive (30 s
    # wall at x3 is 90 sim s, twice what the mapped drive takes; resuming when scans come back
    # is tested in test_companion_protocol)
    o = run_closed_loop("paper-fig14", use_map=True, speedup=SPEEDUP, timeout_s=30,
                        sim_args=["--lidar-dropout", "1.0"])
    assert o.rc is None  # still holding when stopped
    assert "HOLD: range sensor stale" in o.companion_log
    assert not re.search(r"uploaded \d+ waypoints", o.companion_log)
    assert o.results["path_length_m"] < 0.5

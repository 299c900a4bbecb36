"""`rover-planner demo` end to end, the orchestration's cleanup, and the demo/bench helpers."""

import json
import os
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest

from rover_planner.bench_scenarios import scenarios, totals
from rover_planner.bench_soak import rss_growth
from rover_planner.closedloop import Child, ClosedLoopError, collision_kinds
from rover_planner.demo import ascii_map
from rover_planner.rundraw import draw_run
from sitl_mock.world import StaticWorld, load_world, parse_world

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RESULT_KEYS = {"schema", "world", "reached_goal", "collisions", "min_clearance_m", "sim_time_s",
               "path_length_m", "missions_received", "final_x_m", "final_y_m", "mode", "armed",
               "mover_contacts", "replans", "missions_uploaded", "cycle_median_s", "wall_time_s",
               "companion_exit_code", "success"}


def png_size(path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR; fails when the file is not a PNG."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


def _gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def _wait(cond, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while not (value := cond()):
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.05)
    return value


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.timeout(420)
def test_demo_headless_json_reaches_the_goal(tmp_path):
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "rover_planner", "demo", "--headless", "--json",
                          "--out", str(out)],
                         capture_output=True, text=True, timeout=400)
    printed = json.loads(res.stdout)
    written = json.loads((out / "results.json").read_text())
    assert printed == written
    assert RESULT_KEYS <= set(written)
    assert written["world"] == "paper-dynamic-20"
    assert written["reached_goal"] is True, res.stderr[-3000:]
    assert written["collisions"] == 0, res.stderr[-3000:]
    assert res.returncode == 0, res.stderr[-3000:]
    assert written["success"] is True and written["companion_exit_code"] == 0
    assert written["missions_uploaded"] >= 1
    assert np.hypot(written["final_x_m"] - 17.0, written["final_y_m"] - 18.0) <= 0.75
    w, h = png_size(out / "run.png")
    assert w > 300 and h > 300
    assert "dist" in res.stderr      # plain progress lines went to stderr, not into the JSON


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.timeout(180)
def test_demo_sigterm_stops_every_child(tmp_path):
    demo = subprocess.Popen([sys.executable, "-m", "rover_planner", "demo", "--headless",
                             "--speedup", "2", "--out", str(tmp_path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc = psutil.Process(demo.pid)
        kids = _wait(lambda: (k := proc.children()) and len(k) >= 2 and k, 90,
                     "the demo's sim and companion")
        cmdlines = [" ".join(k.cmdline()) for k in kids]
        assert any(" sim " in c for c in cmdlines) and any(" companion " in c for c in cmdlines)
        assert all(os.getpgid(k.pid) == k.pid for k in kids)   # each in its own process group
        demo.send_signal(signal.SIGTERM)
        rc = demo.wait(60)
        assert rc != 0
        for k in kids:
            _wait(lambda: _gone(k.pid), 30, f"child {k.pid} to exit")
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait(10)


def test_child_stop_takes_its_whole_process_group():
    code = ("import subprocess, sys, time;"
            "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)']);"
            "print('ready', p.pid, flush=True); time.sleep(120)")
    child = Child("sleeper", [sys.executable, "-c", code])
    try:
        grandchild = int(child.wait_line("ready", 30).split()[1])
        assert psutil.pid_exists(grandchild)
    finally:
        rc = child.stop(timeout_s=5)
    assert rc == -signal.SIGTERM
    _wait(lambda: _gone(grandchild), 10, "the grandchild to be stopped with its group")


def test_child_wait_line_reports_an_early_exit():
    child = Child("quitter", [sys.executable, "-c",
                              "import sys; sys.stderr.write('bad world\\n'); sys.exit(2)"])
    try:
        with pytest.raises(ClosedLoopError, match="exited with code 2.*\n.*bad world"):
            child.wait_line("ready", 30)
    finally:
        child.stop()


WORLD = """
[world]
size_m = [8.0, 4.0]
resolution_m = 0.5
[home]
lat_deg = -35.0
lon_deg = 149.0
[rover]
x_m = 0.75
y_m = 0.75
[goal]
x_m = 7.25
y_m = 3.25
[[obstacle]]
kind = "box"
x_m = 4.0
y_m = 2.0
width_m = 1.0
height_m = 4.0
"""


def test_ascii_map_by_hand():
    world = parse_world(WORLD)
    raster = StaticWorld(world).raster
    rows = ascii_map(world, raster, (0.75, 0.75), (7.25, 3.25), [(2.25, 3.25, 0.3)],
                     [(5.25, 0.75)], cols=8)
    # 8 columns of 1 m; at least 4 rows (here of 1 m); north row first. The box spans x 3.5..4.5,
    # half of columns 3 and 4 each (more than the 30 % that makes a '#').
    assert rows == ["  o##  G",
                    "   ##   ",
                    "   ##   ",
                    "R  ##*  "]


def test_draw_run_writes_a_png(tmp_path):
    world = load_world("paper-fig14")
    driven = [(1.0, 1.0), (5.0, 7.0), (17.0, 18.0)]
    png = draw_run(tmp_path / "run.png", world, driven, [[[1, 1], [17, 18]]],
                   [[(8.0, 9.0, 0.3)], [(8.2, 9.1, 0.3)]], title="t", subtitle="s")
    w, h = png_size(png)
    assert w > 300 and h > 300


def test_rss_growth_by_hand():
    samples = [(0, 50.0), (5, 100.0), (10, 100.0), (15, 102.0), (200, 109.0), (205, 111.0),
               (210, 110.0)]
    g = rss_growth(samples, warm_s=5, window_s=20)
    assert g["rss_baseline_mb"] == 100.0          # median of 100, 100, 102 (t in [5, 25])
    assert g["rss_end_mb"] == 110.0               # median of 109, 111, 110 (last 20 s)
    assert g["rss_growth_pct"] == 10.0
    assert g["rss_max_mb"] == 111.0


def test_scenario_suite_covers_the_issue():
    suite = scenarios()
    assert len(suite) >= 20
    assert len({s.name for s in suite}) == len(suite)
    kinds = " ".join(s.kind for s in suite)
    for word in ("static", "20 movers", "narrow", "Fig. 14", "geofence"):
        assert word in kinds
    assert sum(not s.reachable for s in suite) >= 2
    for s in suite:
        world = load_world(s.world)
        assert world.goal is not None
        if "20 movers" in s.kind:
            assert world.random_movers is not None and world.random_movers.count == 20


def test_totals_count_outcomes():
    rows = [{"name": "a", "reachable": True, "outcome": "reached", "collisions": 0, "ok": True},
            {"name": "b", "reachable": True, "outcome": "timeout", "collisions": 1, "ok": False},
            {"name": "c", "reachable": False, "outcome": "unreachable", "collisions": 0,
             "ok": True}]
    t = totals(rows)
    assert (t["reached"], t["reachable"], t["reached_pct"]) == (1, 2, 50.0)
    assert (t["unreachable_reported"], t["unreachable"]) == (1, 1)
    assert t["collisions"] == 1 and t["failed"] == ["b"]


def test_collision_kinds_from_sim_log(tmp_path):
    log = tmp_path / "sim.log"
    log.write_text(
        "2026 WARNING sitl_mock.scene: collision 1: mover 5 at (4.46, 5.42), rover at (4.06, 5.00)\n"
        "2026 WARNING sitl_mock.scene: collision 2: static obstacle or border at (8.2, 7.2)\n"
        "2026 WARNING sitl_mock.scene: collision 3: mover 1 at (1.0, 1.0), rover at (1.5, 1.0)\n"
        "2026 INFO sitl_mock.sim: mission received, 4 items\n")
    assert collision_kinds(log) == {"mover": 2, "static": 1}
    assert collision_kinds(tmp_path / "missing.log") == {"mover": 0, "static": 0}

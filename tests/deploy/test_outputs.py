"""--log-file (rotating, one line per event), --record (JSON lines) and its PNG, and a short
closed loop that writes all three plus --save-missions."""

import json
import logging
import re
import zlib

import numpy as np
import pytest
from deploy_helpers import rover_planner

from companion.bus_payloads import map_payload
from companion.logfile import close_log_file, log_event, setup_log_file
from companion.record import read_record
from planner.grid import GridMap

LINE = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z (INFO|WARNING|ERROR) [\w.]+: \S")


def test_log_file_rotates_and_keeps_one_line_per_event(tmp_path):
    path = tmp_path / "logs" / "companion.log"
    handler = setup_log_file(path, max_bytes=4000, backups=2)
    try:
        other = logging.getLogger("companion.loop")
        other.info("not an event: stays out of the file")
        other.warning("a warning\nover two lines")
        for k in range(300):
            log_event("mission_uploaded", items=k, reason="route moved 0.40 m", crc32="1afd846d")
        log_event("hold", reason="range sensor stale")
    finally:
        close_log_file(handler)
    files = sorted(p.name for p in path.parent.iterdir())
    assert files == ["companion.log", "companion.log.1", "companion.log.2"]  # 2 backups, no more
    assert all(p.stat().st_size <= 4000 for p in path.parent.iterdir())
    lines = path.read_text().splitlines()
    assert all(LINE.match(ln) for ln in lines), lines[:3]
    assert lines[-1].endswith('companion.events: hold reason="range sensor stale"')
    assert re.search(r'companion.events: mission_uploaded items=299 reason="route moved 0.40 m" '
                     r'crc32=1afd846d$', lines[-2])
    oldest = (path.parent / "companion.log.2").read_text().splitlines()
    assert all(LINE.match(ln) for ln in oldest)
    assert not any("not an event" in ln for ln in lines + oldest)


def test_warning_lines_are_folded_to_one(tmp_path):
    handler = setup_log_file(tmp_path / "c.log")
    try:
        logging.getLogger("companion.link").warning("first\nsecond")
    finally:
        close_log_file(handler)
    (line,) = (tmp_path / "c.log").read_text().splitlines()
    assert line.endswith("WARNING companion.link: first | second")


def _synthetic_record(path):
    occ = np.zeros((40, 60), bool)
    occ[10:30, 25:28] = True                       # a wall the rover went around
    mp = map_payload(0, GridMap(occ, 0.25, (-2.0, -2.0)), 30.0, 0.0)
    lines = [{"schema": 1, "kind": "start", "home": {"lat_deg": -35.0, "lon_deg": 149.0,
                                                    "alt_m": 0.0}, "goal": {"x_m": 10.0, "y_m": 2.0}}]
    for k in range(31):
        x = k / 3.0
        y = 4.0 * np.sin(np.pi * k / 30.0)
        lines.append({"schema": 1, "kind": "sample", "t_s": float(k), "x_m": x, "y_m": y,
                      "yaw_rad": 0.0, "mode": "AUTO", "armed": True,
                      "holding": "no route" if k == 12 else None, "goal": [10.0, 2.0],
                      "route": [[x, y], [10.0, 2.0]] if k % 10 == 0 else [[10.0, 2.0]],
                      "obstacles": [[8.0 - k * 0.05, 6.0, 0.3]]})
        if k == 12:
            lines.append({"schema": 1, "kind": "event", "t_s": 12.0, "event": "hold",
                          "reason": "no route"})
    lines.append({"schema": 1, "kind": "map", **{k: mp[k] for k in (
        "stamp_s", "encoding", "width", "height", "resolution_m", "origin_m", "data")}})
    text = "\n".join(json.dumps(ln) for ln in lines) + '\n{"schema": 1, "kind": "sam'  # cut short
    path.write_text(text)


def test_record_is_read_back_and_drawn(tmp_path):
    import matplotlib.image

    rec_path = tmp_path / "run.jsonl"
    _synthetic_record(rec_path)
    rec = read_record(rec_path)
    assert len(rec["samples"]) == 31 and rec["skipped"] == 1 and rec["map"] is not None
    # a service appends run after run: the last run is the one read (and drawn)
    earlier = '{"schema": 1, "kind": "start", "goal": null}\n' + \
        '{"schema": 1, "kind": "sample", "t_s": 0.0, "x_m": 99.0, "y_m": 99.0}\n'
    two = tmp_path / "two.jsonl"
    two.write_text(earlier + rec_path.read_text())
    rec2 = read_record(two)
    assert rec2["runs"] == 2 and rec2["samples"] == rec["samples"]
    from companion.record import FlightRecorder

    FlightRecorder(rec_path).close()          # reopened after the cut: the half line is ended
    assert rec_path.read_text().endswith('"kind": "sam\n')
    done = rover_planner("figures", "--record", str(rec_path), "--out", str(tmp_path / "fig"))
    assert done.returncode == 0, done.stderr
    png = tmp_path / "fig" / "run.png"
    assert done.stdout.strip() == str(png)
    img = matplotlib.image.imread(png)
    assert img.shape[0] > 300 and img.shape[1] > 400
    rgb = img[..., :3]
    green = (rgb[..., 1] > 0.5) & (rgb[..., 0] < 0.3) & (rgb[..., 2] < 0.3)   # driven path
    dark = (rgb.sum(axis=-1) < 1.2)                                            # wall, axes, text
    assert green.sum() > 200 and dark.sum() > 500


def test_figures_record_bad_input_is_one_line(tmp_path):
    empty = tmp_path / "empty.jsonl"
    empty.write_text('{"schema": 1, "kind": "start"}\n')
    done = rover_planner("figures", "--record", str(empty), "--out", str(tmp_path))
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "no samples" in done.stderr
    done = rover_planner("figures", "--record", str(tmp_path / "nope.jsonl"), "--out", str(tmp_path))
    assert done.returncode == 2 and "no such file" in done.stderr


@pytest.mark.e2e
@pytest.mark.slow
def test_closed_loop_writes_log_record_and_missions(tmp_path, start_sim):
    sim = start_sim("--world", "open-field", "--speedup", "4")
    log_path, rec_path, missions = tmp_path / "log" / "c.log", tmp_path / "r.jsonl", tmp_path / "m"
    done = rover_planner("companion", "--mavlink", sim.address, "--goal-enu", "6,5",
                         "--no-zenoh", "--auto-arm", "--goal-tolerance-m", "0.5",
                         "--log-file", str(log_path), "--record", str(rec_path),
                         "--save-missions", str(missions), timeout_s=240)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = log_path.read_text().splitlines()
    assert all(LINE.match(ln) for ln in lines)
    events = [ln.split("companion.events: ", 1)[1] for ln in lines if "companion.events: " in ln]
    assert events[0].startswith("connected conn=tcp:127.0.0.1:")
    assert any(e.startswith("goal_reached ") for e in events)
    assert events[-1] == "exit code=0"
    uploads = [e for e in events if e.startswith("mission_uploaded ")]
    files = sorted(missions.iterdir())
    assert uploads and len(files) == len(uploads)
    crcs = {f"{zlib.crc32(f.read_bytes()):08x}" for f in files}
    for e in uploads:
        assert re.search(r"items=\d+ reason=\S", e)
        assert e.rsplit("crc32=", 1)[1] in crcs           # the log names the saved file's CRC
    rec = read_record(rec_path)
    assert rec["start"]["home"]["lat_deg"] == pytest.approx(-35.363262)
    t = [s["t_s"] for s in rec["samples"]]
    # one sample per second of autopilot time at most (never bunched); longer gaps where a
    # cycle itself took long (the planner's first call loads numba kernels as the sim runs on)
    assert len(t) >= 3 and np.diff(t[:-1]).min() >= 0.9, t   # (the last one is written at exit)
    last = rec["samples"][-1]
    assert np.hypot(last["x_m"] - 6, last["y_m"] - 5) < 1.5
    assert any(s["route"] for s in rec["samples"])
    assert rec["map"] is not None
    fig = rover_planner("figures", "--record", str(rec_path), "--out", str(tmp_path))
    assert fig.returncode == 0 and (tmp_path / "r.png").stat().st_size > 10_000

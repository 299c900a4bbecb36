"""`rover-planner plan` and `bench movingai` exit codes and outputs (in-process main())."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from rover_planner.cli import main

MAPS_DIR = Path(__file__).resolve().parents[2] / ".." / "shared" / "maps"


@pytest.fixture()
def ascii_map(tmp_path):
    path = tmp_path / "m.txt"
    path.write_text("....#...\n....#...\n........\n....#...\n")
    return path


@pytest.fixture()
def walled_map(tmp_path):
    path = tmp_path / "w.txt"
    path.write_text("...#...\n...#...\n")
    return path


def _run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_json_found(capsys, ascii_map):
    code, out, err = _run(capsys, ["plan", "--map", str(ascii_map), "--start", "0,0",
                                   "--goal", "7,0", "--json"])
    assert code == 0, err
    data = json.loads(out)
    assert set(data) >= {"found", "path", "length", "expanded", "computed", "elapsed_s"}
    assert data["found"] and data["path"][0] == [0, 0] and data["path"][-1] == [7, 0]
    assert data["length"] == pytest.approx(3 + 4 * 2 ** 0.5)  # diagonals may not cut the wall ends


def test_plan_human_output_and_png(capsys, ascii_map, tmp_path):
    png = tmp_path / "out.png"
    code, out, _ = _run(capsys, ["plan", "--map", str(ascii_map), "--start", "0,0",
                                 "--goal", "7,3", "--algorithm", "improved-astar",
                                 "--png", str(png)])
    assert code == 0
    assert "path found" in out and "(0,0)" in out and "(7,3)" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_no_path_exits_1(capsys, walled_map):
    code, out, _ = _run(capsys, ["plan", "--map", str(walled_map), "--start", "0,0",
                                 "--goal", "6,1", "--json"])
    assert code == 1 and json.loads(out)["found"] is False


@pytest.mark.parametrize("args, needle", [
    (["--map", "MISSING.map", "--start", "0,0", "--goal", "1,1"], "not found"),
    (["--map", "{bad}", "--start", "0,0", "--goal", "1,1"], "line 2"),
    (["--map", "{map}", "--start", "9,0", "--goal", "1,1"], "start (9, 0) is outside"),
    (["--map", "{map}", "--start", "0,0", "--goal", "4,0"], "goal (4, 0) is inside"),
    (["--map", "{map}", "--start", "0;0", "--goal", "1,1"], "--start"),
    (["--map", "{map}", "--start", "0,0", "--goal", "1,nan"], "--goal"),
    (["--map", "{map}", "--start", "0,0", "--goal", "1,1", "--algorithm", "dfs"], "dfs"),
    (["--map", "{map}", "--start", "0,0", "--goal", "1,1", "--obstacles", "MISSING.json"],
     "not found"),
])
def test_plan_bad_input_is_one_line_exit_2(capsys, tmp_path, ascii_map, args, needle):
    bad = tmp_path / "bad.txt"
    bad.write_text("....\n..\n")
    argv = ["plan"] + [a.replace("{map}", str(ascii_map)).replace("{bad}", str(bad))
                       .replace("MISSING", str(tmp_path / "missing")) for a in args]
    code, out, err = _run(capsys, argv)
    assert code == 2
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_plan_obstacles_file_is_read(capsys, ascii_map, tmp_path):
    obs = tmp_path / "o.json"
    obs.write_text("[[2, 2, 0.5], [5, 1, 0.4, 0.1, 0.0]]")
    code, _, err = _run(capsys, ["plan", "--map", str(ascii_map), "--start", "0,0",
                                 "--goal", "7,0", "--obstacles", str(obs), "--seed", "3"])
    assert code == 0, err
    obs.write_text("[[2, 2]]")
    code, _, err = _run(capsys, ["plan", "--map", str(ascii_map), "--start", "0,0",
                                 "--goal", "7,0", "--obstacles", str(obs)])
    assert code == 2 and "item 0" in err


def test_bench_movingai_missing_dir_is_exit_2(capsys, tmp_path):
    code, _, err = _run(capsys, ["bench", "movingai", "--maps", str(tmp_path / "none")])
    assert code == 2 and err.count("\n") == 1


@pytest.mark.skipif(not (MAPS_DIR / "arena.map").is_file(), reason=f"no arena.map in {MAPS_DIR}")
def test_bench_movingai_writes_the_json_object(capsys, tmp_path):
    maps = tmp_path / "maps"
    maps.mkdir()
    for name in ("arena.map", "arena.map.scen"):
        shutil.copy(MAPS_DIR / name, maps / name)
    out_json = tmp_path / "b.json"
    code, out, err = _run(capsys, ["bench", "movingai", "--maps", str(maps), "--queries", "3",
                                   "--json", str(out_json)])
    assert code == 0, err
    data = json.loads(out_json.read_text())
    assert data["schema"] == 1 and data["machine"] and data["date"]
    rows = {r["name"]: r for r in data["rows"]}
    for alg in ("astar", "jps", "bidirectional-astar", "heapq-reference", "pyastar2d"):
        row = rows[f"arena/{alg}"]
        assert row["queries"] == 3 and row["median_s"] > 0 and row["p95_s"] >= row["median_s"]
    for alg in ("astar", "jps", "bidirectional-astar", "heapq-reference"):
        assert rows[f"arena/{alg}"]["optimal_length_count"] == 3
    assert rows["arena/pyastar2d"]["ratio_to_peer"] == 1.0
    assert rows["first-call/astar"]["first_call_s"] > 0


def test_bench_dispatcher_names_a_missing_suite():
    import argparse

    from rover_planner import bench_cmd
    from rover_planner.cli import CliError

    with pytest.raises(CliError, match="suite nosuch is not built yet"):
        bench_cmd.run(argparse.Namespace(suite="nosuch"))


def test_benchutil_statistics_and_object():
    from rover_planner import benchutil

    values = [0.004, 0.001, 0.003, 0.002, 0.010]
    assert benchutil.median(values) == pytest.approx(0.003)
    assert benchutil.p95(values) == pytest.approx(0.0088)  # rank 3.8: 0.004 + 0.8 * 0.006
    obj = benchutil.bench_object([{"name": "x", "median_s": 1.0}])
    assert obj["schema"] == 1 and "cores" in obj["machine"] and obj["date"].endswith("+00:00")
    assert obj["rows"] == [{"name": "x", "median_s": 1.0}]


def test_pyastar2d_rules_are_what_bench_movingai_says():
    """The peer's move rules that make the comparison unequal (pyastar2d 1.1.4)."""
    pyastar2d = pytest.importorskip("pyastar2d")
    import numpy as np

    w = np.ones((2, 2), dtype=np.float32)
    w[0, 1] = w[1, 0] = np.inf
    assert pyastar2d.astar_path(w, (0, 0), (1, 1), allow_diagonal=True).tolist() == [[0, 0],
                                                                                     [1, 1]]
    w = np.ones((3, 3), dtype=np.float32)
    w[0, 1] = 1.5  # straight via (0, 1) costs 2.5; the zigzag costs 2 with unit diagonals
    assert pyastar2d.astar_path(w, (0, 0), (0, 2), allow_diagonal=True).tolist() == [
        [0, 0], [1, 1], [0, 2]]

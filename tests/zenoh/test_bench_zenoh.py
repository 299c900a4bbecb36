"""`bench zenoh` produces the DESIGN bench JSON with honest latency rows."""

import argparse
import json

import pytest

from rover_planner import bench_zenoh

pytestmark = pytest.mark.zenoh


def test_bench_zenoh_rows(tmp_path):
    out = tmp_path / "zenoh.json"
    assert bench_zenoh.run(argparse.Namespace(runs=40, json=str(out))) == 0
    obj = json.loads(out.read_text())
    assert obj["schema"] == 1 and obj["machine"] and obj["date"]
    rows = obj["rows"]
    assert len(rows) == 6
    block = [r for r in rows[4:] if "BLOCK" in r["name"]]
    assert len(block) == 1 and block[0]["lost"] == 0 and block[0]["samples"] == 50
    for row in rows[:4]:
        assert row["samples"] + row["lost"] == 40 and row["samples"] > 0
        assert 0 < row["median_s"] <= row["p95_s"] <= row["p99_s"] <= row["max_s"]
    bus_rows = [r for r in rows[:4] if "ZenohBus" in r["name"]]
    assert len(bus_rows) == 2 and all(r["ratio_to_peer"] > 0 for r in bus_rows)

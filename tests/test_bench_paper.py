"""`rover-planner bench paper`: the JSON object has the documented shape (no timing asserted)."""

import json

from rover_planner.cli import main


def test_bench_paper_json_has_the_documented_keys(tmp_path, capsys):
    out = tmp_path / "paper.json"
    assert main(["bench", "paper", "--runs", "2", "--json", str(out)]) == 0
    obj = json.loads(out.read_text())
    assert set(obj) == {"schema", "machine", "date", "rows"}
    assert obj["schema"] == 1 and isinstance(obj["machine"], str) and obj["machine"]
    assert isinstance(obj["date"], str) and obj["date"]
    names = {r["name"] for r in obj["rows"]}
    assert {"table1-a/astar", "table1-a/improved-astar", "table1-b/astar", "table1-b/improved-astar", "table2/bidirectional-astar",
            "table2/improved-astar", "table3-rrt/rrt", "table3-rrt/fused", "table3-aco/aco",
            "table3-aco/fused", "fig11-nodes/astar", "fig11-nodes/improved-astar"} <= names
    for r in obj["rows"]:
        assert {"name", "median_s", "p95_s", "ratio_to_peer"} <= set(r)
        assert r["runs"] == 2 and 0 < r["median_s"] <= r["p95_s"]
        assert r["found_rate"] == 1.0, r["name"]  # every planner reaches the goal on every map
        if r["peer"] is not None:  # the compared row carries both comparison ratios
            assert r["ratio_to_peer"] > 0 and isinstance(r["reproduced"], bool)
            assert r["paper_change_pct"] in (-31.6, -19.4, -72.6, -58.2, -21.7)
            assert (r["reason"] is None) == r["reproduced"]
    paper = {r["name"]: r for r in obj["rows"]}
    assert paper["table1-a/astar"]["paper_s"] == 0.639
    assert paper["fig11-nodes/astar"]["paper_nodes_computed"] == 106
    printed = capsys.readouterr().out
    assert "Table 1" in printed and "Table 3" in printed and "Fig. 11" in printed

"""`rover-planner bench paper`: every timing and node-count claim of the paper's sec. 5, measured
side by side in one run on this machine.

Claims checked (paper figure -> ours):
* Table 1 (Fig. 12(a) and 12(b) maps, each timed): improved A* 0.437 s vs traditional A* 0.639 s, -31.6 %.
* Table 2 (Fig. 13 map): improved A* 0.437 s vs bidirectional A* 0.542 s, -19.4 %. (The paper's
  Table 2 swaps its row labels and prints 0.437 as the bidirectional average; the text and the
  row's own values give 0.542.)
* Table 3 (Fig. 18 map): fused 0.857 s vs RRT 3.124 s (-72.6 %) and vs ant colony 2.049 s
  (-58.2 %).
* Fig. 11: traditional A* computes 106 nodes, improved A* 83 (-21.7 %).

Each (map, algorithm) is timed `--runs` times after a warm-up call (numba compiles on first use);
the random planners get seed = run index. The paper's times are MATLAB on a Ryzen 5 5600H, so the
ratio ours/paper is a speed-up, and the claim is about direction: the comparison ratio of ours is
shown beside the paper's and the output says where ours does not go the same way, and why.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from planner import plan
from planner.astar import PAPER_PARAMS
from rover_planner import benchutil

_LOG = logging.getLogger(__name__)

#: algorithms that take a seed: one seed per run
_RANDOM = {"rrt", "aco"}

#: speed targets of the issue: algorithm -> median seconds on a 20x20 paper map
TARGETS_S = {"improved-astar": 0.4e-3, "fused": 5e-3}


@dataclass(frozen=True)
class TimeClaim:
    """One timing claim: `subject` is faster than `peer` on `scenario` by `paper_change_pct`."""

    key: str
    title: str
    scenario: str
    subject: str
    peer: str
    paper_subject_s: float
    paper_peer_s: float
    paper_change_pct: float


@dataclass(frozen=True)
class NodeClaim:
    """The node-count claim of Fig. 11: `subject` computes fewer nodes than `peer`."""

    key: str
    title: str
    scenario: str
    subject: str
    peer: str
    paper_subject_nodes: int
    paper_peer_nodes: int
    paper_change_pct: float


TIME_CLAIMS = (
    TimeClaim("table1-a", "Table 1: traditional vs improved A* (Fig. 12(a) map)",
              "paper-fig12a", "improved-astar", "astar", 0.437, 0.639, -31.6),
    TimeClaim("table1-b", "Table 1: traditional vs improved A* (Fig. 12(b) map)",
              "paper-fig12b", "improved-astar", "astar", 0.437, 0.639, -31.6),
    TimeClaim("table2", "Table 2: bidirectional vs improved A* (Fig. 13 map; the paper's table "
              "swaps its row labels, its text and row values give bidirectional 0.542 s)",
              "paper-fig13",
              "improved-astar", "bidirectional-astar", 0.437, 0.542, -19.4),
    TimeClaim("table3-rrt", "Table 3: fused vs RRT (Fig. 18 map)", "paper-fig18", "fused", "rrt",
              0.857, 3.124, -72.6),
    TimeClaim("table3-aco", "Table 3: fused vs ant colony (Fig. 18 map)", "paper-fig18", "fused",
              "aco", 0.857, 2.049, -58.2),
)
NODE_CLAIM = NodeClaim("fig11-nodes", "Fig. 11: nodes computed, traditional vs improved A*",
                       "paper-fig11", "improved-astar", "astar", 83, 106, -21.7)


@dataclass
class Measurement:
    """Timings (seconds) and outcomes of one algorithm on one map over several runs."""

    scenario: str
    algorithm: str
    times_s: list
    found: list
    computed: list
    lengths: list

    @property
    def median_s(self) -> float:
        """Median wall time of a `plan` call, seconds."""
        return benchutil.median(self.times_s)

    @property
    def p95_s(self) -> float:
        """95th percentile of the wall time, seconds."""
        return benchutil.p95(self.times_s)

    @property
    def found_rate(self) -> float:
        """Fraction of runs that found a path."""
        return float(np.mean(self.found))

    @property
    def computed_median(self) -> float:
        """Median of the nodes computed (the paper's count)."""
        return float(np.median(self.computed))

    @property
    def length_median(self) -> float | None:
        """Median path length in cells over the runs that found one."""
        ok = [v for v, f in zip(self.lengths, self.found) if f]
        return float(np.median(ok)) if ok else None


def _measure(scenario_name: str, algorithm: str, runs: int, advance) -> Measurement:
    from planner.scenarios import SCENARIOS

    sc = SCENARIOS[scenario_name]
    seeded = algorithm in _RANDOM
    # the paper's traditional A* uses the Euclidean heuristic (ours defaults to octile)
    params = PAPER_PARAMS if algorithm == "astar" else None
    plan(sc.grid, sc.start, sc.goal, algorithm=algorithm, seed=0 if seeded else None,
         params=params)  # warm-up
    m = Measurement(scenario_name, algorithm, [], [], [], [])
    for i in range(runs):
        t0 = time.perf_counter()
        r = plan(sc.grid, sc.start, sc.goal, algorithm=algorithm, seed=i if seeded else None,
                 params=params)
        m.times_s.append(time.perf_counter() - t0)
        m.found.append(bool(r.found))
        m.computed.append(int(r.computed))
        m.lengths.append(float(r.length))
        advance()
    return m


def _pct(ratio: float) -> float:
    return (ratio - 1.0) * 100.0


def _contour_map_s(scenario_name: str, runs: int) -> float:
    """Median time (s) of building the contour map (once per map, before the timed searches)."""
    from planner.contour import contour_map
    from planner.improved_astar import ImprovedAStarParams
    from planner.scenarios import SCENARIOS

    occ = SCENARIOS[scenario_name].grid.occupied
    radius = ImprovedAStarParams().influence_radius
    contour_map(occ, radius)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        contour_map(occ, radius)
        times.append(time.perf_counter() - t0)
    return benchutil.median(times)


def _time_reason(claim: TimeClaim, subj: Measurement, peer: Measurement,
                 contour_s: float | None) -> str:
    """Why our run does not go the paper's way, from what was measured."""
    if claim.subject == "improved-astar":
        per_s = subj.median_s / max(subj.computed_median, 1.0)
        per_p = peer.median_s / max(peer.computed_median, 1.0)
        text = (f"improved A* computed fewer nodes ({subj.computed_median:.0f} vs "
                f"{peer.computed_median:.0f}) but each cost more ({per_s * 1e6:.2f} us vs "
                f"{per_p * 1e6:.2f} us per node computed)")
        if contour_s is not None:
            text += (f"; its contour map is built once per map ({contour_s * 1e3:.3f} ms "
                     f"here, not in these times)")
        return text + ("; in the paper's MATLAB timing the node count dominated, compiled "
                       "searches on a 20x20 map are dominated by fixed per-call costs")
    what = "samples" if claim.peer == "rrt" else "neighbour evaluations"
    return (f"the fused planner runs improved A*, then the improved APF between interval "
            f"points and a least-squares fit; our {claim.peer} is compiled (numba) and on this "
            f"20x20 map needs only {peer.computed_median:.0f} {what}, so it is not the slow "
            f"interpreted loop the paper timed")


def collect(runs: int, progress=None) -> dict:
    """Measure every claim; return the bench JSON object ({"schema", "machine", "date", "rows"})."""
    pairs: list[tuple[str, str]] = []
    for c in (*TIME_CLAIMS, NODE_CLAIM):
        for alg in (c.peer, c.subject):
            if (c.scenario, alg) not in pairs:
                pairs.append((c.scenario, alg))
    measured: dict[tuple[str, str], Measurement] = {}
    for scen, alg in pairs:
        advance = (lambda: None) if progress is None else progress(f"{scen} {alg}", runs)
        measured[(scen, alg)] = _measure(scen, alg, runs, advance)
    contour_s = {scen: _contour_map_s(scen, runs) for scen, alg in pairs
                 if alg == "improved-astar"}

    rows = []
    for c in TIME_CLAIMS:
        subj, peer = measured[(c.scenario, c.subject)], measured[(c.scenario, c.peer)]
        for role, m, paper_s in (("peer", peer, c.paper_peer_s), ("subject", subj, c.paper_subject_s)):
            row = _base_row(f"{c.key}/{m.algorithm}", c.key, m, runs)
            row.update(paper_s=paper_s, ratio_to_paper=m.median_s / paper_s)
            if role == "subject":
                ratio = subj.median_s / peer.median_s
                paper_ratio = c.paper_subject_s / c.paper_peer_s
                ok = ratio < 1.0
                row.update(peer=c.peer, ratio_to_peer=ratio, paper_ratio_to_peer=paper_ratio,
                           change_pct=_pct(ratio), paper_change_pct=c.paper_change_pct,
                           reproduced=ok,
                           reason=None if ok else _time_reason(c, subj, peer,
                                                               contour_s.get(c.scenario)))
                if c.scenario in contour_s and c.subject == "improved-astar":
                    row["contour_map_s"] = contour_s[c.scenario]
            else:
                row.update(peer=None, ratio_to_peer=None)
            target = TARGETS_S.get(m.algorithm)
            if role == "subject" and target is not None:
                row.update(target_median_s=target, meets_target=m.median_s <= target)
            rows.append(row)

    c = NODE_CLAIM
    subj, peer = measured[(c.scenario, c.subject)], measured[(c.scenario, c.peer)]
    for role, m, paper_n in (("peer", peer, c.paper_peer_nodes), ("subject", subj, c.paper_subject_nodes)):
        row = _base_row(f"{c.key}/{m.algorithm}", c.key, m, runs)
        row.update(paper_nodes_computed=paper_n,
                   nodes_ratio_to_paper=m.computed_median / paper_n, ratio_to_peer=None, peer=None)
        if role == "subject":
            nratio = subj.computed_median / peer.computed_median
            ok = nratio < 1.0
            row.update(peer=c.peer, ratio_to_peer=subj.median_s / peer.median_s,
                       nodes_ratio_to_peer=nratio,
                       paper_nodes_ratio_to_peer=c.paper_subject_nodes / c.paper_peer_nodes,
                       change_pct=_pct(nratio), paper_change_pct=c.paper_change_pct,
                       reproduced=ok,
                       reason=None if ok else (
                           f"improved A* computed {subj.computed_median:.0f} nodes vs "
                           f"{peer.computed_median:.0f}: on our rebuilt Fig. 11 map the height "
                           f"screening does not prune more than A*'s own heuristic"))
        rows.append(row)
    return benchutil.bench_object(rows)


def _base_row(name: str, key: str, m: Measurement, runs: int) -> dict:
    return {
        "name": name, "claim": key, "scenario": m.scenario, "algorithm": m.algorithm,
        "runs": runs, "median_s": m.median_s, "p95_s": m.p95_s, "found_rate": m.found_rate,
        "nodes_computed": m.computed_median, "length_cells": m.length_median,
    }


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v * 1e3:.3f} ms"


def _ratio(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f} ({_pct(v):+.1f} %)"


def render(obj: dict, console) -> None:
    """Print the measured tables, the claims' verdicts and the speed targets."""
    from rich.table import Table

    console.print(f"[bold]bench paper[/bold]  machine: {obj['machine']}  date: {obj['date']}")
    by_claim: dict[str, list[dict]] = {}
    for row in obj["rows"]:
        by_claim.setdefault(row["claim"], []).append(row)
    titles = {c.key: c.title for c in TIME_CLAIMS} | {NODE_CLAIM.key: NODE_CLAIM.title}
    notes = []
    for key, rows in by_claim.items():
        t = Table(title=titles[key], title_justify="left")
        nodes = key == NODE_CLAIM.key
        for col in ("algorithm", "paper", "median", "p95", "ours/paper", "found", "nodes",
                    "vs peer: ours", "paper"):
            t.add_column(col, justify="left" if col == "algorithm" else "right")
        for r in rows:
            if nodes:
                paper, ours_paper = str(r["paper_nodes_computed"]), f"{r['nodes_ratio_to_paper']:.3f}"
                ours_peer = _ratio(r.get("nodes_ratio_to_peer"))
                paper_peer = _ratio(r.get("paper_nodes_ratio_to_peer"))
            else:
                paper, ours_paper = f"{r['paper_s']:.3f} s", f"{r['ratio_to_paper']:.2e}"
                ours_peer = _ratio(r.get("ratio_to_peer"))
                paper_peer = _ratio(r.get("paper_ratio_to_peer"))
            t.add_row(r["algorithm"], paper, _ms(r["median_s"]), _ms(r["p95_s"]), ours_paper,
                      f"{r['found_rate'] * 100:.0f} %",
                      f"{r['nodes_computed']:.0f}" if r["nodes_computed"] else "-", ours_peer,
                      paper_peer)
        console.print(t)
        for r in rows:
            if "reproduced" in r:
                verdict = ("[green]reproduced[/green]" if r["reproduced"]
                           else "[red]NOT reproduced[/red]")
                what = "nodes" if nodes else "time"
                console.print(f"  {r['algorithm']} vs {r['peer']} ({what}): paper "
                              f"{r['paper_change_pct']:+.1f} %, ours {r['change_pct']:+.1f} %: {verdict}")
                if not r["reproduced"]:
                    console.print(f"    why: {r['reason']}")
                    notes.append(r["name"])
            if "meets_target" in r:
                ok = "[green]met[/green]" if r["meets_target"] else "[red]missed[/red]"
                console.print(f"  target: {r['algorithm']} median {_ms(r['median_s'])} <= "
                              f"{_ms(r['target_median_s'])}: {ok}")
    if notes:
        console.print(f"[yellow]{len(notes)} claim(s) not reproduced in direction: "
                      f"{', '.join(notes)}[/yellow]")
    else:
        console.print("[green]every claim's direction reproduced[/green]")


def run(args: argparse.Namespace) -> int:
    """Run the suite (`args.runs`, `args.json`); print the tables; 0 on success, 2 on bad input."""
    from rich.console import Console

    from rover_planner.cli import CliError

    runs = getattr(args, "runs", None) or 30
    if runs < 1:
        raise CliError(f"--runs must be >= 1, got {runs}")
    json_path = getattr(args, "json", None)
    console = Console(stderr=True)
    with benchutil.progress(console) as bar:
        def progress(label: str, total: int):
            task = bar.add_task(label, total=total)
            return lambda: bar.advance(task)

        obj = collect(runs, progress)
    render(obj, Console(width=None if sys.stdout.isatty() else 120))
    if json_path is not None:
        benchutil.write_json(json_path, obj)
    if not all(math.isfinite(r["median_s"]) for r in obj["rows"]):
        _LOG.warning("some timings are not finite")
    return 0

"""The paper's figures (sec. 5), regenerated from our planners as PNG files.

Each `fig_*` function plans on a paper map from `planner.scenarios`, draws the result with
matplotlib's Agg backend (imported inside the functions, so importing this module stays light)
and writes one PNG into `out_dir`. `render_all` writes them all.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from planner import GridMap, PlanResult, plan
from planner.astar import PAPER_PARAMS

_COLOURS = {
    "astar": "tab:blue", "improved-astar": "tab:red", "bidirectional-astar": "tab:purple",
    "apf": "tab:gray", "improved-apf": "tab:green", "fused": "tab:green",
    "rrt": "tab:orange", "aco": "tab:brown",
}

#: the paper's traditional A* (Euclidean heuristic; `astar` defaults to octile)
_PAPER_ASTAR = {"params": PAPER_PARAMS}

#: what `PlanResult.computed` counts, where it is not the paper's "nodes computed"
_COUNTED = {"rrt": "samples drawn", "aco": "neighbour evaluations"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _scenario(name: str):
    from planner.scenarios import SCENARIOS

    return SCENARIOS[name]


def _draw_map(ax, grid: GridMap, title: str) -> None:
    """Obstacles as black cells with the paper's red X, cell grid lines, axes in cells."""
    from matplotlib.colors import ListedColormap

    w, h = grid.width, grid.height
    ax.imshow(grid.occupied, origin="lower", cmap=ListedColormap(["white", "0.15"]),
              vmin=0, vmax=1, extent=(-0.5, w - 0.5, -0.5, h - 0.5), interpolation="nearest")
    ys, xs = np.nonzero(grid.occupied)
    ax.scatter(xs, ys, marker="x", s=14, c="tab:red", linewidths=0.8, zorder=2)
    ax.set_xticks(np.arange(-0.5, w, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, h, 1), minor=True)
    ax.grid(which="minor", color="0.85", linewidth=0.4)
    ax.set_xticks(range(0, w, 2))
    ax.set_yticks(range(0, h, 2))
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(-0.5, h - 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cells)")
    ax.set_ylabel("y (cells)")
    ax.set_title(title, fontsize=9)


def _draw_ends(ax, start, goal) -> None:
    ax.plot(*start, marker="o", ms=7, color="tab:green", mec="k", ls="none",
            label=f"start {tuple(int(v) for v in start)}", zorder=5)
    ax.plot(*goal, marker="*", ms=11, color="gold", mec="k", ls="none",
            label=f"goal {tuple(int(v) for v in goal)}", zorder=5)


def _draw_path(ax, result: PlanResult, label: str, colour: str, marker: str | None = None) -> None:
    if result.found and len(result.path):
        ax.plot(result.path[:, 0], result.path[:, 1], color=colour, lw=1.8, marker=marker,
                ms=3, label=label, zorder=4)
    else:
        ax.plot([], [], color=colour, lw=1.8, ls="--", label=f"{label}: no path")


def _draw_tree(ax, nodes, parents) -> None:
    from matplotlib.collections import LineCollection

    nodes = np.asarray(nodes)
    segs = [(nodes[k], nodes[p]) for k, p in enumerate(parents) if p >= 0]
    ax.add_collection(LineCollection(segs, colors="navajowhite", linewidths=0.8, zorder=3,
                                     label="RRT tree"))


def _draw_obstacles(ax, obstacles, label: str = "dynamic obstacles") -> None:
    from matplotlib.patches import Circle

    for k, (x, y, r, *_rest) in enumerate(obstacles):
        ax.add_patch(Circle((x, y), r, facecolor="yellow", edgecolor="darkgoldenrod",
                            lw=0.8, zorder=3, label=label if k == 0 else None))


def _legend(ax) -> None:
    """Legend under the axes, so it never hides the goal or the path."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7,
              frameon=False)


def _save(fig, out_dir: Path, stem: str) -> Path:
    path = out_dir / f"{stem}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    _pyplot().close(fig)
    return path


def _compare(out_dir: Path, stem: str, suptitle: str, scenario, panels) -> Path:
    """Side-by-side panels on one map: `panels` is [(algorithm, label, kwargs)]."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.9))
    for ax, (algorithm, label, kwargs) in zip(np.atleast_1d(axes), panels):
        r = plan(scenario.grid, scenario.start, scenario.goal, algorithm=algorithm, **kwargs)
        if not r.found:
            title = f"{label}\nno path ({r.info.get('reason', 'not found')})"
        elif r.computed:
            what = _COUNTED.get(algorithm, "nodes computed")
            title = f"{label}\nlength {r.length:.2f} cells, {what} {r.computed}"
        else:
            title = f"{label}\nlength {r.length:.2f} cells"
        _draw_map(ax, scenario.grid, title)
        if "tree" in r.info:
            _draw_tree(ax, r.info["tree"], r.info["tree_parents"])
        _draw_path(ax, r, label.split(") ", 1)[-1], _COLOURS.get(algorithm, "tab:blue"))
        if r.info.get("waypoints"):
            wp = np.asarray(r.info["waypoints"])
            ax.plot(wp[:, 0], wp[:, 1], ls="none", marker="o", ms=3, color="tab:red",
                    label="RRT nodes on the path", zorder=5)
        _draw_ends(ax, scenario.start, scenario.goal)
        _legend(ax)
    fig.suptitle(suptitle, fontsize=11)
    return _save(fig, out_dir, stem)


def fig02(out_dir: Path) -> Path:
    """Fig. 2: the binary occupancy grid beside the contour height map of the Fig. 9 map."""
    from planner.contour import contour_map
    from planner.improved_astar import ImprovedAStarParams

    plt = _pyplot()
    sc = _scenario("paper-fig9")
    grid = sc.grid
    radius = ImprovedAStarParams().influence_radius
    height = contour_map(grid.occupied, radius)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.6))
    _draw_map(a, grid, "(a) traditional grid map (0 free, 1 obstacle)")
    a.plot([], [], marker="s", color="0.15", ls="none", label="obstacle cell (1)")
    a.plot([], [], marker="s", color="white", mec="0.6", ls="none", label="free cell (0)")
    _legend(a)
    w, h = grid.width, grid.height
    im = b.imshow(height, origin="lower", cmap="terrain_r", extent=(-0.5, w - 0.5, -0.5, h - 0.5),
                  interpolation="nearest")
    b.contour(np.arange(w), np.arange(h), height, levels=[2.5, 5.0, 7.5], colors="k",
                   linewidths=0.5)
    for (j, i), v in np.ndenumerate(height):
        if v > 0:
            b.text(i, j, f"{v:.0f}", ha="center", va="center", fontsize=5,
                   color="white" if v >= 8 else "k")
    b.set_xticks(range(0, w, 2))
    b.set_yticks(range(0, h, 2))
    b.set_aspect("equal")
    b.set_xlabel("x (cells)")
    b.set_ylabel("y (cells)")
    b.set_title(f"(b) contour grid map (10 on obstacle boundaries, radius {radius:g})",
                fontsize=9)
    b.plot([], [], color="k", lw=0.5, label="height contours 2.5, 5, 7.5")
    _legend(b)
    fig.colorbar(im, ax=b, label="contour height", shrink=0.85)
    fig.suptitle("Fig. 2: traditional raster map vs contour raster map", fontsize=11)
    return _save(fig, out_dir, "fig02")


def fig10(out_dir: Path) -> Path:
    """Fig. 10: traditional vs improved A*, lower-left start to upper-right goal."""
    return _compare(out_dir, "fig10", "Fig. 10: traditional vs improved A* (lower left to upper right)",
                    _scenario("paper-fig10"),
                    [("astar", "(a) traditional A*", _PAPER_ASTAR),
                     ("improved-astar", "(b) improved A*", {})])


def fig11(out_dir: Path) -> Path:
    """Fig. 11: traditional vs improved A*, upper-left start to lower-right goal (106 vs 83)."""
    return _compare(out_dir, "fig11",
                    "Fig. 11: traditional vs improved A* (upper left to lower right; "
                    "paper: 106 vs 83 nodes computed)",
                    _scenario("paper-fig11"),
                    [("astar", "(a) traditional A*", _PAPER_ASTAR),
                     ("improved-astar", "(b) improved A*", {})])


def fig13(out_dir: Path) -> Path:
    """Fig. 13: bidirectional A* vs improved A*."""
    return _compare(out_dir, "fig13", "Fig. 13: bidirectional A* vs improved A*",
                    _scenario("paper-fig13"),
                    [("bidirectional-astar", "(a) bidirectional A*", {}),
                     ("improved-astar", "(b) improved A*", {})])


def _apf_trace(result: PlanResult) -> np.ndarray | None:
    for key in ("trajectory", "trace", "partial_path"):
        value = result.info.get(key)
        if value is not None and len(value):
            return np.asarray(value, dtype=float).reshape(-1, 2)
    if result.info.get("final_point") is not None:
        return np.asarray([result.info["final_point"]], dtype=float)
    return None


def fig14_15(out_dir: Path) -> Path:
    """Figs. 14/15: traditional APF stalls at the goal ringed by four obstacles; improved APF
    (with the range judgment near the goal) reaches it."""
    plt = _pyplot()
    sc = _scenario("paper-fig14")
    fig, axes = plt.subplots(1, 2, figsize=(9.4, 4.9))
    for ax, algorithm, label in zip(axes, ("apf", "improved-apf"),
                                    ("Fig. 14: traditional APF", "Fig. 15: improved APF")):
        r = plan(sc.grid, sc.start, sc.goal, algorithm=algorithm)
        _draw_map(ax, sc.grid, f"{label}\n" + (
            f"reaches the goal, length {r.length:.2f} cells" if r.found
            else f"goal unreachable ({r.info.get('reason', 'not found')})"))
        if r.found:
            _draw_path(ax, r, label.split(": ")[1], _COLOURS[algorithm])
        else:
            trace = _apf_trace(r)
            if trace is not None:
                if len(trace) > 1:
                    ax.plot(trace[:, 0], trace[:, 1], color="tab:gray", lw=1.5,
                            label="APF trajectory")
                ax.plot(*trace[-1], marker="X", ms=9, color="tab:red", ls="none",
                        label=f"stuck at ({trace[-1, 0]:.1f}, {trace[-1, 1]:.1f})", zorder=6)
            else:
                ax.plot([], [], color="tab:gray", ls="--", label="APF: no path")
        _draw_ends(ax, sc.start, sc.goal)
        _legend(ax)
    fig.suptitle("Figs. 14/15: obstacles at (16,19), (16,17), (18,17), (18,19) around the goal "
                 "(17,18)", fontsize=10)
    return _save(fig, out_dir, "fig14_15")


def _random_obstacles(sc, count: int = 20, seed: int = 7) -> list:
    from planner.obstacles import random_obstacles

    return [o.as_tuple() for o in random_obstacles(sc.grid, count=count, seed=seed,
                                                     keep_away=[sc.start, sc.goal])]


def fig17(out_dir: Path) -> Path:
    """Fig. 17: the fused planner among 20 random dynamic obstacles (yellow circles)."""
    plt = _pyplot()
    sc = _scenario("paper-fig14")
    obstacles = _random_obstacles(sc)
    fig, axes = plt.subplots(1, 2, figsize=(9.4, 4.9))
    r0 = plan(sc.grid, sc.start, sc.goal, algorithm="fused")
    r1 = plan(sc.grid, sc.start, sc.goal, algorithm="fused", obstacles=obstacles)
    _draw_map(axes[0], sc.grid, "(a) fused planner, static map only")
    _draw_path(axes[0], r0, "fused path", "tab:green")
    _draw_ends(axes[0], sc.start, sc.goal)
    _draw_map(axes[1], sc.grid, f"(b) with {len(obstacles)} random dynamic obstacles")
    _draw_obstacles(axes[1], obstacles)
    _draw_path(axes[1], r0, "without them", "tab:gray")
    _draw_path(axes[1], r1, "fused path avoiding them", "tab:green")
    _draw_ends(axes[1], sc.start, sc.goal)
    for ax in axes:
        _legend(ax)
    fig.suptitle("Fig. 17: path planning with dynamic obstacles", fontsize=11)
    return _save(fig, out_dir, "fig17")


def fig18(out_dir: Path) -> Path:
    """Fig. 18: the fused planner vs RRT vs ant colony on the Fig. 18 map."""
    return _compare(out_dir, "fig18", "Fig. 18: fused planner vs RRT vs ant colony",
                    _scenario("paper-fig18"),
                    [("fused", "(a) fused (improved A* + improved APF + fit)", {}),
                     ("rrt", "(b) RRT (seed 0)", {"seed": 0}),
                     ("aco", "(c) ant colony (seed 0)", {"seed": 0})])


FIGURES: dict[str, Callable[[Path], Path]] = {
    "fig02": fig02, "fig10": fig10, "fig11": fig11, "fig13": fig13, "fig14_15": fig14_15,
    "fig17": fig17, "fig18": fig18,
}


def render_all(out_dir, names=None, progress: Callable[[str], None] | None = None) -> list[Path]:
    """Write the named figures (default: all of `FIGURES`) into `out_dir`; return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in names or FIGURES:
        if progress is not None:
            progress(name)
        written.append(FIGURES[name](out))
    return written

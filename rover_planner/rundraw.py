"""The picture of one closed-loop run (`run.png`): the world, what moved, what was planned and driven.

Drawn with matplotlib's Agg backend (imported inside the function, so importing this module
costs nothing). All coordinates are ENU metres around home.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def draw_run(png_path, world, driven_m, paths_m=(), tracks=(), *, title: str = "",
             subtitle: str = "") -> Path:
    """Draw a run and save it as PNG; returns the path.

    `world`: a `sitl_mock.world.WorldSpec` (static obstacles, border, fence, start, goal).
    `driven_m`: the rover's positions [(x_m, y_m), ...] in time order. `paths_m`: the routes
    uploaded, oldest first (each [[x_m, y_m], ...]); the last one is drawn bold. `tracks`: per
    sample, the tracked moving obstacles [(x_m, y_m, radius_m), ...] in time order; drawn as
    dots fading from light (early) to dark (late), the last sample as discs.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.patches import Circle, Polygon, Rectangle

    from sitl_mock.world import StaticWorld

    static = StaticWorld(world)
    w_m, h_m = world.size_m
    fig, ax = plt.subplots(figsize=(7.0, 7.0 * max(h_m / w_m, 0.3) + 0.4), dpi=110)
    raster = static.raster
    ax.imshow(np.where(raster, 1.0, np.nan), origin="lower", cmap="Greys", vmin=0, vmax=1.25,
              extent=(0.0, raster.shape[1] * world.resolution_m, 0.0,
                      raster.shape[0] * world.resolution_m), interpolation="nearest", zorder=1)
    for o in world.obstacles:
        if hasattr(o, "radius_m"):
            ax.add_patch(Circle((o.x_m, o.y_m), o.radius_m, fc="0.35", ec="black", lw=0.8,
                                zorder=2))
        else:
            ax.add_patch(Rectangle((o.x_m - o.width_m / 2, o.y_m - o.height_m / 2), o.width_m,
                                   o.height_m, fc="0.35", ec="black", lw=0.8, zorder=2))
    ax.add_patch(Rectangle((0, 0), w_m, h_m, fill=False, ec="black", lw=2.0, zorder=2))
    if world.fence_m:
        ax.add_patch(Polygon(np.asarray(world.fence_m), closed=True, fill=False, ec="tab:purple",
                             ls="--", lw=1.2, zorder=2, label="geofence"))

    tracks = [t for t in tracks if t]
    if tracks:
        n = len(tracks)
        xs, ys, cs = [], [], []
        for k, sample in enumerate(tracks):
            for x, y, _r in sample:
                xs.append(x)
                ys.append(y)
                cs.append(k / max(n - 1, 1))
        ax.scatter(xs, ys, c=cs, cmap="Oranges", vmin=-0.3, vmax=1.0, s=3, lw=0, zorder=3)
        ax.plot([], [], "o", ms=5, color="tab:orange",
                label="moving obstacles as tracked\n(companion; light = early,\ndiscs = last seen)")
        for x, y, r in tracks[-1]:
            ax.add_patch(Circle((x, y), r, fc="tab:orange", ec="darkred", alpha=0.3, lw=0.6,
                                zorder=4))

    paths = [np.asarray(p, float).reshape(-1, 2) for p in paths_m if len(p)]
    for k, p in enumerate(paths[:-1]):
        ax.plot(p[:, 0], p[:, 1], color="tab:blue", alpha=0.25, lw=0.8, zorder=5,
                label="planned routes" if k == 0 else None)
    if paths:
        ax.plot(paths[-1][:, 0], paths[-1][:, 1], color="tab:blue", lw=1.6, ls="--", zorder=6,
                label="last planned route")
    d = np.asarray(driven_m, float).reshape(-1, 2)
    if len(d):
        ax.plot(d[:, 0], d[:, 1], color="tab:green", lw=2.4, zorder=7, label="driven path")
    r = world.rover
    ax.plot(r.x_m, r.y_m, "o", ms=9, mfc="tab:green", mec="black", zorder=8, label="start")
    if world.goal is not None:
        g = world.goal
        ax.add_patch(Circle((g.x_m, g.y_m), g.tolerance_m, fill=False, ec="tab:red", lw=1.0,
                            ls=":", zorder=8))
        ax.plot(g.x_m, g.y_m, "*", ms=15, mfc="tab:red", mec="black", zorder=8, label="goal")
    if len(d):
        ax.add_patch(Circle(tuple(d[-1]), r.radius_m, fc="tab:green", ec="black", alpha=0.6,
                            zorder=8))
    ax.set_xlim(-0.3, w_m + 0.3)
    ax.set_ylim(-0.3, h_m + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title + (f"\n{subtitle}" if subtitle else ""), fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, bbox_inches="tight")
    plt.close(fig)
    return png_path

"""Draw a companion flight record (`--record FILE`, see `companion.record`) as one PNG.

The picture shows, in ENU metres around home: the sensed occupancy grid of the record's last
`map` line (grey), the driven path from the 1 Hz samples (green, start dot, last position
disc), the routes uploaded (blue: faint as they changed, the last one dashed), the tracked
moving obstacles (orange dots fading from light to dark with time, the last ones as discs),
the goal (red star) and where the companion put the rover in HOLD (red crosses, reason in the
legend). matplotlib's Agg backend is imported inside `draw_record`.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np


def draw_record(record_path, png_path) -> Path:
    """Read the record at `record_path`, draw it to `png_path`; returns the PNG path.

    Raises ValueError when the file holds no samples with a position.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.patches import Circle

    from companion.bus_payloads import decode_map
    from companion.record import read_record

    rec = read_record(record_path)
    samples = [s for s in rec["samples"] if s.get("x_m") is not None and s.get("y_m") is not None]
    if not samples:
        raise ValueError(f"{record_path}: no samples with a position")
    driven = np.array([[s["x_m"], s["y_m"]] for s in samples], float)

    fig, ax = plt.subplots(figsize=(7.5, 6.5), dpi=110)
    pts = [driven]
    if rec["map"] is not None:
        occ, res, origin = decode_map(rec["map"])
        if occ.any():
            h, w = occ.shape
            ax.imshow(np.where(occ, 1.0, np.nan), origin="lower", cmap="Greys", vmin=0,
                      vmax=1.25, interpolation="nearest", zorder=1,
                      extent=(origin[0], origin[0] + w * res, origin[1], origin[1] + h * res))
            rows, cols = np.nonzero(occ)
            pts.append(np.c_[origin[0] + (cols + 0.5) * res, origin[1] + (rows + 0.5) * res])
            ax.plot([], [], "s", color="0.45", label="companion's grid: map, fence, sensed (last)")

    routes, last_route = [], None
    for s in samples:
        r = s.get("route") or []
        if r and r != last_route:
            routes.append(np.asarray(r, float).reshape(-1, 2))
            last_route = r
    for k, r in enumerate(routes[:-1]):
        ax.plot(r[:, 0], r[:, 1], color="tab:blue", alpha=0.25, lw=0.8, zorder=4,
                label="uploaded routes" if k == 0 else None)
    if routes:
        ax.plot(routes[-1][:, 0], routes[-1][:, 1], "--", color="tab:blue", lw=1.5, zorder=5,
                label="last uploaded route")
        pts.extend(routes)

    tracks = [(k, o) for k, s in enumerate(samples) for o in (s.get("obstacles") or [])]
    if tracks:
        n = max(len(samples) - 1, 1)
        xs = [o[0] for _k, o in tracks]
        ys = [o[1] for _k, o in tracks]
        ax.scatter(xs, ys, c=[k / n for k, _o in tracks], cmap="Oranges", vmin=-0.3, vmax=1.0,
                   s=8, lw=0, zorder=3)
        ax.plot([], [], "o", ms=5, color="tab:orange", label="tracked moving obstacles")
        for x, y, r in samples[-1].get("obstacles") or []:
            ax.add_patch(Circle((x, y), r, fc="tab:orange", ec="darkred", alpha=0.8, zorder=4))
        pts.append(np.c_[xs, ys])

    ax.plot(driven[:, 0], driven[:, 1], color="tab:green", lw=2.2, zorder=6, label="driven path")
    ax.plot(*driven[0], "o", ms=8, mfc="tab:green", mec="black", zorder=7, label="start")
    ax.add_patch(Circle(tuple(driven[-1]), 0.3, fc="tab:green", ec="black", alpha=0.6, zorder=7))

    goal = samples[-1].get("goal") or ((rec["start"] or {}).get("goal") or None)
    if isinstance(goal, dict):
        goal = [goal["x_m"], goal["y_m"]]
    if goal:
        ax.plot(goal[0], goal[1], "*", ms=15, mfc="tab:red", mec="black", zorder=8, label="goal")
        pts.append(np.array([goal], float))

    holds = [(s["x_m"], s["y_m"], s["holding"]) for a, s in zip([None] + samples, samples)
             if s.get("holding") and (a is None or a.get("holding") != s["holding"])]
    if holds:
        reasons = Counter(h[2] for h in holds)
        ax.plot([h[0] for h in holds], [h[1] for h in holds], "x", color="tab:red", ms=9, mew=2,
                zorder=9, label="HOLD: " + ", ".join(f"{r} ({n})" for r, n in reasons.items()))

    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - 1.0, allp.max(axis=0) + 1.0
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x east of home (m)")
    ax.set_ylabel("y north of home (m)")
    t0, t1 = samples[0].get("t_s") or 0.0, samples[-1].get("t_s") or 0.0
    length = float(np.sum(np.hypot(*np.diff(driven, axis=0).T))) if len(driven) > 1 else 0.0
    uploads = sum(1 for e in rec["events"] if e.get("event") == "mission_uploaded")
    reached = any(e.get("event") == "goal_reached" for e in rec["events"])
    ax.set_title(f"flight record {Path(record_path).name}\n{len(samples)} samples over "
                 f"{t1 - t0:.0f} s, driven {length:.1f} m, {uploads} uploads"
                 + (", goal reached" if reached else ""), fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, bbox_inches="tight")
    plt.close(fig)
    return png_path

"""Figures (matplotlib, Agg backend): plans for ``ftop plan --plot``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..planning.planfile import Plan
from ..planning.problem import Problem
from ..planning.trajectory import LineSegment

__all__ = ["plot_plan"]

_MAX_SAMPLES = 200_000  # path samples drawn, whatever the loop time
_MAX_LABELS = 400  # POI ids written on their discs up to this many POIs


def plot_plan(problem: Problem, plan: Plan, path: str | Path, step: float = 0.05) -> None:
    """The plan from above (x east, y north, m): what a user needs to read it.

    - POI discs filled by their peak variance (the bound), with a colour bar, each labelled
      with its POI id (up to ``_MAX_LABELS`` POIs);
    - the path coloured by speed, with a colour bar, arrows along it for the direction of
      travel and a marker at the start (t = 0, the entry of the first region);
    - links slowed for a POI (``plan.slowdowns``) drawn dashed;
    - the title: method, loop time, worst bound and the cruise speed actually flown (with
      v_max when it is lower, and the POIs that forced slower links: ``plan.speed_note``).

    ``step`` (s) is the path sampling, coarsened so that at most ``_MAX_SAMPLES`` are drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Circle

    step = max(float(step), plan.loop_time / _MAX_SAMPLES)
    t = np.append(np.arange(0.0, plan.loop_time, step), plan.loop_time)
    sample = plan.trajectory.sample(t)
    xy = sample.position[:, :2]
    speed = np.linalg.norm(sample.velocity, axis=1)
    figure, axes = plt.subplots(figsize=(10, 8))

    peaks = np.asarray(plan.peak_variance, dtype=float)
    finite = np.isfinite(peaks)
    top = float(peaks[finite].max()) if np.any(finite) else 1.0
    shown = np.where(finite, peaks, top)  # a never-observed POI shows at the top of the scale
    index = {poi_id: k for k, poi_id in enumerate(plan.poi_ids)}
    discs = [Circle(poi.position[:2], poi.radius) for poi in problem.pois]
    values = np.array([shown[index[poi.id]] if poi.id in index else np.nan
                       for poi in problem.pois])
    patches = PatchCollection(discs, cmap="YlOrRd", edgecolor="0.35", linewidth=0.6, zorder=1)
    patches.set_array(values)
    patches.set_clim(float(np.nanmin(values)) if np.isfinite(values).any() else 0.0, top)
    axes.add_collection(patches)
    figure.colorbar(patches, ax=axes, label="peak variance (bound)", fraction=0.046, pad=0.02)

    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    lines = LineCollection(segments, cmap="viridis", linewidths=1.4, zorder=2)
    lines.set_array(speed[:-1])
    axes.add_collection(lines)
    figure.colorbar(lines, ax=axes, label="speed (m/s)", orientation="horizontal",
                    fraction=0.04, pad=0.08, aspect=40)

    # direction of travel: arrows spread over the loop; the start point
    arrows = np.linspace(0, len(t) - 2, num=min(24, len(t) - 1), dtype=int)
    heading = xy[arrows + 1] - xy[arrows]
    length = np.linalg.norm(heading, axis=1)
    keep = length > 0
    extent = float(np.ptp(xy, axis=0).max()) or 1.0
    axes.quiver(xy[arrows][keep, 0], xy[arrows][keep, 1],
                (heading[keep] / length[keep, None])[:, 0],
                (heading[keep] / length[keep, None])[:, 1],
                angles="xy", scale_units="xy", scale=40.0 / extent, width=0.003,
                color="black", zorder=4)
    axes.plot(*xy[0], marker="o", markersize=9, markerfacecolor="white",
              markeredgecolor="black", zorder=5, linestyle="none", label="start (t = 0)")

    if plan.slowdowns and plan.cruise_speed is not None:  # the links slowed for a POI
        slow = [seg for seg in plan.trajectory.segments if isinstance(seg, LineSegment)
                and np.linalg.norm(seg.velocity) < plan.cruise_speed * (1.0 - 1e-9)]
        for seg in slow:
            ends = np.array([seg.start, seg.start + seg.velocity * seg.duration])[:, :2]
            axes.plot(ends[:, 0], ends[:, 1], "--", color="tab:red", linewidth=2.2, zorder=3)
        if slow:
            axes.plot([], [], "--", color="tab:red", linewidth=2.2,
                      label="links slowed for " + ", ".join(
                          str(s.poi_id) for s in plan.slowdowns[:3])
                      + (" ..." if len(plan.slowdowns) > 3 else ""))

    if len(problem.pois) <= _MAX_LABELS:
        size = 7 if len(problem.pois) <= 100 else 5
        for poi in problem.pois:
            axes.annotate(str(poi.id), poi.position[:2], fontsize=size, ha="center",
                          va="center", zorder=6)
    axes.legend(loc="upper right", fontsize=8)
    axes.set_aspect("equal")
    axes.autoscale_view()
    axes.set_xlabel("x east (m)")
    axes.set_ylabel("y north (m)")
    axes.set_title(
        f"{plan.method}: loop {plan.loop_time:.1f} s, worst bound {plan.max_variance:.4g}, "
        f"{plan.speed_note}", fontsize=10, wrap=True,
    )
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)

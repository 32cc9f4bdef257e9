"""Figures (matplotlib, Agg backend): plans for ``ftop plan --plot``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..planning.planfile import Plan
from ..planning.problem import Problem

__all__ = ["plot_plan"]


def plot_plan(problem: Problem, plan: Plan, path: str | Path, step: float = 0.05) -> None:
    """POI discs (shaded by peak variance), the path coloured by speed, and the visit order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    t = np.arange(0.0, plan.loop_time + step, step)
    sample = plan.trajectory.sample(t)
    xy = sample.position[:, :2]
    speed = np.linalg.norm(sample.velocity, axis=1)
    figure, axes = plt.subplots(figsize=(9, 8))
    peaks = np.asarray(plan.peak_variance, dtype=float)
    finite = np.where(np.isfinite(peaks), peaks, np.nanmax(peaks[np.isfinite(peaks)], initial=1))
    shade = plt.get_cmap("Greys")
    scale = finite.max() if finite.size and finite.max() > 0 else 1.0
    for poi, peak in zip(problem.pois, finite, strict=True):
        colour = shade(0.15 + 0.5 * peak / scale)
        axes.add_patch(Circle(poi.position[:2], poi.radius, facecolor=colour, edgecolor="0.3",
                              linewidth=0.6, zorder=1))
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    lines = LineCollection(segments, cmap="viridis", linewidths=1.4, zorder=2)
    lines.set_array(speed[:-1])
    axes.add_collection(lines)
    figure.colorbar(lines, ax=axes, label="speed (m/s)")
    index = {poi_id: k for k, poi_id in enumerate(plan.poi_ids)}
    for rank, poi_id in enumerate(plan.order):
        x, y = problem.pois[index[poi_id]].position[:2]
        axes.annotate(str(rank), (x, y), fontsize=7, ha="center", va="center", zorder=3)
    axes.set_aspect("equal")
    axes.autoscale_view()
    axes.set_xlabel("x east (m)")
    axes.set_ylabel("y north (m)")
    axes.set_title(
        f"{plan.method}: loop {plan.loop_time:.1f} s, worst bound {plan.max_variance:.2f}, "
        f"v_max {plan.v_max:g} m/s"
    )
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)

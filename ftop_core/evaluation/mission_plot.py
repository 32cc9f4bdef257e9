"""The picture of a flown mission: paths over the POI discs, and variance against the bounds.

Left: every trajectory's planned loop (dashed) and the flown path (solid), over the discs of
the POIs it was planned for, with the switch points of replans marked. Right: the estimator's
prior variance of every POI over time (log scale), each against its bound (dotted, over the
time its trajectory was in force), with the switches as vertical lines.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .mission import MissionRecord, MissionReport

__all__ = ["plot_mission"]


def plot_mission(record: MissionRecord, report: MissionReport, path: str | Path) -> None:
    """Write the PNG of the mission to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    figure, (left, right) = plt.subplots(1, 2, figsize=(15, 6.5))
    ids: list[str] = []
    for plan in record.plans:
        ids.extend(p.id for p in plan.pois if p.id not in ids)
    colours = {poi_id: plt.get_cmap("tab10")(k % 10) for k, poi_id in enumerate(ids)}
    ends = [plan.start for plan in record.plans[1:]] + [float(record.end)]

    drawn: set[tuple[str, float, float]] = set()
    for number, plan in enumerate(record.plans):
        for poi in plan.pois:
            key = (poi.id, *poi.centre)
            if key in drawn:
                continue
            drawn.add(key)
            left.add_patch(Circle(poi.centre, poi.radius, color=colours[poi.id], alpha=0.25,
                                  zorder=0))
            left.annotate(poi.id, poi.centre, ha="center", va="center", fontsize=8)
        loop = plan.trajectory.loop
        t = np.linspace(0.0, loop.period, 800)
        planned = loop.sample(t).position
        left.plot(planned[:, 0], planned[:, 1], "--", lw=1.0, color=f"C{number % 10}",
                  label=f"planned loop, trajectory {plan.trajectory_id} "
                        f"({loop.period:g} s)")
    left.plot(record.pose_position[:, 0], record.pose_position[:, 1], "k", lw=0.7,
              alpha=0.8, label="flown")
    for switch in report.switches:
        if record.pose_time.size:
            k = int(np.clip(np.searchsorted(record.pose_time, switch.time), 0,
                            record.pose_time.size - 1))
            left.plot(*record.pose_position[k, :2], "r*", ms=12,
                      label=f"switch {switch.from_id} -> {switch.to_id}")
    left.set_aspect("equal")
    left.set_xlabel("x east (m)")
    left.set_ylabel("y north (m)")
    rms = report.tracking_rms
    left.set_title(f"paths: tracking RMS {rms:.2f} m, max {report.tracking_max:.2f} m"
                   if math.isfinite(rms) else "paths")
    left.legend(loc="best", fontsize=7)

    for poi_id in ids:
        prior = record.prior_variance.get(poi_id)
        if prior is None:
            continue
        right.plot(record.sample_time, prior, lw=1.0, color=colours[poi_id], label=poi_id)
    for plan, end in zip(record.plans, ends, strict=True):
        stop = end if math.isfinite(end) else float(record.sample_time[-1])
        for poi in plan.pois:
            bound = plan.bounds.get(poi.id)
            if bound is not None and math.isfinite(bound):
                right.hlines(bound, plan.loop_start, stop, colors=[colours[poi.id]],
                             linestyles=":", lw=1.2)
    for switch in report.switches:
        right.axvline(switch.time, color="r", lw=0.8)
    right.set_yscale("log")
    right.set_xlabel("mission time (s)")
    right.set_ylabel("prior variance (solid) and bound (dotted)")
    verdict = "met its plan" if report.met_plan else "did NOT meet its plan"
    right.set_title(f"variance: worst {report.worst_ratio:.3f} x bound ({report.worst_poi}); "
                    f"mission {verdict}")
    right.legend(loc="upper right", fontsize=7, ncol=2)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)

"""plan.png: what a reader needs (POI ids, the bound's colour bar, start, direction, speeds)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ftop_core.evaluation.plotting import plot_plan  # noqa: E402
from ftop_core.evaluation.scenario import paper_scenario  # noqa: E402
from ftop_core.planning.plan import plan  # noqa: E402
from ftop_core.planning.problem import Poi, Problem, Vehicle  # noqa: E402


def drawn_figure(problem, result, path, monkeypatch):
    """Plot, keeping the figure that plot_plan closes (to read what it drew)."""
    kept = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda figure=None: kept.append(figure))
    plot_plan(problem, result, path)
    monkeypatch.setattr(plt, "close", close)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return kept[0]


def test_plan_plot_labels_ids_bound_start_direction_and_the_speed_flown(tmp_path, monkeypatch):
    base = paper_scenario(8, seed=2, size=200.0)
    small = base.pois[3]
    pois = tuple(Poi(p.id, p.position, 0.5 if p is small else p.radius, p.process_noise,
                     p.measurement_noise) for p in base.pois)
    problem = Problem(pois, Vehicle(12.0, 17.3, 20.0), 1.0)
    result = plan(problem)
    figure = drawn_figure(problem, result, tmp_path / "plan.png", monkeypatch)
    axes = figure.axes[0]
    labels = {text.get_text() for text in axes.texts}
    assert labels >= set(problem.ids)  # discs labelled with POI ids, not visit ranks
    assert "0" not in labels
    bars = {other.get_ylabel() or other.get_xlabel() for other in figure.axes[1:]}
    assert {"peak variance (bound)", "speed (m/s)"} <= bars
    title = axes.get_title()
    assert "cruise 12 m/s" in title and small.id in title and "v_max 12" not in title
    legend = [text.get_text() for text in axes.get_legend().get_texts()]
    assert "start (t = 0)" in legend and any(small.id in text for text in legend)
    start = [line for line in axes.lines if line.get_label() == "start (t = 0)"][0]
    np.testing.assert_allclose(np.ravel(start.get_xydata())[:2],
                               result.trajectory.sample(0.0).position[0, :2])
    assert axes.collections  # discs, path and the direction arrows (quiver)
    assert any(type(c).__name__ == "Quiver" for c in axes.collections)

"""A higher limit never plans worse, by default (issue #11), checked exactly (no allowance).

The paper's scenario (80 POIs, seeds 0-9) over v_max 10..24 m/s at a_max 17.3 m/s^2, and
a_max 11.3..23.3 m/s^2 at v_max 16 m/s on two seeds (``benchmarks/bench_plan.py --monotone``
runs all ten): the bound never rises with the limit.
"""

import pytest

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.plan import plan
from ftop_core.planning.problem import Problem, Vehicle


def rises(values, limits):
    """(limit, relative rise) wherever a value is above the one before it."""
    pairs = zip(values, values[1:], strict=False)
    return [(limits[k + 1], b / a - 1) for k, (a, b) in enumerate(pairs) if b > a]


def bounds(seed, limits):
    base = paper_scenario(80, seed=seed)
    return [plan(Problem(base.pois, Vehicle(v_max, a_max, 20.0), 1.0)).max_variance
            for v_max, a_max in limits]


@pytest.mark.parametrize("seed", range(10))
def test_the_bound_never_rises_with_v_max(seed):
    limits = [(float(v), 17.3) for v in range(10, 25, 2)]
    found = bounds(seed, limits)
    assert not rises(found, limits), f"bound rises with v_max: {rises(found, limits)}, {found}"


@pytest.mark.parametrize("seed", range(2))
def test_the_bound_never_rises_with_a_max(seed):
    limits = [(16.0, 11.3 + 2 * k) for k in range(7)]
    found = bounds(seed, limits)
    assert not rises(found, limits), f"bound rises with a_max: {rises(found, limits)}, {found}"

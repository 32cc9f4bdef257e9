"""The region SOCP templates are cached with a bound on their total size (planner_node RSS)."""

from __future__ import annotations

from ftop_core.planning import region


def test_template_cache_is_bounded_in_knot_intervals_and_reuses_templates():
    region._TEMPLATES.clear()
    first = region._template(40, False)
    assert region._template(40, False) is first  # a hit returns the cached template
    for m in range(8, 400, 7):  # ~11 000 intervals in all: far more than the bound
        region._template(m, False)
        total = sum(key[0] for key in region._TEMPLATES)
        assert total <= region.TEMPLATE_CACHE_INTERVALS
        assert (m, False, False) in region._TEMPLATES  # the newest is always kept
    assert (40, False, False) not in region._TEMPLATES  # least recently used: evicted
    # One template larger than the whole bound is still kept (alone).
    region._template(region.TEMPLATE_CACHE_INTERVALS + 10, True)
    assert list(region._TEMPLATES) == [(region.TEMPLATE_CACHE_INTERVALS + 10, True, False)]
    region._TEMPLATES.clear()

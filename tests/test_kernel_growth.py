"""The search loops return to their callers to grow a queue (sraf.search._kernel, _timekernel): plans that need it.

A queue's rows and the tie heaps start at 256 entries, the time heap at 4096; every map here
makes a search outgrow them (checked when these tests were written, with a print in each
kernel's growing branch).  Each optimum is checked against an independent one: scikit-image's
MCP, the exact references of ``test_tiebreak``, or a closed form.
"""

import math

import numpy as np
import pytest
from skimage.graph import MCP

import sraf
from test_tiebreak import continuous_reference, reference


def _travel(res) -> float:
    return sum(math.dist(a[0], b[0]) for a, b in zip(res.cells[:-1], res.cells[1:]))


def _mcp(harm, starts, ends) -> float:
    """The least sum of ``-ln s`` over the cells of an 8-connected path (both ends counted)."""
    costs, _ = MCP(-np.log1p(-harm), fully_connected=True).find_costs(starts, ends)
    return float(min(costs[e] for e in ends))


def test_discrete_search_on_a_random_map_grows_its_queue():
    n = 700
    harm = np.random.default_rng(3).uniform(0.0, 0.5, (n, n))
    res = sraf.plan(harm, [(0, 0)], start=(n - 1, 0), goal=(0, n - 1))
    assert -res.log_objective == pytest.approx(_mcp(harm, [(n - 1, 0)], [(0, n - 1)]), rel=1e-12)


def test_discrete_search_with_harm_free_regions_grows_its_queue_and_tie_heap():
    m = 150
    rng = np.random.default_rng(4)
    harm = np.where(rng.random((m, m)) < 0.6, 0.0, 0.5)  # one harm-free region spans the map
    ref = reference(harm, np.zeros((m, m), bool), [(0, 0)], 8)
    res = sraf.plan(harm, [(0, 0)], start="bottom", goal="top")
    assert sum(int(harm[r, c] > 0) for step in res.cells for r, c in step) == ref[0]
    assert _travel(res) == pytest.approx(ref[1], abs=1e-9)


def test_continuous_search_with_harm_free_regions_grows_its_queue_and_tie_heap():
    m = 120
    rng = np.random.default_rng(3)
    harm = np.where(rng.random((m, m)) < 0.5, 0.0, 0.5)
    ref = continuous_reference(harm, np.zeros((m, m), bool), 8)
    res = sraf.plan(harm, [(0, 0)], start="bottom", goal="top", model="continuous")
    assert -res.log_objective == pytest.approx(ref[0] * math.log(2), abs=1e-12)
    assert _travel(res) == pytest.approx(ref[1], abs=1e-9)


def test_time_search_over_a_wide_stack_grows_its_heap():
    # two equal maps and waits allowed: plans over time (the time kernel), with the optimum of the map
    harm = np.random.default_rng(5).uniform(0.01, 0.5, (6, 3000))
    res = sraf.plan(np.stack([harm, harm]), [(0, 0)], start="bottom", goal="top", wait=True)
    w = harm.shape[1]
    want = _mcp(harm, [(5, c) for c in range(w)], [(0, c) for c in range(w)])
    assert -res.log_objective == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("model", ["discrete", "continuous"])
def test_harm_free_map_plans_the_diagonal(model):
    n = 300  # every pose at label 0: the tie heap holds the map
    res = sraf.plan(np.zeros((n, n)), [(0, 0)], start=(n - 1, 0), goal=(0, n - 1), model=model)
    assert res.log_objective == 0.0
    assert _travel(res) == pytest.approx((n - 1) * math.sqrt(2), abs=1e-9)


def test_continuous_search_from_more_sources_than_a_queue_row_holds():
    # 700 sources at cost 0, all in one bucket: the labelled search queues them at its loop's first call
    harm = np.where(np.random.default_rng(6).random((4, 700)) < 0.5, 0.0, 0.5)  # the reference's two harm levels
    ref = continuous_reference(harm, np.zeros(harm.shape, bool), 8)
    res = sraf.plan(harm, [(0, 0)], start="bottom", goal="top", model="continuous")
    assert -res.log_objective == pytest.approx(ref[0] * math.log(2), abs=1e-12)
    assert _travel(res) == pytest.approx(ref[1], abs=1e-9)

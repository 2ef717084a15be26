"""Among equally safe paths the robots travel the least (docs/model.md section 1), in the discrete model.

The reference is written from the design alone: a lexicographic Dijkstra over (harm count,
travel) on an explicit lattice of a rigid formation.  With harm 0 or 0.5 only, a path's value
is exactly ``(1/2) ** count`` where ``count`` counts (robot, pose) pairs on harmful cells, so
"equally safe" is an integer comparison and ties are plentiful.
"""

import heapq
import math
from fractions import Fraction

import numpy as np
import pytest

import sraf

STEPS8 = [(-1, 0), (0, 1), (1, 0), (0, -1), (-1, 1), (1, 1), (1, -1), (-1, -1)]
FORMATIONS = {"single": [(0, 0)], "column2": [(0, 0), (1, 0)], "line2": [(0, 0), (0, 1)]}


def reference(harm, obstacles, offsets, connectivity):
    """Best (count, travel) from the bottom edge to the top edge; the error class when there is none."""
    h, w = harm.shape
    free = ~obstacles

    def valid(r, c):
        return all(0 <= r + dr < h and 0 <= c + dc < w and free[r + dr, c + dc] for dr, dc in offsets)

    def count(r, c):
        return sum(int(harm[r + dr, c + dc] > 0) for dr, dc in offsets)

    def sweeps_ok(r, c, sr, sc):  # a diagonal step overlaps the two side cells with positive area
        return sr == 0 or sc == 0 or all(free[r + dr + sr, c + dc] and free[r + dr, c + dc + sc] for dr, dc in offsets)

    steps = STEPS8[:4] if connectivity == 4 else STEPS8
    per_move = {s: len(offsets) * math.hypot(*s) for s in steps}
    best = {}
    heap = []
    poses = [(r, c) for r in range(h) for c in range(w) if valid(r, c)]
    if not any(r + dr == 0 for r, _ in poses for dr, _ in offsets):
        return sraf.SettingsError  # the formation fits nowhere along the goal edge
    for r, c in poses:
        if any(r + dr == h - 1 for dr, _ in offsets):
            heapq.heappush(heap, (count(r, c), 0.0, r, c))
    if not heap:
        return sraf.SettingsError  # nor along the start edge
    while heap:
        n, t, r, c = heapq.heappop(heap)
        if (r, c) in best:
            continue
        best[(r, c)] = (n, t)
        if any(r + dr == 0 for dr, _ in offsets):
            return n, t
        for sr, sc in steps:
            rr, cc = r + sr, c + sc
            if valid(rr, cc) and (rr, cc) not in best and sweeps_ok(r, c, sr, sc):
                heapq.heappush(heap, (n + count(rr, cc), t + per_move[(sr, sc)], rr, cc))
    return sraf.NoPathError


def _case(seed):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(4, 8)), int(rng.integers(4, 9))
    harm = np.where(rng.random((h, w)) < 0.6, 0.0, 0.5)  # mostly harm-free: many equally safe paths
    obstacles = rng.random((h, w)) < 0.12
    return harm, obstacles


@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("form", sorted(FORMATIONS))
@pytest.mark.parametrize("seed", range(50))
def test_discrete_plans_travel_least_among_equally_safe_paths(seed, form, connectivity):
    harm, obstacles = _case(seed)
    offsets = FORMATIONS[form]
    ref = reference(harm, obstacles, offsets, connectivity)
    if not isinstance(ref, tuple):
        with pytest.raises(ref):
            sraf.plan(harm, offsets, obstacles=obstacles, connectivity=connectivity)
        return
    res = sraf.plan(harm, offsets, obstacles=obstacles, connectivity=connectivity)
    # re-evaluated from the returned cells, not from the planner's numbers
    count = sum(int(harm[r, c] > 0) for step in res.cells for r, c in step)
    travel = sum(math.dist(a, b) for s0, s1 in zip(res.cells[:-1], res.cells[1:]) for a, b in zip(s0, s1))
    assert count == ref[0]
    assert travel == pytest.approx(ref[1], abs=1e-9)


# docs/model.md section 1: a unit square sliding one step collects 1/2 of each end cell's ln s; a
# diagonal step sqrt(2)/3 of each end cell's and sqrt(2)/6 of each of the two side cells'.  With
# harm 0 or 1/2 only, a path's -ln value is ln 2 * (a + b sqrt 2) and its travel c + d sqrt 2 with
# rational a, b, c, d: the reference compares them exactly.


class Surd:
    """``a + b * sqrt(2)`` with rational ``a``, ``b``, ordered exactly."""

    def __init__(self, a=0, b=0):
        self.a, self.b = Fraction(a), Fraction(b)

    def __add__(self, o):
        return Surd(self.a + o.a, self.b + o.b)

    def _sign(self):  # the sign of a + b sqrt 2
        a, b = self.a, self.b
        if a >= 0 and b >= 0:
            return int(a > 0 or b > 0)
        if a <= 0 and b <= 0:
            return -1
        return (1 if a > 0 else -1) * (1 if a * a > 2 * b * b else -1 if a * a < 2 * b * b else 0)

    def __lt__(self, o):
        return Surd(self.a - o.a, self.b - o.b)._sign() < 0

    def __eq__(self, o):
        return self.a == o.a and self.b == o.b

    def __float__(self):
        return float(self.a) + float(self.b) * math.sqrt(2)


HALF, DIAGONAL_END, DIAGONAL_SIDE = Surd(Fraction(1, 2)), Surd(0, Fraction(1, 3)), Surd(0, Fraction(1, 6))
STEP_TRAVEL = {True: Surd(0, 1), False: Surd(1, 0)}  # diagonal or not


def continuous_reference(harm, obstacles, connectivity):
    """Best (cost / ln 2, travel) of one robot from the bottom edge to the top edge, continuous model."""
    h, w = harm.shape
    bad = harm > 0  # harm 1/2: ln s = -ln 2
    steps = STEPS8[:4] if connectivity == 4 else STEPS8

    def times(coef, n):
        return Surd(coef.a * n, coef.b * n)

    def move(r, c, sr, sc):
        rr, cc = r + sr, c + sc
        if not (0 <= rr < h and 0 <= cc < w) or obstacles[rr, cc]:
            return None
        if sr and sc:
            if obstacles[r + sr, c] or obstacles[r, c + sc]:
                return None
            return times(DIAGONAL_END, int(bad[r, c]) + int(bad[rr, cc])) + times(
                DIAGONAL_SIDE, int(bad[r + sr, c]) + int(bad[r, c + sc]))
        return times(HALF, int(bad[r, c]) + int(bad[rr, cc]))

    heap = [(Surd(), Surd(), h - 1, c) for c in range(w) if not obstacles[h - 1, c]]
    heapq.heapify(heap)
    done = set()
    while heap:
        cost, t, r, c = heapq.heappop(heap)
        if (r, c) in done:
            continue
        done.add((r, c))
        if r == 0:
            return float(cost), float(t)
        for sr, sc in steps:
            m = move(r, c, sr, sc)
            if m is not None and (r + sr, c + sc) not in done:
                heapq.heappush(heap, (cost + m, t + STEP_TRAVEL[bool(sr and sc)], r + sr, c + sc))
    return None


@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("seed", range(60))
def test_continuous_plans_travel_least_among_equally_safe_paths(seed, connectivity):
    harm, obstacles = _case(1000 + seed)
    ref = continuous_reference(harm, obstacles, connectivity)
    if ref is None:
        with pytest.raises((sraf.NoPathError, sraf.SettingsError)):
            sraf.plan(harm, [(0, 0)], obstacles=obstacles, connectivity=connectivity, model="continuous")
        return
    res = sraf.plan(harm, [(0, 0)], obstacles=obstacles, connectivity=connectivity, model="continuous")
    travel = sum(math.dist(a[0], b[0]) for a, b in zip(res.cells[:-1], res.cells[1:]))
    assert -res.log_objective == pytest.approx(ref[0] * math.log(2), abs=1e-12)
    assert travel == pytest.approx(ref[1], abs=1e-9)


# A few harm-free cells among harmful ones: most cost levels hold one node and some hold many
# (equal counts by other routes, runs of free cells), so the search's lone-node levels and its
# levels ordered by travel both occur, with nodes relabelled by less travel within a level.
# One robot and harm 1/2 only: every path's -ln value is ln 2 added ``count`` times, the same
# float for the same count whatever the order (several robots' poses cost ln 2 or 2 ln 2, and
# sums of both in different orders differ in the last bit: not equally safe to the planner).
@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("seed", range(60))
def test_discrete_travel_least_with_a_few_free_cells(seed, connectivity):
    rng = np.random.default_rng(2000 + seed)
    h, w = int(rng.integers(6, 17)), int(rng.integers(6, 17))
    harm = np.where(rng.random((h, w)) < 0.1, 0.0, 0.5)
    obstacles = rng.random((h, w)) < 0.08
    ref = reference(harm, obstacles, [(0, 0)], connectivity)
    if not isinstance(ref, tuple):
        with pytest.raises(ref):
            sraf.plan(harm, [(0, 0)], obstacles=obstacles, connectivity=connectivity)
        return
    res = sraf.plan(harm, [(0, 0)], obstacles=obstacles, connectivity=connectivity)
    assert res.stats["settled"] > 0
    count = sum(int(harm[r, c] > 0) for step in res.cells for r, c in step)
    travel = sum(math.dist(s0[0], s1[0]) for s0, s1 in zip(res.cells[:-1], res.cells[1:]))
    assert count == ref[0]
    assert travel == pytest.approx(ref[1], abs=1e-9)
    assert -res.log_objective == pytest.approx(count * math.log(2), abs=1e-9)


# ----------------------------------------------------------------------------- ties on every map (issue 24 items 1-2)
# The tie rule is sraf.search.tierule's: values within 64 ulps are equally safe.  The reference
# (tests/reference.py: least_travel) is exact: a path's cost is the multiset of ln s entered.

import reference as R  # noqa: E402
from sraf.search import tierule  # noqa: E402


def _travel(res):
    return sum(math.dist(a, b) for s0, s1 in zip(res.cells[:-1], res.cells[1:]) for a, b in zip(s0, s1))


def test_ties_are_broken_on_a_map_without_a_harm_free_cell():
    # issue 24 item 1: the plan travelled 7.243, 7.0 once a harm-free row no path uses was added
    harm = np.array([[.1, .1, .1, .1], [.1, .3, .1, .1], [.1, .1, .3, .1], [.1, .1, .1, .1]])
    kw = dict(robots=3, rotation_step=90, start=(2, 2), goal="top")
    res = sraf.plan(harm, "wedge", **kw)
    padded = sraf.plan(np.vstack([harm, np.zeros((1, 4))]), "wedge", **kw)
    lat = R.lattice_for(harm, None, R.builtin_offsets("wedge", 3), model="discrete", rotation_step=90, connectivity=8)
    value, travel = R.least_travel(lat, (2, 2), "top")
    assert res.log_objective == pytest.approx(value, rel=1e-12)
    assert _travel(res) == pytest.approx(travel, abs=1e-9) and travel == pytest.approx(7.0)
    assert _travel(padded) == pytest.approx(_travel(res), abs=1e-9)


# A column of 3 turned 180 degrees covers the cells of the straight column two rows up, its robots in
# the other order: the same sums, a few ulps apart.  The plan turned and walked up (7 moves, travel
# 20.66) when its sum was an ulp below the straight path's (5 moves, travel 15).
ULP_MAPS = [[0.5715, 0.3219, 0.5943, 0.3379, 0.3916], [0.4046, 0.1985, 0.0908, 0.5803, 0.2987]]


@pytest.mark.parametrize("kw", [{}, {"path": "pmm"}, {"wait": True}, {"horizon": 12}, {"path": "pmm", "horizon": 12}],
                         ids=["2-D", "pmm", "wait", "horizon", "pmm-horizon"])
@pytest.mark.parametrize("col", ULP_MAPS)
def test_ties_a_few_ulps_apart_are_ties(col, kw):
    harm = np.zeros((8, 3))
    harm[:5] = 0.9
    harm[:5, 1] = col
    res = sraf.plan(harm, "column", robots=3, rotation_step=90, start=(5, 1), goal="top", **kw)
    assert res.steps == 5 and _travel(res) == pytest.approx(15.0)
    assert all(p[0] == 0 for p in res.poses)  # it never turns
    if "path" not in kw:
        lat = R.lattice_for(harm, None, R.builtin_offsets("column", 3), model="discrete", rotation_step=90,
                            connectivity=8)
        value, travel = R.least_travel(lat, (5, 1), "top")
        assert tierule.tied(-res.log_objective, -value) and _travel(res) == pytest.approx(travel, abs=1e-9)


def _quantized_case(seed):
    """A small map of few harm levels and none harm-free (a PNG's 256 levels, a ROS map's percents): many exact ties."""
    rng = np.random.default_rng(7000 + seed)
    h, w = int(rng.integers(4, 7)), int(rng.integers(4, 7))
    levels = np.array([1, 2, 3]) / 10 if seed % 2 else np.array([26, 51, 77]) / 256
    return levels[rng.integers(0, 3, (h, w))]


@pytest.mark.parametrize("form", [("wedge", 3), ("column", 2), ("column", 1)], ids=["wedge3", "column2", "single"])
@pytest.mark.parametrize("seed", range(40))
def test_least_travel_among_equally_safe_paths_on_maps_without_free_cells(seed, form):
    harm = _quantized_case(seed)
    name, k = form
    rot = 90 if k > 1 else 0
    lat = R.lattice_for(harm, None, R.builtin_offsets(name, k), model="discrete", rotation_step=rot, connectivity=8)
    ref = R.least_travel(lat, "bottom", "top")
    if ref is None:
        return
    res = sraf.plan(harm, name, robots=k, rotation_step=rot, start="bottom", goal="top")
    assert tierule.tied(-res.log_objective, -ref[0])
    assert _travel(res) == pytest.approx(ref[1], abs=1e-9)
    # over time (waits on: the time search, a harmless wait ties with going) the same plan
    timed = sraf.plan(harm, name, robots=k, rotation_step=rot, start="bottom", goal="top", wait=True)
    assert tierule.tied(-timed.log_objective, -ref[0])
    assert _travel(timed) == pytest.approx(ref[1], abs=1e-9)


def test_the_tie_rule():
    x = 265.3379
    assert tierule.tied(x, x + 32 * np.spacing(x)) and not tierule.tied(x, x + 1e-9)
    assert tierule.tied(0.0, 1e-15) and not tierule.tied(0.0, 1e-13)
    assert not tierule.tied(1.0, np.inf) and tierule.tied(np.inf, np.inf)
    assert tierule.threshold(2.0) == 2.0 + tierule.slack(2.0) and tierule.slack(np.inf) == 0.0
    assert tierule.improves(1.0, np.inf) and not tierule.improves(x - np.spacing(x), x)

"""Sampled exposure (paper IV-E) and its exact limit, checked against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference as R
import sraf
from sraf.errors import SettingsError
from sraf.evaluate.exposure import (
    body_offsets,
    exact_exposure,
    plan_cells,
    sampled_exposure,
    step_durations,
    trajectories_from_cells,
)


def brute_sampled(cells, harm, n_time, m):
    """The metric written out loop by loop from its definition (docs/evaluation.md): constant speed, lockstep."""
    cells = np.asarray(cells, dtype=float)
    nls = -np.log1p(-np.asarray(harm, dtype=float))
    k = cells.shape[1]
    moves = list(zip(cells[:-1], cells[1:]))
    # a step lasts its longest move at unit speed (1 if nobody moves); a plan with no move stands for 1 unit
    durations = [max(max(math.dist(a[i], b[i]) for i in range(k)), 0.0) or 1.0 for a, b in moves]
    if not moves:
        moves, durations = [(cells[0], cells[0])], [1.0]
    total_time = sum(durations)
    n = max(1, math.ceil(n_time * total_time - 1e-9))
    total, count = 0.0, 0
    g = [(i + 0.5) / m - 0.5 for i in range(m)]
    for i in range(k):
        for j in range(n):
            t = (j + 0.5) * total_time / n
            s = 0
            while s < len(durations) - 1 and t >= sum(durations[:s + 1]):
                s += 1
            u = t - sum(durations[:s])  # time into step s
            a, b = moves[s][0][i], moves[s][1][i]
            length = math.dist(a, b)
            p = a if length == 0 else a + min(u, length) / length * (b - a)  # drives at speed 1, then waits
            for dr in g:
                for dc in g:
                    total += nls[math.floor(p[0] + dr + 0.5), math.floor(p[1] + dc + 0.5)]
                    count += 1
    return total / count, count


def overlap_time_integral(a, b, nls, n=4000):
    """int_0^1 sum_cells overlap(t) (-ln s) dt by a fine midpoint rule on the exact overlap areas."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    acc = 0.0
    for j in range(n):
        p = a + (j + 0.5) / n * (b - a)
        for r in (math.floor(p[0]), math.floor(p[0]) + 1):
            for c in (math.floor(p[1]), math.floor(p[1]) + 1):
                ov = max(0.0, 1 - abs(p[0] - r)) * max(0.0, 1 - abs(p[1] - c))
                if ov > 0:
                    acc += ov * nls[r, c]
    return acc / n


@pytest.fixture(scope="module")
def env1():
    return sraf.paper_environment(1)


@pytest.fixture(scope="module")
def plans(env1):
    return {
        "discrete": sraf.plan(env1, "column", robots=3, model="discrete", start=(17, 3), goal=(0, 16)),
        "continuous": sraf.plan(env1, "column", robots=3, model="continuous", start=(17, 3), goal=(0, 16)),
        "rotating": sraf.plan(env1, "wedge", robots=3, model="continuous", rotation_step=90),
    }


def test_one_robot_by_hand():
    # one robot from row 1 up to row 0; samples at t = 1/4, 3/4 -> rows 0.75 (cell 1), 0.25 (cell 0)
    harm = [[0.5], [0.0]]
    e = sampled_exposure([[(1, 0)], [(0, 0)]], harm, n_time=2, n_points=1)
    assert e.samples == 2
    assert e.total == pytest.approx(math.log(2))
    assert e.metric == pytest.approx(math.log(2) / 2)
    # 4 body points (row offsets -1/4, +1/4): at t=1/4 they sit on rows 0.5 and 1.0 (both cell 1: a point on
    # a boundary belongs to the higher row), at t=3/4 on rows 0.0 (cell 0) and 0.5 (cell 1): 2 of 8 read ln 2
    e4 = sampled_exposure([[(1, 0)], [(0, 0)]], harm, n_time=2, n_points=4)
    assert e4.samples == 8
    assert e4.total == pytest.approx(2 * math.log(2))


@pytest.mark.parametrize("name", ["discrete", "continuous", "rotating"])
@pytest.mark.parametrize("n_time,m", [(1, 1), (3, 2), (5, 3)])
def test_matches_definition_loop(env1, plans, name, n_time, m):
    res = plans[name]
    want, count = brute_sampled(res.cells, env1.harm, n_time, m)
    got = sampled_exposure(res, env1, n_time=n_time, n_points=m * m)
    duration = float(np.sum(step_durations(res)))
    assert got.duration == pytest.approx(duration, rel=1e-12)
    assert got.samples == count == math.ceil(n_time * duration - 1e-9) * res.formation.robots * m * m
    assert got.metric == pytest.approx(want, rel=1e-12)
    assert got.metric == pytest.approx(float(np.mean(got.robot_metric)), rel=1e-12)


@pytest.mark.parametrize("name", ["discrete", "continuous", "rotating"])
def test_converges_to_exact(env1, plans, name):
    res = plans[name]
    exact = exact_exposure(res, env1)
    errs = [abs(sampled_exposure(res, env1, n_time=n, n_points=n * n).metric - exact.metric) for n in (1, 2, 4, 8, 16, 32)]
    # shrinking: each error at most a little above the previous one, and overall by a factor >= 8.  Steps that
    # last sqrt(2) (diagonals at constant speed) put sample slices across step boundaries, so the error may
    # wobble by a few 0.1 % of the metric on the way down.
    for prev, cur in zip(errs, errs[1:]):
        assert cur <= prev * 1.1 + 2e-3 * exact.metric
    assert errs[-1] <= errs[0] / 8 + 1e-12
    assert errs[-1] <= 0.01 * exact.metric


def test_exact_against_numerical_integral(env1, plans):
    nls = -env1.log_survivability()
    res = plans["rotating"]
    cells = np.asarray(res.cells)
    ex = exact_exposure(res, env1)
    lengths = np.hypot(*(cells[1:] - cells[:-1]).transpose(2, 0, 1))
    durations = [max(row) for row in lengths]  # every step of this plan moves some robot
    assert ex.duration == pytest.approx(sum(durations), rel=1e-12)
    for i in range(cells.shape[1]):
        want_time = want_path = 0.0
        for s in range(res.steps):
            a, b = cells[s, i], cells[s + 1, i]
            length = math.hypot(*(b - a))
            if length > 0:
                # at unit speed, the distance integral of the move is also its time integral
                want_path += length * overlap_time_integral(a, b, nls)
            # then it waits on its next cell until the step's longest move is done (a pivot: the whole step)
            want_time += (durations[s] - length) * nls[tuple(b)]
        want_time += want_path
        assert ex.robot_time_integral[i] == pytest.approx(want_time, rel=1e-5)
        assert ex.robot_path_integral[i] == pytest.approx(want_path, rel=1e-5)


def test_path_integral_is_continuous_team_survival(env1, plans):
    logs = env1.log_survivability().tolist()
    for name in ("continuous", "rotating"):
        res = plans[name]
        ex = exact_exposure(res, env1)
        assert ex.path_integral == pytest.approx(-res.log_team_survival, rel=1e-10)
        for i, (got, surv) in enumerate(zip(ex.robot_path_integral, res.robot_survival)):
            assert math.exp(-got) == pytest.approx(surv, rel=1e-9)
            # the reference model's exact rational stencils
            want = -sum(R.segment_log_survival(logs, a[i], b[i]) for a, b in zip(res.cells, res.cells[1:]))
            assert got == pytest.approx(want, rel=1e-12)


def test_orthogonal_moves_time_equals_path():
    harm = np.linspace(0.0, 0.6, 12).reshape(4, 3)
    nls = -np.log1p(-harm)
    cells = [[(3, 1)], [(2, 1)], [(2, 2)], [(1, 2)], [(0, 2)]]
    ex = exact_exposure(cells, harm)
    # an orthogonal unit move sweeps half of each of its two cells
    want = sum(0.5 * (nls[a] + nls[b]) for (a,), (b,) in zip(cells, cells[1:]))
    assert ex.path_integral == pytest.approx(want, rel=1e-12)
    assert ex.time_integral == pytest.approx(want, rel=1e-12)
    assert ex.metric == pytest.approx(want / 4, rel=1e-12) and ex.duration == 4.0
    # at constant speed a diagonal lasts sqrt(2): time integral = path integral, over a longer time
    exd = exact_exposure([[(1, 0)], [(0, 1)]], harm)
    assert exd.time_integral == pytest.approx(exd.path_integral, rel=1e-12)
    assert exd.duration == pytest.approx(math.sqrt(2), rel=1e-15)


def test_constant_speed_issue_example():
    """Issue 9: harm 0.5 on the start cell only, (2,0) -> (1,1) -> (0,1).  One time unit per step gave
    metric / ln 2 = 1/6 (the diagonal driven at sqrt(2) speed); at constant speed it is
    (sqrt(2)/3) / (1 + sqrt(2)) = 0.1953."""
    harm = np.array([[0.0, 0.0], [0.0, 0.0], [0.5, 0.0]])
    cells = [[(2, 0)], [(1, 1)], [(0, 1)]]
    want = math.sqrt(2) / 3 / (1 + math.sqrt(2))
    ex = exact_exposure(cells, harm)
    assert ex.metric / math.log(2) == pytest.approx(want, rel=1e-12)
    assert ex.duration == pytest.approx(1 + math.sqrt(2), rel=1e-15)
    fine = sampled_exposure(cells, harm, n_time=400, n_points=400)
    assert fine.metric / math.log(2) == pytest.approx(want, rel=5e-3)
    assert fine.time_integral == pytest.approx(ex.time_integral, rel=5e-3)
    assert step_durations(cells).tolist() == [math.sqrt(2), 1.0]


def test_total_exposure_does_not_reward_length():
    """The paper's metric divides by the samples, so a detour over harm-free cells lowers it; the total does not."""
    harm = np.zeros((3, 4))
    harm[2, 0] = 0.5
    short = [[(2, 0)], [(1, 0)], [(0, 0)]]
    detour = [[(2, 0)], [(1, 0)], [(1, 1)], [(1, 2)], [(1, 3)], [(0, 3)]]
    s, d = (sampled_exposure(c, harm, n_time=40, n_points=64) for c in (short, detour))
    assert d.metric < s.metric
    assert d.time_integral == pytest.approx(s.time_integral, rel=1e-12)
    assert s.time_integral == pytest.approx(exact_exposure(short, harm).time_integral, rel=0.05)


def test_pivot_stands_in_its_cell_for_the_step():
    """A rotation's pivot keeps its cell: exposed to it for the whole step in time, not at all over distance.

    The step lasts sqrt(2), the other robot's diagonal at unit speed (as IR-SIM drives it)."""
    harm = np.array([[0.1, 0.2], [0.3, 0.4]])
    nls = -np.log1p(-harm)
    ex = exact_exposure([[(1, 1), (1, 0)], [(1, 1), (0, 1)]], harm)
    assert ex.duration == pytest.approx(math.sqrt(2), rel=1e-15)
    assert ex.robot_time_integral[0] == pytest.approx(math.sqrt(2) * nls[1, 1], rel=1e-12)
    assert ex.robot_path_integral[0] == 0.0
    # the paper's diagonal constants: sqrt(2)/3 on the two cells left and entered, sqrt(2)/6 on the other two
    diag = math.sqrt(2) / 3 * (nls[1, 0] + nls[0, 1]) + math.sqrt(2) / 6 * (nls[0, 0] + nls[1, 1])
    assert ex.robot_path_integral[1] == pytest.approx(diag, rel=1e-12)
    assert ex.robot_time_integral[1] == pytest.approx(diag, rel=1e-12)
    assert ex.metric == pytest.approx((math.sqrt(2) * nls[1, 1] + diag) / (2 * math.sqrt(2)), rel=1e-12)


def test_shorter_move_waits_on_its_next_cell():
    """In a step whose longest move is a diagonal, a robot with an orthogonal move arrives first and waits."""
    harm = np.array([[0.1, 0.2, 0.6], [0.3, 0.4, 0.5]])
    nls = -np.log1p(-harm)
    cells = [[(1, 0), (1, 2)], [(0, 1), (0, 2)]]  # robot 0 diagonal, robot 1 straight up
    ex = exact_exposure(cells, harm)
    wait = math.sqrt(2) - 1
    assert ex.robot_time_integral[1] == pytest.approx(0.5 * (nls[1, 2] + nls[0, 2]) + wait * nls[0, 2], rel=1e-12)
    assert ex.robot_path_integral[1] == pytest.approx(0.5 * (nls[1, 2] + nls[0, 2]), rel=1e-12)
    tr = trajectories_from_cells(cells)[1]
    assert tr.tolist() == [[0.0, 2.0, 1.0], [1.0, 2.0, 0.0], [math.sqrt(2), 2.0, 0.0]]
    fine = sampled_exposure(cells, harm, n_time=300, n_points=100)
    assert fine.robot_metric[1] * fine.duration == pytest.approx(ex.robot_time_integral[1], rel=5e-3)


def test_infinite_exposure_is_inf_not_nan():
    harm = [[0.2, 1.0], [0.1, 0.3]]
    cells = [[(1, 0)], [(0, 1)]]  # diagonal, sweeps the harm-1 cell (0, 1)
    s = sampled_exposure(cells, harm, n_time=4, n_points=4)
    e = exact_exposure(cells, harm)
    assert s.metric == math.inf and e.metric == math.inf and e.path_integral == math.inf
    # harm 1 on a cell the body never touches leaves everything finite
    harm2 = [[0.2, 0.5], [0.1, 1.0]]
    e2 = exact_exposure([[(1, 0)], [(0, 0)]], harm2)
    s2 = sampled_exposure([[(1, 0)], [(0, 0)]], harm2, n_time=3, n_points=9)
    assert math.isfinite(e2.metric) and math.isfinite(s2.metric)


def test_zero_step_plan_reads_start_cells():
    harm = [[0.5, 0.75]]
    e = sampled_exposure([[(0, 0), (0, 1)]], harm, n_time=5, n_points=4)
    want = (math.log(2) + math.log(4)) / 2
    assert e.samples == 2 * 4 and e.metric == pytest.approx(want)
    assert exact_exposure([[(0, 0), (0, 1)]], harm).metric == pytest.approx(want)


def test_trajectories_give_the_plan_metric(env1, plans):
    res = plans["rotating"]
    a = sampled_exposure(res, env1, n_time=4, n_points=9)
    b = sampled_exposure(trajectories_from_cells(res), env1, n_time=4, n_points=9)
    assert b.metric == pytest.approx(a.metric, rel=1e-12) and b.samples == a.samples


def test_arbitrary_trajectory_and_outside():
    harm = [[0.0, 0.5], [0.0, 0.0]]
    # robot parked at x=1.2, y=0.1 (cell (0, 1)) for 2 time units; uneven time stamps
    tr = np.array([[0.0, 1.2, 0.1], [0.5, 1.2, 0.1], [2.0, 1.2, 0.1]])
    e = sampled_exposure([tr], harm, n_time=3, n_points=1)
    assert e.samples == 6 and e.metric == pytest.approx(math.log(2))
    # a robot that drives off the top edge reads the edge cell and is counted as outside
    off = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, -1.0]])
    e2 = sampled_exposure([off], harm, n_time=4, n_points=1)
    assert e2.outside == 2 and e2.metric == pytest.approx(math.log(2))


def test_body_offsets_and_errors():
    third = 1 / 3
    want = [[-third, -third], [-third, 0], [-third, third], [0, -third], [0, 0], [0, third],
            [third, -third], [third, 0], [third, third]]
    assert np.allclose(body_offsets(9), want, rtol=0, atol=1e-15)
    assert body_offsets(1).tolist() == [[0.0, 0.0]]
    with pytest.raises(SettingsError, match="perfect square"):
        sampled_exposure([[(0, 0)], [(0, 0)]], [[0.1]], n_points=5)
    with pytest.raises(SettingsError, match="n_time"):
        sampled_exposure([[(0, 0)], [(0, 0)]], [[0.1]], n_time=0)
    off = r"the plan leaves the 1x2 map: robot 0 at step 1 is on cell \(0, 3\), off the map"
    with pytest.raises(SettingsError, match=off):
        sampled_exposure([[(0, 0)], [(0, 3)]], [[0.1, 0.2]])
    with pytest.raises(SettingsError, match=off):
        exact_exposure([[(0, 0)], [(0, 3)]], [[0.1, 0.2]])
    with pytest.raises(SettingsError, match="times must be non-decreasing"):
        sampled_exposure([np.array([[1.0, 0, 0], [0.0, 0, 0]])], [[0.1]])
    with pytest.raises(SettingsError, match="grid plan"):
        exact_exposure([np.array([[0.0, 0, 0], [1.0, 0, 0]])], [[0.1]])


def test_plan_cells():
    assert plan_cells([[(1, 0), (2, 0)], [(0, 0), (1, 0)]]).tolist() == [[[1, 0], [2, 0]], [[0, 0], [1, 0]]]
    assert plan_cells([[(1, 0)]]).dtype == np.int64
    with pytest.raises(SettingsError, match=r"shape \(steps \+ 1, robots, 2\), got \(2, 3\)"):
        plan_cells([[1, 0, 2], [0, 0, 1]])
    with pytest.raises(SettingsError, match="integer"):
        plan_cells([[(0.5, 0)]])
    with pytest.raises(SettingsError, match=r"robot 1 at step 0 is on cell \(-1, 0\)"):
        plan_cells([[(0, 0), (-1, 0)]], sraf.ThreatMap([[0.1]]))


def test_sampling_that_cannot_fit_is_refused():
    with pytest.raises(SettingsError, match="readings per robot, more than 1e\\+08"):
        sampled_exposure([[(1, 0)], [(0, 0)]], [[0.1], [0.2]], n_time=10**9, n_points=9)

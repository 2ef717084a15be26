"""Monte Carlo survival: calibration of the planner's predictions, intervals, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference as R
import sraf
from sraf.errors import SettingsError
from sraf.evaluate.montecarlo import event_probabilities, montecarlo_survival, wilson_interval

TRIALS = 20_000


@pytest.fixture(scope="module")
def cases():
    """Several plans with survival probabilities away from 0 and 1 (so the test has power)."""
    rng = np.random.default_rng(7)
    harm = rng.uniform(0.0, 0.08, size=(9, 7))
    m5 = sraf.paper_environment(5).harm * 0.25  # milder, so survival stays well inside (0, 1)
    return [
        (harm, sraf.plan(harm, "column", robots=3, model="discrete")),
        (harm, sraf.plan(harm, "wedge", robots=3, model="continuous", rotation_step=90)),
        (harm, sraf.plan(harm, "line", robots=3, model="discrete", rotation_step=45)),
        (m5, sraf.plan(m5, "column", robots=3, model="continuous")),
        (m5, sraf.plan(m5, "column", robots=2, model="discrete", start=(18, 2), goal=(0, 9))),
    ]


def reference_log_survival(harm, cells, model):
    """Each robot's ln survival along ``cells``, from docs/model.md by the independent reference model."""
    logs = [[R._log(1.0 - h) for h in row] for row in np.asarray(harm).tolist()]
    k = len(cells[0])
    if model == "discrete":  # every pose visited, the start included
        return [sum(logs[step[i][0]][step[i][1]] for step in cells) for i in range(k)]
    return [sum(R.segment_log_survival(logs, a[i], b[i]) for a, b in zip(cells, cells[1:])) for i in range(k)]


def test_predictions_match_planner_and_reference(cases):
    for harm, res in cases:
        est = montecarlo_survival(res, harm, trials=10, seed=0)
        assert est.model == res.settings.model
        assert est.predicted_team == pytest.approx(res.team_survival, rel=1e-12)
        assert est.predicted_robots == pytest.approx(res.robot_survival, rel=1e-12)
        for model in ("discrete", "continuous"):
            want = reference_log_survival(harm, res.cells, model)
            other = montecarlo_survival(res, harm, model=model, trials=10, seed=0)
            assert other.predicted_robots == pytest.approx([math.exp(x) for x in want], rel=1e-10)
            assert other.predicted_team == pytest.approx(math.exp(sum(want)), rel=1e-10)


def test_events_read_the_map_given_not_the_plans(cases):
    """Evaluating a plan on another map (e.g. the true threats) uses that map."""
    harm, res = cases[0]
    truth = np.clip(harm * 3.0, 0.0, 1.0)
    cells = np.asarray(res.cells)
    want = truth[cells[..., 0], cells[..., 1]]
    assert event_probabilities(res, truth, "discrete") == pytest.approx(want, rel=1e-12)
    est = montecarlo_survival(res, truth, trials=10, seed=0)
    assert est.predicted_team == pytest.approx(float(np.prod(1.0 - want)), rel=1e-12)
    assert est.predicted_team < res.team_survival


def test_calibration(cases):
    """The planner's team and robot survival lie inside the simulated intervals.

    Each 95 % interval misses the truth 5 % of the time, so over many checks a few
    misses are expected: every prediction must lie in the 99.9 % interval and at
    least 90 % of them in the 95 % interval.
    """
    inside95, checks = 0, 0
    for n, (harm, res) in enumerate(cases):
        e95 = montecarlo_survival(res, harm, trials=TRIALS, seed=100 + n)
        e999 = montecarlo_survival(res, harm, trials=TRIALS, seed=100 + n, confidence=0.999)
        assert 0.01 < res.team_survival < 0.99, "a calibration case must not be trivial"
        pairs = [(e95.team, e999.team, res.team_survival)] + list(zip(e95.robots, e999.robots, res.robot_survival))
        for p95, p999, pred in pairs:
            assert p95.successes == p999.successes  # same draws, wider interval
            assert p999.contains(pred), (n, pred, p999)
            inside95 += p95.contains(pred)
            checks += 1
        assert e95.expected_survivors == pytest.approx(sum(res.robot_survival), abs=0.05)
    assert inside95 >= 0.9 * checks


def test_wrong_predictions_are_rejected(cases):
    """Power: a 10 % relative error, or the other model's events, fall outside the interval."""
    harm, res = cases[1]  # continuous, rotating wedge
    est = montecarlo_survival(res, harm, trials=TRIALS, seed=5)
    assert not est.team.contains(res.team_survival * 0.9)
    assert not est.team.contains(min(1.0, res.team_survival * 1.1))
    other = montecarlo_survival(res, harm, model="discrete", trials=TRIALS, seed=5)
    assert abs(other.predicted_team - res.team_survival) > 0.05
    assert not other.team.contains(res.team_survival)


def test_event_models_by_hand():
    harm = [[0.5, 0.2], [0.1, 0.0]]
    cells = [[(1, 0)], [(0, 0)], [(0, 1)]]
    # discrete: every pose visited, start included
    assert event_probabilities(cells, harm, "discrete")[:, 0].tolist() == [0.1, 0.5, 0.2]
    # continuous: per move, 1 - s_a^0.5 s_b^0.5
    cont = event_probabilities(cells, harm, "continuous")[:, 0]
    assert cont == pytest.approx([1 - math.sqrt(0.9 * 0.5), 1 - math.sqrt(0.5 * 0.8)])
    # a robot that keeps its cell (pivot) meets no continuous event but is counted again in the discrete model
    pivot = [[(1, 1), (1, 0)], [(1, 1), (0, 1)]]
    assert event_probabilities(pivot, harm, "continuous")[:, 0].tolist() == [0.0]
    assert event_probabilities(pivot, harm, "discrete")[:, 0].tolist() == [0.0, 0.0]


def test_certain_harm_and_no_move():
    harm = [[1.0], [0.0]]
    est = montecarlo_survival([[(1, 0)], [(0, 0)]], harm, model="continuous", trials=500, seed=1)
    assert est.team.successes == 0 and est.predicted_team == 0.0 and est.team.low == 0.0
    still = montecarlo_survival([[(1, 0)]], harm, model="continuous", trials=50, seed=1)
    assert still.team.estimate == 1.0 and still.team.high == 1.0


def test_seeded_and_deterministic(cases):
    harm, res = cases[0]
    a = montecarlo_survival(res, harm, trials=3000, seed=11)
    b = montecarlo_survival(res, harm, trials=3000, seed=11)
    c = montecarlo_survival(res, harm, trials=3000, seed=12)
    assert a == b
    assert a.team.successes != c.team.successes or a.robots != c.robots


@pytest.mark.parametrize("case,team,robots", [(0, 1819, [2504, 2615, 2488]), (1, 1641, [2588, 2306, 2451])])
def test_same_seed_same_counts_as_before(cases, case, team, robots):
    """Counts recorded with the first release's event code: a refactor must not change what a seed draws."""
    harm, res = cases[case]
    est = montecarlo_survival(res, harm, trials=3000, seed=11)
    assert (est.team.successes, [p.successes for p in est.robots]) == (team, robots)
    assert est.expected_survivors == sum(robots) / 3000


def test_chunking_does_not_change_results(cases, monkeypatch):
    import sraf.evaluate.montecarlo as mc

    harm, res = cases[2]
    whole = montecarlo_survival(res, harm, trials=2000, seed=3)
    monkeypatch.setattr(mc, "_CHUNK_DRAWS", 1000)  # many small chunks
    assert montecarlo_survival(res, harm, trials=2000, seed=3) == whole


def test_wilson_interval():
    lo, hi = wilson_interval(50, 100)
    assert (lo, hi) == pytest.approx((0.40383, 0.59617), abs=1e-5)
    z = 1.959963984540054
    assert wilson_interval(0, 40)[1] == pytest.approx(z * z / (40 + z * z))
    assert wilson_interval(40, 40) == (pytest.approx(40 / (40 + z * z)), 1.0)
    with pytest.raises(SettingsError, match="trials must be positive, got 0"):
        wilson_interval(1, 0)
    with pytest.raises(SettingsError, match=r"confidence must be in \(0, 1\)"):
        wilson_interval(1, 2, confidence=1.0)


def test_bad_arguments():
    with pytest.raises(SettingsError, match="trials must be a positive integer, got 0"):
        montecarlo_survival([[(0, 0)]], [[0.1]], trials=0)
    with pytest.raises(SettingsError, match="model 'fuzzy' is unknown; choose one of discrete, continuous"):
        montecarlo_survival([[(0, 0)]], [[0.1]], model="fuzzy")
    with pytest.raises(SettingsError, match=r"the plan leaves the 1x2 map: robot 1 at step 1 is on cell \(1, 0\)"):
        event_probabilities([[(0, 0), (0, 1)], [(0, 1), (1, 0)]], [[0.1, 0.2]], "continuous")

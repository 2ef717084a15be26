"""The evaluators follow docs/model.md section 5.1: Monte Carlo per part of the harm, exposure per robot's own field."""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_sight as RS
import sraf
from sraf import Threat
from sraf.errors import SettingsError
from sraf.evaluate.exposure import exact_exposure, sampled_exposure
from sraf.evaluate.montecarlo import event_probabilities, montecarlo_survival

TRIALS = 20_000


@pytest.fixture(scope="module")
def shielded_cases():
    """Plans with shielding, line-of-sight threats behind walls and uneven vulnerabilities, survival inside (0, 1)."""
    rng = np.random.default_rng(11)
    bg = rng.uniform(0.0, 0.01, (10, 8))
    obs = np.zeros((10, 8), bool)
    obs[4, 0:3] = True
    threats = [Threat((-1.5, 3.0), 14.0, "linear", 1.0, 0.15, line_of_sight=True),
               Threat((5.0, 9.0), 5.0, "gaussian", 0.8, 0.3, line_of_sight=True),
               Threat((7.0, 2.0), 3.0, "linear", 1.0, 0.2)]
    out = []
    for form, sigma, v in (("column", 1.0, None), ("wedge", 0.5, [1.0, 1.5, 0.5]), ("line", 0.75, [2.0, 1.0, 0.0])):
        res = sraf.plan(bg, form, robots=3, obstacles=obs, threats=threats, shielding=sigma, vulnerability=v,
                        rotation_step=45)
        out.append((bg, obs, threats, sigma, v, res))
    res = sraf.plan(bg, "wedge", robots=3, obstacles=obs, threats=threats, vulnerability=[1.0, 2.0, 0.5],
                    model="continuous")
    out.append((bg, obs, threats, 0.0, [1.0, 2.0, 0.5], res))
    return out


def test_events_per_part_and_predictions(shielded_cases):
    for bg, obs, threats, sigma, v, res in shielded_cases:
        probs = event_probabilities(res, sraf.ThreatMap(bg, obs), res.settings.model)
        # one block of events per part: the background, then each threat
        assert probs.shape[0] == (len(threats) + 1) * res.step_log_survival.shape[0]
        est = montecarlo_survival(res, sraf.ThreatMap(bg, obs), trials=10)
        assert est.predicted_robots == pytest.approx(res.robot_survival, rel=1e-10)
        if res.settings.model == "discrete":
            # the reference's per-robot, per-pose survivability, summed over the path
            want = [sum(RS.robot_log(bg, obs, threats, list(step), i, sigma, v) for step in res.cells)
                    for i in range(3)]
            assert est.predicted_robots == pytest.approx([math.exp(x) for x in want], rel=1e-9)


def test_calibration_with_shielding(shielded_cases):
    inside95, checks = 0, 0
    for n, (bg, obs, _, _, _, res) in enumerate(shielded_cases):
        assert 0.01 < res.team_survival < 0.99, "a calibration case must not be trivial"
        e95 = montecarlo_survival(res, sraf.ThreatMap(bg, obs), trials=TRIALS, seed=200 + n)
        e999 = montecarlo_survival(res, sraf.ThreatMap(bg, obs), trials=TRIALS, seed=200 + n, confidence=0.999)
        pairs = [(e95.team, e999.team, res.team_survival)] + list(zip(e95.robots, e999.robots, res.robot_survival))
        for p95, p999, pred in pairs:
            assert p999.contains(pred), (n, pred, p999)
            inside95 += p95.contains(pred)
            checks += 1
    assert inside95 >= 0.9 * checks


def test_monte_carlo_tells_shielding_apart(shielded_cases):
    """Power: the same plan evaluated without its shields is less safe, and the interval says so."""
    bg, obs, _, _, _, res = shielded_cases[0]
    est = montecarlo_survival(res, sraf.ThreatMap(bg, obs), trials=TRIALS, seed=3)
    bare = montecarlo_survival(res, sraf.ThreatMap(bg, obs), trials=TRIALS, seed=3, shielding=0.0)
    assert bare.predicted_team < res.team_survival
    assert not bare.team.contains(res.team_survival) and est.team.contains(res.team_survival)


def test_sampled_exposure_reads_each_robots_own_field():
    # one robot column of 2 going up a 3x1 strip under a threat with sight; vulnerability 2 doubles robot 1's harm
    t = Threat((-1.0, 0.0), 10.0, "step", 1.0, 0.2, line_of_sight=True)
    res = sraf.plan(np.zeros((4, 1)), "column", robots=2, start=(2, 0), goal=(0, 0), threats=[t],
                    vulnerability=[1.0, 2.0])
    e = sampled_exposure(res, np.zeros((4, 1)), n_time=4, n_points=1)
    assert e.robot_metric == pytest.approx((-math.log(0.8), -math.log(0.6)))
    # the exact exposure is the continuous sweep of the same fields
    x = exact_exposure(res, np.zeros((4, 1)))
    assert x.robot_path_integral == pytest.approx((-2 * math.log(0.8), -2 * math.log(0.6)))


def test_sampled_exposure_with_shielding_counts_the_teammates_where_they_are():
    # sigma = 1: the rear robot of a column pointing at the threat reads nothing from it
    t = Threat((-1.0, 0.0), 10.0, "step", 1.0, 0.2, line_of_sight=True)
    res = sraf.plan(np.zeros((4, 1)), "column", robots=2, start=(2, 0), goal=(0, 0), threats=[t], shielding=1.0)
    e = sampled_exposure(res, np.zeros((4, 1)), n_time=4, n_points=1)
    assert e.robot_metric[0] == pytest.approx(-math.log(0.8)) and e.robot_metric[1] == 0.0
    unshielded = sampled_exposure(res, np.zeros((4, 1)), n_time=4, n_points=1, shielding=0.0)
    assert unshielded.robot_metric[1] == pytest.approx(-math.log(0.8))
    with pytest.raises(SettingsError, match="no shielding"):
        exact_exposure(res, np.zeros((4, 1)))


def brute_sampled_harm(cells, bg, obs, threats, sigma, v, n_time, m):
    """Each robot's sampled metric written out loop by loop (docs/evaluation.md, lockstep at unit speed) with
    docs/model.md §5.1's harm: robot i's reading at a point counts the shields of its teammates where their centres are."""
    cells = np.asarray(cells, dtype=float)
    k = cells.shape[1]
    moves = list(zip(cells[:-1], cells[1:]))
    durations = [max(math.dist(a[i], b[i]) for i in range(k)) or 1.0 for a, b in moves]
    total_time = sum(durations)
    n = max(1, math.ceil(n_time * total_time - 1e-9))
    g = [(i + 0.5) / m - 0.5 for i in range(m)]

    def where(i, t):
        s = 0
        while s < len(durations) - 1 and t >= sum(durations[:s + 1]):
            s += 1
        u = t - sum(durations[:s])
        a, b = moves[s][0][i], moves[s][1][i]
        length = math.dist(a, b)
        return a if length == 0 else a + min(u, length) / length * (b - a)

    out = []
    for i in range(k):
        total, count = 0.0, 0
        for j in range(n):
            t = (j + 0.5) * total_time / n
            centres = [tuple(int(math.floor(x + 0.5)) for x in where(q, t)) for q in range(k)]
            p = where(i, t)
            for dr in g:
                for dc in g:
                    pose = list(centres)
                    pose[i] = (math.floor(p[0] + dr + 0.5), math.floor(p[1] + dc + 0.5))
                    total += -RS.robot_log(bg, obs, threats, pose, i, sigma, v)
                    count += 1
        out.append(total / count)
    return out


@pytest.mark.parametrize("sigma, v", [(0.0, [1.0, 2.0, 0.5]), (1.0, None), (0.5, [0.5, 1.0, 1.5])])
def test_sampled_exposure_matches_the_definition_loop(shielded_cases, sigma, v):
    bg, obs, threats = shielded_cases[0][:3]
    res = sraf.plan(bg, "column", robots=3, obstacles=obs, threats=threats, shielding=sigma, vulnerability=v)
    got = sampled_exposure(res, sraf.ThreatMap(bg, obs), n_time=3, n_points=4)
    want = brute_sampled_harm(res.cells, bg, obs, threats, sigma, v, 3, 2)
    assert got.robot_metric == pytest.approx(want, rel=1e-9)

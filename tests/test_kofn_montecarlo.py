"""Monte Carlo under k_of_n and per_threat (docs/model.md section 6.3): its 95 % interval holds the plan's objective."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sraf
from sraf.evaluate.montecarlo import montecarlo_survival
from sraf.model.maps import Threat

THREATS = [Threat((3.0, 2.0), 3.0, "linear", p_exist=0.5, p_harm=0.8, line_of_sight=True),
           Threat((6.0, 6.0), 2.5, "step", p_exist=0.3, p_harm=0.6)]


@pytest.mark.parametrize("team,k,existence,model", [
    ("k_of_n", 2, "per_cell", "discrete"), ("k_of_n", 1, "per_cell", "continuous"),
    ("k_of_n", 2, "per_threat", "discrete"), ("tspr", None, "per_threat", "discrete"),
    ("k_of_n", 2, "per_threat", "continuous"),
])
def test_interval_contains_the_planned_objective(team, k, existence, model):
    rng = np.random.default_rng(2)
    bg = rng.uniform(0.0, 0.15, (9, 9))
    res = sraf.plan(bg, "wedge", robots=3, team=team, k=k, existence=existence, model=model, threats=THREATS,
                    start="bottom", goal="top")
    est = montecarlo_survival(res, res.threat_map, trials=40_000, seed=7)
    if k is None:
        assert est.team.contains(res.objective)
        assert math.isclose(est.predicted_team, res.objective, rel_tol=1e-9)
    else:
        assert est.k_of_n.contains(res.objective), (est.k_of_n, res.objective)
        assert math.isclose(est.predicted_k_of_n, res.objective, rel_tol=1e-9)
    # the team and each robot too (many intervals at once: within 4 standard errors)
    for p, want in zip((est.team,) + est.robots, (res.team_survival,) + res.robot_survival):
        assert abs(p.estimate - want) <= 4 * math.sqrt(want * (1 - want) / p.trials) + 1e-12
    assert 0.0 <= est.expected_survivors <= 3.0
    assert est.to_dict()["expected_survivors"] == est.expected_survivors


def test_per_threat_draws_existence_once_per_trial():
    """One threat of p_exist 0.5 that surely harms: the team survives half of the trials, not 0.5 ** steps."""
    t = [Threat((0.0, 0.0), 50.0, "step", p_exist=0.5, p_harm=1.0)]
    res = sraf.plan(np.zeros((5, 1)), "column", robots=1, start=(4, 0), goal=(0, 0), threats=t, existence="per_threat")
    assert math.isclose(res.objective, 0.5)
    est = montecarlo_survival(res, res.threat_map, trials=20_000, seed=1)
    assert est.team.contains(0.5)
    cell = montecarlo_survival(res, res.threat_map, trials=20_000, seed=1, existence="per_cell")
    assert cell.team.contains(0.5 ** 5)

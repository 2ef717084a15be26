"""A third move model, registered here and nowhere in sraf, plans through every entry point (issue 20).

``cautious``: the discrete model with every pose counted twice (each robot survives every cell
it enters twice over).  Its optimum is the discrete one's path with twice its log objective, which
makes the checks exact: through the API, a scenario file, the CLI, Monte Carlo and a picture.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import sraf
from sraf.cli import main
from sraf.evaluate import montecarlo_survival
from sraf.formats.mapfiles import save_map
from sraf.formats.scenario import load_scenario
from sraf.model.moves import MOVE_MODELS, Discrete, NodeWeights, register_move_model
from sraf.search.ranking import solve_scenario


class Cautious(Discrete):
    name = "cautious"
    counts_start = True
    shields = False

    def weights(self, lat, harm, team, stored=False):
        w = super().weights(lat, harm, team, stored)
        if not isinstance(w, NodeWeights):
            raise NotImplementedError("the toy model takes node weights only")
        return NodeWeights(2.0 * w.node_cost, w.legal, w.move_cost)

    def step_log_survival(self, harm, cells):
        return 2.0 * super().step_log_survival(harm, cells)


@pytest.fixture
def cautious():
    register_move_model(Cautious())
    yield "cautious"
    MOVE_MODELS.pop("cautious", None)


@pytest.fixture
def harm():
    return np.random.default_rng(3).uniform(0.0, 0.4, size=(9, 8)).round(3)


def _check(res, harm):
    ref = sraf.plan(harm, "wedge", robots=3, model="discrete")
    assert res.poses == ref.poses
    assert res.log_objective == pytest.approx(2 * ref.log_objective, rel=1e-12)
    assert res.settings.model == "cautious"


def test_api(cautious, harm):
    _check(sraf.plan(harm, "wedge", robots=3, model=cautious), harm)


def test_scenario_file(cautious, harm, tmp_path):
    save_map(sraf.ThreatMap(harm), tmp_path / "m.csv")
    (tmp_path / "s.toml").write_text('[map]\nfile = "m.csv"\n[formation]\nname = "wedge"\nrobots = 3\n'
                                     '[criteria]\nmodel = "cautious"\n')
    res, _ = solve_scenario(load_scenario(tmp_path / "s.toml"))
    _check(res, harm)


def test_cli(cautious, harm, tmp_path, capsys):
    save_map(sraf.ThreatMap(harm), tmp_path / "m.csv")
    assert main(["plan", "--map", str(tmp_path / "m.csv"), "--formation", "wedge", "--model", "cautious",
                 "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    ref = sraf.plan(harm, "wedge", robots=3)
    assert [tuple(p) for p in out["poses"]] == list(ref.poses)
    assert out["log_objective"] == pytest.approx(2 * ref.log_objective, rel=1e-12)


def test_montecarlo(cautious, harm):
    res = sraf.plan(harm, "wedge", robots=3, model=cautious)
    mc = montecarlo_survival(res, harm, trials=20_000, seed=0)
    assert mc.team.contains(res.team_survival)


def test_picture(cautious, harm, tmp_path):
    from sraf.plot.plans import plot_plan

    res = sraf.plan(harm, "wedge", robots=3, model=cautious)
    ax = plot_plan(res, harm)
    ax.figure.savefig(tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 1000

"""Threat sources, shielding and vulnerability in scenario files, the CLI and ``--json`` (docs/model.md section 5.6)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sraf
from sraf.formats.scenario import Scenario, ScenarioError, load_scenario, save_scenario
from sraf.formats.scenario.fields import parse_threat_flag
from sraf.search.ranking import solve_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "sraf.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_example_shield_changes_the_best_formation_and_path():
    sc = load_scenario(EXAMPLES / "shield.toml")
    assert sc.shielding == 1.0 and any(t.line_of_sight for t in sc.threats)
    shielded, _ = solve_scenario(sc)
    plain, _ = solve_scenario(sc.updated(shielding=0.0))
    assert shielded.formation.name != plain.formation.name
    assert shielded.cells != plain.cells
    # each is the best of its own model: the other plan, re-planned under it, is no better
    assert shielded.objective > plain.objective
    tmap = sc.threat_map()
    other = sraf.run_plan(tmap, sc.updated(shielding=0.0).plan_settings().replace(
        formation=shielded.formation))
    assert other.objective <= plain.objective


def test_scenario_round_trip(tmp_path):
    sc = Scenario.from_dict({
        "shielding": 0.5, "vulnerability": [1, 2, 0.5],
        "map": {"shape": [6, 5], "obstacles": [[2, 1, 2, 3]]},
        "threats": [{"position": [-1, 2], "range": 8, "profile": "step", "p_harm": 0.4, "line_of_sight": True},
                    {"position": [3, 3], "range": 2}],
        "formation": {"name": "column", "robots": 3},
    })
    assert sc.vulnerability == (1.0, 2.0, 0.5) and sc.threats[0].line_of_sight and not sc.threats[1].line_of_sight
    save_scenario(sc, tmp_path / "s.toml")
    again = load_scenario(tmp_path / "s.toml")
    assert again == sc
    # with a vulnerability every threat stays a source (baking is exact only at vulnerability 1)
    assert len(sc.threat_map().threats) == 2 and not sc.threat_map().harm.any()
    res, _ = solve_scenario(sc)
    assert res.settings.shielding == 0.5 and res.settings.vulnerability == (1.0, 2.0, 0.5)
    assert [t["line_of_sight"] for t in res.to_dict()["threats"]] == [True, False]


def test_threats_without_sight_are_baked_as_before():
    sc = Scenario.from_dict({"map": {"shape": [5, 5]}, "threats": [{"position": [2, 2], "range": 2}]})
    tmap = sc.threat_map()
    assert tmap.threats == () and tmap.harm[2, 2] == 1.0


@pytest.mark.parametrize("data, msg", [
    ({"shielding": 2}, "scenario: shielding must be in [0, 1]"),
    ({"vulnerability": [1, -1, 1]}, "scenario: vulnerability must be finite numbers >= 0"),
    ({"vulnerability": [1, 1]}, "scenario: vulnerability has 2 values for the 3 robots"),
    ({"threats": [{"position": [1, 1], "range": 0}]}, "threat range must be a positive number"),
    ({"threats": [{"position": [1, 1], "range": 2, "line_of_sight": "yes"}]}, "line_of_sight must be true or false"),
    ({"shielding": 0.5, "criteria": {"model": "continuous"}}, "shielding 0.5 with the continuous model"),
])
def test_bad_scenario_values(data, msg):
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict({"map": {"shape": [5, 5]}} | data)
    assert msg in str(err.value) and "\n" not in str(err.value)


def test_threat_flag():
    t = parse_threat_flag("--threat", "-2,3.5,6,step,p_harm=0.4,los")
    assert t == sraf.Threat((-2.0, 3.5), 6.0, "step", 1.0, 0.4, line_of_sight=True)
    with pytest.raises(ScenarioError, match="--threat '1,2' must be ROW,COL,RANGE"):
        parse_threat_flag("--threat", "1,2")
    with pytest.raises(ScenarioError, match="is neither a profile"):
        parse_threat_flag("--threat", "1,2,3,wobbly")


def test_cli_flags_and_json(tmp_path):
    np.savetxt(tmp_path / "m.csv", np.zeros((6, 3)), delimiter=",")
    out = _cli("plan", "--map", str(tmp_path / "m.csv"), "--formation", "column", "--robots", "3", "--start", "3,1",
               "--goal", "0,1", "--threat=-2,1,20,step,p_harm=0.5,los", "--shielding", "1",
               "--vulnerability", "1,1,1", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    # only the front robot of a column pointing at the threat is harmed: 0.5 per pose, 4 poses
    assert d["objective"] == pytest.approx(0.5 ** 4) and d["robot_survival"][1:] == [1.0, 1.0]
    assert d["settings"]["shielding"] == 1.0 and d["settings"]["vulnerability"] == [1.0, 1.0, 1.0]
    assert d["threats"] == [{"position": [-2.0, 1.0], "range": 20.0, "profile": "step", "p_exist": 1.0,
                             "p_harm": 0.5, "line_of_sight": True}]


@pytest.mark.parametrize("flags, msg", [
    (["--shielding", "1.5"], "--shielding must be in [0, 1]"),
    (["--shielding", "nan"], "--shielding must be a finite number"),
    (["--vulnerability", "1,2"], "--vulnerability has 2 values"),
    (["--vulnerability", "1,-2,1"], "--vulnerability must be finite numbers >= 0"),
    (["--threat", "1,1,-3"], "threat range must be a positive number"),
    (["--shielding", "0.5", "--model", "continuous"], "shielding 0.5 with the continuous model"),
])
def test_cli_bad_values_exit_2_with_one_line(tmp_path, flags, msg):
    np.savetxt(tmp_path / "m.csv", np.zeros((5, 5)), delimiter=",")
    out = _cli("plan", "--map", str(tmp_path / "m.csv"), "--robots", "3", *flags)
    assert out.returncode == 2 and out.stdout == ""
    assert msg in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_simulate_replays_a_shielded_plan():
    pytest.importorskip("irsim")
    out = _cli("simulate", str(EXAMPLES / "shield.toml"), "--formation", "line", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    # the replay drives the plan exactly (omni robots, no lag here): the driven exposure is the planned one,
    # both read with the teammates' shields; the continuous sweep has no shielding, so no exact limit
    assert d["exact_metric"] is None and d["simulated_metric"] == pytest.approx(d["planned_metric"], rel=0.05)
    plain = json.loads(_cli("simulate", str(EXAMPLES / "shield.toml"), "--formation", "line", "--shielding", "0",
                            "--json").stdout)
    assert plain["planned_metric"] > d["planned_metric"]
